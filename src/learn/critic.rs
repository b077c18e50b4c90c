//! A value head: one critic network with its optimiser and return normaliser. MAPPO has one
//! for the reward; MAPPO-Lagrangian adds a second, the cost critic, of the same type.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::loss::{CriticBatch, value_loss};
use super::nets::{CriticNet, Dev, build_critic};
use super::normalize::ValueNorm;
use super::params::{Adam, apply_gradients, param_count};
use crate::error::{Error, Result};

/// What a value head needs beyond its weights to resume exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValueHeadState {
    /// Adam's step count and rates (its moments are checkpoint tensors).
    pub adam: Adam,
    pub norm: ValueNorm,
}

/// A centralized critic: the network, its Adam and the normaliser of its return targets.
pub struct ValueHead<const S: usize> {
    pub net: CriticNet<S>,
    pub state: ValueHeadState,
    /// Name in error messages and checkpoint tensors (`critic`, `cost_critic`).
    pub name: &'static str,
}

impl<const S: usize> ValueHead<S> {
    pub fn new(name: &'static str, dev: &Dev, rng: &mut ChaCha8Rng, lr: f64, eps: f64) -> Self {
        let net = build_critic::<S>(dev, rng);
        let adam = Adam::new(param_count(&net), lr, eps);
        Self {
            net,
            state: ValueHeadState {
                adam,
                norm: ValueNorm::default(),
            },
            name,
        }
    }

    /// Regression targets for the returns: normalised after updating the normaliser with them
    /// when `value_norm`, raw otherwise.
    pub fn targets(&mut self, returns: &[f64], value_norm: bool) -> Vec<f32> {
        if value_norm {
            self.state.norm.update(returns);
            returns
                .iter()
                .map(|&x| self.state.norm.normalize(x) as f32)
                .collect()
        } else {
            returns.iter().map(|&x| x as f32).collect()
        }
    }

    /// One gradient step on a mini-batch; returns (loss, gradient norm before clipping).
    pub fn step(
        &mut self,
        dev: &Dev,
        batch: &CriticBatch,
        clip: Option<f64>,
        huber_delta: f64,
        max_grad_norm: f64,
    ) -> Result<(f64, f64)> {
        let (mut grads, loss) = value_loss(dev, &self.net, batch, clip, huber_delta);
        let norm = apply_gradients(
            &mut self.net,
            &mut grads,
            &mut self.state.adam,
            max_grad_norm,
        )
        .ok_or_else(|| Error::Diverged(format!("{} gradient is not finite", self.name)))?;
        Ok((loss, norm))
    }
}
