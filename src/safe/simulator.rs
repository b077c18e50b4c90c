//! The true simulator as MPC dynamics: set the state, step, read the result; Jacobians by
//! central finite differences. With it the MPC's remaining error is the optimiser's alone, so
//! model error and optimiser error can be told apart. Also the task's cost velocity as the
//! MPC's constraint kind: the adapters between `env` and `mpc`, which knows neither.

use crate::env::spec::CostVelocity;
use crate::env::{EnvConfig, MultiAgentEnv};
use crate::mpc::{
    Dynamics, LimitKind, Linearization, MpcError, MpcResult, Prediction, check_vector, fd_linearize,
};

impl From<CostVelocity> for LimitKind {
    fn from(c: CostVelocity) -> Self {
        match c {
            CostVelocity::AbsX => LimitKind::Abs,
            CostVelocity::SignedX => LimitKind::Upper,
            CostVelocity::PlanarSpeed => LimitKind::Norm,
        }
    }
}

/// The task's own environment as MPC [`Dynamics`]: each prediction resets a private copy to the
/// state and steps it once.
pub struct SimulatorDynamics {
    env: MultiAgentEnv,
    /// The state stands for one generalized state: no task clip in it.
    exact: bool,
    cost: CostVelocity,
    state_dim: usize,
    action_dim: usize,
    /// Finite-difference step (state and action units).
    pub fd_step: f64,
}

impl SimulatorDynamics {
    /// A private environment built from `config` (same task, backend and settings), with
    /// `fd_step = 1e-4`.
    pub fn new(config: &EnvConfig) -> crate::Result<Self> {
        let env = MultiAgentEnv::new(config)?;
        Ok(Self {
            cost: env.spec().cost_velocity,
            state_dim: env.state_dim(),
            action_dim: env.action_dims().iter().sum(),
            exact: env.spec().state_qvel_clip.is_none(),
            env,
            fd_step: 1e-4,
        })
    }
}

impl Dynamics for SimulatorDynamics {
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    /// The simulator is the world: no error, where the state says everything. The walkers'
    /// state clips velocities to ±10 (Hopper-v4, Walker2d-v4), so a clipped state stands for
    /// many and restarting from it loses the excess: there the error is not known.
    fn cost_velocity_error(&self, _level: f64) -> Option<f64> {
        self.exact.then_some(0.0)
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn velocity_dim(&self) -> usize {
        self.cost.components()
    }
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction> {
        check_vector("state", state, self.state_dim)?;
        check_vector("action", action, self.action_dim)?;
        let dynamics = |e: crate::Error| MpcError::Dynamics(e.to_string());
        let (qpos, qvel) = self.env.generalized_from_state(state).map_err(dynamics)?;
        self.env.reset_to(&qpos, &qvel).map_err(dynamics)?;
        let actions = self.env.split_joint_action(action).map_err(dynamics)?;
        let step = self.env.step(&actions).map_err(dynamics)?;
        if step.end.is_diverged() {
            return Err(MpcError::NonFinite("simulated state (diverged)"));
        }
        Ok(Prediction {
            next_state: step.state,
            velocity: self
                .cost
                .signed_components(step.info.x_velocity, step.info.y_velocity),
        })
    }
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        let h = self.fd_step;
        fd_linearize(self, state, action, h)
    }
}
