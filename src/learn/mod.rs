//! Learning: MAPPO and MAPPO-Lagrangian (dfdx) on the vectorised tasks, the transition buffer the
//! dynamics predictor learns from, and trained policies.
//!
//! - [`config`]: every hyperparameter with its documented default.
//! - [`run`]: training runs with metrics, checkpoints and resume ([`train`]); the algorithm
//!   itself (`trainer.rs`, with the networks, losses, GAE, Adam, normalisers, the critics and the
//!   rollout buffer beside it) is internal to the crate.
//! - [`lagrange`]: MAPPO-Lagrangian's multiplier, usable on its own.
//! - [`checkpoint`], [`tensorfile`]: the file formats.
//! - [`policy`]: load a trained policy as a [`policy::JointPolicy`]; [`eval`]: evaluate it.
//! - [`transitions`]: the buffer D of (state, joint action, next state, velocity, cost).

pub(crate) mod chains;
pub mod checkpoint;
pub mod config;
pub(crate) mod critic;
pub mod eval;
pub(crate) mod fast_tanh;
pub mod filter;
pub(crate) mod gae;
pub mod lagrange;
pub(crate) mod loss;
pub(crate) mod nets;
pub(crate) mod normalize;
pub(crate) mod params;
pub(crate) mod plain_mlp;
pub mod policy;
pub mod predictor;
pub mod predictor_eval;
pub(crate) mod predictor_rescale;
pub mod predictor_train;
pub(crate) mod rollout_buffer;
pub mod run;
pub mod symmetry;
pub mod tanh_f64;
pub mod tensorfile;
pub(crate) mod trainer;
pub mod transitions;

pub use config::{CreditedAction, LagrangianConfig, MappoConfig, PidGains, ShieldConfig, StdParam};
pub use eval::EvalReport;
pub use filter::{ActionFilter, EnvFilter, FilterDecision};
pub use policy::{JointPolicy, load_policy};
pub use predictor::Predictor;
pub use predictor_eval::{PredictorEval, evaluate_predictor};
pub use predictor_train::{
    PredictorConfig, PredictorTraining, train_predictor, train_predictor_from,
};
pub use run::{TrainOptions, TrainSummary, train, train_with_filter};
pub use symmetry::YawSymmetry;
pub use trainer::{EpisodeStats, IterationMetrics};
pub use transitions::{Transition, TransitionBuffer};

/// Calls `f::<OBS, ACT, STATE>(args)` with the network dimensions of `task` under the SafePO
/// observation (per-agent obs = state + one-hot id; the critic sees the state). Where agents
/// differ in action size (the Humanoid's 9 and 8), `ACT` is the widest's. Crate-internal: not
/// part of the public API, so not exported at the crate root.
macro_rules! dispatch_task {
    ($task:expr, $f:ident ( $($arg:expr),* $(,)? )) => {
        match $task {
            $crate::env::TaskId::HalfCheetah2x3 => $f::<19, 3, 17>($($arg),*),
            $crate::env::TaskId::Swimmer2x1 => $f::<10, 1, 8>($($arg),*),
            $crate::env::TaskId::Ant2x4 => $f::<29, 4, 27>($($arg),*),
            $crate::env::TaskId::Ant4x2 => $f::<31, 2, 27>($($arg),*),
            $crate::env::TaskId::HalfCheetah6x1 => $f::<23, 1, 17>($($arg),*),
            $crate::env::TaskId::Hopper3x1 => $f::<14, 1, 11>($($arg),*),
            $crate::env::TaskId::Walker2d2x3 => $f::<19, 3, 17>($($arg),*),
            // Agents of 9 and 8 actuators: both actors have 9 outputs, agent 1's last unused.
            $crate::env::TaskId::Humanoid9And8 => $f::<378, 9, 376>($($arg),*),
        }
    };
}
pub(crate) use dispatch_task;

#[cfg(test)]
mod unit_tests;
