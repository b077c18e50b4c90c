//! The rollout buffer: what one iteration's rollout leaves for the update, flattened
//! step-major (row `t · n_envs + env`), with the successor values GAE needs.

use super::trainer::EpisodeStats;

/// One critic's view of the rollout: raw outputs (for value clipping), denormalised values and
/// the successor values (the next stored value inside an episode, the critic's value of the
/// state where it was cut, 0 where it terminated).
#[derive(Debug, Default)]
pub struct ValueTrace {
    pub raw: Vec<f32>,
    pub values: Vec<f64>,
    pub next_values: Vec<f64>,
}

#[derive(Debug, Default)]
pub struct RolloutBuffer {
    /// Per agent: normalised observations (`O` per row), sampled actions (`A` per row) and
    /// their log-probabilities.
    pub obs: Vec<Vec<f32>>,
    pub actions: Vec<Vec<f32>>,
    pub log_probs: Vec<Vec<f32>>,
    /// Normalised critic inputs (`S` per row).
    pub critic_in: Vec<f32>,
    pub reward_values: ValueTrace,
    /// Present for MAPPO-Lagrangian.
    pub cost_values: Option<ValueTrace>,
    pub rewards: Vec<f64>,
    pub costs: Vec<f64>,
    /// The row ends an episode for GAE: terminated, truncated or the rollout's last step.
    pub episode_end: Vec<bool>,
    pub episodes: Vec<EpisodeStats>,
    pub time_physics: f64,
    pub time_inference: f64,
}

impl RolloutBuffer {
    pub fn new(n_agents: usize, rows: usize, widths: [usize; 3], lagrangian: bool) -> Self {
        let [o, a, s] = widths;
        let trace = || ValueTrace {
            raw: Vec::with_capacity(rows),
            values: Vec::with_capacity(rows),
            next_values: vec![0.0; rows],
        };
        Self {
            obs: vec![Vec::with_capacity(rows * o); n_agents],
            actions: vec![Vec::with_capacity(rows * a); n_agents],
            log_probs: vec![Vec::with_capacity(rows); n_agents],
            critic_in: Vec::with_capacity(rows * s),
            reward_values: trace(),
            cost_values: lagrangian.then(trace),
            rewards: Vec::with_capacity(rows),
            costs: Vec::with_capacity(rows),
            episode_end: Vec::with_capacity(rows),
            ..Default::default()
        }
    }

    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Inside an episode the successor value is the next row of the same env (`n_envs` on);
    /// rows that end an episode keep what bootstrapping wrote (0 for a termination).
    pub fn link_successors(&mut self, n_envs: usize) {
        let ends = &self.episode_end;
        for trace in std::iter::once(&mut self.reward_values).chain(self.cost_values.as_mut()) {
            for (i, &end) in ends.iter().enumerate() {
                if !end {
                    trace.next_values[i] = trace.values[i + n_envs];
                }
            }
        }
    }

    /// Gathers rows `rows` of a `width`-wide column (a mini-batch).
    pub fn gather(column: &[f32], width: usize, rows: &[usize]) -> Vec<f32> {
        let mut out = Vec::with_capacity(rows.len() * width);
        for &i in rows {
            out.extend_from_slice(&column[i * width..(i + 1) * width]);
        }
        out
    }
}
