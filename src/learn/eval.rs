//! The evaluation report of a joint policy: whole episodes, return and cost statistics. The
//! episode runner itself is `safe::evaluate` / `safe::evaluate_safe` (one loop for the plain
//! env and the shielded one).

use serde::Serialize;

use super::trainer::EpisodeStats;
use crate::env::TaskId;

/// Per-episode statistics of an evaluation and their means and (population) standard deviations.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Serialised as the CLI name (`halfcheetah-2x3`).
    #[serde(serialize_with = "task_name")]
    pub task: TaskId,
    /// Whether the policy's mean action was applied (`false`: actions sampled from the Gaussian).
    pub deterministic: bool,
    /// Return, cost and length of each episode, in order.
    pub episodes: Vec<EpisodeStats>,
    /// Mean episode return.
    pub mean_return: f64,
    /// Standard deviation of the episode return over episodes.
    pub std_return: f64,
    /// Mean episode cost (the safety cost summed over the episode).
    pub mean_cost: f64,
    /// Standard deviation of the episode cost over episodes.
    pub std_cost: f64,
    /// Mean episode length in env steps.
    pub mean_length: f64,
    /// Mean over all steps of the cost-relevant velocity.
    pub mean_velocity: f64,
}

fn task_name<S: serde::Serializer>(t: &TaskId, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(t.name())
}
