//! An `Mlp`'s inference forward pass on plain `f32` buffers, bit for bit what dfdx's CPU
//! forward gives, without its per-call tensors and matmul dispatch.
//!
//! dfdx multiplies through the `gemm` crate, whose micro-kernel computes each output of
//! `x · Wᵀ` as one fused multiply-add chain over the inputs in order, starting from zero (an inner
//! dimension of at most 512 is never split into blocks; one of at most 2 takes `gemm`'s unfused
//! outer-product path instead, so such a network keeps dfdx's pass); then dfdx adds the bias and
//! applies `max(x, 0)`. This module does the same operations in the same order, so the values
//! are equal, not merely close (tested against dfdx on the shipped policies). For one
//! observation (what the MPC asks of a policy on each predicted state) dfdx spends ~180 k
//! instructions on an actor's forward pass, this ~10 k.
//!
//! The plain pass runs where the CPU has FMA and AVX2 (x86-64), where `gemm` runs its FMA
//! kernel; [`PlainMlp::from_mlp`] returns `None` elsewhere (other architectures, older x86),
//! and callers keep dfdx's forward: the same values, at dfdx's speed.

use dfdx::nn::modules::Linear;
use dfdx::prelude::*;

use super::nets::{HIDDEN, Mlp};

/// The widest inner dimension `gemm` never splits into blocks (which would sum in another order).
const MAX_INPUTS: usize = 512;
/// The narrowest inner dimension `gemm` sends to its micro-kernel (at most 2: `gevv`, unfused).
const MIN_INPUTS: usize = 3;

/// One layer: `Wᵀ` (`inputs × outputs`, so that the outputs' chains advance together) and `b`.
#[derive(Debug, Clone)]
struct PlainLinear {
    inputs: usize,
    outputs: usize,
    weight_t: Vec<f32>,
    bias: Vec<f32>,
}

impl PlainLinear {
    fn from_linear<const I: usize, const O: usize>(l: &Linear<I, O, f32, Cpu>) -> Self {
        let w = l.weight.as_vec();
        let mut weight_t = vec![0.0; I * O];
        for (j, row) in w.chunks_exact(I).enumerate() {
            for (k, &x) in row.iter().enumerate() {
                weight_t[k * O + j] = x;
            }
        }
        Self {
            inputs: I,
            outputs: O,
            weight_t,
            bias: l.bias.as_vec(),
        }
    }

    /// `out = x · Wᵀ + b`, then `max(·, 0)` when `relu`.
    fn apply(&self, x: &[f32], out: &mut Vec<f32>, relu: bool) {
        out.clear();
        out.resize(self.outputs, 0.0);
        // SAFETY: `PlainMlp` is only built where the CPU has FMA and AVX2 (`from_mlp` checks).
        unsafe { fused_chains(&self.weight_t, x, out) };
        for (o, b) in out.iter_mut().zip(&self.bias) {
            *o += b;
            if relu {
                *o = o.max(0.0);
            }
        }
    }
}

/// `acc[j] = fma(Wᵀ[k][j], x[k], acc[j])` for `k` in order: each output's chain as `gemm`'s
/// micro-kernel runs it.
#[inline(always)]
fn chains(weight_t: &[f32], x: &[f32], acc: &mut [f32]) {
    let n = acc.len();
    for (k, &xk) in x.iter().enumerate() {
        let row = &weight_t[k * n..(k + 1) * n];
        for (a, &w) in acc.iter_mut().zip(row) {
            *a = w.mul_add(xk, *a);
        }
    }
}

/// [`chains`] compiled for FMA, so that `mul_add` is the vector instruction, not a call.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,avx2")]
unsafe fn fused_chains(weight_t: &[f32], x: &[f32], acc: &mut [f32]) {
    chains(weight_t, x, acc)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn fused_chains(weight_t: &[f32], x: &[f32], acc: &mut [f32]) {
    chains(weight_t, x, acc)
}

/// Whether this CPU runs `gemm`'s FMA kernel and can run the plain pass's (FMA and AVX2).
fn gemm_fuses() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `I → 128 → ReLU → 128 → ReLU → O` on plain buffers (see the module docs).
#[derive(Debug, Clone)]
pub struct PlainMlp {
    layers: [PlainLinear; 3],
}

impl PlainMlp {
    /// The network's weights, or `None` where the plain pass would not be dfdx's bit for bit
    /// (no FMA and AVX2, or an input width outside `3..=512`).
    pub fn from_mlp<const I: usize, const O: usize>(net: &Mlp<I, O>) -> Option<Self> {
        let widths = [I, HIDDEN];
        if !gemm_fuses()
            || widths
                .iter()
                .any(|w| !(MIN_INPUTS..=MAX_INPUTS).contains(w))
        {
            return None;
        }
        Some(Self {
            layers: [
                PlainLinear::from_linear(&net.0.0),
                PlainLinear::from_linear(&net.1.0),
                PlainLinear::from_linear(&net.2),
            ],
        })
    }

    /// The outputs for one input row of the first layer's width (callers pass a row of the
    /// network's input width; another length panics, as a slice index out of range does).
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        assert_eq!(x.len(), self.layers[0].inputs, "PlainMlp input width");
        self.forward_rows(x)
    }

    /// The outputs for rows of the first layer's width laid end to end, row after row: what
    /// dfdx's forward on an `(n, I)` tensor gives (each output's chain is the same whatever the
    /// number of rows). A length that is not a whole number of rows panics.
    pub fn forward_rows(&self, x: &[f32]) -> Vec<f32> {
        let width = self.layers[0].inputs;
        assert!(
            x.len().is_multiple_of(width),
            "PlainMlp input: not whole rows of {width}"
        );
        let mut out = Vec::with_capacity(x.len() / width * self.layers[2].outputs);
        let (mut h1, mut h2, mut y) = (Vec::new(), Vec::new(), Vec::new());
        for row in x.chunks_exact(width) {
            self.layers[0].apply(row, &mut h1, true);
            self.layers[1].apply(&h1, &mut h2, true);
            self.layers[2].apply(&h2, &mut y, false);
            out.extend_from_slice(&y);
        }
        out
    }
}
