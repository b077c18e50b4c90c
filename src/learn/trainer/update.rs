//! The PPO update: `epochs` passes of mini-batch steps on every actor and critic.
//!
//! Each network's steps form a chain ([`StepChain`]) over the same mini-batches, drawn up front
//! in the order the serial loop drew them; the chains run side by side on the learner's workers
//! ([`ChainWorkers`]). A network's steps, and so its weights, are the bits the serial loop
//! `for mini-batch { for actor { step } critic step }` gives, and the metrics are summed back in
//! that loop's order.

use rand::seq::SliceRandom;

use super::super::chains::StepChain;
use super::super::config::{MappoConfig, StdParam};
use super::super::critic::ValueHead;
use super::super::loss::{ActorBatch, ActorStats, CriticBatch, actor_loss};
use super::super::nets::{ActorNet, Dev};
use super::super::params::{Adam, apply_gradients};
use super::super::rollout_buffer::RolloutBuffer;
use super::{IterationMetrics, Trainer};
use crate::error::{Error, Result};

/// Sums over an update's mini-batch steps, averaged into the metrics at the end.
#[derive(Default)]
pub(super) struct UpdateSums {
    pub(super) policy_loss: f64,
    pub(super) entropy: f64,
    pub(super) approx_kl: f64,
    pub(super) clip_fraction: f64,
    pub(super) actor_grad_norm: f64,
    pub(super) actor_steps: usize,
    pub(super) value_loss: f64,
    pub(super) critic_grad_norm: f64,
    pub(super) cost_value_loss: f64,
    pub(super) critic_steps: usize,
}

/// Actor `agent`'s clipped-surrogate steps over the update's mini-batches.
struct ActorChain<'a, const O: usize, const A: usize> {
    agent: usize,
    actor: &'a mut ActorNet<O, A>,
    /// The agent's own action size (≤ A).
    action_dim: usize,
    adam: &'a mut Adam,
    rollout: &'a RolloutBuffer,
    advantages: &'a [f32],
    minibatches: &'a [Vec<usize>],
    dev: &'a Dev,
    cfg: &'a MappoConfig,
    /// Per step: the loss's statistics and the gradient norm before clipping.
    stats: Vec<(ActorStats, f64)>,
}

impl<const O: usize, const A: usize> StepChain for ActorChain<'_, O, A> {
    fn len(&self) -> usize {
        self.minibatches.len()
    }

    fn step(&mut self, k: usize) -> Result<()> {
        let (mb, r, a) = (&self.minibatches[k], self.rollout, self.agent);
        let (obs, act, lp, adv) = (
            RolloutBuffer::gather(&r.obs[a], O, mb),
            RolloutBuffer::gather(&r.actions[a], A, mb),
            RolloutBuffer::gather(&r.log_probs[a], 1, mb),
            RolloutBuffer::gather(self.advantages, 1, mb),
        );
        let batch = ActorBatch {
            obs: &obs,
            actions: &act,
            old_log_prob: &lp,
            advantages: &adv,
        };
        let cfg = self.cfg;
        let std: StdParam = cfg.std;
        let (mut grads, stats) = actor_loss(
            self.dev,
            self.actor,
            self.action_dim,
            &batch,
            std,
            cfg.clip,
            cfg.entropy_coef,
        );
        let norm = apply_gradients(self.actor, &mut grads, self.adam, cfg.max_grad_norm)
            .ok_or_else(|| Error::Diverged(format!("actor {a} gradient is not finite")))?;
        self.stats.push((stats, norm));
        Ok(())
    }
}

/// A value head's (clipped) Huber steps over the update's mini-batches.
struct CriticChain<'a, const S: usize> {
    head: &'a mut ValueHead<S>,
    inputs: &'a [f32],
    /// The rollout's raw value predictions (for the value clip) and the regression targets.
    old_values: &'a [f32],
    targets: &'a [f32],
    minibatches: &'a [Vec<usize>],
    dev: &'a Dev,
    cfg: &'a MappoConfig,
    /// Per step: (loss, gradient norm before clipping).
    stats: Vec<(f64, f64)>,
}

impl<const S: usize> StepChain for CriticChain<'_, S> {
    fn len(&self) -> usize {
        self.minibatches.len()
    }

    fn step(&mut self, k: usize) -> Result<()> {
        let mb = &self.minibatches[k];
        let inputs = RolloutBuffer::gather(self.inputs, S, mb);
        let old = RolloutBuffer::gather(self.old_values, 1, mb);
        let tgt = RolloutBuffer::gather(self.targets, 1, mb);
        let batch = CriticBatch {
            inputs: &inputs,
            targets: &tgt,
            old_values: &old,
        };
        let cfg = self.cfg;
        let clip = cfg.clip_value_loss.then_some(cfg.clip);
        let step = self
            .head
            .step(self.dev, &batch, clip, cfg.huber_delta, cfg.max_grad_norm)?;
        self.stats.push(step);
        Ok(())
    }
}

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// Advantages, the Lagrange multiplier, then `epochs` passes of mini-batch updates.
    pub(super) fn update(&mut self, r: &RolloutBuffer) -> Result<IterationMetrics> {
        let targets = self.advantages(r);
        let minibatches = self.draw_minibatches(r.len());
        let (devs, cfg) = (&self.net_devices, &self.cfg);
        let mut actors: Vec<ActorChain<O, A>> = self
            .actors
            .iter_mut()
            .zip(self.progress.actor_adam.iter_mut())
            .enumerate()
            .map(|(agent, (actor, adam))| ActorChain {
                agent,
                actor,
                action_dim: self.action_dims[agent],
                adam,
                rollout: r,
                advantages: &targets.advantages,
                minibatches: &minibatches,
                dev: &devs[agent],
                cfg,
                stats: Vec::with_capacity(minibatches.len()),
            })
            .collect();
        let critic_chain = |head, dev, old_values, targets| CriticChain {
            head,
            inputs: &r.critic_in,
            old_values,
            targets,
            minibatches: &minibatches,
            dev,
            cfg,
            stats: Vec::with_capacity(minibatches.len()),
        };
        let n = self.n_agents;
        let mut critic = critic_chain(
            &mut self.critic,
            &devs[n],
            &r.reward_values.raw,
            &targets.reward_targets,
        );
        let mut cost_critic = self
            .cost_critic
            .as_mut()
            .zip(r.cost_values.as_ref())
            .map(|(head, cv)| critic_chain(head, &devs[n + 1], &cv.raw, &targets.cost_targets));
        let mut chains: Vec<&mut dyn StepChain> = Vec::new();
        chains.extend(actors.iter_mut().map(|c| c as &mut dyn StepChain));
        chains.push(&mut critic);
        if let Some(c) = cost_critic.as_mut() {
            chains.push(c);
        }
        self.workers.run(chains)?;
        let sums = sum_in_serial_order(&actors, &critic, cost_critic.as_ref());
        self.summarize(&sums, &targets)
    }

    /// The update's mini-batches, epoch after epoch: the row order is reshuffled in place each
    /// epoch and cut into `minibatches` equal parts.
    fn draw_minibatches(&mut self, rows: usize) -> Vec<Vec<usize>> {
        let mb_size = rows / self.cfg.minibatches;
        let mut index: Vec<usize> = (0..rows).collect();
        let mut out = Vec::with_capacity(self.cfg.epochs * self.cfg.minibatches);
        for _ in 0..self.cfg.epochs {
            index.shuffle(&mut self.rng);
            out.extend(index.chunks_exact(mb_size).map(<[usize]>::to_vec));
        }
        out
    }
}

/// The chains' statistics summed as the serial loop summed them: per mini-batch, every actor
/// in agent order, then the critics (the same floating-point sums, so the same metrics).
fn sum_in_serial_order<const O: usize, const A: usize, const S: usize>(
    actors: &[ActorChain<O, A>],
    critic: &CriticChain<S>,
    cost_critic: Option<&CriticChain<S>>,
) -> UpdateSums {
    let mut sums = UpdateSums::default();
    for (k, &(loss, norm)) in critic.stats.iter().enumerate() {
        for chain in actors {
            let (stats, norm) = chain.stats[k];
            sums.policy_loss += stats.policy_loss;
            sums.entropy += stats.entropy;
            sums.approx_kl += stats.approx_kl;
            sums.clip_fraction += stats.clip_fraction;
            sums.actor_grad_norm += norm;
            sums.actor_steps += 1;
        }
        sums.value_loss += loss;
        sums.critic_grad_norm += norm;
        sums.critic_steps += 1;
        if let Some(cc) = cost_critic {
            sums.cost_value_loss += cc.stats[k].0;
        }
    }
    sums
}
