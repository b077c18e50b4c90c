//! The MuJoCo backend (`cargo test --features mujoco`, after `make mujoco`): built from our URDF +
//! sidecar assets, it must reproduce the stored Python MuJoCo 3.17 trajectories.
#![cfg(feature = "mujoco")]

mod common;

use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv, Robot, TaskId};
use deepsafempc::validate::reference::ReferenceRun;
use deepsafempc::validate::rollout::replay;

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
    for task in TaskId::one_per_robot() {
        // Contacts amplify last-digit differences. The Ant is compared over its first 100
        // steps (the stored runs and ours agree to 1e-5 up to steps 122 and 174); so are the
        // walkers, whose assets put the knee and ankle frames on their hinges (one rounding
        // apart from MuJoCo's body frames), and which fall within that time.
        let n = match task.robot() {
            Robot::Ant | Robot::Hopper | Robot::Walker2d | Robot::Humanoid => 100,
            Robot::HalfCheetah | Robot::Swimmer => 1000,
        };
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
    for task in TaskId::one_per_robot() {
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
/// `gen_317.py` makes: MuJoCo 3 removed `option/@collision`; the Hopper and Walker2d come in
/// the local coordinates `tools/refgen/local_mjcf.py` writes, as MuJoCo 3 rejects global ones).
fn source_model(task: TaskId) -> mujoco_rs::prelude::MjModel {
    let file = match task.robot() {
        Robot::Hopper | Robot::Walker2d => "local",
        _ => "source",
    };
    let path = common::refdata().join(format!(
        "safety_gymnasium_v4/{}.{file}.xml",
        task.refdata_stem()
    ));
    let mut xml = deepsafempc::validate::refdata::read_text(&path).unwrap();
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

/// The compiled arrays of two models that must agree, as (name, max relative difference).
fn array_differences(
    ours: &mujoco_rs::prelude::MjModel,
    src: &mujoco_rs::prelude::MjModel,
) -> Vec<(&'static str, f64)> {
    vec![
        ("body_mass", max_rel(ours.body_mass(), src.body_mass())),
        (
            "body_inertia",
            max_rel(
                ours.body_inertia().iter().flatten(),
                src.body_inertia().iter().flatten(),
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
    ]
}

#[test]
fn model_from_our_assets_equals_mujoco_loading_the_original_xml() {
    use mujoco_rs::prelude::*;
    for task in TaskId::one_per_robot() {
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
        let checks = array_differences(&ours, &src);
        for (name, err) in checks {
            assert!(err <= 1e-6, "{task} {name}: relative difference {err}");
        }
        // Where the assets move a link frame onto its hinge (the walkers' knees and ankles),
        // body-frame arrays differ by design; the world-frame kinematics at qpos0 must not:
        // every body's centre of mass and every geom's position.
        let (mut d1, mut d2) = (MjData::new(&ours), MjData::new(&src));
        d1.forward();
        d2.forward();
        let world = [
            (
                "xipos",
                (d1.xipos().iter().flatten().zip(d2.xipos().iter().flatten()))
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max),
            ),
            (
                "geom_xpos",
                (d1.geom_xpos()
                    .iter()
                    .flatten()
                    .zip(d2.geom_xpos().iter().flatten()))
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max),
            ),
        ];
        for (name, err) in world {
            assert!(err <= 1e-12, "{task} {name} at qpos0: difference {err} m");
        }
        // Step both models side by side from qpos0 with the stored actions.
        let n = if task.robot() == Robot::Ant { 30 } else { 100 };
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
    // The same reference actions on both backends from the same initial state: with MuJoCo's
    // constraint model on Rapier the trajectories agree pointwise, not only statistically.
    let refdata = common::refdata();
    let max_err = |a: &deepsafempc::validate::rollout::RolloutSteps,
                   b: &deepsafempc::validate::rollout::RolloutSteps,
                   n: usize| {
        (0..n.min(a.qpos.len()).min(b.qpos.len()))
            .flat_map(|k| a.qpos[k].iter().zip(&b.qpos[k]).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max)
    };
    for task in TaskId::one_per_robot() {
        let (mut ra, mut mj) = (common::env(task), mujoco_env(task));
        for kind in ["zero", "sine", "random"] {
            let r = ReferenceRun::load(
                refdata.join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem())),
            )
            .unwrap();
            let n = r.actions.len().min(100);
            let a = replay(&mut ra, &r.init.qpos, &r.init.qvel, &r.actions[..n]).unwrap();
            let b = replay(&mut mj, &r.init.qpos, &r.init.qvel, &r.actions[..n]).unwrap();
            let (e20, e100) = (max_err(&a, &b, 20), max_err(&a, &b, 100));
            // HalfCheetah under random actions doubles a perturbation every ~2.5 steps: from
            // 1e-14 at step 20 its 100-step figure is a lottery on the last bits of either
            // build (about a third of fresh seeds miss 1e-3 with any build measured:
            // docs/results/crosscheck-fresh-seeds.json), so it is held to a gross-regression
            // bound; every 20-step figure and every other run to the targets.
            let bound_100 = if task.robot() == Robot::HalfCheetah && kind == "random" {
                5e-3
            } else {
                1e-3
            };
            assert!(
                e20 <= 1e-4 && e100 <= bound_100,
                "{task} {kind}: {e20:e} @20, {e100:e} @100"
            );
        }
    }
}

#[test]
fn smooth_dynamics_and_constraint_solve_match_mujoco_state_by_state() {
    // Along MuJoCo's random run: M, qfrc_smooth, qacc_smooth and the constrained qacc that the
    // Rapier backend computes at MuJoCo's own states. Both start their solves from a zero warm
    // start here, so qacc differs only by where the two solvers stop.
    use deepsafempc::env::AssetSource;
    use deepsafempc::physics::mujoco::MujocoBackend;
    use deepsafempc::physics::sidecar::ConstraintSolver;
    use deepsafempc::physics::{PhysicsBackend, RapierBackend, RapierSettings};
    let refdata = common::refdata();
    for task in TaskId::one_per_robot() {
        let model = AssetSource::Embedded.load(task.spec().asset).unwrap();
        let mut r = RapierBackend::new(model.clone(), &RapierSettings::default()).unwrap();
        let mut mj = MujocoBackend::new(model.clone()).unwrap();
        let run = ReferenceRun::load(
            refdata.join(format!("mujoco_3_17/{}_random.json", task.refdata_stem())),
        )
        .unwrap();
        mj.set_state(&run.init.qpos, &run.init.qvel).unwrap();
        let (mut q, mut v) = (vec![0.0; model.nq()], vec![0.0; model.nv()]);
        let relerr = |x: &[f64], y: &[f64]| {
            x.iter()
                .zip(y)
                .map(|(a, b)| (a - b).abs() / (1.0 + b.abs()))
                .fold(0.0, f64::max)
        };
        let mut worst = [0.0f64; 4];
        let mut loose = 0;
        for a in run.actions.iter().take(200) {
            mj.get_state(&mut q, &mut v);
            r.set_state(&q, &v).unwrap();
            let s = r.constraint_snapshot(a).unwrap();
            mj.set_state(&q, &v).unwrap();
            mj.forward_report(a).unwrap();
            let (m, f_s, a_s, qacc) = mj.smooth_dynamics();
            worst[0] = worst[0].max(relerr(&s.mass, &m));
            worst[1] = worst[1].max(relerr(&s.qfrc_smooth, &f_s));
            worst[2] = worst[2].max(relerr(&s.qacc_smooth, &a_s));
            worst[3] = worst[3].max(relerr(&s.qacc, &qacc));
            loose += usize::from(relerr(&s.qacc, &qacc) >= 1e-8);
            mj.step(a).unwrap();
        }
        assert!(
            worst[0] < 1e-12 && worst[1] < 1e-11 && worst[2] < 1e-10,
            "{task}: {worst:?}"
        );
        if model.options.solver == ConstraintSolver::Pgs {
            // PGS stops after the sweep whose improvement falls under its tolerance, and
            // converges slowly: where inputs a rounding apart (the mass matrix above) put a
            // state at the edge of that test, the two stop a sweep apart and qacc differs by
            // that sweep (12 of the Humanoid's 200 states, up to 3e-3). On the others, and
            // on MuJoCo's own solver inputs always (`tests/physics_pgs.rs`), they agree.
            assert!(
                loose <= 20 && worst[3] < 1e-2,
                "{task}: {loose} states, qacc {worst:?}"
            );
        } else {
            assert!(worst[3] < 1e-8, "{task}: qacc {worst:?}");
        }
    }
}

#[test]
fn contacts_and_forces_match_mujoco_on_the_same_states() {
    use deepsafempc::validate::crosscheck::compare_along;
    let refdata = common::refdata();
    // The Hopper's sine and random runs reach its self-contacts (torso, thigh, leg and foot
    // against each other, frictionless) from control steps 68 and 71.
    for task in [
        TaskId::HalfCheetah2x3,
        TaskId::Ant2x4,
        TaskId::Hopper3x1,
        TaskId::Walker2d2x3,
    ] {
        for kind in ["sine", "random"] {
            let r = ReferenceRun::load(
                refdata.join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem())),
            )
            .unwrap();
            let c = compare_along(
                task,
                &r.init.qpos,
                &r.init.qvel,
                &r.actions[..300.min(r.actions.len())],
            )
            .unwrap();
            assert_eq!(c.contact_count_mismatches, 0, "{task} {kind}: {c:?}");
            assert!(
                c.mean_active_contacts > 0.1,
                "{task} {kind}: the run must touch the floor: {c:?}"
            );
            assert!(c.max_penetration_err < 1e-10, "{task} {kind}: {c:?}");
            assert!(
                c.max_normal_force_rel_err < 1e-6 && c.max_friction_force_rel_err < 1e-6,
                "{task} {kind}: {c:?}"
            );
            assert!(
                c.max_qpos_err < 1e-8 && c.max_qvel_err < 1e-6,
                "{task} {kind}: {c:?}"
            );
        }
    }
}

#[test]
fn the_mujoco_backend_refuses_bad_controls_and_reports_its_silent_resets_as_divergences() {
    use deepsafempc::Error;
    use deepsafempc::env::StepEnd;
    use deepsafempc::physics::PhysicsBackend;
    use deepsafempc::physics::mujoco::MujocoBackend;
    for task in TaskId::one_per_robot() {
        let model = deepsafempc::env::AssetSource::Embedded
            .load(task.spec().asset)
            .unwrap();
        let nu = model.nu();
        let mut b = MujocoBackend::new(model).unwrap();
        for len in [0, nu - 1, nu + 1] {
            assert!(matches!(
                b.step(&vec![0.1; len]),
                Err(Error::ActionLength { got, .. }) if got == len
            ));
        }
        assert!(matches!(
            b.step(&vec![f64::INFINITY; nu]),
            Err(Error::NonFiniteAction { .. })
        ));
        assert!(b.forward_report(&vec![0.0; nu + 2]).is_err());
        // A velocity MuJoCo cannot integrate: it resets the simulation to qpos0 with a warning;
        // the env sees a divergence (state restored, episode over), not a teleport.
        let mut env = mujoco_env(task);
        env.reset(Some(0));
        let (q, mut v) = env.get_state();
        v.iter_mut().for_each(|x| *x = 1e12);
        env.reset_to(&q, &v).unwrap();
        let s = env.step_global(&vec![0.0; nu]).unwrap();
        assert_eq!(s.end, StepEnd::Diverged, "{task}");
        assert_eq!(
            env.get_state(),
            (q, v),
            "{task}: the state before the step is kept"
        );
    }
}

/// The Humanoid (no task over it yet): the MJCF written from our assets, whose bodies of several
/// hinges are chains of joint frames, must be MuJoCo's own Humanoid — the same dimensions,
/// masses, joints and geoms, the same world-frame kinematics at qpos0 — and step like it: MuJoCo
/// 3.17 on both models side by side with the stored random actions for 100 control steps.
#[test]
fn humanoid_from_our_assets_is_mujocos_humanoid() {
    use mujoco_rs::prelude::*;
    let model = deepsafempc::env::AssetSource::Embedded
        .load("humanoid")
        .unwrap();
    let ours = MjModel::from_xml_string(&deepsafempc::physics::mjcf::to_mjcf(&model)).unwrap();
    let xml = deepsafempc::validate::refdata::read_text(
        &common::refdata().join("safety_gymnasium_v4/humanoid.local.xml"),
    )
    .unwrap();
    let src = MjModel::from_xml_string(&xml).unwrap();
    let (o, s) = (ours.ffi(), src.ffi());
    assert_eq!(
        (o.nq, o.nv, o.nu, o.nbody, o.njnt, o.ngeom),
        (s.nq, s.nv, s.nu, s.nbody, s.njnt, s.ngeom)
    );
    assert_eq!((o.nbody, o.njnt), (14, 18));
    assert_eq!(ours.body_parentid(), src.body_parentid());
    assert_eq!(ours.jnt_bodyid(), src.jnt_bodyid());
    for (name, err) in array_differences(&ours, &src) {
        assert!(err <= 1e-12, "{name}: relative difference {err}");
    }
    let (mut d1, mut d2) = (MjData::new(&ours), MjData::new(&src));
    d1.forward();
    d2.forward();
    let far = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    assert!(far(d1.xipos(), d2.xipos()) <= 1e-12, "xipos at qpos0");
    assert!(
        far(d1.geom_xpos(), d2.geom_xpos()) <= 1e-12,
        "geom_xpos at qpos0"
    );
    let r = ReferenceRun::load(common::refdata().join("mujoco_3_17/humanoid_random.json")).unwrap();
    for (k, a) in r.actions.iter().take(100).enumerate() {
        d1.ctrl_mut().copy_from_slice(a);
        d2.ctrl_mut().copy_from_slice(a);
        for _ in 0..model.options.frame_skip {
            d1.step();
            d2.step();
        }
        for (i, (x, y)) in d1.qpos().iter().zip(d2.qpos()).enumerate() {
            assert!((x - y).abs() <= 1e-6, "step {k} qpos[{i}]: {x} vs {y}");
        }
    }
}

/// MuJoCo's per-body quantities as a step leaves them (`xipos`, `cinert`, `cvel` at the last
/// RK4 stage, `cfrc_ext` from that stage's contact forces by `mj_rnePostConstraint`,
/// `qfrc_actuator`): Rapier's must be MuJoCo's own, from the same states of the Humanoid's
/// random run (standing, falling, lying on the floor with a dozen contacts) after one step.
#[test]
fn humanoid_body_quantities_match_mujoco_after_a_step() {
    use deepsafempc::physics::mujoco::MujocoBackend;
    use deepsafempc::physics::{PhysicsBackend, RapierBackend};
    let model = deepsafempc::env::AssetSource::Embedded
        .load("humanoid")
        .unwrap();
    let mut rapier = RapierBackend::new(model.clone(), &Default::default()).unwrap();
    let mut mujoco = MujocoBackend::new(model.clone()).unwrap();
    let r = ReferenceRun::load(common::refdata().join("mujoco_3_17/humanoid_random.json")).unwrap();
    let (mut contacts_seen, mut exact) = (0.0f64, 0);
    for k in [0usize, 10, 20, 40, 60, 90, 120, 150] {
        let mut worst = 0.0f64;
        let (q, v) = (&r.steps.qpos[k], &r.steps.qvel[k]);
        for b in [&mut rapier as &mut dyn PhysicsBackend, &mut mujoco] {
            b.set_state(q, v).unwrap();
            b.step(&r.actions[k + 1]).unwrap();
        }
        let (ours, theirs) = (
            rapier.body_quantities().unwrap(),
            mujoco.body_quantities().unwrap(),
        );
        assert_eq!(ours.xipos.len(), 14);
        let close = |name: &str, a: &[f64], b: &[f64], worst: &mut f64| {
            let scale = b.iter().fold(1.0f64, |s, x| s.max(x.abs()));
            let d = a
                .iter()
                .zip(b)
                .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
            *worst = worst.max(d / scale);
            assert!(
                d <= 1e-5 * scale,
                "state {k} {name}: {d:.2e} (scale {scale:.2e})"
            );
        };
        let mut close = |name: &str, a: &[f64], b: &[f64]| close(name, a, b, &mut worst);
        let flat = |x: &[[f64; 3]]| x.iter().flatten().copied().collect::<Vec<_>>();
        close("xipos", &flat(&ours.xipos), &flat(&theirs.xipos));
        close("mass", &ours.mass, &theirs.mass);
        let c10 = |x: &[[f64; 10]]| x.iter().flatten().copied().collect::<Vec<_>>();
        close("cinert", &c10(&ours.cinert), &c10(&theirs.cinert));
        let c6 = |x: &[[f64; 6]]| x.iter().flatten().copied().collect::<Vec<_>>();
        close("cvel", &c6(&ours.cvel), &c6(&theirs.cvel));
        close("cfrc_ext", &c6(&ours.cfrc_ext), &c6(&theirs.cfrc_ext));
        close("qfrc_actuator", &ours.qfrc_actuator, &theirs.qfrc_actuator);
        contacts_seen =
            contacts_seen.max(c6(&theirs.cfrc_ext).iter().fold(0.0, |s, x| s.max(x.abs())));
        exact += usize::from(worst <= 1e-10);
    }
    assert!(
        contacts_seen > 100.0,
        "the states include contacts ({contacts_seen} N)"
    );
    // Measured: seven of the eight states agree to 3e-13; from state 60 the step ends 1.6e-6
    // apart in cvel (1e-8 in xipos), where PGS, short of its optimum, takes a different path
    // on rounding-level differences of its inputs.
    assert!(exact >= 6, "{exact} of 8 states agree to 1e-10");
}
