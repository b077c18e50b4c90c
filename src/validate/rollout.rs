//! Open-loop replays: run a sequence of global actions from an exact initial state and record
//! every step in the reference data's column layout.

use serde::Serialize;

use crate::env::MultiAgentEnv;
use crate::error::Result;
use crate::validate::reference::ReferenceRun;

/// Per-step columns; row k is the state after `actions[k]` (same names as `refdata`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct RolloutSteps {
    /// Generalized positions after each step.
    pub qpos: Vec<Vec<f64>>,
    /// Generalized velocities after each step.
    pub qvel: Vec<Vec<f64>>,
    /// Finite-difference torso x velocity of each step.
    pub x_velocity: Vec<f64>,
    /// Finite-difference torso y velocity of each step.
    pub y_velocity: Vec<f64>,
    /// The velocity the Safety-Gymnasium cost thresholds, per step.
    pub sg_velocity: Vec<f64>,
    /// Reward of each step.
    pub reward: Vec<f64>,
    /// Cost (0 or 1) of each step.
    pub cost: Vec<f64>,
    /// Whether each step is unhealthy (Ant's termination; the replay steps on regardless).
    pub terminated: Vec<bool>,
    /// Whether the step diverged (then it is the last row).
    pub diverged: Vec<bool>,
}

/// What a replay was run on, so that a written rollout is self-describing.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutHeader {
    /// Task CLI name, e.g. `ant-2x4`.
    pub task: String,
    /// Physics backend name.
    pub backend: String,
    /// Control duration of one step, in seconds.
    pub dt: f64,
    /// Generalized position coordinates.
    pub nq: usize,
    /// Generalized velocity coordinates.
    pub nv: usize,
    /// Actuators (the length of a global action).
    pub nu: usize,
    /// The task's cost velocity threshold.
    pub velocity_threshold: f64,
    /// The reference file replayed.
    pub source: String,
    /// How to read `steps` (row k is the state after `actions[k]`, replayed past terminations).
    pub note: &'static str,
}

/// A reference file replayed on our backend, in the reference data's layout.
#[derive(Debug, Clone, Serialize)]
pub struct Rollout {
    /// What was run.
    pub header: RolloutHeader,
    /// The reference's initial state.
    pub init: RolloutInit,
    /// The reference's global actions, as replayed.
    pub actions: Vec<Vec<f64>>,
    /// Our backend's per-step results.
    pub steps: RolloutSteps,
}

/// The initial state of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutInit {
    /// `qpos` at the start (length nq).
    pub qpos: Vec<f64>,
    /// `qvel` at the start (length nv).
    pub qvel: Vec<f64>,
}

/// Replays `actions` from `(qpos, qvel)` without noise. Like the reference generator, it keeps
/// stepping past Ant's termination (`terminated` then flags each unhealthy step); it stops early
/// only if the simulation diverges.
pub fn replay(
    env: &mut MultiAgentEnv,
    qpos: &[f64],
    qvel: &[f64],
    actions: &[Vec<f64>],
) -> Result<RolloutSteps> {
    env.reset_to(qpos, qvel)?;
    let mut out = RolloutSteps::default();
    for a in actions {
        if env.is_done() {
            // Keep stepping the same physics past a termination, as the reference files do.
            env.continue_episode();
        }
        let s = env.step_global(a)?;
        let (q, v) = env.get_state();
        out.qpos.push(q);
        out.qvel.push(v);
        out.x_velocity.push(s.info.x_velocity);
        out.y_velocity.push(s.info.y_velocity);
        out.sg_velocity.push(s.info.cost_velocity);
        out.reward.push(s.reward);
        out.cost.push(s.cost);
        out.terminated.push(s.end.is_terminated());
        out.diverged.push(s.end.is_diverged());
        if s.end.is_diverged() {
            break;
        }
    }
    Ok(out)
}

/// Replays a reference file's `init` and `actions`.
pub fn replay_reference(env: &mut MultiAgentEnv, run: &ReferenceRun) -> Result<Rollout> {
    let m = env.model();
    run.check_dims(m.nq(), m.nv(), m.nu())?;
    let steps = replay(env, &run.init.qpos, &run.init.qvel, &run.actions)?;
    let m = env.model();
    Ok(Rollout {
        header: RolloutHeader {
            task: env.spec().id.name().into(),
            backend: env.backend().name().into(),
            dt: m.control_dt(),
            nq: m.nq(),
            nv: m.nv(),
            nu: m.nu(),
            velocity_threshold: env.spec().velocity_threshold,
            source: run.path.display().to_string(),
            note: "row k of steps is the state after actions[k]; replayed from init without noise, past terminations",
        },
        init: RolloutInit {
            qpos: run.init.qpos.clone(),
            qvel: run.init.qvel.clone(),
        },
        actions: run.actions.clone(),
        steps,
    })
}

/// The scripted open-loop gait of the reference data: `a_j(t) = 0.8 sin(2π·1.5 Hz·t·dt + j)`.
pub fn sine_gait(nu: usize, dt: f64, steps: usize) -> Vec<Vec<f64>> {
    (0..steps)
        .map(|t| {
            (0..nu)
                .map(|j| 0.8 * (2.0 * std::f64::consts::PI * t as f64 * dt * 1.5 + j as f64).sin())
                .collect()
        })
        .collect()
}
