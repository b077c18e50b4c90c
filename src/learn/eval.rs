//! The evaluation report of a joint policy: whole episodes, return and cost statistics. The
//! episode runner itself is `safe::evaluate` / `safe::evaluate_safe` (one loop for the plain
//! env and the shielded one).

use serde::Serialize;

use super::trainer::EpisodeStats;
use crate::env::TaskId;

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Serialised as the CLI name (`halfcheetah-2x3`).
    #[serde(serialize_with = "task_name")]
    pub task: TaskId,
    pub deterministic: bool,
    pub episodes: Vec<EpisodeStats>,
    pub mean_return: f64,
    pub std_return: f64,
    pub mean_cost: f64,
    pub std_cost: f64,
    pub mean_length: f64,
    /// Mean over all steps of the cost-relevant velocity.
    pub mean_velocity: f64,
}

fn task_name<S: serde::Serializer>(t: &TaskId, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(t.name())
}
