//! The Lagrange multiplier of MAPPO-Lagrangian: λ ≥ 0 moved by its own Adam on the loss
//! −λ·(Jc − limit), so that it grows while the episode cost Jc exceeds the limit and shrinks
//! (to 0) while the policy is safe. Serialisable whole, moments included, for exact resume.

use serde::{Deserialize, Serialize};

use super::config::LagrangianConfig;
use super::params::Adam;

/// λ with its Adam state and the cost limit it prices against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LagrangeMultiplier {
    /// λ, never negative.
    pub value: f64,
    /// The episode cost Jc may reach before λ grows ([`LagrangianConfig::cost_limit`]).
    pub cost_limit: f64,
    /// Adam over the single parameter λ.
    adam: Adam,
    /// Adam's first and second moments (its own `m`, `v` are not serialised: for networks they
    /// live in the checkpoint's tensors).
    moment1: f32,
    moment2: f32,
}

impl LagrangeMultiplier {
    /// λ at `lambda_init`, Adam at `lambda_lr` with zero moments.
    pub fn new(cfg: &LagrangianConfig) -> Self {
        Self {
            value: cfg.lambda_init,
            cost_limit: cfg.cost_limit,
            adam: Adam::new(1, cfg.lambda_lr, 1e-8),
            moment1: 0.0,
            moment2: 0.0,
        }
    }

    /// One step on the measured episode cost `jc`: λ ← max(0, λ − lr·Adam(−(Jc − limit))).
    /// Returns the new λ.
    pub fn update(&mut self, jc: f64) -> f64 {
        let mut lambda = [self.value as f32];
        self.adam.m = vec![self.moment1];
        self.adam.v = vec![self.moment2];
        self.adam
            .step(&mut lambda, &[-(jc - self.cost_limit) as f32]);
        self.moment1 = self.adam.m[0];
        self.moment2 = self.adam.v[0];
        self.value = (lambda[0] as f64).max(0.0);
        self.value
    }

    /// The penalised advantage SafePO uses: (A − λ·A_c) / (1 + λ), in place.
    pub fn penalize(&self, advantages: &mut [f64], cost_advantages: &[f64]) {
        let l = self.value;
        for (a, c) in advantages.iter_mut().zip(cost_advantages) {
            *a = (*a - l * c) / (1.0 + l);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grows_over_the_limit_stays_non_negative_and_round_trips() {
        let mut m = LagrangeMultiplier::new(&LagrangianConfig::default());
        let start = m.value;
        for _ in 0..5 {
            m.update(100.0);
        }
        assert!(m.value > start);
        for _ in 0..200 {
            m.update(0.0);
        }
        assert_eq!(m.value, 0.0);
        let back: LagrangeMultiplier =
            serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
        let (mut a, mut b) = (m.clone(), back);
        assert_eq!(a.update(40.0).to_bits(), b.update(40.0).to_bits());
        let mut adv = vec![1.0, -1.0];
        a.penalize(&mut adv, &[2.0, 0.0]);
        let l = a.value;
        assert_eq!(adv, vec![(1.0 - 2.0 * l) / (1.0 + l), -1.0 / (1.0 + l)]);
    }
}
