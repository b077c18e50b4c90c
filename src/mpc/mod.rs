//! SQP model-predictive control over a [`Dynamics`] trait, every QP solved by Clarabel.
//!
//! The safety filter of DeepSafeMPC: take the policy's action (continued over the horizon by the
//! policy on predicted states) as the reference and the initial guess, and find the nearest
//! action sequence whose predicted cost velocity stays within the limit.
//!
//! - [`linalg`]: the small dense matrices the condensing needs.
//! - [`dynamics`]: the [`Dynamics`] trait (prediction + Jacobians), finite-difference Jacobians
//!   and an analytic double integrator for tests.
//! - [`constraint`]: the velocity limit in its true form (two half-spaces, one half-space, or a
//!   second-order cone).
//! - [`qp`]: one SQP iteration's condensed QP, built for and solved by Clarabel.
//! - [`settings`]: [`MpcSettings`] with documented defaults; [`sqp`]: [`MpcController`], the
//!   solver with its line search, warm start and fallbacks; [`outcome`]: what a step returns
//!   ([`MpcOutcome`], [`MpcStatus`]) and the statistics over steps ([`MpcStats`]).
//!
//! Nothing here knows the tasks or the learner: the predictor and the simulator enter through
//! [`Dynamics`] like any other model (their adapters are in [`crate::safe`]), and a task's
//! limit through [`VelocityLimit`].

pub mod constraint;
pub mod dynamics;
pub mod linalg;
pub mod outcome;
pub mod qp;
mod qp_solver;
pub mod sensitivity;
pub mod settings;
pub mod sqp;

pub use constraint::{LimitKind, StateBound, VelocityLimit};
pub use dynamics::{DoubleIntegrator, Dynamics, Linearization, Prediction, fd_linearize};
pub use linalg::Matrix;
pub use outcome::{MpcOutcome, MpcStats, MpcStatus, quantile};
pub use sensitivity::PlanSensitivity;
pub use settings::{Fallback, MpcMode, MpcSettings};
pub use sqp::{EpisodeBudget, HoldAction, MpcController, ReferencePolicy};

/// Errors of the MPC layer. A failing control step never returns one of these: it falls back
/// (see [`MpcStatus`]); they come from bad inputs and bad settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// A vector or matrix row has the wrong length for the model's dimensions.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// Which input was checked (e.g. `"state"`, `"action"`, `"matrix row"`).
        what: &'static str,
        /// The length the dimensions call for.
        expected: usize,
        /// The length it had.
        got: usize,
    },
    /// An input (or a simulated state that diverged) holds a NaN or an infinity; the payload
    /// names it.
    #[error("{0} has a non-finite entry")]
    NonFinite(&'static str),
    /// [`MpcSettings`], a state bound or a finite-difference step failed validation.
    #[error("invalid MPC settings: {0}")]
    Settings(String),
    /// The [`Dynamics`] model itself failed (the predictor or the simulator behind it).
    #[error("dynamics failed: {0}")]
    Dynamics(String),
    /// The [`ReferencePolicy`] failed to produce an action.
    #[error("the reference policy failed: {0}")]
    Policy(String),
}

/// The MPC layer's result type.
pub type MpcResult<T> = std::result::Result<T, MpcError>;

/// Fails unless `v` has `expected` finite entries.
pub fn check_vector(what: &'static str, v: &[f64], expected: usize) -> MpcResult<()> {
    if v.len() != expected {
        return Err(MpcError::Dimension {
            what,
            expected,
            got: v.len(),
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(MpcError::NonFinite(what));
    }
    Ok(())
}
