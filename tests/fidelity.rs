//! Rapier against the MuJoCo 3.17 reference data: the tolerances this backend reaches, so that a
//! regression fails. The targets, and where they are missed, are in the book's Fidelity chapter.
//!
//! Bounds are the measured figures (`fidelity --json`, release and test builds alike) with the
//! margin stated beside each; the files' own rounding (6 significant digits) is 5e-7–5e-6, so a
//! figure at that floor gets 2× (a change of the last digit), larger ones about 2–10×.

mod common;

use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::validate::fidelity::{
    Metric, ensemble_metrics, physics_pointwise, trajectory_metrics,
};

/// Asserts `error <= bound` for the metric whose name contains `key`.
fn check(ms: &[Metric], key: &str, bound: f64) {
    let m = ms
        .iter()
        .find(|m| m.name.contains(key))
        .unwrap_or_else(|| panic!("no metric '{key}'"));
    assert!(
        m.error <= bound,
        "{}: error {} > {} (ours {}, mujoco {})",
        m.name,
        m.error,
        bound,
        m.ours,
        m.mujoco
    );
}

#[test]
fn halfcheetah_trajectories() {
    let ms =
        trajectory_metrics(&EnvConfig::new(TaskId::HalfCheetah2x3), &common::refdata()).unwrap();
    check(&ms, "rest torso z", 1e-6); // measured 8.3e-8
    check(&ms, "rest pitch", 1e-6); // 2.1e-8
    check(&ms, "zero: max |qpos err|, steps 1-100", 1e-6); // 5.0e-7 (rounding)
    check(&ms, "sine: max |qpos err|, steps 1-20", 1e-6); // 5.0e-7
    check(&ms, "sine: max |qpos err|, steps 1-100", 1e-5); // 5.1e-6
    check(&ms, "random: max |qpos err|, steps 1-20", 1e-6); // 4.8e-7
    // Chaotic: its 20-step figure sits on the files' rounding (4.8e-7) and MuJoCo replayed live
    // agrees to 1e-14 after 20 steps, yet the 100-step figure is a lottery on the build's last
    // bits (2.4e-4 with Rapier's kinematics, 1.1e-3 with the tree kinematics; over 30 fresh
    // seeds both builds put about a third of the runs over the 1e-3 target:
    // docs/results/crosscheck-fresh-seeds.json). This bound catches a gross regression (Rapier's
    // own contacts: 1.45).
    check(&ms, "random: max |qpos err|, steps 1-100", 5e-3);
    check(&ms, "sine: x after 1000", 1e-5); // 1.6e-6 relative
}

/// The walkers' pointwise figures, over the falls and (the Hopper's sine and random runs, from
/// control step 68 and 71) the self-contacts: all at the files' rounding (4.8e-6–5.0e-6), bound
/// 1e-5 (2×).
#[test]
fn hopper_and_walker2d_trajectories() {
    for task in [TaskId::Hopper3x1, TaskId::Walker2d2x3] {
        let ms = trajectory_metrics(&EnvConfig::new(task), &common::refdata()).unwrap();
        assert_eq!(ms.len(), 6, "{task}: three sequences, 20 and 100 steps");
        pointwise_at_rounding(&ms);
    }
}

/// The Humanoid's physics (its multi-hinge bodies as chains of joint frames, MuJoCo's PGS
/// solver, self-contacts between its capsules and spheres) on its reference runs, which the
/// repository keeps to their first 200 control steps. Measured: zero 4.2e-6 / 5.0e-6, sine
/// 5.0e-6 / 8.6e-6, random 4.9e-6 over 20 steps (20 / 100 steps); the random run falls and lies on the floor, where the
/// difference grows from the files' rounding at step 68 to 1.5e-4 at step 100 (bound: the
/// target, 1e-3).
#[test]
fn humanoid_physics_trajectories() {
    let model = deepsafempc::physics::RobotModel::load_sidecar(
        common::assets_dir().join("humanoid.sim.json"),
    )
    .unwrap();
    let mut physics =
        deepsafempc::physics::RapierBackend::new(std::sync::Arc::new(model), &Default::default())
            .unwrap();
    let ms = physics_pointwise(&mut physics, &common::refdata(), "humanoid").unwrap();
    assert_eq!(ms.len(), 6);
    for kind in ["zero", "sine", "random"] {
        check(&ms, &format!("{kind}: max |qpos err|, steps 1-20"), 1e-5);
    }
    check(&ms, "zero: max |qpos err|, steps 1-100", 1e-5);
    check(&ms, "sine: max |qpos err|, steps 1-100", 2e-5);
    check(&ms, "random: max |qpos err|, steps 1-100", 1e-3);
}

/// The Humanoid task's pointwise figures, through its env (reward, termination and the body
/// quantities beside the physics above): the same sequences, the same bounds.
#[test]
fn humanoid_task_trajectories() {
    let ms =
        trajectory_metrics(&EnvConfig::new(TaskId::Humanoid9And8), &common::refdata()).unwrap();
    assert_eq!(ms.len(), 6, "three sequences, 20 and 100 steps");
    for kind in ["zero", "sine", "random"] {
        check(&ms, &format!("{kind}: max |qpos err|, steps 1-20"), 1e-5);
    }
    check(&ms, "sine: max |qpos err|, steps 1-100", 2e-5);
    check(&ms, "random: max |qpos err|, steps 1-100", 1e-3);
}

/// The Ant's reward and cost read the torso's frame where MuJoCo's `mj_step` leaves `xpos` (at
/// its last RK4 stage, not at the state the step ends in): its velocities must be the files'.
/// Differencing the end states instead is off by up to 0.039 m/s in the first 50 steps of the
/// random run. Measured: 5.0e-6 (the files' rounding over one control step).
#[test]
fn ant_velocities_read_the_torso_where_mujoco_leaves_it() {
    let mut env = common::env(TaskId::Ant2x4);
    let path = common::refdata().join("mujoco_3_17/ant_random.json");
    let (ours, r) = deepsafempc::validate::fidelity::replay_file(&mut env, &path, 100).unwrap();
    for k in 0..100 {
        for (a, b, what) in [
            (ours.x_velocity[k], r.steps.x_velocity[k], "x"),
            (ours.y_velocity[k], r.steps.y_velocity[k], "y"),
        ] {
            assert!((a - b).abs() <= 2e-5, "step {k} {what}_velocity {a} vs {b}");
        }
    }
}

/// The Ant's pointwise figures: all at the files' rounding (4.4e-6–5.0e-6), bound 1e-5 (2×).
fn pointwise_at_rounding(ms: &[Metric]) {
    for kind in ["zero", "sine", "random"] {
        check(ms, &format!("{kind}: max |qpos err|, steps 1-20"), 1e-5);
        check(ms, &format!("{kind}: max |qpos err|, steps 1-100"), 1e-5);
    }
}

#[test]
fn swimmer_trajectories() {
    let ms = trajectory_metrics(&EnvConfig::new(TaskId::Swimmer2x1), &common::refdata()).unwrap();
    check(&ms, "sine: max |qpos err|", 1e-5); // 4.6e-6 (rounding)
    check(&ms, "random: max |qpos err|", 1e-5); // 4.9e-6 (rounding)
    check(&ms, "zero: max |qpos err|", 1e-9); // 0
    check(&ms, "sine: x after 1000", 3e-3); // 2.0e-4 relative (1.4e-3 with Rapier's kinematics)
}

#[test]
fn ant_trajectories() {
    let ms = trajectory_metrics(&EnvConfig::new(TaskId::Ant2x4), &common::refdata()).unwrap();
    check(&ms, "rest torso z", 1e-6); // 1.3e-8
    pointwise_at_rounding(&ms);
    // Over 1000 steps single runs are chaotic (a debug and a release build already part after
    // ~100 steps: 0.30 against 0.06 here), so these bounds only catch gross regressions.
    // Measured-value regression bounds, not targets (the ensembles below are the yardstick).
    check(&ms, "sine: mean planar speed", 0.45);
    check(&ms, "random: mean planar speed", 0.45);
}

/// Every ensemble figure within the tolerance, except the listed known misses, which
/// must stay within their bound.
fn check_ensembles(task: TaskId, known_misses: &[(&str, f64)]) {
    let cmp = ensemble_metrics(&EnvConfig::new(task), &common::refdata(), None).unwrap();
    for kind in &cmp {
        assert_eq!(kind.runs, 20);
        for m in &kind.metrics {
            match known_misses.iter().find(|(k, _)| m.name == *k) {
                Some((_, bound)) => assert!(
                    m.error <= *bound,
                    "{task} {}: {} > known bound {bound}",
                    m.name,
                    m.error
                ),
                None => assert!(
                    m.pass,
                    "{task} {}: ours {} mujoco {} error {} > target {}",
                    m.name, m.ours, m.mujoco, m.error, m.target
                ),
            }
        }
    }
}

#[test]
fn swimmer_ensembles() {
    check_ensembles(TaskId::Swimmer2x1, &[]);
}

#[test]
fn halfcheetah_ensembles() {
    check_ensembles(TaskId::HalfCheetah2x3, &[]);
}

#[test]
fn ant_ensembles() {
    check_ensembles(TaskId::Ant2x4, &[]);
}

#[test]
fn hopper_ensembles() {
    check_ensembles(TaskId::Hopper3x1, &[]);
}

#[test]
fn walker2d_ensembles() {
    check_ensembles(TaskId::Walker2d2x3, &[]);
}

#[test]
fn humanoid_ensembles() {
    // Its sine file keeps 200 steps; the ensembles' 1,000 come from the gait formula.
    check_ensembles(TaskId::Humanoid9And8, &[]);
}
