//! N copies of a task stepped in parallel with rayon.
//!
//! Each copy owns its physics and noise generator (copy `i` is seeded `seed + 1000·i`, SafePO's
//! convention), so results are identical for a seed whatever the number of threads. Finished
//! episodes reset automatically; the step that ended keeps its final observation and the next
//! episode's first observation is returned beside it.

use rayon::prelude::*;

use super::multi_agent::{EnvConfig, MultiAgentEnv, Reset, Step};
use crate::error::Result;

/// One environment's result in a vectorised step.
#[derive(Debug, Clone)]
pub struct VecStep {
    /// The transition, with the observation reached by it (final if the episode ended).
    pub step: Step,
    /// When the episode ended: the first observation of the next one.
    pub next_episode: Option<Reset>,
}

/// `n` copies of one task stepped in parallel (rayon), each reset with its own seed.
///
/// ```
/// use deepsafempc::env::{EnvConfig, TaskId, VecEnv};
///
/// let config = EnvConfig::new(TaskId::HalfCheetah2x3);
/// let mut venv = VecEnv::new(&config, 4)?;
/// let resets = venv.reset(100); // env i resets with seed 100 + 1000·i
/// assert_eq!(resets.len(), 4);
/// // Per env, per agent: a zero action of the agent's size.
/// let actions: Vec<Vec<Vec<f64>>> = (0..4)
///     .map(|_| vec![vec![0.0; 3], vec![0.0; 3]])
///     .collect();
/// let steps = venv.step(&actions)?;
/// assert!(steps.iter().all(|s| s.next_episode.is_none()), "no episode ends on step 1");
/// # Ok::<(), deepsafempc::Error>(())
/// ```
pub struct VecEnv {
    envs: Vec<MultiAgentEnv>,
}

impl VecEnv {
    /// Builds `n` independent copies of the task; call [`reset`](Self::reset) before stepping.
    pub fn new(config: &EnvConfig, n: usize) -> Result<Self> {
        let envs = (0..n)
            .map(|_| MultiAgentEnv::new(config))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { envs })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Whether there are no copies (`n = 0`).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    /// The copies, in seed order.
    pub fn envs(&self) -> &[MultiAgentEnv] {
        &self.envs
    }
    /// The copies, mutable (e.g. to restore states).
    pub fn envs_mut(&mut self) -> &mut [MultiAgentEnv] {
        &mut self.envs
    }

    /// Resets copy `i` with seed `seed + 1000·i`.
    pub fn reset(&mut self, seed: u64) -> Vec<Reset> {
        self.envs
            .par_iter_mut()
            .enumerate()
            .map(|(i, e)| e.reset(Some(seed.wrapping_add(1000 * i as u64))))
            .collect()
    }

    /// Steps every copy with its joint action (`actions[env][agent][i]`).
    pub fn step(&mut self, actions: &[Vec<Vec<f64>>]) -> Result<Vec<VecStep>> {
        if actions.len() != self.envs.len() {
            return Err(crate::Error::ActionLength {
                who: "the vector env".into(),
                got: actions.len(),
                expected: self.envs.len(),
            });
        }
        self.envs
            .par_iter_mut()
            .zip(actions.par_iter())
            .map(|(env, act)| {
                let step = env.step(act)?;
                let next_episode = step.done().then(|| env.reset(None));
                Ok(VecStep { step, next_episode })
            })
            .collect()
    }
}
