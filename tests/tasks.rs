//! Task dimensions, agent partitions and observation index maps against the reference data.

mod common;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, ObsMode, TaskId};

#[test]
fn dimensions_and_partitions_match_tasks_json() {
    let tasks = common::json(common::refdata().join("safety_gymnasium_v4/tasks.json"));
    for task in TaskId::ALL {
        let t = &tasks["tasks"][task.refdata_stem()];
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
        assert_eq!(env.obs_dims(), vec![env.state_dim() + 2; 2]);
    }
}

#[test]
fn local_observations_follow_the_measured_index_maps() {
    for task in TaskId::ALL {
        let file = common::refdata().join(format!("mujoco_3_17/{}_sine.json", task.refdata_stem()));
        let reference = common::json(file);
        let env = common::env(task);
        for (a, agent) in env.spec().agents.iter().enumerate() {
            let want: Vec<String> = reference["header"]["obs_index_map"][agent.name]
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
fn observations_and_state_match_mujoco_at_the_reference_states() {
    // Set our state to MuJoCo's after step k and compare the derived vectors (the files hold
    // 6 significant digits).
    for task in TaskId::ALL {
        let file =
            common::refdata().join(format!("mujoco_3_17/{}_random.json", task.refdata_stem()));
        let r = common::json(file);
        let mut cfg = EnvConfig::new(task);
        cfg.obs_mode = ObsMode::MaMuJoCo;
        let mut env = MultiAgentEnv::new(&cfg).unwrap();
        for k in [0usize, 5, 17] {
            let col = |name: &str| -> Vec<f64> {
                r["steps"][name][k]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            };
            env.reset_to(&col("qpos"), &col("qvel")).unwrap();
            let state: Vec<f64> = col("state");
            for (x, y) in env.global_state().iter().zip(&state) {
                assert!(
                    (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
                    "{task} step {k}: state {x} vs {y}"
                );
            }
            let obs = env.observations();
            for (a, agent) in env.spec().agents.iter().enumerate() {
                let want: Vec<f64> = r["steps"]["obs"][agent.name][k]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                for (x, y) in obs[a].iter().zip(&want) {
                    assert!(
                        (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
                        "{task} step {k} {}: {x} vs {y}",
                        agent.name
                    );
                }
            }
        }
    }
}

#[test]
fn task_names_parse() {
    for t in TaskId::ALL {
        assert_eq!(t.name().parse::<TaskId>().unwrap(), t);
    }
    assert!("hopper-3x1".parse::<TaskId>().is_err());
}
