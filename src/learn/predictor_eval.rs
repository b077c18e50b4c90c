//! How well a predictor fits recorded transitions: one-step errors in raw units and the error
//! of open-loop rollouts over 1..K steps along recorded action sequences.

use serde::Serialize;

use super::predictor::Predictor;
use super::predictor_train::CostVelocityError;
use super::transitions::TransitionBuffer;
use crate::error::{Error, Result};

/// The error `k` steps into an open-loop rollout.
#[derive(Debug, Clone, Serialize)]
pub struct OpenLoopError {
    /// Steps into the rollout, from 1 (1: the one-step error).
    pub k: usize,
    /// RMSE of the signed velocity components at step `k`.
    pub velocity_rmse: f64,
    /// RMSE of the thresholded velocity (`|vx|`, `vx` or the planar speed) at step `k`.
    pub cost_velocity_rmse: f64,
    /// RMSE over all state entries at step `k` (raw units).
    pub state_rmse: f64,
    /// Rollouts that reached step `k`.
    pub rollouts: usize,
}

/// A predictor's errors on a transition buffer: one step, and open loop per horizon step.
#[derive(Debug, Clone, Serialize)]
pub struct PredictorEval {
    /// The task's CLI name (`halfcheetah-2x3`).
    pub task: String,
    /// Rows in the buffer (non-finite rows counted, though the errors skip them).
    pub transitions: usize,
    /// One-step RMSE of the signed velocity components (m/s).
    pub velocity_rmse: f64,
    /// One-step RMSE of the thresholded velocity.
    pub cost_velocity_rmse: f64,
    /// One-step RMSE over all state entries (raw units).
    pub state_rmse: f64,
    /// Errors at `k = 1..=max_k` (empty when `max_k` is 0). Rollouts of more than one step
    /// start from a subsample of the rows (every `⌈rows / 4000⌉`-th, roughly).
    pub open_loop: Vec<OpenLoopError>,
    /// One step: quantiles of the thresholded velocity's underprediction on these rows (what
    /// [`Predictor::calibrated`] stores for `MpcSettings::episode_guarantee`).
    pub cost_velocity_error: CostVelocityError,
}

#[derive(Default, Clone)]
struct Acc {
    vel: f64,
    cost_vel: f64,
    state: f64,
    rows: usize,
}

/// Errors of `predictor` on `buffer`, open loop up to `max_k` steps. Consecutive rows belong to
/// one rollout when a row's `state` equals the previous row's `next_state` exactly.
pub fn evaluate_predictor(
    predictor: &Predictor,
    buffer: &TransitionBuffer,
    max_k: usize,
) -> Result<PredictorEval> {
    if buffer.task != predictor.task
        || buffer.state_dim != predictor.state_dim
        || buffer.action_dim != predictor.action_dim
    {
        return Err(Error::Config(format!(
            "a {} predictor cannot be evaluated on {} transitions",
            predictor.task, buffer.task
        )));
    }
    if buffer.is_empty() {
        return Err(Error::Config("no transitions to evaluate on".into()));
    }
    let rows: Vec<_> = buffer.iter().collect();
    let kind = predictor.task.spec().cost_velocity;
    let (s_dim, v_dim) = (predictor.state_dim, predictor.velocity_dim);
    // run[i]: how many rows from i on continue one trajectory (including i).
    let mut run = vec![1usize; rows.len()];
    let finite = |t: &super::transitions::Transition| {
        t.state
            .iter()
            .chain(&t.action)
            .chain(&t.next_state)
            .chain(&t.velocity_components)
            .all(|x| x.is_finite())
    };
    for i in (0..rows.len().saturating_sub(1)).rev() {
        if !rows[i].terminated && finite(rows[i + 1]) && rows[i].next_state == rows[i + 1].state {
            run[i] = run[i + 1] + 1;
        }
    }
    let mut acc = vec![Acc::default(); max_k.max(1)];
    let mut under = Vec::with_capacity(rows.len());
    let stride = (rows.len() / 4000).max(1);
    for (i, r0) in rows.iter().enumerate() {
        // A damaged row is skipped (as training skips it), not an error for the whole file.
        if !finite(r0) {
            continue;
        }
        let k_here = if i % stride == 0 {
            max_k.max(1).min(run[i])
        } else {
            1
        };
        let mut s = r0.state.clone();
        for (k, a) in acc.iter_mut().enumerate().take(k_here) {
            let truth = rows[i + k];
            let (next, vel) = predictor.predict(&s, &truth.action)?;
            if next.iter().chain(&vel).any(|x| !x.is_finite()) {
                break;
            }
            a.vel += vel
                .iter()
                .zip(&truth.velocity_components)
                .map(|(p, t)| (p - t) * (p - t))
                .sum::<f64>();
            let cv = kind.from_components(&vel) - kind.from_components(&truth.velocity_components);
            a.cost_vel += cv * cv;
            if k == 0 {
                under.push(-cv);
            }
            a.state += next
                .iter()
                .zip(&truth.next_state)
                .map(|(p, t)| (p - t) * (p - t))
                .sum::<f64>();
            a.rows += 1;
            s = next;
        }
    }
    let rmse = |sum: f64, n: usize| (sum / n.max(1) as f64).sqrt();
    let open_loop: Vec<OpenLoopError> = acc
        .iter()
        .enumerate()
        .map(|(k, a)| OpenLoopError {
            k: k + 1,
            velocity_rmse: rmse(a.vel, a.rows * v_dim),
            cost_velocity_rmse: rmse(a.cost_vel, a.rows),
            state_rmse: rmse(a.state, a.rows * s_dim),
            rollouts: a.rows,
        })
        .collect();
    let one = &open_loop[0];
    Ok(PredictorEval {
        task: predictor.task.name().to_string(),
        transitions: rows.len(),
        velocity_rmse: one.velocity_rmse,
        cost_velocity_rmse: one.cost_velocity_rmse,
        state_rmse: one.state_rmse,
        open_loop: if max_k == 0 { Vec::new() } else { open_loop },
        cost_velocity_error: CostVelocityError::from_errors(under),
    })
}

impl Predictor {
    /// This predictor with `error` as its measured error (in its training summary, where
    /// [`Predictor::cost_velocity_error`] reads it): a calibration on transitions it did not
    /// fit, e.g. recorded under the filter it will plan for. The weights are unchanged.
    pub fn calibrated(mut self, error: &CostVelocityError) -> Result<Self> {
        let mut summary: serde_json::Value = match serde_json::from_str(&self.training) {
            Ok(serde_json::Value::Object(m)) => serde_json::Value::Object(m),
            _ => serde_json::json!({}),
        };
        summary["cost_velocity_error"] = serde_json::to_value(error)
            .map_err(|e| Error::Config(format!("error quantiles: {e}")))?;
        self.training = summary.to_string();
        Ok(self)
    }
}
