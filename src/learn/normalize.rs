//! Running statistics: per-feature input normalisation and MAPPO's value normaliser.

use serde::{Deserialize, Serialize};

/// Per-feature running mean and variance (Chan et al.'s parallel update, f64), used to scale
/// actor and critic inputs. Updated from each rollout, frozen while the networks train on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Samples seen (starts at a tiny positive count, as in Gym's `RunningMeanStd`).
    pub count: f64,
}

/// Normalised inputs are clipped to ±this (Gym's `NormalizeObservation` default).
pub const INPUT_CLIP: f64 = 10.0;

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Folds in a batch of rows (`data.len()` a multiple of `dim`).
    pub fn update(&mut self, data: &[f64]) {
        let d = self.dim();
        let n = data.len() / d;
        if n == 0 {
            return;
        }
        let mut bmean = vec![0.0; d];
        for row in data.chunks_exact(d) {
            for (m, x) in bmean.iter_mut().zip(row) {
                *m += x;
            }
        }
        bmean.iter_mut().for_each(|m| *m /= n as f64);
        let mut bvar = vec![0.0; d];
        for row in data.chunks_exact(d) {
            for ((v, x), m) in bvar.iter_mut().zip(row).zip(&bmean) {
                *v += (x - m) * (x - m);
            }
        }
        bvar.iter_mut().for_each(|v| *v /= n as f64);
        let (na, nb) = (self.count, n as f64);
        let tot = na + nb;
        for i in 0..d {
            let delta = bmean[i] - self.mean[i];
            self.mean[i] += delta * nb / tot;
            let m2 = self.var[i] * na + bvar[i] * nb + delta * delta * na * nb / tot;
            self.var[i] = m2 / tot;
        }
        self.count = tot;
    }

    /// `clip((x − mean) / √(var + 1e-8), ±10)` in place, row by row.
    pub fn normalize(&self, data: &mut [f64]) {
        let d = self.dim();
        for row in data.chunks_exact_mut(d) {
            for ((x, m), v) in row.iter_mut().zip(&self.mean).zip(&self.var) {
                *x = ((*x - m) / (v + 1e-8).sqrt()).clamp(-INPUT_CLIP, INPUT_CLIP);
            }
        }
    }
}

/// MAPPO's `ValueNorm`: debiased exponential running mean and mean square of the return targets
/// (β = 0.99999); the critic predicts normalised values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValueNorm {
    pub running_mean: f64,
    pub running_mean_sq: f64,
    pub debiasing_term: f64,
    pub beta: f64,
}

impl Default for ValueNorm {
    fn default() -> Self {
        Self {
            running_mean: 0.0,
            running_mean_sq: 0.0,
            debiasing_term: 0.0,
            beta: 0.99999,
        }
    }
}

impl ValueNorm {
    pub fn update(&mut self, x: &[f64]) {
        if x.is_empty() {
            return;
        }
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let sq = x.iter().map(|v| v * v).sum::<f64>() / n;
        let b = self.beta;
        self.running_mean = b * self.running_mean + (1.0 - b) * mean;
        self.running_mean_sq = b * self.running_mean_sq + (1.0 - b) * sq;
        self.debiasing_term = b * self.debiasing_term + (1.0 - b);
    }

    /// Debiased mean and variance (variance floored at 1e-2, as MAPPO does).
    pub fn mean_var(&self) -> (f64, f64) {
        let d = self.debiasing_term.max(1e-5);
        let mean = self.running_mean / d;
        let sq = self.running_mean_sq / d;
        (mean, (sq - mean * mean).max(1e-2))
    }

    pub fn normalize(&self, x: f64) -> f64 {
        let (m, v) = self.mean_var();
        (x - m) / v.sqrt()
    }

    pub fn denormalize(&self, x: f64) -> f64 {
        let (m, v) = self.mean_var();
        x * v.sqrt() + m
    }
}
