//! The Lagrange multiplier of MAPPO-Lagrangian: λ ≥ 0 moved by its own Adam on the loss
//! −λ·(Jc − limit), so that it grows while the episode cost Jc exceeds the limit and shrinks
//! (to 0) while the policy is safe; or, for PID-Lagrangian MAPPO, λ the output of a PID
//! controller on the same error ([`PidGains`]), which reacts to a rising cost before the
//! integral has wound up and damps the oscillation of the gradient-ascent multiplier
//! (Stooke, Achiam & Abbeel 2020). Serialisable whole, moments and controller state included,
//! for exact resume.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::config::{LagrangianConfig, PidGains};
use super::params::Adam;

/// The PID controller's state between updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PidState {
    /// The gains and filters it runs with.
    pub gains: PidGains,
    /// I: the accumulated `K_i·(Jc − limit)`, floored at 0.
    pub integral: f64,
    /// P's smoothed error.
    pub delta_p: f64,
    /// D's smoothed cost.
    pub cost_d: f64,
    /// The last `d_delay` smoothed costs, oldest first (the derivative's reference).
    pub history: VecDeque<f64>,
}

impl PidState {
    fn new(gains: &PidGains, lambda_init: f64) -> Self {
        Self {
            gains: gains.clone(),
            integral: lambda_init,
            delta_p: 0.0,
            cost_d: 0.0,
            history: VecDeque::from([0.0]),
        }
    }

    /// One controller step on the episode cost `jc`; returns λ.
    fn update(&mut self, jc: f64, cost_limit: f64) -> f64 {
        let g = &self.gains;
        let error = jc - cost_limit;
        self.integral = (self.integral + g.ki * error).max(0.0);
        self.delta_p = g.p_ema_alpha * self.delta_p + (1.0 - g.p_ema_alpha) * error;
        self.cost_d = g.d_ema_alpha * self.cost_d + (1.0 - g.d_ema_alpha) * jc;
        let reference = self.history.front().copied().unwrap_or(0.0);
        let rise = (self.cost_d - reference).max(0.0);
        let lambda = (g.kp * self.delta_p + self.integral + g.kd * rise).max(0.0);
        if self.history.len() == g.d_delay {
            self.history.pop_front();
        }
        self.history.push_back(self.cost_d);
        lambda
    }
}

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
    /// The PID controller, for PID-Lagrangian (then Adam is unused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pid: Option<PidState>,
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
            pid: cfg.pid.as_ref().map(|g| PidState::new(g, cfg.lambda_init)),
        }
    }

    /// The PID controller's state (`None` for the gradient-ascent multiplier).
    pub fn pid(&self) -> Option<&PidState> {
        self.pid.as_ref()
    }

    /// One step on the measured episode cost `jc`: λ ← max(0, λ − lr·Adam(−(Jc − limit))), or
    /// the PID controller's output. Returns the new λ.
    pub fn update(&mut self, jc: f64) -> f64 {
        if let Some(pid) = self.pid.as_mut() {
            self.value = pid.update(jc, self.cost_limit);
            return self.value;
        }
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

    fn pid(kp: f64, ki: f64, kd: f64) -> LagrangeMultiplier {
        LagrangeMultiplier::new(&LagrangianConfig {
            cost_limit: 25.0,
            lambda_init: 0.0,
            pid: Some(PidGains {
                kp,
                ki,
                kd,
                d_delay: 3,
                p_ema_alpha: 0.5,
                d_ema_alpha: 0.5,
            }),
            ..LagrangianConfig::default()
        })
    }

    #[test]
    fn the_pid_multiplier_responds_as_its_terms_say() {
        // Integral alone: a constant error e = 10 ramps λ by K_i·e per update, exactly.
        let mut i = pid(0.0, 0.01, 0.0);
        let ramp: Vec<f64> = (0..5).map(|_| i.update(35.0)).collect();
        for (k, l) in ramp.iter().enumerate() {
            assert!((l - 0.1 * (k + 1) as f64).abs() < 1e-12, "{ramp:?}");
        }
        // ... and a safe cost winds it back down to 0, never below (anti-windup).
        for _ in 0..20 {
            i.update(0.0);
        }
        assert_eq!(i.value, 0.0);
        assert_eq!(i.pid().unwrap().integral, 0.0);
        // Proportional alone: λ = K_p · EMA(e), 1 − α^k of the step after k updates.
        let mut p = pid(0.2, 0.0, 0.0);
        for k in 1..=4 {
            let l = p.update(35.0);
            assert!((l - 0.2 * 10.0 * (1.0 - 0.5f64.powi(k))).abs() < 1e-12);
        }
        // Below the limit the proportional term is negative and λ is floored at 0.
        assert_eq!(pid(0.2, 0.0, 0.0).update(5.0), 0.0);
        // Derivative alone: a rising cost raises λ at once (before any integral), a flat one
        // lets it decay, a falling one adds nothing.
        let mut d = pid(0.0, 0.0, 1.0);
        assert!(
            (d.update(40.0) - 20.0).abs() < 1e-12,
            "EMA 20 against the seeded 0"
        );
        let rise = d.update(40.0);
        assert!((rise - 30.0).abs() < 1e-12, "EMA 30 against 0: {rise}");
        let mut last = d.update(40.0);
        for _ in 0..6 {
            let l = d.update(40.0);
            assert!(l <= last + 1e-12);
            last = l;
        }
        assert!(
            last < 1.0,
            "a flat cost: the rise over the delay vanishes ({last})"
        );
        for _ in 0..5 {
            assert_eq!(d.update(0.0), 0.0);
        }
    }

    #[test]
    fn the_pid_state_round_trips_and_resumes_exactly() {
        let mut a = LagrangeMultiplier::new(&LagrangianConfig {
            pid: Some(PidGains::default()),
            ..LagrangianConfig::default()
        });
        for jc in [
            60.0, 40.0, 10.0, 80.0, 30.0, 5.0, 90.0, 20.0, 25.0, 70.0, 15.0, 50.0,
        ] {
            a.update(jc);
        }
        let mut b: LagrangeMultiplier =
            serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        for jc in [33.0, 12.0, 61.0] {
            assert_eq!(a.update(jc).to_bits(), b.update(jc).to_bits());
        }
        // A multiplier recorded before PID-Lagrangian existed reads as the gradient one.
        let mut v =
            serde_json::to_value(LagrangeMultiplier::new(&LagrangianConfig::default())).unwrap();
        v.as_object_mut().unwrap().remove("pid");
        let old: LagrangeMultiplier = serde_json::from_value(v).unwrap();
        assert!(old.pid().is_none());
    }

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
