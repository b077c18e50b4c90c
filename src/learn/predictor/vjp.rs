//! Vector–Jacobian products through a plan: the gradients of a few output rows of every stage
//! by the plan's actions, without forming the stages' `(S + V) × (S + A)` Jacobians.
//!
//! A condensed QP reads 1–3 rows of the 18–29 a stage predicts. The full Jacobians cost
//! `T·(S + V)` backward rows through the network; the rows the QP reads cost `R·T(T + 1)/2`
//! (each row is carried back through the stages before it): at `T = 10` on HalfCheetah,
//! 55 rows instead of 180. The backward pass visits the stages last to first, with every row
//! that reaches a stage stacked into one matrix product per layer.

use super::{Predictor, PredictorWorkspace, check_output};
use crate::error::{Error, Result};

impl Predictor {
    /// Rolls the plan `actions` out from `state` as [`Predictor::rollout_into`] does (its
    /// predictions into `next_states`, `velocities`) and writes, for stage `t` and the `j`-th
    /// of `rows` (indices into the stage's `(s', v)`), `∂o_{t,r}/∂u_k` for every stage `k` into
    /// `gradients[((t·R + j)·T + k)·A..][..A]` (zero for `k > t`; `T·R·T·A` entries).
    ///
    /// A row of a one-stage plan is, on a CPU with FMA, bit for bit the same row of
    /// [`Predictor::predict_with_jacobian`]'s action columns; a longer plan's rows agree with the
    /// Jacobians' adjoint products to rounding (the sums associate differently).
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_row_gradients(
        &self,
        state: &[f64],
        actions: &[f64],
        rows: &[usize],
        ws: &mut PredictorWorkspace,
        next_states: &mut [f64],
        velocities: &mut [f64],
        gradients: &mut [f64],
    ) -> Result<()> {
        let stages = self.plan_stages(state, actions)?;
        let n_out = self.state_dim + self.velocity_dim;
        if let Some(&r) = rows.iter().find(|&&r| r >= n_out) {
            return Err(Error::Input(format!(
                "predictor output row {r}: a stage has {n_out} (S + V)"
            )));
        }
        let width = stages * self.action_dim;
        check_output("gradients", gradients, stages * rows.len() * width)?;
        self.roll(state, actions, ws, next_states, velocities, true)?;
        gradients.fill(0.0);
        let mut seeds = std::mem::take(&mut ws.seeds);
        seeds.clear();
        for k in (0..stages).rev() {
            // Stage k's batch: the rows of stages k, k + 1, …, T − 1, in that order; the rows
            // of the later stages bring their adjoint λ = ∂o/∂s_{k+1} (`seeds`, S per row, in
            // the same order, from stage k + 1's pass).
            let at = if k == 0 {
                state
            } else {
                &next_states[(k - 1) * self.state_dim..k * self.state_dim]
            };
            self.backward_stage(k, at, rows, &seeds, ws);
            let n_raw = self.state_dim + self.action_dim;
            for (i, raw) in ws.d_raw.chunks_exact(n_raw).enumerate() {
                let (t, j) = (k + i / rows.len(), i % rows.len());
                let row = &mut gradients[(t * rows.len() + j) * width..][..width];
                row[k * self.action_dim..(k + 1) * self.action_dim]
                    .copy_from_slice(&raw[self.state_dim..]);
            }
            // The batch's ∂o/∂s_k are the next stage's seeds, in the next batch's row order.
            seeds.clear();
            for raw in ws.d_raw.chunks_exact(n_raw) {
                seeds.extend_from_slice(&raw[..self.state_dim]);
            }
        }
        ws.seeds = seeds;
        Ok(())
    }

    /// One stage's backward pass for its batch (see [`Predictor::rollout_row_gradients`]) into
    /// `ws.d_raw`, one `∂o/∂(s_k, u_k)` row (`S + A`) per batch row; `at` is the stage's input
    /// state, `seeds` the adjoints of the rows of later stages.
    fn backward_stage(
        &self,
        k: usize,
        at: &[f64],
        rows: &[usize],
        seeds: &[f64],
        ws: &mut PredictorWorkspace,
    ) {
        let (l0, l1, l2) = (&self.layers[0], &self.layers[1], &self.layers[2]);
        let (n_in, hid) = (l0.inputs, l0.outputs);
        let s_dim = self.state_dim;
        let carried = seeds.len() / s_dim;
        let batch = rows.len() + carried;
        let h2 = &ws.h2s[k * hid..(k + 1) * hid];
        // M = (seed ⊙ σ_y) · W3 · diag(1 − h2²): a stage's own row r is a unit seed, so its M
        // row is σ_y[r]·W3[r] scaled (the Jacobians' own expression, so a one-stage plan gives
        // their bits); a carried row's seed covers the next-state outputs only.
        ws.m.resize(batch * hid, 0.0);
        let (own, later) = ws.m.split_at_mut(rows.len() * hid);
        for (m, &r) in own.chunks_exact_mut(hid).zip(rows) {
            for (q, m) in m.iter_mut().enumerate() {
                let d2 = 1.0 - h2[q] * h2[q];
                *m = self.output_std[r] * l2.weight[r * hid + q] * d2;
            }
        }
        if carried > 0 {
            ws.scaled_seeds.clear();
            for seed in seeds.chunks_exact(s_dim) {
                ws.scaled_seeds
                    .extend(seed.iter().zip(&self.output_std).map(|(x, s)| x * s));
            }
            rows_times(
                &ws.scaled_seeds,
                &l2.weight[..s_dim * hid],
                later,
                s_dim,
                hid,
            );
            for m in later.chunks_exact_mut(hid) {
                m.iter_mut().zip(h2).for_each(|(m, h)| *m *= 1.0 - h * h);
            }
        }
        // · W2 · diag(1 − h1²), · W1: ∂o/∂x by the standardised features.
        ws.m2.resize(batch * hid, 0.0);
        rows_times(&ws.m, &l1.weight, &mut ws.m2, hid, hid);
        let h1 = &ws.h1s[k * hid..(k + 1) * hid];
        for row in ws.m2.chunks_exact_mut(hid) {
            row.iter_mut().zip(h1).for_each(|(d, h)| *d *= 1.0 - h * h);
        }
        ws.d_features.resize(batch * n_in, 0.0);
        rows_times(&ws.m2, &l0.weight, &mut ws.d_features, hid, n_in);
        // Through φ to (s_k, u_k), plus s' = s + Δ's identity: a unit on an own next-state row,
        // the seed λ itself on a carried row.
        let n_raw = s_dim + self.action_dim;
        ws.d_raw.resize(batch * n_raw, 0.0);
        for i in 0..batch {
            let feat = &mut ws.d_features[i * n_in..(i + 1) * n_in];
            let dst = &mut ws.d_raw[i * n_raw..(i + 1) * n_raw];
            self.features_to_raw(feat, at, dst);
        }
        let (own, later) = ws.d_raw.split_at_mut(rows.len() * n_raw);
        for (dst, &r) in own.chunks_exact_mut(n_raw).zip(rows) {
            if r < s_dim {
                dst[r] += 1.0;
            }
        }
        for (dst, seed) in later.chunks_exact_mut(n_raw).zip(seeds.chunks_exact(s_dim)) {
            dst.iter_mut().zip(seed).for_each(|(d, l)| *d += l);
        }
    }
}

/// `out = z · W` for row-major `z` (`m × k`), `W` (`k × n`) and `out` (`m × n`): each entry
/// summed over `k` in order from zero, with fused multiply-adds where the CPU has them. That is
/// how matrixmultiply's FMA kernel accumulates an entry (`Predictor`'s stacked Jacobians use it),
/// so on such a CPU a row here is that row of theirs bit for bit (a test checks it), without
/// their packing: they copy `W` twice per call, which a backward pass of a few rows per stage
/// would pay at every stage.
fn rows_times(z: &[f64], w: &[f64], out: &mut [f64], k: usize, n: usize) {
    assert!(
        w.len() == k * n && z.len().is_multiple_of(k) && out.len() == z.len() / k * n,
        "rows_times: ({}×{k})·({k}×{n}) into {} entries",
        z.len() / k.max(1),
        out.len()
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX and FMA (checked just above); the shapes are checked above.
        unsafe { rows_times_fma(z, w, out, k, n) };
        return;
    }
    for (zi, oi) in z.chunks_exact(k).zip(out.chunks_exact_mut(n)) {
        for (j, o) in oi.iter_mut().enumerate() {
            *o = zi
                .iter()
                .enumerate()
                .fold(0.0, |acc, (q, &x)| acc + x * w[q * n + j]);
        }
    }
}

/// [`rows_times`] with AVX's four-wide fused multiply-adds, sixteen columns at a time (four
/// independent chains), the rest one by one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,fma")]
unsafe fn rows_times_fma(z: &[f64], w: &[f64], out: &mut [f64], k: usize, n: usize) {
    use std::arch::x86_64::{
        __m256d, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };
    let wide = n / 16 * 16;
    for (zi, oi) in z.chunks_exact(k).zip(out.chunks_exact_mut(n)) {
        for j in (0..wide).step_by(16) {
            let mut acc: [__m256d; 4] = [_mm256_setzero_pd(); 4];
            for (q, &x) in zi.iter().enumerate() {
                let x = _mm256_set1_pd(x);
                let row = w[q * n + j..q * n + j + 16].as_ptr();
                for (c, a) in acc.iter_mut().enumerate() {
                    // SAFETY: `row` has 16 entries from `j` (the slice above).
                    *a = _mm256_fmadd_pd(x, unsafe { _mm256_loadu_pd(row.add(4 * c)) }, *a);
                }
            }
            for (c, a) in acc.iter().enumerate() {
                // SAFETY: `oi` has `n ≥ j + 16` entries.
                unsafe { _mm256_storeu_pd(oi[j + 4 * c..j + 4 * c + 4].as_mut_ptr(), *a) };
            }
        }
        for (j, o) in oi.iter_mut().enumerate().skip(wide) {
            *o = zi
                .iter()
                .enumerate()
                .fold(0.0, |acc, (q, &x)| x.mul_add(w[q * n + j], acc));
        }
    }
}
