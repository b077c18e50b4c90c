//! Task dimensions, agent partitions, observation index maps, observations, state, termination,
//! reward and cost against the reference data: the task table and MaMuJoCo 1.2.2's own
//! observations along a rollout of each task (`tools/refgen/sg_info.py`).

mod common;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, ObsMode, TaskId};

#[test]
fn dimensions_and_partitions_match_tasks_json() {
    let tasks = common::json(common::refdata().join("safety_gymnasium_v4/tasks.json"));
    for task in TaskId::ALL {
        let t = &tasks["tasks"][task.table_key()];
        let env = common::env(task);
        let m = env.model();
        assert_eq!(m.nq() as u64, t["nq"].as_u64().unwrap(), "{task} nq");
        assert_eq!(m.nv() as u64, t["nv"].as_u64().unwrap(), "{task} nv");
        assert_eq!(m.nu() as u64, t["nu"].as_u64().unwrap(), "{task} nu");
        assert_eq!(
            env.state_dim() as u64,
            t["global_state_size"].as_u64().unwrap(),
            "{task} state"
        );
        assert_eq!(
            env.spec().velocity_threshold,
            t["sg_velocity_threshold"].as_f64().unwrap(),
            "{task} threshold"
        );
        assert_eq!(
            env.spec().max_episode_steps as u64,
            t["max_episode_steps"].as_u64().unwrap()
        );
        let qpos0: Vec<f64> = t["init_qpos"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(m.qpos0, qpos0, "{task} qpos0");
        for (a, agent) in env.spec().agents.iter().enumerate() {
            let part = t["partition"][agent.name].as_array().unwrap();
            let want: Vec<usize> = part
                .iter()
                .map(|n| n["global_action_index"].as_u64().unwrap() as usize)
                .collect();
            assert_eq!(
                env.layout().agent_actuators[a],
                want,
                "{task} {} actuators",
                agent.name
            );
            let joints: Vec<&str> = part
                .iter()
                .map(|n| n["actuator_joint"].as_str().unwrap())
                .collect();
            let ours: Vec<&str> = env.layout().agent_actuators[a]
                .iter()
                .map(|&i| m.joints[m.actuators[i].joint].name.as_str())
                .collect();
            assert_eq!(ours, joints, "{task} {} joints", agent.name);
            assert_eq!(
                env.layout().local_obs[a].len() as u64,
                t["obs_size_per_agent"][agent.name].as_u64().unwrap(),
                "{task} {} local obs size",
                agent.name
            );
        }
        // SafePO's actor observation: state + one-hot.
        let n = env.n_agents();
        assert_eq!(n, t["agents"].as_array().unwrap().len(), "{task} agents");
        assert_eq!(env.obs_dims(), vec![env.state_dim() + n; n]);
    }
}

/// MaMuJoCo's observation samples of a task (`<key>_obs.json`).
fn mamujoco_samples(task: TaskId) -> serde_json::Value {
    common::json(
        common::refdata().join(format!("safety_gymnasium_v4/{}_obs.json", task.table_key())),
    )
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn local_observations_follow_the_probed_index_maps() {
    for task in TaskId::ALL {
        let samples = mamujoco_samples(task);
        let env = common::env(task);
        for (a, agent) in env.spec().agents.iter().enumerate() {
            let want: Vec<String> = samples["header"]["obs_index_map"][agent.name]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap().to_string())
                .collect();
            let ours: Vec<String> = env.layout().local_obs[a].iter().map(|c| c.tag()).collect();
            assert_eq!(ours, want, "{task} {}", agent.name);
        }
    }
}

#[test]
fn the_original_index_maps_agree_with_the_probed_ones() {
    // The original reference trajectories carry maps fitted to stored runs; the probe of
    // MaMuJoCo's observation function must give the same.
    for task in TaskId::DEEPSAFEMPC {
        let file = common::refdata().join(format!("mujoco_3_17/{}_sine.json", task.refdata_stem()));
        let fitted = &common::json(file)["header"]["obs_index_map"];
        assert_eq!(
            fitted,
            &mamujoco_samples(task)["header"]["obs_index_map"],
            "{task}"
        );
    }
}

#[test]
fn observations_and_state_match_mamujoco_along_its_rollout() {
    // MaMuJoCo's own vectors after every step of its rollout, at full precision: our env set
    // to the same (qpos, qvel) must give them to the last bits (clips included). The body
    // quantities (the Humanoid's) are what a step leaves, not a function of the state alone:
    // `body_quantities_follow_mamujoco_along_its_rollout` checks them.
    for task in TaskId::ALL {
        let samples = mamujoco_samples(task);
        let steps = &samples["steps"];
        let mut cfg = EnvConfig::new(task);
        cfg.obs_mode = ObsMode::MaMuJoCo;
        let mut env = MultiAgentEnv::new(&cfg).unwrap();
        let n = steps["qpos"].as_array().unwrap().len();
        assert!(n >= 10, "{task}: {n} samples");
        for k in 0..n {
            let (qpos, qvel) = (floats(&steps["qpos"][k]), floats(&steps["qvel"][k]));
            env.reset_to(&qpos, &qvel).unwrap();
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + y.abs());
            let want_state = floats(&steps["state"][k]);
            assert_eq!(
                env.global_state().len(),
                want_state.len(),
                "{task}: state length"
            );
            let layout = env.layout().clone();
            for ((x, y), c) in env.global_state().iter().zip(want_state).zip(&layout.state) {
                assert!(
                    !c.is_generalized() || close(*x, y),
                    "{task} step {k}: state {x} vs {y}"
                );
            }
            let obs = env.observations();
            for (a, agent) in env.spec().agents.iter().enumerate() {
                let want = floats(&steps["obs"][agent.name][k]);
                assert_eq!(obs[a].len(), want.len(), "{task} {}", agent.name);
                for ((x, y), c) in obs[a].iter().zip(&want).zip(&layout.local_obs[a]) {
                    assert!(
                        !c.is_generalized() || close(*x, *y),
                        "{task} step {k} {}: {x} vs {y}",
                        agent.name
                    );
                }
            }
            // Termination: Gymnasium's is_healthy on the same state.
            let terminated = steps["terminated"][k].as_bool().unwrap();
            let healthy = env.spec().health.is_none_or(|h| h.is_healthy(&qpos, &qvel));
            assert_eq!(healthy, !terminated, "{task} step {k}: termination");
        }
    }
}

#[test]
fn body_quantities_reward_and_cost_follow_mamujoco_until_the_first_contact() {
    // The Humanoid observes what each step leaves of MuJoCo's body quantities (stale by an RK4
    // stage), and its velocity differences the mass centre of stale `xipos`: neither follows
    // from a state alone. Replayed from MaMuJoCo's initial state with its actions, every entry
    // of the state and of each agent's observation, the reward, the velocity and the cost must
    // be MaMuJoCo's while the robot falls free. From the first contact on, MuJoCo 2.3.3's
    // contacts (MaMuJoCo's) and 3.17's (what ours tracks, `tests/physics_pointwise.rs`) part.
    let task = TaskId::Humanoid9And8;
    let samples = mamujoco_samples(task);
    let steps = &samples["steps"];
    let mut cfg = EnvConfig::new(task);
    cfg.obs_mode = ObsMode::MaMuJoCo;
    let mut env = MultiAgentEnv::new(&cfg).unwrap();
    let init = &samples["init"];
    env.reset_to(&floats(&init["qpos"]), &floats(&init["qvel"]))
        .unwrap();
    let layout = env.layout().clone();
    let contact_free = |v: &[f64]| {
        v.iter()
            .zip(&layout.state)
            .all(|(x, c)| !matches!(c, deepsafempc::env::Coord::CfrcExt(..)) || *x == 0.0)
    };
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * (1.0 + y.abs());
    let mut checked = 0;
    for k in 0..steps["qpos"].as_array().unwrap().len() {
        let want = floats(&steps["state"][k]);
        if !contact_free(&want) {
            break;
        }
        let step = env.step_global(&floats(&samples["actions"][k])).unwrap();
        assert_eq!(step.state.len(), want.len());
        for ((x, y), c) in step.state.iter().zip(&want).zip(&layout.state) {
            assert!(close(*x, *y), "step {k}: state {} {x} vs {y}", c.tag());
        }
        for (a, agent) in env.spec().agents.iter().enumerate() {
            let want = floats(&steps["obs"][agent.name][k]);
            for ((x, y), c) in step.obs[a].iter().zip(&want).zip(&layout.local_obs[a]) {
                assert!(
                    close(*x, *y),
                    "step {k} {}: {} {x} vs {y}",
                    agent.name,
                    c.tag()
                );
            }
        }
        let reward = steps["reward"][k].as_f64().unwrap();
        assert!(
            close(step.reward, reward),
            "step {k}: reward {} vs {reward}",
            step.reward
        );
        let vx = steps["x_velocity"][k].as_f64().unwrap();
        assert!(
            (step.info.x_velocity - vx).abs() < 1e-9,
            "step {k}: x velocity {} vs {vx}",
            step.info.x_velocity
        );
        assert_eq!(
            step.cost,
            steps["cost"][k].as_f64().unwrap(),
            "step {k}: cost"
        );
        checked += 1;
    }
    assert!(checked >= 5, "{checked} contact-free steps");
}

#[test]
fn the_task_tables_reward_and_cost_constants_give_mamujocos_numbers() {
    // Where the velocity is a finite difference of qpos[0] (every planar robot), MaMuJoCo's
    // reward and Safety-Gymnasium's cost follow from its own states and actions alone: the
    // task table's weights, healthy reward and threshold must reproduce them (the env's use of
    // them is `tests/formulas.rs`'s).
    for task in TaskId::ALL {
        let env = common::env(task);
        let spec = env.spec().clone();
        let deepsafempc::env::VelocityPoint::RootSlides(x, _) = spec.velocity_point else {
            continue;
        };
        let samples = mamujoco_samples(task);
        let steps = &samples["steps"];
        let mut prev = floats(&samples["init"]["qpos"])[x];
        for k in 0..steps["qpos"].as_array().unwrap().len() {
            let now = floats(&steps["qpos"][k])[x];
            let vx = (now - prev) / env.dt();
            prev = now;
            let action = floats(&samples["actions"][k]);
            let ctrl = spec.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
            let reward = spec.forward_reward_weight * vx + spec.healthy_reward - ctrl;
            let want = steps["reward"][k].as_f64().unwrap();
            assert!(
                (reward - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{task} step {k}: reward {reward} vs {want}"
            );
            let v = spec.cost_velocity.from_components(&[vx]);
            let cost = if v > spec.velocity_threshold {
                1.0
            } else {
                0.0
            };
            assert_eq!(
                cost,
                steps["cost"][k].as_f64().unwrap(),
                "{task} step {k}: cost"
            );
        }
    }
}

#[test]
fn task_names_parse() {
    for t in TaskId::ALL {
        assert_eq!(t.name().parse::<TaskId>().unwrap(), t);
    }
    // Safety-Gymnasium's spelling of the Humanoid's partition parses too.
    assert_eq!(
        "humanoid-9|8".parse::<TaskId>().unwrap(),
        TaskId::Humanoid9And8
    );
    assert_eq!("humanoid".parse::<TaskId>().unwrap(), TaskId::Humanoid9And8);
    assert!("humanoid-9|9".parse::<TaskId>().is_err());
}

#[test]
fn velocity_clips_match_mamujocos_probe() {
    // sg_info.py set every qvel to 50 in MaMuJoCo and recorded what each agent's velocity
    // entries show: 10 where MaMuJoCo clips (the Hopper), 50 where it does not. The state clips
    // wherever the -v4 observation does (the Hopper, Walker2d).
    for task in TaskId::ALL {
        let samples = mamujoco_samples(task);
        let mut cfg = EnvConfig::new(task);
        cfg.obs_mode = ObsMode::MaMuJoCo;
        let mut env = MultiAgentEnv::new(&cfg).unwrap();
        let q = env.model().qpos0.clone();
        let v = vec![50.0; env.model().nv()];
        env.reset_to(&q, &v).unwrap();
        let obs = env.observations();
        for (a, agent) in env.spec().agents.iter().enumerate() {
            let shown = floats(&samples["header"]["qvel_clip_probe"][agent.name]);
            let ours: Vec<f64> = env.layout().local_obs[a]
                .iter()
                .zip(&obs[a])
                .filter(|(c, _)| matches!(c, deepsafempc::env::Coord::Qvel(_)))
                .map(|(_, x)| *x)
                .collect();
            assert!(!ours.is_empty(), "{task} {}", agent.name);
            assert!(
                ours.iter().all(|x| shown.contains(x)),
                "{task} {}: {ours:?} vs MaMuJoCo's {shown:?}",
                agent.name
            );
        }
        let clip = env.spec().state_qvel_clip.unwrap_or(f64::INFINITY);
        let velocities: Vec<f64> = env
            .global_state()
            .into_iter()
            .zip(&env.layout().state)
            .filter(|(_, c)| matches!(c, deepsafempc::env::Coord::Qvel(_)))
            .map(|(x, _)| x)
            .collect();
        assert_eq!(velocities.len(), env.model().nv(), "{task}");
        assert!(
            velocities.iter().all(|&x| x == 50f64.min(clip)),
            "{task}: state velocities {velocities:?}"
        );
    }
}

#[test]
fn the_physics_applies_the_action_that_applied_action_names() {
    // The predictor learns from `applied_action`: it must be exactly what the physics uses. Two
    // envs from one reset, one stepped with wild actions and one with their clamped copies, must
    // stay bit for bit together, and the clamp must have had work to do.
    use rand::{Rng, SeedableRng};
    for task in TaskId::ALL {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut raw, mut clamped) = (
            MultiAgentEnv::new(&EnvConfig::new(task)).unwrap(),
            MultiAgentEnv::new(&EnvConfig::new(task)).unwrap(),
        );
        let (a, b) = (raw.reset(Some(3)), clamped.reset(Some(3)));
        assert_eq!(a.state, b.state, "{task}");
        let bounds = raw.action_bounds();
        let mut moved = 0;
        for t in 0..20 {
            let wild: Vec<f64> = bounds
                .iter()
                .map(|[lo, hi]| rng.gen_range(3.0 * lo..3.0 * hi))
                .collect();
            let applied = raw.applied_action(&wild);
            moved += wild.iter().zip(&applied).filter(|(w, a)| w != a).count();
            assert!(
                applied
                    .iter()
                    .zip(&bounds)
                    .all(|(x, [lo, hi])| lo <= x && x <= hi),
                "{task}"
            );
            let s1 = raw.step(&raw.split_joint_action(&wild).unwrap()).unwrap();
            let s2 = clamped
                .step(&clamped.split_joint_action(&applied).unwrap())
                .unwrap();
            assert_eq!(s1.state, s2.state, "{task}: step {t}");
            if s1.done() {
                break;
            }
        }
        assert!(moved > 0, "{task}: no action was outside its box");
    }
    let humanoid = MultiAgentEnv::new(&EnvConfig::new(TaskId::Humanoid9And8)).unwrap();
    assert!(humanoid.action_bounds().iter().all(|b| *b == [-0.4, 0.4]));
}
