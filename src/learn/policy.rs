//! Trained policies behind one object-safe trait, whatever the task's network sizes.

use std::path::Path;

use rand::RngCore;
use rand_distr::{Distribution, StandardNormal};

use super::checkpoint::{PolicyWeights, load_policy_weights, policy_task};
use super::nets::{Dev, log_std_values, mlp_forward};
use super::plain_mlp::PlainMlp;
use crate::env::TaskId;
use crate::error::{Error, Result};

/// A decentralised joint policy: one actor per agent, each seeing only its own observation.
pub trait JointPolicy: Send {
    /// The task the policy was trained on (it fixes the agents and their dimensions).
    fn task(&self) -> TaskId;
    /// Env steps the policy was trained for (0 when unknown).
    fn env_steps(&self) -> u64;
    /// Mean actions (the deterministic policy), one vector per agent.
    fn act(&self, obs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>>;
    /// Actions sampled from the Gaussian policy.
    fn sample(&self, obs: &[Vec<f64>], rng: &mut dyn RngCore) -> Result<Vec<Vec<f64>>>;
}

struct Policy<const O: usize, const A: usize> {
    dev: Dev,
    w: PolicyWeights<O, A>,
    /// The actors' mean networks on plain buffers (the same values as dfdx's forward, cheaper
    /// for one observation); `None` where the CPU lacks what makes them equal.
    plain: Option<Vec<PlainMlp>>,
    /// Each agent's action size: the first outputs of its actor's `A` (fewer where agents
    /// differ in size).
    action_dims: Vec<usize>,
}

impl<const O: usize, const A: usize> Policy<O, A> {
    fn means(&self, obs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
        if obs.len() != self.w.actors.len() {
            return Err(Error::Input(format!(
                "policy has {} agents, got {} observations",
                self.w.actors.len(),
                obs.len()
            )));
        }
        obs.iter()
            .enumerate()
            .map(|(a, o)| {
                if o.len() != O || o.iter().any(|x| !x.is_finite()) {
                    return Err(Error::Input(format!(
                        "observation of agent {a} must be {O} finite numbers"
                    )));
                }
                let mut row = o.clone();
                if self.w.cfg.normalize_inputs {
                    self.w.obs_norm[a].normalize(&mut row);
                }
                let input: Vec<f32> = row.iter().map(|&x| x as f32).collect();
                let out = match &self.plain {
                    Some(nets) => nets[a].forward(&input),
                    None => mlp_forward(&self.dev, &self.w.actors[a].0, input),
                };
                Ok(out[..self.action_dims[a]]
                    .iter()
                    .map(|&x| x as f64)
                    .collect())
            })
            .collect()
    }
}

impl<const O: usize, const A: usize> JointPolicy for Policy<O, A> {
    fn task(&self) -> TaskId {
        self.w.task
    }
    fn env_steps(&self) -> u64 {
        self.w.env_steps
    }
    fn act(&self, obs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
        self.means(obs)
    }
    fn sample(&self, obs: &[Vec<f64>], rng: &mut dyn RngCore) -> Result<Vec<Vec<f64>>> {
        let means = self.means(obs)?;
        Ok(means
            .into_iter()
            .zip(&self.w.actors)
            .map(|(m, actor)| {
                let ls = log_std_values(self.w.cfg.std, &actor.1.as_vec());
                m.iter()
                    .zip(ls)
                    .map(|(m, ls)| {
                        let e: f64 = StandardNormal.sample(rng);
                        m + ls.exp() * e
                    })
                    .collect()
            })
            .collect())
    }
}

fn load_typed<const O: usize, const A: usize, const S: usize>(
    path: &Path,
) -> Result<Box<dyn JointPolicy>> {
    let dev = Dev::default();
    let w = load_policy_weights::<O, A>(&dev, path)?;
    let plain = w
        .actors
        .iter()
        .map(|actor| PlainMlp::from_mlp(&actor.0))
        .collect();
    let action_dims = w.task.spec().action_dims();
    Ok(Box::new(Policy {
        dev,
        w,
        plain,
        action_dims,
    }))
}

/// Loads `policy.safetensors` (or a checkpoint) from a file or a run directory.
pub fn load_policy(path: &Path) -> Result<Box<dyn JointPolicy>> {
    let file = if path.is_dir() {
        path.join(super::checkpoint::POLICY_FILE)
    } else {
        path.to_path_buf()
    };
    let task = policy_task(&file)?;
    super::dispatch_task!(task, load_typed(&file))
}

/// The environment a policy file says it was trained on (its `env` metadata), or `None` for
/// files written before policies recorded it.
pub fn recorded_env(path: &Path) -> Result<Option<crate::env::EnvConfig>> {
    let file = if path.is_dir() {
        path.join(super::checkpoint::POLICY_FILE)
    } else {
        path.to_path_buf()
    };
    let f = super::tensorfile::TensorFile::read(&file)?;
    f.meta_opt("env")
        .map(|text| {
            serde_json::from_str(text).map_err(|e| Error::Checkpoint {
                path: file.clone(),
                message: format!("metadata 'env' is not valid: {e}"),
            })
        })
        .transpose()
}
