//! The networks: per-agent Gaussian actors and centralized critics, 2 × 128 ReLU MLPs in dfdx.
//!
//! ReLU, as in MAPPO (`marlbenchmark/on-policy`) and HARL. SafePO runs ELU + LayerNorm with three
//! hidden layers; with tanh, libm's scalar `tanhf`/`expm1f` took 24 % of a training iteration in
//! a profile, while ReLU is a compare.
//!
//! dfdx 0.13 layers have compile-time sizes, so every network is generic over its input and
//! output widths; the trainer is written once over `<OBS, ACT, STATE>` and dispatched per task
//! (see [`super::dispatch`]).

use dfdx::nn::modules::{Linear, ReLU};
use dfdx::prelude::*;
use rand::Rng;
use rand_distr::StandardNormal;

use super::config::StdParam;

/// Hidden width of every layer (the paper's table and SafePO's MaMuJoCo setting: 128).
pub const HIDDEN: usize = 128;

pub type Dev = Cpu;

/// A CPU device that reuses tensor buffers between mini-batches: without the cache every
/// activation is a fresh allocation (for the trainer's multi-MB ones a fresh mmap, whose page
/// faults and TLB shootdowns took ~20 % of an iteration). Empty it once per iteration or epoch:
/// it keeps every dropped buffer.
pub fn caching_device() -> Dev {
    let dev = Dev::default();
    dev.enable_cache();
    dev
}

/// `I → 128 → ReLU → 128 → ReLU → O`.
pub type Mlp<const I: usize, const O: usize> = (
    (Linear<I, HIDDEN, f32, Dev>, ReLU),
    (Linear<HIDDEN, HIDDEN, f32, Dev>, ReLU),
    Linear<HIDDEN, O, f32, Dev>,
);

/// An actor: the mean network and the state-independent std parameter `p` (see [`StdParam`]).
pub type ActorNet<const O: usize, const A: usize> = (Mlp<O, A>, Tensor<Rank1<A>, f32, Dev>);

/// A critic on the global state.
pub type CriticNet<const S: usize> = Mlp<S, 1>;

/// Orthogonal init as `torch.nn.init.orthogonal_` (QR of a Gaussian matrix, sign-fixed) × gain;
/// zero bias.
fn orthogonal_linear<const I: usize, const O: usize>(
    dev: &Dev,
    gain: f64,
    rng: &mut impl Rng,
) -> Linear<I, O, f32, Dev> {
    let w = orthogonal(O, I, gain, rng);
    Linear {
        weight: dev.tensor_from_vec(w, (Const::<O>, Const::<I>)),
        bias: dev.zeros(),
    }
}

/// A `rows × cols` matrix (row-major) with orthonormal rows or columns, scaled by `gain`.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut impl Rng) -> Vec<f32> {
    // Gram–Schmidt on the columns of a tall (n × k) Gaussian matrix equals QR with R's diagonal
    // made positive, which is torch's sign convention.
    let (n, k) = (rows.max(cols), rows.min(cols));
    let mut q: Vec<Vec<f64>> = (0..k)
        .map(|_| (0..n).map(|_| rng.sample(StandardNormal)).collect())
        .collect();
    for j in 0..k {
        let (done, rest) = q.split_at_mut(j);
        let col = &mut rest[0];
        for prev in done.iter() {
            let d: f64 = col.iter().zip(prev).map(|(a, b)| a * b).sum();
            col.iter_mut().zip(prev).for_each(|(a, b)| *a -= d * b);
        }
        let norm = q[j].iter().map(|x| x * x).sum::<f64>().sqrt();
        q[j].iter_mut().for_each(|x| *x /= norm);
    }
    let mut out = vec![0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Tall case: column c of Q; wide case: the transpose.
            let v = if rows >= cols { q[c][r] } else { q[r][c] };
            out[r * cols + c] = (gain * v) as f32;
        }
    }
    out
}

/// ReLU's recommended gain (`torch.nn.init.calculate_gain('relu')` = √2).
const RELU_GAIN: f64 = std::f64::consts::SQRT_2;

pub fn build_mlp<const I: usize, const O: usize>(
    dev: &Dev,
    out_gain: f64,
    rng: &mut impl Rng,
) -> Mlp<I, O> {
    (
        (orthogonal_linear(dev, RELU_GAIN, rng), ReLU),
        (orthogonal_linear(dev, RELU_GAIN, rng), ReLU),
        orthogonal_linear(dev, out_gain, rng),
    )
}

pub fn build_actor<const O: usize, const A: usize>(
    dev: &Dev,
    gain: f64,
    std: StdParam,
    rng: &mut impl Rng,
) -> ActorNet<O, A> {
    let mlp = build_mlp::<O, A>(dev, gain, rng);
    let p0 = match std {
        StdParam::Sigmoid { x_coef, .. } => x_coef,
        StdParam::Exp { init_log_std } => init_log_std,
    };
    (mlp, dev.tensor_from_vec(vec![p0 as f32; A], (Const::<A>,)))
}

pub fn build_critic<const S: usize>(dev: &Dev, rng: &mut impl Rng) -> CriticNet<S> {
    build_mlp::<S, 1>(dev, 1.0, rng)
}

/// `log std` from the raw parameter, on any tape (used in the loss).
pub fn log_std_traced<const A: usize, T: Tape<f32, Dev>>(
    std: StdParam,
    p: Tensor<Rank1<A>, f32, Dev, T>,
) -> Tensor<Rank1<A>, f32, Dev, T> {
    match std {
        StdParam::Sigmoid { x_coef, y_coef } => {
            ((p * (1.0 / x_coef) as f32).sigmoid() * y_coef as f32).ln()
        }
        StdParam::Exp { .. } => p,
    }
}

/// `log std` from the raw parameter values (inference).
pub fn log_std_values(std: StdParam, p: &[f32]) -> Vec<f64> {
    p.iter()
        .map(|&v| {
            let v = v as f64;
            match std {
                StdParam::Sigmoid { x_coef, y_coef } => (y_coef / (1.0 + (-v / x_coef).exp())).ln(),
                StdParam::Exp { .. } => v,
            }
        })
        .collect()
}

/// `0.5·ln(2π)`, the Gaussian log-density constant per dimension.
pub const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// Log-density of `a` under N(mean, exp(log_std)²), summed over dimensions.
pub fn gaussian_log_prob(a: &[f64], mean: &[f64], log_std: &[f64]) -> f64 {
    a.iter()
        .zip(mean)
        .zip(log_std)
        .map(|((a, m), ls)| {
            let z = (a - m) / ls.exp();
            -0.5 * z * z - ls - HALF_LN_2PI
        })
        .sum()
}

/// Batched forward without a tape: `n` rows of `I` inputs → `n` rows of `O` outputs.
pub fn mlp_forward<const I: usize, const O: usize>(
    dev: &Dev,
    net: &Mlp<I, O>,
    input: Vec<f32>,
) -> Vec<f32> {
    let n = input.len() / I;
    let x = dev.tensor_from_vec(input, (n, Const::<I>));
    net.forward(x).as_vec()
}
