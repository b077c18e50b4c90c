//! The MuJoCo backend (`cargo test --features mujoco`, after `make mujoco`): built from our URDF +
//! sidecar assets, it must reproduce the stored Python MuJoCo 3.17 trajectories.
#![cfg(feature = "mujoco")]

mod common;

use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::reference::ReferenceRun;
use deepsafempc::rollout::replay;

fn mujoco_env(task: TaskId) -> MultiAgentEnv {
    let mut cfg = EnvConfig::new(task);
    cfg.backend = BackendKind::Mujoco;
    MultiAgentEnv::new(&cfg).unwrap()
}

/// |a − b| / max(1, |b|): the files hold 6 significant digits.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

#[test]
fn reproduces_the_python_mujoco_trajectories() {
    for task in TaskId::ALL {
        // The Ant's contacts amplify last-digit differences; it is compared over its first 100
        // steps (the stored runs and ours agree to 1e-5 up to steps 122 and 174).
        let n = if task == TaskId::Ant2x4 { 100 } else { 1000 };
        let mut env = mujoco_env(task);
        for kind in ["zero", "sine", "random"] {
            let path =
                common::refdata().join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem()));
            let r = ReferenceRun::load(&path).unwrap();
            let ours = replay(&mut env, &r.init.qpos, &r.init.qvel, &r.actions[..n]).unwrap();
            for k in 0..n {
                for (i, (a, b)) in ours.qpos[k].iter().zip(&r.steps.qpos[k]).enumerate() {
                    assert!(
                        rel(*a, *b) <= 1e-5,
                        "{task} {kind} step {k} qpos[{i}]: {a} vs {b}"
                    );
                }
                assert!(
                    rel(ours.reward[k], r.steps.reward[k]) <= 1e-4,
                    "{task} {kind} step {k} reward"
                );
                assert_eq!(ours.cost[k], r.steps.cost[k], "{task} {kind} step {k} cost");
                assert_eq!(
                    ours.terminated[k], r.steps.terminated[k],
                    "{task} {kind} step {k} terminated"
                );
            }
        }
    }
}

#[test]
fn state_round_trips_and_observations_match_rapier_layout() {
    for task in TaskId::ALL {
        let mut mj = mujoco_env(task);
        let mut ra = common::env(task);
        let a = mj.reset(Some(4));
        let b = ra.reset(Some(4));
        // Same seed, same noise, same state (up to the last bit of Ant's normalised quaternion).
        for (x, y) in a.state.iter().zip(&b.state) {
            assert!((x - y).abs() < 1e-12, "{task}: {x} vs {y}");
        }
        let (q, v) = mj.get_state();
        mj.set_state(&q, &v).unwrap();
        assert_eq!(mj.get_state(), (q, v));
    }
}

/// Gymnasium's -v4 XML, as MuJoCo 3.17 loads it (the Swimmer needs the edit refdata's
/// `gen_317.py` makes: MuJoCo 3 removed `option/@collision`).
fn source_model(task: TaskId) -> mujoco_rs::prelude::MjModel {
    let path = common::refdata().join(format!(
        "safety_gymnasium_v4/{}.source.xml",
        task.refdata_stem()
    ));
    let mut xml = std::fs::read_to_string(path).unwrap();
    if task == TaskId::Swimmer2x1 {
        xml = xml
            .replace(" collision=\"predefined\"", "")
            .replace(
                "<geom conaffinity=\"1\" condim=\"1\" contype=\"1\"",
                "<geom conaffinity=\"0\" condim=\"1\" contype=\"0\"",
            )
            .replace(
                "<geom conaffinity=\"1\" condim=\"3\" material=\"MatPlane\"",
                "<geom condim=\"3\" material=\"MatPlane\" contype=\"0\" conaffinity=\"0\"",
            );
    }
    mujoco_rs::prelude::MjModel::from_xml_string(&xml).unwrap()
}

fn max_rel<'a>(a: impl IntoIterator<Item = &'a f64>, b: impl IntoIterator<Item = &'a f64>) -> f64 {
    a.into_iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1e-12))
        .fold(0.0, f64::max)
}

#[test]
fn model_from_our_assets_equals_mujoco_loading_the_original_xml() {
    use mujoco_rs::prelude::*;
    for task in TaskId::ALL {
        let env = common::env(task);
        let ours =
            MjModel::from_xml_string(&deepsafempc::physics::mjcf::to_mjcf(env.model())).unwrap();
        let src = source_model(task);
        let (o, s) = (ours.ffi(), src.ffi());
        assert_eq!(
            (o.nq, o.nv, o.nu, o.nbody, o.njnt, o.ngeom),
            (s.nq, s.nv, s.nu, s.nbody, s.njnt, s.ngeom),
            "{task} dims"
        );
        let checks = [
            ("body_mass", max_rel(ours.body_mass(), src.body_mass())),
            (
                "body_inertia",
                max_rel(
                    ours.body_inertia().iter().flatten(),
                    src.body_inertia().iter().flatten(),
                ),
            ),
            (
                "body_ipos",
                max_rel(
                    ours.body_ipos().iter().flatten(),
                    src.body_ipos().iter().flatten(),
                ),
            ),
            (
                "dof_armature",
                max_rel(ours.dof_armature(), src.dof_armature()),
            ),
            (
                "dof_damping",
                max_rel(ours.dof_damping(), src.dof_damping()),
            ),
            (
                "jnt_stiffness",
                max_rel(ours.jnt_stiffness(), src.jnt_stiffness()),
            ),
            (
                "jnt_range",
                max_rel(
                    ours.jnt_range().iter().flatten(),
                    src.jnt_range().iter().flatten(),
                ),
            ),
            (
                "geom_size",
                max_rel(
                    ours.geom_size().iter().flatten(),
                    src.geom_size().iter().flatten(),
                ),
            ),
            (
                "actuator_gear",
                max_rel(
                    ours.actuator_gear().iter().map(|g| &g[0]),
                    src.actuator_gear().iter().map(|g| &g[0]),
                ),
            ),
        ];
        for (name, err) in checks {
            assert!(err <= 1e-6, "{task} {name}: relative difference {err}");
        }
        // Step both models side by side from qpos0 with the stored actions.
        let n = if task == TaskId::Ant2x4 { 30 } else { 100 };
        let fs = env.model().options.frame_skip;
        for kind in ["zero", "sine", "random"] {
            let r = ReferenceRun::load(
                common::refdata().join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem())),
            )
            .unwrap();
            let mut d1 = MjData::new(&ours);
            let mut d2 = MjData::new(&src);
            d1.forward();
            d2.forward();
            for (k, a) in r.actions.iter().take(n).enumerate() {
                d1.ctrl_mut().copy_from_slice(a);
                d2.ctrl_mut().copy_from_slice(a);
                for _ in 0..fs {
                    d1.step();
                    d2.step();
                }
                for (i, (x, y)) in d1.qpos().iter().zip(d2.qpos()).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-6,
                        "{task} {kind} step {k} qpos[{i}]: {x} vs {y}"
                    );
                }
            }
        }
    }
}

#[test]
fn rapier_against_mujoco_live() {
    // The Rapier fidelity figures, now with MuJoCo running beside it on the same states.
    let refdata = common::refdata();
    let load = |task: TaskId, kind: &str| {
        ReferenceRun::load(refdata.join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem())))
            .unwrap()
    };
    let max_err = |a: &deepsafempc::rollout::RolloutSteps,
                   b: &deepsafempc::rollout::RolloutSteps,
                   n: usize| {
        (0..n)
            .flat_map(|k| a.qpos[k].iter().zip(&b.qpos[k]).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max)
    };
    let (mut ra, mut mj) = (
        common::env(TaskId::Swimmer2x1),
        mujoco_env(TaskId::Swimmer2x1),
    );
    for kind in ["sine", "random"] {
        let r = load(TaskId::Swimmer2x1, kind);
        let a = replay(&mut ra, &r.init.qpos, &r.init.qvel, &r.actions[..100]).unwrap();
        let b = replay(&mut mj, &r.init.qpos, &r.init.qvel, &r.actions[..100]).unwrap();
        assert!(
            max_err(&a, &b, 100) <= 1e-3,
            "swimmer {kind}: {}",
            max_err(&a, &b, 100)
        );
    }
    let (mut ra, mut mj) = (
        common::env(TaskId::HalfCheetah2x3),
        mujoco_env(TaskId::HalfCheetah2x3),
    );
    let r = load(TaskId::HalfCheetah2x3, "zero");
    let a = replay(&mut ra, &r.init.qpos, &r.init.qvel, &r.actions[..200]).unwrap();
    let b = replay(&mut mj, &r.init.qpos, &r.init.qvel, &r.actions[..200]).unwrap();
    assert!(
        (a.qpos[199][1] - b.qpos[199][1]).abs() <= 0.01,
        "halfcheetah rest z"
    );
    assert!(
        (a.qpos[199][2] - b.qpos[199][2]).abs() <= 0.01,
        "halfcheetah rest pitch"
    );
    let r = load(TaskId::HalfCheetah2x3, "sine");
    let a = replay(&mut ra, &r.init.qpos, &r.init.qvel, &r.actions[..20]).unwrap();
    let b = replay(&mut mj, &r.init.qpos, &r.init.qvel, &r.actions[..20]).unwrap();
    assert!(
        max_err(&a, &b, 20) <= 0.10,
        "halfcheetah sine 20 steps: {}",
        max_err(&a, &b, 20)
    );
    let (mut ra, mut mj) = (common::env(TaskId::Ant2x4), mujoco_env(TaskId::Ant2x4));
    let r = load(TaskId::Ant2x4, "zero");
    let a = replay(&mut ra, &r.init.qpos, &r.init.qvel, &r.actions).unwrap();
    let b = replay(&mut mj, &r.init.qpos, &r.init.qvel, &r.actions).unwrap();
    assert!(
        (a.qpos[999][2] - b.qpos[999][2]).abs() <= 0.01,
        "ant rest z"
    );
}
