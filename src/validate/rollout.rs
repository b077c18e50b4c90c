//! Open-loop replays: run a sequence of global actions from an exact initial state and record
//! every step in the reference data's column layout.

use serde::Serialize;

use crate::env::MultiAgentEnv;
use crate::error::Result;
use crate::validate::reference::ReferenceRun;

/// Per-step columns; row k is the state after `actions[k]` (same names as `refdata`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct RolloutSteps {
    pub qpos: Vec<Vec<f64>>,
    pub qvel: Vec<Vec<f64>>,
    pub x_velocity: Vec<f64>,
    pub y_velocity: Vec<f64>,
    pub sg_velocity: Vec<f64>,
    pub reward: Vec<f64>,
    pub cost: Vec<f64>,
    pub terminated: Vec<bool>,
    pub diverged: Vec<bool>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RolloutHeader {
    pub task: String,
    pub backend: String,
    pub dt: f64,
    pub nq: usize,
    pub nv: usize,
    pub nu: usize,
    pub velocity_threshold: f64,
    pub source: String,
    pub note: &'static str,
}

#[derive(Debug, Clone, Serialize)]
pub struct Rollout {
    pub header: RolloutHeader,
    pub init: RolloutInit,
    pub actions: Vec<Vec<f64>>,
    pub steps: RolloutSteps,
}

#[derive(Debug, Clone, Serialize)]
pub struct RolloutInit {
    pub qpos: Vec<f64>,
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
