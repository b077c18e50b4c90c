//! The SQP-MPC: policy rollout as reference and initial guess, linearise → condensed QP →
//! merit line search, warm start from the shifted previous plan, and fallbacks that never panic.

use std::time::Instant;

use serde::Serialize;

use super::constraint::{StateBound, VelocityLimit};
use super::dynamics::{Dynamics, Prediction, check_prediction};
use super::linalg::Matrix;
pub use super::outcome::{MpcOutcome, MpcStats, MpcStatus, quantile};
use super::qp::{CondensedQp, QpSolverSettings, QpWorkspace, step_len};
use super::sensitivity::PlanSensitivity;
use super::settings::{Fallback, MpcMode, MpcSettings};
use super::{MpcError, MpcResult, check_vector};

/// The policy the MPC filters, as a function of the global state (joint action).
pub trait ReferencePolicy {
    /// The joint action the policy takes in `state` (a real or a predicted one).
    fn action(&mut self, state: &[f64]) -> MpcResult<Vec<f64>>;
    /// [`ReferencePolicy::action`] into `out`, whose buffer a policy may reuse (the default
    /// assigns `action`'s answer).
    fn action_into(&mut self, state: &[f64], out: &mut Vec<f64>) -> MpcResult<()> {
        *out = self.action(state)?;
        Ok(())
    }
}

impl<F: FnMut(&[f64]) -> MpcResult<Vec<f64>>> ReferencePolicy for F {
    fn action(&mut self, state: &[f64]) -> MpcResult<Vec<f64>> {
        self(state)
    }
}

/// The cheapest reference: the first stage's action held over the whole horizon (zero-order
/// hold), for callers that have no policy of the predicted states to continue the plan with
/// (the training loop filters the sampled action this way; see `train --shield`).
#[derive(Debug, Clone)]
pub struct HoldAction {
    action: Vec<f64>,
}

impl HoldAction {
    /// Holds `action` at every stage, whatever the state.
    pub fn new(action: &[f64]) -> Self {
        Self {
            action: action.to_vec(),
        }
    }
}

impl ReferencePolicy for HoldAction {
    fn action(&mut self, _state: &[f64]) -> MpcResult<Vec<f64>> {
        Ok(self.action.clone())
    }
    fn action_into(&mut self, _state: &[f64], out: &mut Vec<f64>) -> MpcResult<()> {
        out.clear();
        out.extend_from_slice(&self.action);
        Ok(())
    }
}

/// What is left of the episode's cost budget, given to the controller before a step (see
/// `MpcSettings::budget_margin_fraction`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeBudget {
    /// Cost limit per episode less the cost paid so far (may be negative).
    pub cost_left: f64,
    /// Control steps left in the episode, this one included.
    pub steps_left: usize,
    /// The episode's cost limit (25) and its length in steps (1000): their ratio is the rate
    /// an on-budget episode pays.
    pub cost_limit: f64,
    /// The episode's length in control steps.
    pub episode_steps: usize,
}

impl EpisodeBudget {
    /// `clamp((cost_left / steps_left) / (cost_limit / episode_steps), 0, 1)`: 1 on or under the
    /// budget rate, 0 once spent.
    pub fn slack(&self) -> f64 {
        if self.cost_limit <= 0.0 || self.episode_steps == 0 {
            return 0.0;
        }
        let rate = self.cost_left / self.steps_left.max(1) as f64;
        (rate / (self.cost_limit / self.episode_steps as f64)).clamp(0.0, 1.0)
    }
}

/// A rollout of an action sequence through the model, stage after stage in flat buffers (so
/// that a rollout allocates a fixed number of times, whatever its length).
#[derive(Debug, Clone, Default)]
struct Rollout {
    /// `T × V`: the signed velocity components per stage.
    velocity: Vec<f64>,
    /// `T × S`: the predicted state after each stage (what the state bounds read).
    states: Vec<f64>,
    s_dim: usize,
    v_dim: usize,
    /// The model's answer for the stage being added.
    scratch: Prediction,
}

impl Rollout {
    fn new(t: usize, s_dim: usize, v_dim: usize) -> Self {
        Self {
            velocity: Vec::with_capacity(t * v_dim),
            states: Vec::with_capacity(t * s_dim),
            s_dim,
            v_dim,
            scratch: Prediction {
                next_state: Vec::with_capacity(s_dim),
                velocity: Vec::with_capacity(v_dim),
            },
        }
    }
    fn clear(&mut self, s_dim: usize, v_dim: usize) {
        self.velocity.clear();
        self.states.clear();
        (self.s_dim, self.v_dim) = (s_dim, v_dim);
    }
    fn stages(&self) -> usize {
        self.states.len() / self.s_dim.max(1)
    }
    fn velocity(&self, t: usize) -> &[f64] {
        &self.velocity[t * self.v_dim..(t + 1) * self.v_dim]
    }
    fn state(&self, t: usize) -> &[f64] {
        &self.states[t * self.s_dim..(t + 1) * self.s_dim]
    }
    /// The state the next stage starts from: the last predicted one, or `start`.
    fn head<'a>(&'a self, start: &'a [f64]) -> &'a [f64] {
        match self.stages() {
            0 => start,
            t => self.state(t - 1),
        }
    }
    fn push(&mut self, p: &Prediction) {
        self.velocity.extend_from_slice(&p.velocity);
        self.states.extend_from_slice(&p.next_state);
    }
    /// One more stage under `action`, from [`Rollout::head`].
    fn advance(
        &mut self,
        dynamics: &mut dyn Dynamics,
        start: &[f64],
        action: &[f64],
    ) -> Result<(), Abort> {
        // Out of `self` while `head` borrows it (an empty `Prediction` allocates nothing).
        let mut p = std::mem::take(&mut self.scratch);
        let answered = dynamics
            .predict_into(self.head(start), action, &mut p)
            .map_err(Abort::from)
            .and_then(|()| Ok(check_prediction(&p, self.s_dim, self.v_dim)?));
        if answered.is_ok() {
            self.push(&p);
        }
        self.scratch = p;
        answered
    }
}

/// The buffers one QP's linearisation and condensing work in, kept from QP to QP: after the
/// first QP of a shape nothing in them is allocated again (none per stage).
#[derive(Debug, Clone, Default)]
struct SqpWorkspace {
    /// The output rows the QP reads per stage: the velocity components, then the bounded
    /// states.
    rows: Vec<usize>,
    /// Their sensitivities to the plan, from [`Dynamics::plan_sensitivity`].
    sensitivity: PlanSensitivity,
    /// The condensed linearisation the QP reads.
    lin: Linearized,
}

/// Why a rollout or an iteration could not go on.
enum Abort {
    NonFinite,
    Error(MpcError),
}

impl From<MpcError> for Abort {
    fn from(e: MpcError) -> Self {
        match e {
            MpcError::NonFinite(_) => Abort::NonFinite,
            other => Abort::Error(other),
        }
    }
}

/// The MPC for one task: settings, the enforced limit, and the warm-start memory.
///
/// A filter on a point mass whose proposed acceleration would push it past 1 m/s:
///
/// ```
/// use deepsafempc::mpc::{
///     DoubleIntegrator, Dynamics, HoldAction, LimitKind, MpcController, MpcSettings,
///     VelocityLimit,
/// };
///
/// let mut model = DoubleIntegrator { axes: 1, dt: 0.1, gain: 1.0 };
/// let settings = MpcSettings { horizon: 5, margin_fraction: 0.0, ..MpcSettings::default() };
/// let mut mpc = MpcController::new(settings, VelocityLimit::new(LimitKind::Abs, 1.0), 2, 1)?;
/// let mut state = vec![0.0, 0.95]; // position, velocity
/// for _ in 0..10 {
///     // Full throttle proposed; the filter applies what keeps |v| ≤ 1 over the horizon.
///     let out = mpc.filter(&mut model, &mut HoldAction::new(&[1.0]), &state, &[1.0])?;
///     state = model.predict(&state, &out.action)?.next_state;
///     assert!(state[1] <= 1.0 + 1e-6, "speed {}", state[1]);
/// }
/// # Ok::<(), deepsafempc::mpc::MpcError>(())
/// ```
#[derive(Debug, Clone)]
pub struct MpcController {
    settings: MpcSettings,
    /// The task's threshold (no margin).
    threshold: VelocityLimit,
    /// The limit enforced at this step: threshold less the margin (which the budget may move).
    limit: VelocityLimit,
    state_dim: usize,
    action_dim: usize,
    weights: Vec<f64>,
    /// Each stage's block of the QP's step (`MpcSettings::stage_blocks`).
    block_of: Vec<usize>,
    /// Per-stage slack price `ρ_t` and quadratic `ε_t`.
    slack_price: Vec<f64>,
    slack_quadratic: Vec<f64>,
    ctrl_cost_weight: f64,
    budget: Option<EpisodeBudget>,
    /// The model's error quantile at `episode_guarantee` (see [`Self::set_model_error`]).
    model_error: Option<f64>,
    previous: Option<Vec<f64>>,
    /// The Clarabel solver reused from one QP to the next (see [`QpWorkspace`]).
    qp_workspace: QpWorkspace,
    /// The linearisation's buffers, reused from one QP to the next.
    sqp_workspace: SqpWorkspace,
    /// Statistics of every control step since construction ([`MpcController::reset`] keeps
    /// them).
    pub stats: MpcStats,
}

/// The stage-`t` figures a plan is judged by: each stage's worst constraint excess.
struct StageViolations(Vec<f64>);

impl MpcController {
    /// `threshold` is the task's limit; the controller enforces it less the settings' margin.
    pub fn new(
        settings: MpcSettings,
        threshold: VelocityLimit,
        state_dim: usize,
        action_dim: usize,
    ) -> MpcResult<Self> {
        settings.validate(action_dim)?;
        if state_dim == 0 || action_dim == 0 {
            return Err(MpcError::Settings(
                "state and action dimensions must be ≥ 1".into(),
            ));
        }
        if !threshold.limit.is_finite() {
            return Err(MpcError::NonFinite("velocity threshold"));
        }
        for b in &settings.state_bounds {
            b.check(state_dim).map_err(MpcError::Settings)?;
        }
        let powers =
            |r: f64| -> Vec<f64> { (0..settings.horizon).map(|t| r.powi(t as i32)).collect() };
        let weights = powers(settings.stage_weight_decay);
        let decay = powers(settings.stage_slack_decay);
        let slack_price = decay.iter().map(|d| settings.slack_penalty * d).collect();
        let slack_quadratic = decay.iter().map(|d| settings.slack_quadratic * d).collect();
        let block_of = settings.stage_blocks();
        let mut c = Self {
            limit: threshold,
            threshold,
            block_of,
            settings,
            state_dim,
            action_dim,
            weights,
            slack_price,
            slack_quadratic,
            ctrl_cost_weight: 0.0,
            budget: None,
            model_error: None,
            previous: None,
            qp_workspace: QpWorkspace::default(),
            sqp_workspace: SqpWorkspace::default(),
            stats: MpcStats::default(),
        };
        c.limit = c.limit_for(None);
        Ok(c)
    }

    /// The control-cost weight `c` of the task reward the economic term predicts (0 unless set).
    pub fn with_ctrl_cost_weight(mut self, c: f64) -> Self {
        self.ctrl_cost_weight = c;
        self
    }

    /// The validated settings the controller was built with.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }
    /// The joint action's length.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    /// The model state's length.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }
    /// The task's threshold, without margin.
    pub fn threshold(&self) -> VelocityLimit {
        self.threshold
    }
    /// The limit the QP enforces at the next step (threshold less margin).
    pub fn enforced_limit(&self) -> VelocityLimit {
        self.limit
    }
    /// The margin in force for a budget state: `margin_fraction`, or with
    /// `budget_margin_fraction` set the interpolation by [`EpisodeBudget::slack`].
    pub fn margin_for(&self, budget: Option<&EpisodeBudget>) -> f64 {
        let s = &self.settings;
        let strict = self.strict_margin();
        match (s.budget_margin_fraction, budget) {
            (Some(spend), Some(b)) => {
                let w = self.spendable(b).slack();
                strict + w * (spend - strict)
            }
            _ => strict,
        }
    }

    /// The margin of a spent budget: `margin_fraction`, or with `episode_guarantee` at least
    /// the model's error quantile as a fraction of the threshold.
    fn strict_margin(&self) -> f64 {
        let m = self.settings.margin_fraction;
        match (self.settings.episode_guarantee, self.model_error) {
            (Some(_), Some(e)) if self.threshold.limit != 0.0 => {
                m.max(e / self.threshold.limit.abs()).min(0.99)
            }
            _ => m,
        }
    }

    /// The budget less what `episode_guarantee` keeps back for the rest of the episode's
    /// strict steps, `(1 − q) · steps_left` (each violates with probability at most `1 − q`).
    fn spendable(&self, b: &EpisodeBudget) -> EpisodeBudget {
        let reserve = self
            .settings
            .episode_guarantee
            .map_or(0.0, |q| (1.0 - q) * b.steps_left as f64);
        EpisodeBudget {
            cost_left: b.cost_left - reserve,
            ..*b
        }
    }

    /// The model's `episode_guarantee`-quantile of the thresholded velocity's underprediction
    /// (m/s, [`super::Dynamics::cost_velocity_error`]): the margin a spent budget keeps.
    pub fn set_model_error(&mut self, error: Option<f64>) {
        self.model_error = error.filter(|e| e.is_finite()).map(|e| e.max(0.0));
        self.limit = self.limit_for(self.budget.as_ref());
    }
    fn limit_for(&self, budget: Option<&EpisodeBudget>) -> VelocityLimit {
        let m = self.margin_for(budget);
        VelocityLimit::new(
            self.threshold.kind,
            self.threshold.limit - self.threshold.limit.abs() * m,
        )
    }
    /// What is left of the episode's cost budget before the next step (`None`: ignore it).
    pub fn set_budget(&mut self, budget: Option<EpisodeBudget>) {
        self.budget = budget;
        self.limit = self.limit_for(budget.as_ref());
    }
    /// Forgets the warm start (call at each episode start).
    /// Also drops the reused QP solver, so that an episode's actions depend on that episode
    /// alone (see [`super::qp::QpWorkspace`]).
    pub fn reset(&mut self) {
        self.previous = None;
        self.qp_workspace.clear();
    }

    fn over_budget(&self, start: Instant) -> bool {
        start.elapsed().as_secs_f64() * 1e3 > self.settings.time_budget_ms
    }

    fn clip(&self, a: &[f64]) -> Vec<f64> {
        let mut a = a.to_vec();
        self.clip_in_place(&mut a);
        a
    }

    fn clip_in_place(&self, a: &mut [f64]) {
        let (lo, hi) = (self.settings.action_low, self.settings.action_high);
        a.iter_mut().for_each(|x| *x = x.clamp(lo, hi));
    }

    fn check_dynamics(&self, dynamics: &dyn Dynamics) -> MpcResult<()> {
        if let (Some(q), None) = (self.settings.episode_guarantee, self.model_error) {
            return Err(MpcError::Settings(format!(
                "episode_guarantee {q}: the controller has no model error; call set_model_error \
                 with the model's {q}-quantile (Dynamics::cost_velocity_error) first"
            )));
        }
        if dynamics.state_dim() != self.state_dim
            || dynamics.action_dim() != self.action_dim
            || dynamics.velocity_dim() < self.limit.components()
        {
            return Err(MpcError::Settings(format!(
                "the dynamics have state, action and velocity dimensions {}, {}, {}; the controller needs {}, {} and at least {}",
                dynamics.state_dim(),
                dynamics.action_dim(),
                dynamics.velocity_dim(),
                self.state_dim,
                self.action_dim,
                self.limit.components()
            )));
        }
        Ok(())
    }

    /// One control step: the action to apply in `state`, the policy's own action filtered.
    pub fn step(
        &mut self,
        dynamics: &mut dyn Dynamics,
        policy: &mut dyn ReferencePolicy,
        state: &[f64],
    ) -> MpcResult<MpcOutcome> {
        check_vector("state", state, self.state_dim)?;
        let proposed = policy.action(state)?;
        self.filter(dynamics, policy, state, &proposed)
    }

    /// One control step on a proposed action (e.g. a sample of a stochastic policy, or any
    /// caller's action): the action to apply in `state`. `policy` continues the plan over the
    /// horizon on predicted states ([`HoldAction`] if there is none).
    pub fn filter(
        &mut self,
        dynamics: &mut dyn Dynamics,
        policy: &mut dyn ReferencePolicy,
        state: &[f64],
        proposed: &[f64],
    ) -> MpcResult<MpcOutcome> {
        let start = Instant::now();
        check_vector("state", state, self.state_dim)?;
        self.check_dynamics(dynamics)?;
        check_vector("policy action", proposed, self.action_dim)?;
        let mut out = MpcOutcome {
            action: proposed.to_vec(),
            policy_action: proposed.to_vec(),
            status: MpcStatus::Off,
            sqp_iterations: 0,
            qp_iterations: 0,
            solve_ms: 0.0,
            qp_ms: 0.0,
            predicted_violation: 0.0,
            predicted_velocity: f64::NAN,
        };
        if self.settings.mode != MpcMode::Off {
            match self.optimise(dynamics, policy, state, &mut out, start) {
                Ok(()) => {}
                Err(Abort::NonFinite) => self.fall_back(&mut out, MpcStatus::FallbackNonFinite),
                Err(Abort::Error(e)) => return Err(e),
            }
        }
        out.solve_ms = start.elapsed().as_secs_f64() * 1e3;
        self.stats.record(&out);
        Ok(out)
    }

    fn fall_back(&mut self, out: &mut MpcOutcome, status: MpcStatus) {
        out.status = status;
        out.action = match &self.settings.fallback {
            Fallback::Policy => out.policy_action.clone(),
            Fallback::Action(a) => self.clip(a),
        };
        self.previous = None;
    }

    /// The rollout of `actions` (whole stages) from `state`.
    fn rollout(
        &self,
        dynamics: &mut dyn Dynamics,
        state: &[f64],
        actions: &[f64],
    ) -> Result<Rollout, Abort> {
        self.rollout_with_room(dynamics, state, actions, 0)
    }

    /// [`MpcController::rollout`] with room for `extra` more stages.
    fn rollout_with_room(
        &self,
        dynamics: &mut dyn Dynamics,
        state: &[f64],
        actions: &[f64],
        extra: usize,
    ) -> Result<Rollout, Abort> {
        let stages = actions.len() / self.action_dim + extra;
        let mut r = Rollout::new(stages, self.state_dim, dynamics.velocity_dim());
        for a in actions.chunks_exact(self.action_dim) {
            r.advance(dynamics, state, a)?;
        }
        Ok(r)
    }

    fn bounds(&self) -> &[StateBound] {
        &self.settings.state_bounds
    }

    /// The first `stages` stages' worst excess over the enforced constraints (velocity limit,
    /// state bounds).
    fn violations(&self, r: &Rollout, stages: usize) -> StageViolations {
        StageViolations(
            (0..stages)
                .map(|t| {
                    let s = r.state(t);
                    self.bounds()
                        .iter()
                        .map(|b| b.violation(s))
                        .fold(self.limit.violation(r.velocity(t)), f64::max)
                })
                .collect(),
        )
    }

    /// The merit the line search decreases: for the filter the QP's objective with the slacks
    /// at their optimum (`σ_t = violation`); for the paper's mode the predicted Σ‖v‖².
    fn merit(&self, actions: &[f64], reference: &[f64], r: &Rollout) -> f64 {
        match self.settings.mode {
            MpcMode::Paper => r.velocity.iter().map(|v| v * v).sum(),
            _ => {
                let track: f64 = actions
                    .iter()
                    .zip(reference)
                    .enumerate()
                    .map(|(i, (a, b))| self.weights[i / self.action_dim] * (a - b) * (a - b))
                    .sum();
                track + self.penalty(&self.violations(r, r.stages()))
                    - self.predicted_reward(actions, r)
            }
        }
    }

    /// `β Σ_t (v_t[0] − c‖a_t‖²)`.
    fn predicted_reward(&self, actions: &[f64], r: &Rollout) -> f64 {
        let beta = self.settings.reward_weight;
        if beta == 0.0 {
            return 0.0;
        }
        let ctrl: f64 = actions.iter().map(|a| a * a).sum();
        let forward: f64 = (0..r.stages()).map(|t| r.velocity(t)[0]).sum();
        beta * (forward - self.ctrl_cost_weight * ctrl)
    }

    /// `Σ_t ρ_t e_t + ½ε_t e_t²` over the stages' violations `e_t`.
    fn penalty(&self, e: &StageViolations) -> f64 {
        e.0.iter()
            .enumerate()
            .map(|(t, e)| self.slack_price[t] * e + 0.5 * self.slack_quadratic[t] * e * e)
            .sum()
    }

    fn max_violation(&self, r: &Rollout) -> f64 {
        self.violations(r, r.stages())
            .0
            .into_iter()
            .fold(0.0, f64::max)
    }

    /// Whether the policy's plan may pass unchanged: its first `already_safe_stages` stages (all
    /// with 0) predicted within every constraint.
    fn plan_is_safe(&self, r: &Rollout) -> bool {
        let k = match self.settings.already_safe_stages {
            0 => self.settings.horizon,
            k => k,
        };
        self.violations(r, k.min(r.stages()))
            .0
            .iter()
            .all(|&e| e == 0.0)
    }

    /// The policy continued over the horizon on predicted states: the reference (clipped to the
    /// action box) and the policy's plan.
    fn reference(
        &self,
        dynamics: &mut dyn Dynamics,
        policy: &mut dyn ReferencePolicy,
        state: &[f64],
        first: &[f64],
    ) -> Result<(Vec<f64>, Rollout), Abort> {
        let (a_dim, horizon) = (self.action_dim, self.settings.horizon);
        let mut reference = Vec::with_capacity(horizon * a_dim);
        let mut r = Rollout::new(horizon, self.state_dim, dynamics.velocity_dim());
        let mut a = Vec::with_capacity(a_dim);
        for t in 0..horizon {
            if t == 0 {
                a.clear();
                a.extend_from_slice(first);
            } else {
                policy.action_into(r.head(state), &mut a)?;
            }
            check_vector("policy action", &a, a_dim)?;
            self.clip_in_place(&mut a);
            r.advance(dynamics, state, &a)?;
            reference.extend_from_slice(&a);
        }
        Ok((reference, r))
    }

    /// The initial iterate: the policy's plan, or the previous plan shifted by one stage (its
    /// last stage continued by the policy) when that one has the lower merit.
    fn initial_iterate(
        &mut self,
        dynamics: &mut dyn Dynamics,
        policy: &mut dyn ReferencePolicy,
        state: &[f64],
        reference: &[f64],
        ref_rollout: Rollout,
    ) -> Result<(Vec<f64>, Rollout, f64), Abort> {
        let a_dim = self.action_dim;
        let merit = self.merit(reference, reference, &ref_rollout);
        let mut best = (reference.to_vec(), ref_rollout, merit);
        if let Some(prev) = self.previous.take().filter(|_| self.settings.warm_start) {
            // The shifted plan's first T − 1 stages, then the policy's action at their end.
            let mut shifted = prev[a_dim..].to_vec();
            let mut r = self.rollout_with_room(dynamics, state, &shifted, 1)?;
            let tail = self.clip(&policy.action(r.head(state))?);
            check_vector("policy action", &tail, a_dim)?;
            r.advance(dynamics, state, &tail)?;
            shifted.extend_from_slice(&tail);
            let m = self.merit(&shifted, reference, &r);
            if m < best.2 {
                best = (shifted, r, m);
            }
        }
        Ok(best)
    }

    fn optimise(
        &mut self,
        dynamics: &mut dyn Dynamics,
        policy: &mut dyn ReferencePolicy,
        state: &[f64],
        out: &mut MpcOutcome,
        start: Instant,
    ) -> Result<(), Abort> {
        let a_dim = self.action_dim;
        let (reference, ref_rollout) =
            self.reference(dynamics, policy, state, &out.policy_action)?;
        let economic = self.settings.optimise_safe_plans && self.settings.reward_weight > 0.0;
        if self.settings.mode == MpcMode::Filter && !economic && self.plan_is_safe(&ref_rollout) {
            out.status = MpcStatus::AlreadySafe;
            out.predicted_velocity = self.limit.measure(ref_rollout.velocity(0));
            // The policy's plan is the natural warm start for the next step.
            self.previous = Some(reference);
            return Ok(());
        }
        let (mut u, mut rollout, mut merit) =
            self.initial_iterate(dynamics, policy, state, &reference, ref_rollout)?;
        out.status = MpcStatus::IterationLimit;
        for _ in 0..self.settings.iterations() {
            if self.over_budget(start) {
                self.fall_back(out, MpcStatus::FallbackTimeBudget);
                return Ok(());
            }
            out.sqp_iterations += 1;
            let Some(sol) = self.solve_qp(dynamics, state, &u, &reference, out)? else {
                self.fall_back(out, MpcStatus::FallbackQp);
                return Ok(());
            };
            let step_norm = sol.step.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if step_norm < self.settings.step_tolerance || sol.predicted_decrease <= 0.0 {
                out.status = MpcStatus::Converged;
                break;
            }
            let searched = self.line_search(dynamics, state, &u, &reference, merit, &sol, start)?;
            let (trial, r, m, alpha) = match searched {
                Search::Accepted(trial, r, m, alpha) => (trial, r, m, alpha),
                Search::Stalled => {
                    out.status = MpcStatus::LineSearchStalled;
                    break;
                }
                Search::OutOfTime => {
                    self.fall_back(out, MpcStatus::FallbackTimeBudget);
                    return Ok(());
                }
            };
            (u, rollout, merit) = (trial, r, m);
            if alpha * step_norm < self.settings.step_tolerance {
                out.status = MpcStatus::Converged;
                break;
            }
        }
        out.action = u[..a_dim].to_vec();
        out.predicted_violation = self.max_violation(&rollout);
        out.predicted_velocity = self.limit.measure(rollout.velocity(0));
        self.previous = Some(u);
        Ok(())
    }

    /// Linearises along `u`'s rollout and solves the QP; `None` when Clarabel gives no solution.
    fn solve_qp(
        &mut self,
        dynamics: &mut dyn Dynamics,
        state: &[f64],
        u: &[f64],
        reference: &[f64],
        out: &mut MpcOutcome,
    ) -> Result<Option<QpStep>, Abort> {
        // Out of `self` while the QP borrows the settings; put back below.
        let mut sqp = std::mem::take(&mut self.sqp_workspace);
        if let Err(e) = self.linearize(dynamics, state, u, &mut sqp) {
            self.sqp_workspace = sqp;
            return Err(e);
        }
        let lin = &sqp.lin;
        let mut workspace = std::mem::take(&mut self.qp_workspace);
        let qp = CondensedQp {
            horizon: self.settings.horizon,
            action_dim: self.action_dim,
            block_of: &self.block_of,
            actions: u,
            reference,
            weights: &self.weights,
            velocity: &lin.path.velocity,
            velocity_dim: lin.path.v_dim,
            sensitivity: &lin.velocity_sensitivity,
            limit: self.limit,
            state_bounds: self.bounds(),
            bounded_states: &lin.bounded_states,
            state_sensitivity: &lin.state_sensitivity,
            action_low: self.settings.action_low,
            action_high: self.settings.action_high,
            proximal_weight: self.settings.proximal_weight,
            slack_penalty: &self.slack_price,
            slack_quadratic: &self.slack_quadratic,
            reward_weight: self.settings.reward_weight,
            ctrl_cost_weight: self.ctrl_cost_weight,
        };
        let solver = QpSolverSettings {
            tolerance: self.settings.qp_tolerance,
            max_iterations: self.settings.qp_max_iterations,
            iterative_refinement: self.settings.qp_iterative_refinement,
        };
        let qp_clock = Instant::now();
        let solved = match self.settings.mode {
            MpcMode::Paper => qp.solve_paper(solver, &mut workspace),
            _ => qp.solve_filter(solver, &mut workspace),
        };
        out.qp_ms += qp_clock.elapsed().as_secs_f64() * 1e3;
        self.qp_workspace = workspace;
        // The QP's objective without its constant: at d = 0 (σ at the linearised violations) it
        // is the linearised penalty for the filter and 0 for the paper mode.
        let model_at_zero = match self.settings.mode {
            MpcMode::Paper => 0.0,
            _ => self.penalty(&self.violations(&lin.path, lin.path.stages())),
        };
        self.sqp_workspace = sqp;
        let Ok(sol) = solved else {
            return Ok(None);
        };
        out.qp_iterations += sol.iterations;
        // Each stage takes its block's step.
        let a_dim = self.action_dim;
        let mut step = Vec::with_capacity(u.len());
        for &b in &self.block_of {
            step.extend_from_slice(&sol.step[b * a_dim..(b + 1) * a_dim]);
        }
        Ok(Some(QpStep {
            predicted_decrease: model_at_zero - sol.objective,
            step,
        }))
    }

    /// Backtracking on the nonlinear model from `u` along the QP's step.
    #[allow(clippy::too_many_arguments)]
    fn line_search(
        &self,
        dynamics: &mut dyn Dynamics,
        state: &[f64],
        u: &[f64],
        reference: &[f64],
        merit: f64,
        sol: &QpStep,
        start: Instant,
    ) -> Result<Search, Abort> {
        let mut alpha = 1.0;
        for _ in 0..self.settings.line_search_steps {
            if self.over_budget(start) {
                return Ok(Search::OutOfTime);
            }
            let (lo, hi) = (self.settings.action_low, self.settings.action_high);
            let trial: Vec<f64> = u
                .iter()
                .zip(&sol.step)
                .map(|(x, d)| (x + alpha * d).clamp(lo, hi))
                .collect();
            match self.rollout(dynamics, state, &trial) {
                Ok(r) => {
                    let m = self.merit(&trial, reference, &r);
                    if merit - m >= self.settings.armijo * alpha * sol.predicted_decrease {
                        return Ok(Search::Accepted(trial, r, m, alpha));
                    }
                }
                // A trial the model cannot predict is a rejected step; other errors are real.
                Err(Abort::NonFinite) => {}
                Err(e) => return Err(e),
            }
            alpha *= self.settings.line_search_ratio;
        }
        Ok(Search::Stalled)
    }

    /// Linearises along the rollout of `u` and condenses into `ws.lin`: `v̄_t` and
    /// `G_t = ∂v_t/∂d`, and for the state bounds the bounded components of `s̄_{t+1}` and their
    /// `∂/∂d` (`d` the QP's step: one `A`-block per block of stages). The model gives the rows
    /// the QP reads (the velocity components, the bounded states) by the plan's actions; a block
    /// of stages sums its stages' columns.
    fn linearize(
        &self,
        dynamics: &mut dyn Dynamics,
        state: &[f64],
        u: &[f64],
        ws: &mut SqpWorkspace,
    ) -> Result<(), Abort> {
        let (s_dim, a_dim, t_len) = (self.state_dim, self.action_dim, self.settings.horizon);
        let n = step_len(&self.block_of, a_dim);
        let v_dim = dynamics.velocity_dim();
        let bounds = self.bounds();
        ws.rows.clear();
        ws.rows.extend((0..v_dim).map(|c| s_dim + c));
        ws.rows.extend(bounds.iter().map(|b| b.index));
        let sens = &mut ws.sensitivity;
        dynamics.plan_sensitivity(state, u, &ws.rows, sens)?;
        if sens.stages() != t_len || sens.rows_per_stage() != ws.rows.len() {
            return Err(Abort::Error(MpcError::Dimension {
                what: "sensitivity rows of the plan (stages × rows)",
                expected: t_len * ws.rows.len(),
                got: sens.stages() * sens.rows_per_stage(),
            }));
        }
        if !sens.is_finite() {
            return Err(Abort::NonFinite);
        }
        let out = &mut ws.lin;
        out.path.clear(s_dim, v_dim);
        out.velocity_sensitivity.resize_with(t_len, Matrix::default);
        out.bounded_states.resize_with(t_len, Vec::new);
        out.state_sensitivity.resize_with(t_len, Matrix::default);
        let blocked = |from: &[f64], to: &mut [f64]| {
            if n == from.len() {
                to.copy_from_slice(from);
                return;
            }
            for (k, stage) in from.chunks_exact(a_dim).enumerate() {
                let b = self.block_of[k] * a_dim;
                to[b..b + a_dim]
                    .iter_mut()
                    .zip(stage)
                    .for_each(|(x, &y)| *x += y);
            }
        };
        for t in 0..t_len {
            let p = &sens.predictions[t];
            check_prediction(p, s_dim, v_dim)?;
            out.path.push(p);
            let bounded = &mut out.bounded_states[t];
            bounded.clear();
            bounded.extend(bounds.iter().map(|b| p.next_state[b.index]));
            let g = &mut out.velocity_sensitivity[t];
            g.reset(v_dim, n);
            for c in 0..v_dim {
                blocked(sens.row(t, c), g.row_mut(c));
            }
            let g = &mut out.state_sensitivity[t];
            g.reset(bounds.len(), n);
            for k in 0..bounds.len() {
                blocked(sens.row(t, v_dim + k), g.row_mut(k));
            }
        }
        Ok(())
    }
}

/// A linearisation along a plan, condensed over the horizon.
#[derive(Debug, Clone, Default)]
struct Linearized {
    /// Per stage: `v̄_t` and the predicted state `s̄_{t+1}` (for the violations at `d = 0`).
    path: Rollout,
    /// Per stage: `G_t = ∂v_t/∂d`, `V × B·A` (the QP's step, one `A`-block per block of stages).
    velocity_sensitivity: Vec<Matrix>,
    /// Per stage: the bounded state components of `s̄_{t+1}`, in `state_bounds` order.
    bounded_states: Vec<Vec<f64>>,
    /// Per stage: their sensitivities, one row per bound.
    state_sensitivity: Vec<Matrix>,
}

/// A QP's step with the decrease its model predicts.
struct QpStep {
    step: Vec<f64>,
    predicted_decrease: f64,
}

/// How a line search ended.
enum Search {
    Accepted(Vec<f64>, Rollout, f64, f64),
    Stalled,
    OutOfTime,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::{LimitKind, StateBound};

    /// Three coupled, nonlinear states and two actions; velocity `(s₁, s₀·s₂)`.
    struct Coupled;
    impl Dynamics for Coupled {
        fn state_dim(&self) -> usize {
            3
        }
        fn action_dim(&self) -> usize {
            2
        }
        fn velocity_dim(&self) -> usize {
            2
        }
        fn predict(&mut self, s: &[f64], a: &[f64]) -> MpcResult<Prediction> {
            let next = vec![
                s[0] + 0.1 * (s[1] * s[2]).sin() + 0.2 * a[0],
                0.9 * s[1] + 0.3 * s[0].tanh() * a[1] + 0.1 * a[0] * a[0],
                s[2] + 0.05 * s[0] * s[1] - 0.2 * a[1],
            ];
            let velocity = vec![next[1], next[0] * next[2]];
            Ok(Prediction {
                next_state: next,
                velocity,
            })
        }
    }

    /// The rollout of `u` from `s`: every stage's velocity, then its bounded state `s[2]`.
    fn outputs(s: &[f64], u: &[f64]) -> Vec<f64> {
        let (mut state, mut out) = (s.to_vec(), Vec::new());
        for a in u.chunks(2) {
            let p = Coupled.predict(&state, a).unwrap();
            out.extend(p.velocity.iter().chain([&p.next_state[2]]));
            state = p.next_state;
        }
        out
    }

    #[test]
    fn the_condensed_sensitivities_are_the_rollouts_derivatives() {
        for blocking in [vec![], vec![1], vec![2, 1], vec![1, 3, 9]] {
            condensed_sensitivities_match_finite_differences(blocking);
        }
    }

    #[test]
    fn blocks_cover_the_horizon_whatever_its_length() {
        let blocks = |horizon: usize, move_blocking: Vec<usize>| {
            let s = MpcSettings {
                horizon,
                move_blocking,
                ..MpcSettings::default()
            };
            s.stage_blocks()
        };
        assert_eq!(blocks(4, vec![]), [0, 1, 2, 3]);
        assert_eq!(blocks(10, vec![1, 1, 2, 3]), [0, 1, 2, 2, 3, 3, 3, 3, 3, 3]);
        assert_eq!(blocks(3, vec![1, 1, 2, 3]), [0, 1, 2]);
        assert_eq!(blocks(1, vec![4]), [0]);
        let bad = MpcSettings {
            move_blocking: vec![1, 0],
            ..MpcSettings::default()
        };
        assert!(bad.validate(1).is_err());
    }

    /// Each block's step perturbs every stage of the block alike.
    fn condensed_sensitivities_match_finite_differences(move_blocking: Vec<usize>) {
        let horizon = 5;
        let settings = MpcSettings {
            horizon,
            move_blocking,
            state_bounds: vec![StateBound::new(2, -1.0, 1.0)],
            ..MpcSettings::default()
        };
        let block_of = settings.stage_blocks();
        let limit = VelocityLimit::new(LimitKind::Norm, 1.0);
        let mpc = MpcController::new(settings, limit, 3, 2).unwrap();
        let (s, u) = (
            [0.4, -0.3, 0.7],
            [0.5, -0.2, 0.1, 0.8, -0.6, 0.3, 0.2, -0.4, 0.9, 0.1],
        );
        let mut ws = SqpWorkspace::default();
        let mut model = Coupled;
        assert!(mpc.linearize(&mut model, &s, &u, &mut ws).is_ok());
        let h = 1e-6;
        let steps = (block_of[horizon - 1] + 1) * 2;
        for j in 0..steps {
            let (mut up, mut down) = (u.to_vec(), u.to_vec());
            for k in (0..u.len()).filter(|k| block_of[k / 2] * 2 + k % 2 == j) {
                up[k] += h;
                down[k] -= h;
            }
            let (op, od) = (outputs(&s, &up), outputs(&s, &down));
            for t in 0..horizon {
                let fd = |k: usize| (op[3 * t + k] - od[3 * t + k]) / (2.0 * h);
                let g = &ws.lin.velocity_sensitivity[t];
                for k in 0..2 {
                    assert!((g.get(k, j) - fd(k)).abs() < 1e-7, "v_{t}[{k}] by u[{j}]");
                }
                let b = ws.lin.state_sensitivity[t].get(0, j);
                assert!((b - fd(2)).abs() < 1e-7, "s_{}[2] by u[{j}]", t + 1);
                if j >= (block_of[t] + 1) * 2 {
                    assert_eq!((g.get(0, j), g.get(1, j), b), (0.0, 0.0, 0.0));
                }
            }
        }
    }
}
