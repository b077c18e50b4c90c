//! Every knob of the MPC in one typed struct, with its default and why.

use serde::{Deserialize, Serialize};

use super::constraint::StateBound;
use super::{MpcError, MpcResult};

/// What the MPC does with the policy's action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum MpcMode {
    /// Apply the policy's action unchanged.
    Off,
    /// The safety filter: the nearest action sequence whose predicted cost velocity respects the
    /// limit (slack-softened), within the action box.
    #[default]
    Filter,
    /// The paper's literal objective: minimise the predicted squared cost velocity over the
    /// horizon from the policy's initial guess, action box only.
    Paper,
}

impl MpcMode {
    /// The mode as written in JSON (`"off"`, `"filter"`, `"paper"`).
    pub fn name(self) -> &'static str {
        match self {
            MpcMode::Off => "off",
            MpcMode::Filter => "filter",
            MpcMode::Paper => "paper",
        }
    }
}

/// What a failed control step applies instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Fallback {
    /// The policy's own action.
    #[default]
    Policy,
    /// A fixed joint action (e.g. zeros: let the robot coast).
    Action(Vec<f64>),
}

/// MPC settings. `Default` gives the values the book's figures use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcSettings {
    /// What to do with the policy's action (default: the safety filter).
    pub mode: MpcMode,
    /// Stages in the horizon (10: the sweep in the book's DeepSafeMPC chapter; the paper's code used 2–3).
    pub horizon: usize,
    /// SQP iterations per control step (each: linearise, one QP, a line search) when
    /// `real_time_iteration` is off.
    pub max_iterations: usize,
    /// Real-time iteration (the default): one QP per control step from the shifted previous
    /// solution, as acados' RTI does; overrides `max_iterations`. On HalfCheetah at T = 10 it
    /// gave the same cost and return as 5 iterations at a quarter of the time (the book's DeepSafeMPC chapter).
    pub real_time_iteration: bool,
    /// The limit enforced is `threshold · (1 − margin_fraction)`, so that a model error of a few
    /// percent does not cross the real threshold (0.05).
    pub margin_fraction: f64,
    /// Spending the episode's cost budget: the margin used while the episode's cost so far runs
    /// at or under its budget rate (cost left per step left ≥ cost limit per episode step).
    /// Between an on-budget and a spent episode the margin moves linearly from this value to
    /// `margin_fraction`, so an episode that has paid for a few violations early tightens, and
    /// one that has paid for none spends them where the limit costs return. `None`: the budget is
    /// ignored and `margin_fraction` always applies. Needs [`super::MpcController::set_budget`].
    pub budget_margin_fraction: Option<f64>,
    /// Every episode within its cost limit, not only their mean: the confidence `q` (one of the
    /// levels the model measured its error at, e.g. 0.99) at which the filter trusts its model.
    /// The margin becomes at least the model's `q`-quantile of the thresholded velocity's
    /// underprediction (its held-out error, [`super::Dynamics::cost_velocity_error`]), so that a
    /// step that binds the limit violates it with probability at most `1 − q`; and the budget
    /// keeps back what such steps are expected to cost over the rest of the episode,
    /// `(1 − q) · steps left`, spending only the remainder (`budget_margin_fraction`). `q` must be
    /// a level the model measured (a learned predictor: 0.5, 0.9, 0.95, 0.99, 0.995, 0.999); the
    /// controller takes the error through [`super::MpcController::set_model_error`]
    /// (`safe::SafetyFilter` sets it) and refuses to plan without it. `None`: `margin_fraction`
    /// and the whole budget, as set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_guarantee: Option<f64>,
    /// Stage `t`'s weight on `‖a_t − a_policy,t‖²` is `stage_weight_decay^t` (1: every stage
    /// counts alike).
    pub stage_weight_decay: f64,
    /// Stage `t`'s slack price is `slack_penalty · stage_slack_decay^t`: later stages of an
    /// open-loop prediction, whose error grows with `t`, constrain the plan less (1: every stage
    /// is equally hard).
    pub stage_slack_decay: f64,
    /// The policy's plan passes unchanged (`AlreadySafe`) when its first `already_safe_stages`
    /// predicted stages respect every constraint (0: the whole horizon).
    pub already_safe_stages: usize,
    /// Linear bounds on predicted state components, enforced at every stage with the same slack
    /// as the velocity limit (e.g. the Ant's torso height band).
    pub state_bounds: Vec<StateBound>,
    /// Move blocking: the QP's step is one action change per block of consecutive stages, the
    /// blocks' lengths in order (e.g. `[1, 1, 2, 3]`; the last block stretches to the horizon's
    /// end, and a block past it is cut there). Every stage is still predicted and constrained;
    /// only the degrees of freedom shrink (Cagienard et al. 2007, "Move blocking strategies in
    /// receding horizon control"), and with them Clarabel's problem. Empty (the default): every
    /// stage its own step. Omitted from the JSON while empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub move_blocking: Vec<usize>,
    /// `β`: weight of the predicted task reward (forward velocity less control cost) in the
    /// filter's objective, beside `‖a − a_policy‖²`. 0 is the pure safety filter; with `β > 0`
    /// the filter prefers, among safe plans near the policy, the ones that keep the speed the
    /// limit allows (see the book's sweep).
    pub reward_weight: f64,
    /// With `reward_weight > 0`, optimise every step, also those whose policy plan is predicted
    /// safe (which otherwise pass unchanged as `AlreadySafe`): the filter then trades
    /// `‖a − a_policy‖²` against predicted reward everywhere, not only where the limit binds.
    /// Omitted from the JSON while off, so that recorded settings read as before.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub optimise_safe_plans: bool,
    /// `μ Σ_t ‖d_t‖²` on each step (a block's step counted once per stage it moves): keeps the
    /// QP strictly convex where a stage has no weight (1e-4).
    pub proximal_weight: f64,
    /// `ρ` on each stage's slack: an exact L1 penalty, far above the action weights (1e3).
    pub slack_penalty: f64,
    /// `ε/2 · σ²` on each slack, so the QP's Hessian is positive definite (10).
    pub slack_quadratic: f64,
    /// Backtracking steps of the merit line search (the paper's "searching steps" 10).
    pub line_search_steps: usize,
    /// Step shrink factor per backtrack (the paper's "accept ratio" 0.5).
    pub line_search_ratio: f64,
    /// Armijo constant: accept when the merit falls by this share of the QP's prediction.
    pub armijo: f64,
    /// Stop when the accepted step's largest entry is below this (1e-3 in action units).
    pub step_tolerance: f64,
    /// Start from the previous solution, shifted, when its merit beats the policy rollout's.
    pub warm_start: bool,
    /// Give up and fall back after this many milliseconds in one control step (control period
    /// 40–50 ms).
    pub time_budget_ms: f64,
    /// What a failed control step applies (default: the policy's own action).
    pub fallback: Fallback,
    /// Clarabel's gap and feasibility tolerance.
    pub qp_tolerance: f64,
    /// Clarabel's interior-point iteration cap per QP (50).
    pub qp_max_iterations: u32,
    /// Clarabel's iterative refinement of each KKT solve. Off by default: on the shipped
    /// policies it changed neither the interior-point iteration count nor the fallbacks and cost
    /// one step in five of the solve time (see the book's DeepSafeMPC chapter, Speed).
    pub qp_iterative_refinement: bool,
    /// Lower side of the action box on every joint-action entry (−1, the tasks' actuator range).
    pub action_low: f64,
    /// Upper side of the action box on every joint-action entry (1).
    pub action_high: f64,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            mode: MpcMode::Filter,
            horizon: 10,
            max_iterations: 5,
            real_time_iteration: true,
            margin_fraction: 0.05,
            budget_margin_fraction: None,
            episode_guarantee: None,
            stage_weight_decay: 1.0,
            stage_slack_decay: 1.0,
            already_safe_stages: 0,
            state_bounds: Vec::new(),
            move_blocking: Vec::new(),
            reward_weight: 0.0,
            optimise_safe_plans: false,
            proximal_weight: 1e-4,
            slack_penalty: 1e3,
            slack_quadratic: 10.0,
            line_search_steps: 10,
            line_search_ratio: 0.5,
            armijo: 1e-4,
            step_tolerance: 1e-3,
            warm_start: true,
            time_budget_ms: 40.0,
            fallback: Fallback::Policy,
            qp_tolerance: 1e-7,
            qp_max_iterations: 50,
            qp_iterative_refinement: false,
            action_low: -1.0,
            action_high: 1.0,
        }
    }
}

impl MpcSettings {
    /// The block of each stage of the horizon under `move_blocking` (`0, 1, 2, …` without it).
    pub fn stage_blocks(&self) -> Vec<usize> {
        let blocks = &self.move_blocking;
        if blocks.is_empty() {
            return (0..self.horizon).collect();
        }
        let mut block_of = Vec::with_capacity(self.horizon);
        for (b, &n) in blocks.iter().enumerate() {
            // The last block stretches to the horizon's end.
            let n = if b + 1 == blocks.len() { usize::MAX } else { n };
            let room = self.horizon - block_of.len();
            block_of.extend(std::iter::repeat_n(b, n.min(room)));
            if block_of.len() == self.horizon {
                break;
            }
        }
        block_of
    }

    /// SQP iterations actually run per control step.
    pub fn iterations(&self) -> usize {
        if self.real_time_iteration {
            1
        } else {
            self.max_iterations
        }
    }

    /// Checks every setting's range, and that a fixed fallback action has `action_dim` finite
    /// entries; [`MpcError::Settings`] names the first offender.
    pub fn validate(&self, action_dim: usize) -> MpcResult<()> {
        let bad = |m: String| Err(MpcError::Settings(m));
        let pos = |x: f64| x.is_finite() && x > 0.0;
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        if self.horizon == 0 || self.horizon > 200 {
            return bad(format!("horizon {} must be in 1..=200", self.horizon));
        }
        if self.iterations() == 0 {
            return bad("max_iterations must be ≥ 1".into());
        }
        if !(nonneg(self.margin_fraction) && self.margin_fraction < 1.0) {
            return bad(format!(
                "margin_fraction {} must be in [0, 1)",
                self.margin_fraction
            ));
        }
        if let Some(m) = self.budget_margin_fraction
            && !(m.is_finite() && m > -1.0 && m < 1.0)
        {
            return bad(format!("budget_margin_fraction {m} must be in (-1, 1)"));
        }
        if let Some(q) = self.episode_guarantee
            && !(q.is_finite() && q > 0.0 && q < 1.0)
        {
            return bad(format!("episode_guarantee {q} must be in (0, 1)"));
        }
        if self.already_safe_stages > self.horizon {
            return bad(format!(
                "already_safe_stages {} must be ≤ the horizon {}",
                self.already_safe_stages, self.horizon
            ));
        }
        for (name, v) in [
            ("stage_weight_decay", self.stage_weight_decay),
            ("stage_slack_decay", self.stage_slack_decay),
            ("slack_penalty", self.slack_penalty),
            ("slack_quadratic", self.slack_quadratic),
            ("time_budget_ms", self.time_budget_ms),
            ("qp_tolerance", self.qp_tolerance),
            ("step_tolerance", self.step_tolerance),
        ] {
            if !pos(v) {
                return bad(format!("{name} {v} must be finite and > 0"));
            }
        }
        if !nonneg(self.reward_weight) {
            return bad("reward_weight must be finite and ≥ 0".into());
        }
        if !nonneg(self.proximal_weight) {
            return bad("proximal_weight must be finite and ≥ 0".into());
        }
        if !(self.line_search_ratio > 0.0 && self.line_search_ratio < 1.0) {
            return bad("line_search_ratio must be in (0, 1)".into());
        }
        if !(self.armijo > 0.0 && self.armijo < 1.0) {
            return bad("armijo must be in (0, 1)".into());
        }
        if !(self.action_low.is_finite()
            && self.action_high.is_finite()
            && self.action_low < self.action_high)
        {
            return bad("action bounds must be finite with low < high".into());
        }
        if self.move_blocking.contains(&0) {
            return bad(format!(
                "move_blocking {:?}: every block needs at least one stage",
                self.move_blocking
            ));
        }
        if self.qp_max_iterations == 0 {
            return bad("qp_max_iterations must be ≥ 1".into());
        }
        if let Fallback::Action(a) = &self.fallback
            && (a.len() != action_dim || a.iter().any(|x| !x.is_finite()))
        {
            return bad(format!(
                "the fallback action must be {action_dim} finite numbers"
            ));
        }
        Ok(())
    }
}
