//! Every MAPPO / MAPPO-Lagrangian hyperparameter in one place, with its origin.
//!
//! Defaults follow what the paper's stack (SafePO's `mappo` config with its `mamujoco:` override
//! block, which the DeepSafeMPC code loads) actually runs, not the paper's table where the two
//! differ; each field says which.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How the state-independent action standard deviation is parameterised.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StdParam {
    /// SafePO/HARL: `std = sigmoid(p / x_coef) · y_coef`, `p` initialised to `x_coef`
    /// (with the defaults 1 and 0.5: std 0.366 at the start, bounded by 0.5).
    Sigmoid {
        /// Divides `p` inside the sigmoid, and is `p`'s initial value.
        x_coef: f64,
        /// Scales the sigmoid: the std's upper bound.
        y_coef: f64,
    },
    /// CleanRL: `std = exp(p)`, `p` initialised to `init_log_std`.
    Exp {
        /// `ln std` at the start.
        init_log_std: f64,
    },
}

impl Default for StdParam {
    fn default() -> Self {
        StdParam::Sigmoid {
            x_coef: 1.0,
            y_coef: 0.5,
        }
    }
}

/// MAPPO-Lagrangian: a cost critic and a multiplier λ that prices the episode cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LagrangianConfig {
    /// Episode cost the policy may spend (SafePO: 25).
    pub cost_limit: f64,
    /// λ at the start (SafePO's single-agent PPO-Lag: 0.001).
    pub lambda_init: f64,
    /// Adam learning rate of λ on the loss −λ·(Jc − limit) (SafePO's PPO-Lag: 0.035).
    /// SafePO's multi-agent `mappolag` instead moves λ by 1e-5 per update with plain SGD, which
    /// needs ~10⁴ updates to matter; the Adam form converges within the 1e7-step budget.
    pub lambda_lr: f64,
    /// Cost critic learning rate (same as the reward critic by default).
    pub cost_critic_lr: f64,
    /// PID-Lagrangian (Stooke, Achiam & Abbeel 2020): λ is a PID controller's output on the
    /// episode cost instead of a gradient step (`lambda_lr` is then unused, `lambda_init` seeds
    /// the integral). Absent: the gradient-ascent multiplier above (and older runs read so).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<PidGains>,
}

/// The PID-Lagrangian multiplier's gains and filters; the defaults are OmniSafe's CPPO-PID
/// (`configs/on-policy/CPPOPID.yaml`: K_p 0.1, K_i 0.01, K_d 0.01, derivative delay 10,
/// EMA α 0.95 on the proportional and derivative terms). With `e = Jc − limit`:
/// `I ← max(0, I + K_i·e)`, `P ← α_p·P + (1 − α_p)·e`, `D ← α_d·D + (1 − α_d)·Jc`,
/// `λ = max(0, K_p·P + I + K_d·max(0, D − D_{k−delay}))`. The advantage stays SafePO's
/// `(A − λ·A_c) / (1 + λ)` (OmniSafe's `sum_norm`, which leaves λ unclamped).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PidGains {
    /// K_p, on the smoothed cost error.
    pub kp: f64,
    /// K_i, on the accumulated cost error (the integral is floored at 0: anti-windup).
    pub ki: f64,
    /// K_d, on the rise of the smoothed cost over `d_delay` updates (falls are ignored).
    pub kd: f64,
    /// Updates between the two smoothed costs the derivative compares (≥ 1).
    pub d_delay: usize,
    /// EMA α of the proportional term's error, in [0, 1).
    pub p_ema_alpha: f64,
    /// EMA α of the derivative term's cost, in [0, 1).
    pub d_ema_alpha: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp: 0.1,
            ki: 0.01,
            kd: 0.01,
            d_delay: 10,
            p_ema_alpha: 0.95,
            d_ema_alpha: 0.95,
        }
    }
}

impl PidGains {
    fn validate(&self) -> Result<()> {
        let gains = [self.kp, self.ki, self.kd];
        let alphas = [self.p_ema_alpha, self.d_ema_alpha];
        if !gains.iter().all(|g| g.is_finite() && *g >= 0.0)
            || !alphas.iter().all(|a| (0.0..1.0).contains(a))
            || self.d_delay == 0
        {
            return Err(Error::Config(
                "MappoConfig.lagrangian.pid: kp, ki, kd finite and >= 0, alphas in [0, 1), \
                 d_delay >= 1"
                    .into(),
            ));
        }
        Ok(())
    }
}

impl Default for LagrangianConfig {
    fn default() -> Self {
        Self {
            cost_limit: 25.0,
            lambda_init: 0.001,
            lambda_lr: 0.035,
            cost_critic_lr: 5e-3,
            pid: None,
        }
    }
}

/// The whole trainer configuration; `serde` fills omitted fields with these defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappoConfig {
    /// Parallel environments (SafePO MaMuJoCo: 10).
    pub n_envs: usize,
    /// Steps per environment per iteration (SafePO: 1000 = one whole episode). Environments are
    /// reset at the start of every iteration (seeded from the run seed and the iteration), so an
    /// iteration is self-contained and a checkpoint needs no simulator state. With fewer steps than
    /// the episode limit, episodes are cut at the iteration end (bootstrapped like a time limit).
    pub rollout_steps: usize,
    /// Discount. The paper's table says 0.96; SafePO's MaMuJoCo override (what runs) uses 0.99.
    pub gamma: f64,
    /// GAE λ (paper and SafePO: 0.95).
    pub gae_lambda: f64,
    /// PPO ratio clip and value clip (paper and SafePO: 0.2).
    pub clip: f64,
    /// Clip the value update around the rollout's values (MAPPO's `use_clipped_value_loss`).
    pub clip_value_loss: bool,
    /// Passes over each rollout (paper and SafePO: 5).
    pub epochs: usize,
    /// Mini-batches per epoch. Paper and SafePO: 1 (the whole rollout); default 4, which with
    /// `actor_lr` 3e-4 reached twice the return at 5e5 HalfCheetah steps (the book's Learning chapter, "Tuning").
    pub minibatches: usize,
    /// Actor Adam learning rate. Paper and SafePO: 9e-5; default 3e-4 (see `minibatches`).
    pub actor_lr: f64,
    /// Critic Adam learning rate (paper and SafePO: 5e-3).
    pub critic_lr: f64,
    /// Adam ε (paper: 1e-5).
    pub adam_eps: f64,
    /// Global-norm gradient clip per network (paper: 10).
    pub max_grad_norm: f64,
    /// Huber δ of the value loss (paper: 10).
    pub huber_delta: f64,
    /// Entropy bonus. The paper's table says 0; SafePO's MaMuJoCo override uses 0.01.
    pub entropy_coef: f64,
    /// Action noise parameterisation.
    pub std: StdParam,
    /// Orthogonal-init gain of the actor's output layer (SafePO: 0.01).
    pub actor_gain: f64,
    /// Running mean/std normalisation of actor and critic inputs (on top of SafePO's per-vector
    /// z-scoring, which leaves each feature at its own scale).
    pub normalize_inputs: bool,
    /// Train the critic on normalised returns (MAPPO's ValueNorm, what SafePO calls PopArt).
    pub value_norm: bool,
    /// Save a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: usize,
    /// Also keep the policy (and a shielded run's online predictor) every this many iterations
    /// in `snapshots/<env steps>/`, for learning curves evaluated after training; 0 keeps none.
    /// Omitted from the JSON at 0, so earlier runs record (and sweeps hash) the same
    /// configuration.
    #[serde(skip_serializing_if = "is_zero")]
    pub snapshot_every: usize,
    /// Transitions kept for the dynamics predictor (the paper's buffer D; 0 keeps none).
    pub transitions_cap: usize,
    /// `Some` makes the run MAPPO-Lagrangian.
    pub lagrangian: Option<LagrangianConfig>,
    /// `Some`: rollouts execute the actions of a safety filter (`train --shield`), which plans
    /// on a predictor learnt online from this run's buffer D. Omitted from the JSON when
    /// absent, so plain runs record (and sweeps hash) the same configuration as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield: Option<ShieldConfig>,
}

/// Training through a safety filter (the filter is part of the environment: the policy gradient
/// uses the log-probability of the *proposed* action; the reward is computed on what was
/// executed, less a penalty on the correction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShieldConfig {
    /// `β` in the learner's reward `r − β‖clip(a_proposed) − a_applied‖²`: teaches the policy to
    /// propose what the filter accepts, so that the gait adapts to the limit instead of being
    /// corrected at every step. 0 hides the filter from the learner entirely.
    pub correction_penalty: f64,
    /// Refit the predictor on buffer D after iteration 1 and then every `refit_every`
    /// iterations (the paper's Algorithm 1 retrains the model on D as it grows).
    pub refit_every: usize,
    /// Settings of each refit (from scratch on the buffer, seeded by the run seed and the
    /// iteration). Fewer epochs than an offline fit: refits are frequent and the data change.
    pub predictor: super::predictor_train::PredictorConfig,
    /// Epochs of each refit after the first, warm-started from the last predictor (its
    /// function re-expressed in the new buffer's scaling, then `warm_refit_epochs` of Adam on
    /// the buffer's training split at `predictor`'s learning-rate schedule; with the defaults
    /// the buffer has turned over since the last refit, so its validation rows are new to the
    /// warm-started network). `None`: every refit from
    /// scratch with `predictor.epochs`, the default: on HalfCheetah warm refits of a few epochs
    /// took a fifth of the time but left a larger validation velocity error than refits from
    /// scratch reach (the fit is bound by the samples it sees, and a smaller step size did
    /// worse), so they are an opt-in trade of the filter's accuracy for speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_refit_epochs: Option<usize>,
    /// Which action the policy gradient credits on a step the filter corrected. Omitted from
    /// the JSON at its default, so earlier runs record (and sweeps hash) the same configuration.
    #[serde(skip_serializing_if = "CreditedAction::is_proposed")]
    pub credited_action: CreditedAction,
}

/// The action a shielded run stores (with its log-probability under the sampling policy) for
/// the PPO ratio on a step where the filter changed the proposal.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum CreditedAction {
    /// The sampled (proposed) action: the filter is part of the environment, and the gradient
    /// is the unbiased one of the filtered MDP (Markgraf et al. 2025's environment view).
    #[default]
    Proposed,
    /// The executed action, where the filter changed it: the ratio `π(a_applied|o) /
    /// π_old(a_applied|o)` pulls the policy toward what the filter accepts (projection-aware,
    /// biased: `a_applied` was not drawn from `π_old`); uncorrected steps keep the proposal.
    Applied,
}

impl CreditedAction {
    fn is_proposed(&self) -> bool {
        *self == CreditedAction::Proposed
    }
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            correction_penalty: 1.0,
            refit_every: 10,
            predictor: super::predictor_train::PredictorConfig {
                epochs: 15,
                patience: 4,
                ..Default::default()
            },
            warm_refit_epochs: None,
            credited_action: CreditedAction::Proposed,
        }
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Default for MappoConfig {
    fn default() -> Self {
        Self {
            n_envs: 10,
            rollout_steps: 1000,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            clip_value_loss: true,
            epochs: 5,
            minibatches: 4,
            actor_lr: 3e-4,
            critic_lr: 5e-3,
            adam_eps: 1e-5,
            max_grad_norm: 10.0,
            huber_delta: 10.0,
            entropy_coef: 0.01,
            std: StdParam::default(),
            actor_gain: 0.01,
            normalize_inputs: true,
            value_norm: true,
            checkpoint_every: 10,
            snapshot_every: 0,
            transitions_cap: 100_000,
            lagrangian: None,
            shield: None,
        }
    }
}

impl MappoConfig {
    /// Env steps (joint control steps summed over environments) per iteration.
    pub fn steps_per_iteration(&self) -> usize {
        self.n_envs.saturating_mul(self.rollout_steps)
    }

    /// Rejects settings the trainer cannot run, with the field named.
    pub fn validate(&self) -> Result<()> {
        let bad =
            |field: &str, why: &str| Err(Error::Config(format!("MappoConfig.{field}: {why}")));
        let positive = [
            ("gamma", self.gamma),
            ("clip", self.clip),
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("adam_eps", self.adam_eps),
            ("max_grad_norm", self.max_grad_norm),
            ("huber_delta", self.huber_delta),
            ("actor_gain", self.actor_gain),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, &format!("must be finite and > 0, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad("gamma/gae_lambda", "must lie in [0, 1]");
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            return bad("entropy_coef", "must be finite and >= 0");
        }
        for (name, v) in [
            ("n_envs", self.n_envs),
            ("rollout_steps", self.rollout_steps),
            ("epochs", self.epochs),
            ("minibatches", self.minibatches),
            ("checkpoint_every", self.checkpoint_every),
        ] {
            if v == 0 {
                return bad(name, "must be >= 1");
            }
        }
        if self.n_envs.checked_mul(self.rollout_steps).is_none() {
            return bad("n_envs × rollout_steps", "overflows");
        }
        if self.minibatches > self.steps_per_iteration() {
            return bad(
                "minibatches",
                "more mini-batches than samples per iteration",
            );
        }
        match self.std {
            StdParam::Sigmoid { x_coef, y_coef }
                if !(x_coef.is_finite() && y_coef.is_finite() && x_coef > 0.0 && y_coef > 0.0) =>
            {
                return bad("std", "sigmoid coefficients must be > 0");
            }
            StdParam::Exp { init_log_std } if !init_log_std.is_finite() => {
                return bad("std", "init_log_std must be finite");
            }
            _ => {}
        }
        if let Some(l) = &self.lagrangian {
            if !(l.cost_limit.is_finite() && l.cost_limit >= 0.0) {
                return bad("lagrangian.cost_limit", "must be finite and >= 0");
            }
            let finite = [l.lambda_init, l.lambda_lr, l.cost_critic_lr]
                .iter()
                .all(|v| v.is_finite());
            if !(finite && l.lambda_init >= 0.0 && l.lambda_lr > 0.0 && l.cost_critic_lr > 0.0) {
                return bad(
                    "lagrangian",
                    "lambda_init >= 0, lambda_lr and cost_critic_lr > 0",
                );
            }
            if let Some(pid) = &l.pid {
                pid.validate()?;
            }
        }
        if let Some(sh) = &self.shield {
            if !(sh.correction_penalty.is_finite() && sh.correction_penalty >= 0.0) {
                return bad("shield.correction_penalty", "must be finite and >= 0");
            }
            if sh.warm_refit_epochs == Some(0) {
                return bad(
                    "shield.warm_refit_epochs",
                    "must be >= 1 (or null: from scratch)",
                );
            }
            if sh.refit_every == 0 {
                return bad("shield.refit_every", "must be >= 1");
            }
            if self.transitions_cap == 0 {
                return bad(
                    "transitions_cap",
                    "must be >= 1 with a shield: its predictor learns from buffer D",
                );
            }
            sh.predictor.validate()?;
        }
        Ok(())
    }
}
