//! The two losses, on dfdx tapes: PPO's clipped surrogate with entropy bonus (per actor) and the
//! clipped Huber value loss (per critic). Each returns its gradients and plain-number statistics.

use dfdx::prelude::*;

use super::config::StdParam;
use super::nets::{ActorNet, CriticNet, Dev, HALF_LN_2PI, log_std_traced};

/// A mini-batch for one actor, flattened row-major.
pub struct ActorBatch<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub old_log_prob: &'a [f32],
    pub advantages: &'a [f32],
}

#[derive(Debug, Clone, Copy, Default)]
pub struct ActorStats {
    /// −min(r·A, clip(r)·A), averaged.
    pub policy_loss: f64,
    /// Mean entropy per sample (nats).
    pub entropy: f64,
    /// Mean of (old − new) log-probability: a first-order KL estimate.
    pub approx_kl: f64,
    /// Fraction of samples whose ratio left [1 − clip, 1 + clip].
    pub clip_fraction: f64,
}

/// `−E[min(r·A, clip(r, 1±ε)·A)] − c_H·H`, with its gradients w.r.t. `actor`. The agent
/// drives the first `action_dim` of the network's `A` outputs (fewer where agents differ in
/// size, the Humanoid's 9 and 8): the log-probability and the entropy run over those only, so
/// the padding outputs take no gradient.
/// The largest |log r| the PPO ratio takes (see [`actor_loss`]).
pub const MAX_LOG_RATIO: f32 = 20.0;

pub fn actor_loss<const O: usize, const A: usize>(
    dev: &Dev,
    actor: &ActorNet<O, A>,
    action_dim: usize,
    batch: &ActorBatch,
    std: StdParam,
    clip: f64,
    entropy_coef: f64,
) -> (Gradients<f32, Dev>, ActorStats) {
    let b = batch.old_log_prob.len();
    let grads = actor.alloc_grads();
    let obs = dev.tensor_from_vec(batch.obs.to_vec(), (b, Const::<O>));
    let act = dev.tensor_from_vec(batch.actions.to_vec(), (b, Const::<A>));
    let old = dev.tensor_from_vec(batch.old_log_prob.to_vec(), (b,));
    let adv = dev.tensor_from_vec(batch.advantages.to_vec(), (b,));

    let mean = actor.0.forward(obs.traced(grads));
    let log_std = log_std_traced(std, actor.1.retaped::<OwnedTape<f32, Dev>>());
    // Where the agent drives every output (all tasks but the Humanoid) nothing is masked, so
    // those runs keep their bits.
    let mask = (action_dim < A).then(|| {
        let m: Vec<f32> = (0..A)
            .map(|i| if i < action_dim { 1.0 } else { 0.0 })
            .collect();
        dev.tensor_from_vec(m, (Const::<A>,))
    });
    let log_std = match &mask {
        Some(m) => log_std * m.clone(),
        None => log_std,
    };
    let inv_std = log_std
        .with_empty_tape()
        .negate()
        .exp()
        .broadcast_like(&(b, Const::<A>));
    let z = (mean.negate() + act) * inv_std;
    let z = match &mask {
        Some(m) => z * m.clone().broadcast_like(&(b, Const::<A>)),
        None => z,
    };
    let sq_sum = (z.square() * 0.5).sum::<(usize,), _>();
    let log_std_sum = log_std.with_empty_tape().sum::<Rank0, _>();
    let log_prob = (sq_sum + log_std_sum.broadcast_like(&(b,))).negate()
        - (action_dim as f64 * HALF_LN_2PI) as f32;
    let log_prob_values = log_prob.as_vec();
    // log r clamped before exp: a credited action many σ from the mean (`CreditedAction::Applied`
    // on a hard correction) can move its log-density by more than f32's exp range in one epoch,
    // and an infinite ratio makes the gradient NaN. Within ±MAX_LOG_RATIO (r up to 5e8) the
    // clamp is the identity, its gradient 1: every ordinary update keeps its bits.
    let ratio = (log_prob - old).clamp(-MAX_LOG_RATIO, MAX_LOG_RATIO).exp();
    let surr1 = ratio.with_empty_tape() * adv.clone();
    let surr2 = ratio.clamp(1.0 - clip as f32, 1.0 + clip as f32) * adv;
    let policy_loss = surr1.minimum(surr2).mean().negate();
    let entropy = log_std.sum::<Rank0, _>() + (action_dim as f64 * (0.5 + HALF_LN_2PI)) as f32;
    let entropy_value = entropy.as_vec()[0] as f64;
    let policy_value = policy_loss.as_vec()[0] as f64;
    let loss = policy_loss - entropy * entropy_coef as f32;
    let grads = loss.backward();

    let mut kl = 0.0;
    let mut clipped = 0usize;
    for (new, old) in log_prob_values.iter().zip(batch.old_log_prob) {
        // log r; the KL estimate (r − 1) − log r is unbiased and never negative.
        let d = ((*new - *old) as f64).clamp(-MAX_LOG_RATIO as f64, MAX_LOG_RATIO as f64);
        kl += d.exp() - 1.0 - d;
        if (d.exp() - 1.0).abs() > clip {
            clipped += 1;
        }
    }
    (
        grads,
        ActorStats {
            policy_loss: policy_value,
            entropy: entropy_value,
            approx_kl: kl / b as f64,
            clip_fraction: clipped as f64 / b as f64,
        },
    )
}

/// A mini-batch for a critic: inputs, normalised return targets and the rollout's (normalised)
/// value predictions for clipping.
pub struct CriticBatch<'a> {
    pub inputs: &'a [f32],
    pub targets: &'a [f32],
    pub old_values: &'a [f32],
}

/// `E[max(huber(V − R), huber(V_clipped − R))]` (MAPPO's clipped Huber value loss) or the plain
/// Huber loss when `clip` is `None`; returns gradients and the loss value.
pub fn value_loss<const S: usize>(
    dev: &Dev,
    critic: &CriticNet<S>,
    batch: &CriticBatch,
    clip: Option<f64>,
    huber_delta: f64,
) -> (Gradients<f32, Dev>, f64) {
    let b = batch.targets.len();
    let grads = critic.alloc_grads();
    let x = dev.tensor_from_vec(batch.inputs.to_vec(), (b, Const::<S>));
    let targets = dev.tensor_from_vec(batch.targets.to_vec(), (b,));
    let v = critic.forward(x.traced(grads)).sum::<(usize,), _>();
    let loss = match clip {
        Some(c) => {
            let old = dev.tensor_from_vec(batch.old_values.to_vec(), (b,));
            let v_clipped = (v.with_empty_tape() - old.clone()).clamp(-c as f32, c as f32) + old;
            let e_clipped = v_clipped.huber_error(targets.clone(), huber_delta);
            let e = v.huber_error(targets, huber_delta);
            e.maximum(e_clipped).mean()
        }
        None => v.huber_error(targets, huber_delta).mean(),
    };
    let value = loss.as_vec()[0] as f64;
    (loss.backward(), value)
}
