//! A trained joint policy seen from the global state, as the MPC needs it on predicted states.

use rand_chacha::ChaCha8Rng;

use crate::env::obs::safepo_actor_obs;
use crate::learn::JointPolicy;
use crate::mpc::{MpcError, MpcResult, ReferencePolicy};

/// `state → (SafePO observation per agent) → joint action` (agent 0's actions, then agent 1's).
pub struct StatePolicy<'a> {
    /// The trained policy, fed one SafePO actor observation per agent.
    pub policy: &'a dyn JointPolicy,
    /// Agents of the task (sets the one-hot in each observation).
    pub n_agents: usize,
    /// Sample from the Gaussian policy instead of taking its mean.
    pub sampler: Option<ChaCha8Rng>,
    /// With a sampler, the MPC's next query (the real state's action) is sampled; its queries
    /// on predicted states take the mean, so the reference plan is not noise.
    pub sample_next: bool,
}

impl<'a> StatePolicy<'a> {
    /// The policy's mean action, no sampler.
    pub fn deterministic(policy: &'a dyn JointPolicy, n_agents: usize) -> Self {
        Self {
            policy,
            n_agents,
            sampler: None,
            sample_next: false,
        }
    }

    /// The joint action in `state` (sampled when there is a sampler).
    pub fn joint_action(&mut self, state: &[f64]) -> crate::Result<Vec<f64>> {
        self.action_of(state, self.sampler.is_some())
    }

    fn action_of(&mut self, state: &[f64], sample: bool) -> crate::Result<Vec<f64>> {
        let obs: Vec<Vec<f64>> = (0..self.n_agents)
            .map(|a| safepo_actor_obs(state, a, self.n_agents))
            .collect();
        let acts = match self.sampler.as_mut().filter(|_| sample) {
            Some(rng) => self.policy.sample(&obs, rng)?,
            None => self.policy.act(&obs)?,
        };
        Ok(acts.concat())
    }
}

impl ReferencePolicy for StatePolicy<'_> {
    fn action(&mut self, state: &[f64]) -> MpcResult<Vec<f64>> {
        if state.iter().any(|x| !x.is_finite()) {
            return Err(MpcError::NonFinite("state given to the policy"));
        }
        let sample = std::mem::take(&mut self.sample_next);
        self.action_of(state, sample)
            .map_err(|e| MpcError::Policy(e.to_string()))
    }
}
