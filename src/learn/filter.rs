//! A safety filter in the training loop, as the learner sees it.
//!
//! The learner does not know how the filter decides (that is `safe`'s business, and `safe` comes
//! after `learn`): it hands over each env's state and proposed joint action, applies what comes
//! back, reports each step's cost, and gives the filter a new model of the dynamics whenever it
//! refits the predictor on buffer D. The filter is part of the environment: the policy gradient
//! uses the proposed action's log-probability (see [`super::ShieldConfig`]).

use serde::Serialize;

use super::predictor::Predictor;
use crate::error::Result;

/// What the filter made of one env's proposed joint action.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FilterDecision {
    /// The joint action to execute.
    pub applied: Vec<f64>,
    /// `‖clip(proposed) − applied‖₂`: the correction the learner is penalised for.
    pub intervention: f64,
    /// The filter could not make this step safe in its own model (a fallback, or a plan
    /// applied with a predicted violation).
    pub predicted_unsafe: bool,
}

/// The filter of one environment: the trainer runs each env's rollout on a worker of its own
/// and calls its filter from there.
pub trait EnvFilter: Send {
    /// The env starts a new episode (its budget and warm start reset).
    fn reset(&mut self);
    /// The decision for the env in state `state` proposing the joint action `proposed`.
    /// Before a model is set the filter passes actions through.
    fn decide(&mut self, state: &[f64], proposed: &[f64]) -> Result<FilterDecision>;
    /// The env's last step cost `cost` (what the episode's budget pays).
    fn record_cost(&mut self, cost: f64);
}

/// The filters of a run's `n` parallel environments.
pub trait ActionFilter: Send {
    /// One filter per env, in env order (the trainer checks there are `n_envs`).
    fn envs(&mut self) -> Vec<&mut dyn EnvFilter>;
    /// The dynamics model every env's filter plans with from now on.
    fn set_model(&mut self, model: &Predictor) -> Result<()>;
    /// Everything about the filter that changes a run's numbers (recorded in `run.json`).
    fn describe(&self) -> serde_json::Value;
}
