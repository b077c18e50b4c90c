//! The learned predictor as MPC dynamics, with its exact Jacobians: the adapter between `learn`
//! (the model) and `mpc` (which knows only the [`Dynamics`] trait).
//!
//! [`LearnedDynamics`] is what the shield plans with: it keeps the predictor's workspace and a
//! Jacobian buffer, so that after the first QP of an episode a linearisation along the plan
//! allocates nothing per stage (the `T` stages' Jacobian chains run as two stacked matrix
//! products). `Predictor` itself is a [`Dynamics`] too, with a fresh workspace per call: the
//! same numbers, bit for bit, for callers that linearise once.

use crate::learn::Predictor;
use crate::learn::predictor::PredictorWorkspace;
use crate::mpc::dynamics::{check_prediction, plan_stages};
use crate::mpc::sensitivity::check_rows;
use crate::mpc::{
    Dynamics, Linearization, MpcError, MpcResult, PlanSensitivity, Prediction, check_vector,
};

/// A [`Predictor`] with the buffers the MPC's rollouts and linearisations reuse.
///
/// A plan of three stages linearised at once, each stage from the state the one before
/// predicted, with the numbers a lone linearisation gives:
///
/// ```
/// use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
/// use deepsafempc::learn::Predictor;
/// use deepsafempc::mpc::{Dynamics, Linearization};
/// use deepsafempc::safe::LearnedDynamics;
///
/// let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
///     .join("assets/policies/halfcheetah-2x3");
/// let predictor = Predictor::load(&folder)?;
/// let state = MultiAgentEnv::new(&EnvConfig::new(TaskId::HalfCheetah2x3))?.reset(Some(1)).state;
/// let a = predictor.action_dim;
/// let plan = vec![0.3; 3 * a]; // three stages of the joint action
/// let mut model = LearnedDynamics::new(predictor.clone());
/// let mut stages: Vec<Linearization> = Vec::new(); // reused from call to call
/// model.linearize_plan(&state, &plan, &mut stages)?;
/// assert_eq!(stages.len(), 3);
/// let after_first = &stages[0].prediction.next_state;
/// let second = predictor.predict_with_jacobian(after_first, &plan[a..2 * a])?;
/// assert_eq!(stages[1].prediction.next_state, second.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct LearnedDynamics {
    predictor: Predictor,
    workspace: PredictorWorkspace,
    /// A plan's predictions (`T·S`, `T·V`) and Jacobians (`T·(S + V)·(S + A)`).
    next_states: Vec<f64>,
    velocities: Vec<f64>,
    jacobians: Vec<f64>,
}

impl LearnedDynamics {
    /// Plans with `predictor`.
    pub fn new(predictor: Predictor) -> Self {
        Self {
            predictor,
            workspace: PredictorWorkspace::default(),
            next_states: Vec::new(),
            velocities: Vec::new(),
            jacobians: Vec::new(),
        }
    }
    /// The predictor planned with.
    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }

    /// The plan's stages, with `state` and every stage's action of the right length; the plan
    /// buffers sized for them.
    fn check_plan(&mut self, state: &[f64], actions: &[f64]) -> MpcResult<usize> {
        let p = &self.predictor;
        let (s, a, v) = (p.state_dim, p.action_dim, p.velocity_dim);
        check_vector("state", state, s)?;
        let stages = plan_stages(a, actions)?;
        for chunk in actions.chunks_exact(a) {
            check_vector("action", chunk, a)?;
        }
        self.next_states.resize(stages * s, 0.0);
        self.velocities.resize(stages * v, 0.0);
        Ok(stages)
    }

    /// Rolls `actions` out from `state` through the predictor into the plan buffers (with the
    /// Jacobians when `jacobians`); `T` stages.
    fn roll(&mut self, state: &[f64], actions: &[f64], jacobians: bool) -> MpcResult<usize> {
        let stages = self.check_plan(state, actions)?;
        let p = &self.predictor;
        let (s, a, v) = (p.state_dim, p.action_dim, p.velocity_dim);
        let jac = if jacobians {
            self.jacobians.resize(stages * (s + v) * (s + a), 0.0);
            Some(self.jacobians.as_mut_slice())
        } else {
            None
        };
        p.rollout_into(
            state,
            actions,
            &mut self.workspace,
            &mut self.next_states,
            &mut self.velocities,
            jac,
        )
        .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        Ok(stages)
    }

    /// Stage `t`'s prediction from the plan buffers into `out` (its buffers reused).
    fn copy_prediction(&self, t: usize, out: &mut Prediction) {
        let (s, v) = (self.predictor.state_dim, self.predictor.velocity_dim);
        out.next_state.clear();
        out.next_state
            .extend_from_slice(&self.next_states[t * s..(t + 1) * s]);
        out.velocity.clear();
        out.velocity
            .extend_from_slice(&self.velocities[t * v..(t + 1) * v]);
    }

    /// Stage `t`'s Jacobian from the plan buffers into `out`'s two matrices.
    fn copy_jacobian(&self, t: usize, out: &mut Linearization) {
        let p = &self.predictor;
        let size = (p.state_dim + p.velocity_dim) * (p.state_dim + p.action_dim);
        let jac = &self.jacobians[t * size..(t + 1) * size];
        split_jacobian(jac, p.state_dim, p.action_dim, out);
    }
}

/// A row-major `(S + V) × (S + A)` Jacobian of `(s', v)` by `(s, a)` into `out.d_state` (its
/// first `S` columns) and `out.d_action` (the last `A`), reusing their buffers.
fn split_jacobian(jac: &[f64], s: usize, a: usize, out: &mut Linearization) {
    let rows = jac.len() / (s + a);
    out.d_state.reset(rows, s);
    out.d_action.reset(rows, a);
    for (r, row) in jac.chunks_exact(s + a).enumerate() {
        out.d_state.row_mut(r).copy_from_slice(&row[..s]);
        out.d_action.row_mut(r).copy_from_slice(&row[s..]);
    }
}

impl From<Predictor> for LearnedDynamics {
    fn from(predictor: Predictor) -> Self {
        Self::new(predictor)
    }
}

impl Dynamics for LearnedDynamics {
    fn state_dim(&self) -> usize {
        self.predictor.state_dim
    }
    fn cost_velocity_error(&self, level: f64) -> Option<f64> {
        self.predictor.cost_velocity_error()?.at(level)
    }
    fn action_dim(&self) -> usize {
        self.predictor.action_dim
    }
    fn velocity_dim(&self) -> usize {
        self.predictor.velocity_dim
    }
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction> {
        let mut out = Prediction::default();
        self.predict_into(state, action, &mut out)?;
        Ok(out)
    }
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        check_vector("action", action, self.predictor.action_dim)?;
        let mut out = vec![Linearization::default()];
        self.linearize_plan(state, action, &mut out)?;
        Ok(out.swap_remove(0))
    }
    fn predict_into(
        &mut self,
        state: &[f64],
        action: &[f64],
        out: &mut Prediction,
    ) -> MpcResult<()> {
        check_vector("action", action, self.predictor.action_dim)?;
        self.roll(state, action, false)?;
        self.copy_prediction(0, out);
        Ok(())
    }
    fn linearize_plan(
        &mut self,
        state: &[f64],
        actions: &[f64],
        out: &mut Vec<Linearization>,
    ) -> MpcResult<()> {
        let stages = self.roll(state, actions, true)?;
        out.resize_with(stages, Linearization::default);
        let (s, v) = (self.predictor.state_dim, self.predictor.velocity_dim);
        for (t, lin) in out.iter_mut().enumerate() {
            self.copy_prediction(t, &mut lin.prediction);
            // A non-finite state ends the plan here, as a stage-by-stage linearisation would.
            check_prediction(&lin.prediction, s, v)?;
            self.copy_jacobian(t, lin);
        }
        Ok(())
    }
    /// By vector–jacobian products through the network (`Predictor::rollout_row_gradients`):
    /// only the rows asked for are carried back, no stage Jacobian is formed.
    fn plan_sensitivity(
        &mut self,
        state: &[f64],
        actions: &[f64],
        rows: &[usize],
        out: &mut PlanSensitivity,
    ) -> MpcResult<()> {
        let stages = self.check_plan(state, actions)?;
        let (s, a, v) = (
            self.predictor.state_dim,
            self.predictor.action_dim,
            self.predictor.velocity_dim,
        );
        check_rows(rows, s + v)?;
        out.reset(stages, rows.len(), a);
        self.predictor
            .rollout_row_gradients(
                state,
                actions,
                rows,
                &mut self.workspace,
                &mut self.next_states,
                &mut self.velocities,
                out.gradients_mut(),
            )
            .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        for (t, p) in out.predictions.iter_mut().enumerate() {
            self.copy_prediction(t, p);
            // A non-finite state ends the plan here, as a stage-by-stage linearisation would.
            check_prediction(p, s, v)?;
        }
        Ok(())
    }
}

/// The predictor with a fresh workspace per call (see [`LearnedDynamics`] for the reused one).
impl Dynamics for Predictor {
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn cost_velocity_error(&self, level: f64) -> Option<f64> {
        Predictor::cost_velocity_error(self)?.at(level)
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn velocity_dim(&self) -> usize {
        self.velocity_dim
    }
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction> {
        check_vector("state", state, self.state_dim)?;
        check_vector("action", action, self.action_dim)?;
        let (next_state, velocity) = Predictor::predict(self, state, action)
            .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        Ok(Prediction {
            next_state,
            velocity,
        })
    }
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        check_vector("state", state, self.state_dim)?;
        check_vector("action", action, self.action_dim)?;
        let (next_state, velocity, jac) = self
            .predict_with_jacobian(state, action)
            .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        let mut out = Linearization {
            prediction: Prediction {
                next_state,
                velocity,
            },
            ..Linearization::default()
        };
        split_jacobian(&jac, self.state_dim, self.action_dim, &mut out);
        Ok(out)
    }
}
