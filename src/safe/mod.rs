//! DeepSafeMPC put together: a trained policy, a model of the dynamics and the MPC safety
//! filter, evaluated and recorded on a task.
//!
//! - [`policy`]: a [`crate::learn::JointPolicy`] as the MPC's [`crate::mpc::ReferencePolicy`]
//!   (global state → observations → joint action).
//! - [`episodes`]: closed-loop episodes with the filter on or off, optional action
//!   perturbations, recorded transitions, traces and frames; [`SafeEvalReport`].
//! - [`aggregate`]: the predictor's data loop (perturbed episodes, then rounds with the filter
//!   on, retraining on the union).
//! - [`pipeline`]: all of it on one task, written up as a report folder.
//! - [`learned`], [`simulator`]: the predictor and the true simulator as MPC [`crate::mpc::Dynamics`],
//!   and a task's cost velocity as the MPC's constraint kind (the adapters: `mpc` knows neither
//!   `env` nor `learn`).
//! - [`shield`]: the filter any env can wear ([`Shield`], [`VecShield`]) and the one MAPPO
//!   trains through ([`TrainingShield`]).

pub mod aggregate;
pub mod episodes;
pub mod learned;
pub mod pipeline;
pub mod policy;
pub mod shield;
pub mod simulator;

pub use aggregate::{AggregateOptions, AggregateRound, Aggregated, aggregate_and_train};
pub use episodes::{
    ActionNoise, DynamicsChoice, EpisodeTrace, MpcSummary, SafeEvalOptions, SafeEvalReport,
    evaluate, evaluate_safe,
};
pub use learned::LearnedDynamics;
pub use pipeline::{Comparison, PipelineOptions, PipelineReport, run_pipeline};
pub use policy::StatePolicy;
pub use shield::{
    DEFAULT_COST_LIMIT, FilterStep, SafetyFilter, Shield, ShieldStep, TrainingShield, VecShield,
    VecShieldStep, task_limit, task_state_bounds,
};
pub use simulator::SimulatorDynamics;
