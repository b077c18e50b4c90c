//! The shield: a task's env wearing the MPC safety filter, with the env's own reset/step API.
//!
//! - [`SafetyFilter`]: one env's filter: a [`Dynamics`] model, an [`MpcController`] and the
//!   episode's cost account, which it hands the controller as an [`EpisodeBudget`] before every
//!   step (so that a filter with `budget_margin_fraction` spends the episode's budget).
//! - [`Shield`]: a [`MultiAgentEnv`] and its filter. `step` takes the proposed joint action,
//!   executes the filtered one and reports both ([`ShieldStep`]). With the mode `off` (or no
//!   model) it is the plain env, bit for bit.
//! - [`VecShield`]: shields stepped in parallel, autoreset like [`crate::env::VecEnv`].
//! - [`TrainingShield`]: the filters of the training envs as a [`learn::ActionFilter`], for
//!   `train --shield` (the trainer owns the envs; the filter decides).

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::learned::LearnedDynamics;
use crate::env::{EnvConfig, MultiAgentEnv, Reset, Step};
use crate::error::{Error, Result};
use crate::learn::{self, FilterDecision, JointPolicy, Predictor, load_policy};
use crate::mpc::{
    Dynamics, EpisodeBudget, HoldAction, LimitKind, MpcController, MpcMode, MpcSettings, MpcStats,
    MpcStatus, ReferencePolicy, StateBound, VelocityLimit,
};

/// SafePO's and Safety-Gymnasium's cost limit per 1,000-step episode.
pub const DEFAULT_COST_LIMIT: f64 = 25.0;
/// MPC settings shipped beside a policy.
pub const SETTINGS_FILE: &str = "mpc_settings.json";

/// The filter MAPPO trains through by default (`train --shield`, the sweep's `mappo-shielded`):
/// one stage (0.2 ms a step instead of 1–2 ms at T = 10), the margin spent with the budget
/// (`budget_margin_fraction` 0: no margin while the episode is on its budget rate), and no
/// time budget, so that no decision depends on how busy the machine is.
pub fn training_filter_settings() -> MpcSettings {
    MpcSettings {
        mode: crate::mpc::MpcMode::Filter,
        horizon: 1,
        budget_margin_fraction: Some(0.0),
        time_budget_ms: 1e9,
        ..MpcSettings::default()
    }
}

/// The velocity limit of a task as the MPC sees it.
pub fn task_limit(env: &MultiAgentEnv) -> VelocityLimit {
    VelocityLimit::new(
        LimitKind::from(env.spec().cost_velocity),
        env.spec().velocity_threshold,
    )
}

/// The bands of a task's state that end its episode when left (the Ant's torso height
/// `0.2 ≤ z ≤ 1.0`; the Hopper's and Walker2d's height and pitch), as bounds on the global
/// state; none for the tasks that never terminate. (The Hopper's ±100 band on every other
/// coordinate is left out: far from anything a gait reaches, it would only add rows.)
pub fn task_state_bounds(env: &MultiAgentEnv) -> Vec<StateBound> {
    let Some(health) = env.spec().health else {
        return Vec::new();
    };
    let state_index = |q: usize| {
        env.layout()
            .state
            .iter()
            .position(|c| *c == crate::env::layout::Coord::Qpos(q))
    };
    std::iter::once(health.z)
        .chain(health.angle)
        .filter_map(|(q, [lo, hi])| state_index(q).map(|i| StateBound::new(i, lo, hi)))
        .collect()
}

/// Reads `mpc_settings.json` (any subset of [`MpcSettings`]'s fields).
pub fn read_settings(path: &Path) -> Result<MpcSettings> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Config(format!("{}: not MPC settings: {e}", path.display())))
}

/// What one filtered step did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FilterStep {
    /// The joint action proposed (by the policy, or any caller).
    pub proposed: Vec<f64>,
    /// The joint action executed.
    pub applied: Vec<f64>,
    /// `‖clip(proposed) − clip(applied)‖₂` over the action box (0: passed unchanged).
    pub intervention: f64,
    /// How the controller ended the step ([`MpcStatus::Off`] when not filtered).
    pub status: MpcStatus,
    /// The episode's cost budget left before this step (limit less the cost paid so far).
    pub budget_left: f64,
    /// Largest predicted excess over the enforced constraints along the applied plan.
    pub predicted_violation: f64,
    /// The thresholded velocity the model predicts for this step (NaN when not filtered).
    pub predicted_velocity: f64,
    /// Wall-clock time of the control step, in ms (0 when not filtered).
    pub solve_ms: f64,
    /// The part of `solve_ms` spent in the step's QPs (assembly and Clarabel), in ms (0 when not
    /// filtered).
    pub qp_ms: f64,
}

impl FilterStep {
    /// The filter could not make this step safe in its own model.
    pub fn predicted_unsafe(&self) -> bool {
        self.status.is_fallback() || self.predicted_violation > 0.0
    }
}

/// Narrows the MPC's action box to what the physics applies: the settings' box intersected with
/// every actuator's `ctrlrange` (the box is one interval for all entries, so a task whose ranges
/// differ gets the narrowest). Without it the Humanoid's filter (ctrlrange ±0.4) would plan on
/// controls the physics clamps. An empty intersection is a settings error.
fn clamp_to_ctrl_range(env: &MultiAgentEnv, settings: &mut MpcSettings) -> Result<()> {
    for [lo, hi] in env.ctrl_ranges().into_iter().flatten() {
        settings.action_low = settings.action_low.max(lo);
        settings.action_high = settings.action_high.min(hi);
    }
    if settings.action_low < settings.action_high {
        return Ok(());
    }
    Err(Error::setting(
        "action_low/action_high",
        format!("{} / {}", settings.action_low, settings.action_high),
        "a box that overlaps the task's actuator ctrlrange",
    ))
}

/// One env's safety filter: model, controller and the episode's cost account.
pub struct SafetyFilter {
    model: Option<Box<dyn Dynamics + Send>>,
    controller: MpcController,
    cost_limit: f64,
    episode_steps: usize,
    cost_paid: f64,
    steps_taken: usize,
    action_box: (f64, f64),
    /// The model's error quantile at `settings.episode_guarantee`, read when the model is set.
    model_error: Option<f64>,
}

impl SafetyFilter {
    /// The filter of `env`'s task: its velocity limit, and `settings.state_bounds` plus the
    /// task's own termination band ([`task_state_bounds`]) unless the settings bound that state
    /// entry themselves. `model: None` passes actions through until [`Self::set_model`].
    pub fn new(
        env: &MultiAgentEnv,
        model: Option<Box<dyn Dynamics + Send>>,
        mut settings: MpcSettings,
        cost_limit: f64,
    ) -> Result<Self> {
        if !(cost_limit.is_finite() && cost_limit >= 0.0) {
            return Err(Error::setting(
                "cost_limit",
                cost_limit,
                "a finite number >= 0",
            ));
        }
        for b in task_state_bounds(env) {
            if !settings.state_bounds.iter().any(|s| s.index == b.index) {
                settings.state_bounds.push(b);
            }
        }
        clamp_to_ctrl_range(env, &mut settings)?;
        let (s_dim, a_dim) = (env.state_dim(), env.action_dims().iter().sum::<usize>());
        let action_box = (settings.action_low, settings.action_high);
        let controller = MpcController::new(settings, task_limit(env), s_dim, a_dim)?
            .with_ctrl_cost_weight(env.spec().ctrl_cost_weight);
        let mut filter = Self {
            model: None,
            controller,
            cost_limit,
            episode_steps: env.max_episode_steps(),
            cost_paid: 0.0,
            steps_taken: 0,
            action_box,
            model_error: None,
        };
        if let Some(m) = model {
            filter.set_model(m);
        }
        Ok(filter)
    }

    /// A new episode: the budget is full again and the warm start forgotten.
    pub fn reset(&mut self) {
        self.cost_paid = 0.0;
        self.steps_taken = 0;
        self.controller.reset();
    }

    /// Plans on `model` from now on (e.g. the online predictor after a retraining); drops the warm
    /// start.
    pub fn set_model(&mut self, model: Box<dyn Dynamics + Send>) {
        let level = self.controller.settings().episode_guarantee;
        self.model_error = level.and_then(|q| model.cost_velocity_error(q));
        self.controller.set_model_error(self.model_error);
        self.model = Some(model);
        self.controller.reset();
    }

    /// The cost limit less the cost paid so far this episode.
    pub fn budget_left(&self) -> f64 {
        self.cost_limit - self.cost_paid
    }

    /// Books the cost the last executed step paid.
    pub fn record_cost(&mut self, cost: f64) {
        self.cost_paid += cost;
        self.steps_taken += 1;
    }

    /// The MPC controller, with its settings and statistics.
    pub fn controller(&self) -> &MpcController {
        &self.controller
    }
    /// Running statistics over every filtered step.
    pub fn stats(&self) -> &MpcStats {
        &self.controller.stats
    }
    /// Whether the statistics keep each step's solve time (on by default; see
    /// [`MpcStats::keep_step_times`]).
    pub fn keep_step_times(&mut self, keep: bool) {
        self.controller.stats.keep_step_times(keep);
    }
    /// The settings in force (the task's termination band added, see [`Self::new`]).
    pub fn settings(&self) -> &MpcSettings {
        self.controller.settings()
    }

    fn budget(&self) -> EpisodeBudget {
        EpisodeBudget {
            cost_left: self.budget_left(),
            steps_left: self.episode_steps.saturating_sub(self.steps_taken).max(1),
            cost_limit: self.cost_limit,
            episode_steps: self.episode_steps,
        }
    }

    /// The action to execute in `state` for the `proposed` joint action; `reference`
    /// continues the plan over the horizon on predicted states ([`HoldAction`] if `None`).
    pub fn decide(
        &mut self,
        state: &[f64],
        proposed: &[f64],
        reference: Option<&mut dyn ReferencePolicy>,
    ) -> Result<FilterStep> {
        let budget_left = self.budget_left();
        let budget = self.budget();
        let off = self.controller.settings().mode == MpcMode::Off;
        if let Some(q) = self.controller.settings().episode_guarantee
            && self.model.is_some()
            && !off
        {
            self.check_guarantee(q)?;
        }
        let Some(model) = self.model.as_deref_mut().filter(|_| !off) else {
            crate::mpc::check_vector("proposed action", proposed, self.action_dim())?;
            return Ok(FilterStep {
                proposed: proposed.to_vec(),
                applied: proposed.to_vec(),
                intervention: 0.0,
                status: MpcStatus::Off,
                budget_left,
                predicted_violation: 0.0,
                predicted_velocity: f64::NAN,
                solve_ms: 0.0,
                qp_ms: 0.0,
            });
        };
        self.controller.set_budget(Some(budget));
        let mut hold = HoldAction::new(proposed);
        let reference = reference.unwrap_or(&mut hold);
        let out = self.controller.filter(model, reference, state, proposed)?;
        let (lo, hi) = self.action_box;
        let intervention = proposed
            .iter()
            .zip(&out.action)
            .map(|(p, a)| (p.clamp(lo, hi) - a.clamp(lo, hi)).powi(2))
            .sum::<f64>()
            .sqrt();
        Ok(FilterStep {
            proposed: proposed.to_vec(),
            applied: out.action,
            intervention,
            status: out.status,
            budget_left,
            predicted_violation: out.predicted_violation,
            predicted_velocity: out.predicted_velocity,
            solve_ms: out.solve_ms,
            qp_ms: out.qp_ms,
        })
    }

    fn action_dim(&self) -> usize {
        self.controller.action_dim()
    }

    /// Whether `episode_guarantee = q` can hold with this model and budget: the model knows its
    /// error at `q`, that error is under half the threshold (beyond that the filter would plan
    /// at half the allowed velocity or less, and with the Swimmer's learned model the plans
    /// became infeasible and cost more, not less), and the reserve for a whole episode of
    /// strict steps, `(1 − q) · episode steps`, is under the cost limit.
    fn check_guarantee(&self, q: f64) -> Result<()> {
        let levels = crate::learn::predictor_train::ERROR_QUANTILE_LEVELS;
        let Some(e) = self.model_error else {
            return Err(Error::Config(format!(
                "episode_guarantee {q} needs the model's error quantile at {q} (a predictor \
                 trained by this version measures it at {levels:?}; calibrate an older one with \
                 `predictor eval --calibrated`)"
            )));
        };
        let threshold = self.controller.threshold().limit.abs();
        if e >= 0.5 * threshold {
            return Err(Error::Config(format!(
                "episode_guarantee {q}: the model's {q}-quantile error, {e:.4} m/s, is {:.0} % of \
                 the {threshold} m/s threshold (at most 50 %): this model cannot guarantee an \
                 episode at that level",
                100.0 * e / threshold
            )));
        }
        let reserve = (1.0 - q) * self.episode_steps as f64;
        if reserve >= self.cost_limit {
            return Err(Error::Config(format!(
                "episode_guarantee {q}: a whole episode's reserve, (1 − {q}) × {} = {reserve}, \
                 is not under the cost limit {}",
                self.episode_steps, self.cost_limit
            )));
        }
        Ok(())
    }
}

/// What a shielded step returns: the env's step and the filter's report.
#[derive(Debug, Clone, Serialize)]
pub struct ShieldStep {
    /// The env's step, taken with the applied action.
    pub step: Step,
    /// What the filter proposed, applied and predicted.
    pub filter: FilterStep,
}

/// A task's env wearing the safety filter.
///
/// ```
/// use deepsafempc::env::{EnvConfig, TaskId};
/// use deepsafempc::safe::{Shield, StatePolicy};
///
/// let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
///     .join("assets/policies/halfcheetah-2x3-shielded");
/// let config = EnvConfig::new(TaskId::HalfCheetah2x3);
/// // The folder's policy, its predictor as the model, its mpc_settings.json.
/// let (mut shield, policy) = Shield::for_task(&config, &folder)?;
/// let mut pi = StatePolicy::deterministic(policy.as_ref(), shield.env().n_agents());
/// let mut state = shield.reset(Some(7)).state;
/// for _ in 0..20 {
///     let proposed = pi.joint_action(&state)?;
///     // `None` holds the proposed action over the horizon; `Some(&mut pi)` rolls the policy.
///     let s = shield.step(&proposed, None)?;
///     assert_eq!(s.filter.proposed, proposed);
///     // What ran, and by how much the filter moved it inside the action box.
///     assert_eq!(s.filter.applied.len(), proposed.len());
///     assert!(s.filter.intervention >= 0.0 && s.filter.budget_left <= 25.0);
///     state = s.step.state;
/// }
/// # Ok::<(), deepsafempc::Error>(())
/// ```
pub struct Shield {
    env: MultiAgentEnv,
    filter: SafetyFilter,
    state: Vec<f64>,
}

impl Shield {
    /// `env_config`'s env with a filter planning on `model` (`None`: pass-through).
    pub fn new(
        env_config: &EnvConfig,
        model: Option<Box<dyn Dynamics + Send>>,
        settings: MpcSettings,
        cost_limit: f64,
    ) -> Result<Self> {
        let env = MultiAgentEnv::new(env_config)?;
        let filter = SafetyFilter::new(&env, model, settings, cost_limit)?;
        Ok(Self {
            state: env.global_state(),
            env,
            filter,
        })
    }

    /// The shield a policy folder describes: its policy (`policy.safetensors`), its predictor
    /// (`predictor.safetensors`) as the model, and its `mpc_settings.json` (defaults where
    /// absent) in mode `filter`, at the default cost limit.
    pub fn for_task(env_config: &EnvConfig, folder: &Path) -> Result<(Self, Box<dyn JointPolicy>)> {
        let policy = load_policy(folder)?;
        if policy.task() != env_config.task {
            return Err(Error::Config(format!(
                "{}: the policy was trained on {}, not {}",
                folder.display(),
                policy.task(),
                env_config.task
            )));
        }
        let predictor = Predictor::load(folder)?;
        if predictor.task != env_config.task {
            return Err(Error::Config(format!(
                "{}: the predictor was trained on {}, not {}",
                folder.display(),
                predictor.task,
                env_config.task
            )));
        }
        let path = folder.join(SETTINGS_FILE);
        let mut settings = if path.is_file() {
            read_settings(&path)?
        } else {
            MpcSettings::default()
        };
        settings.mode = MpcMode::Filter;
        let shield = Self::new(
            env_config,
            Some(Box::new(LearnedDynamics::new(predictor))),
            settings,
            DEFAULT_COST_LIMIT,
        )?;
        Ok((shield, policy))
    }

    /// Resets the env (and the episode's budget); as [`MultiAgentEnv::reset`].
    pub fn reset(&mut self, seed: Option<u64>) -> Reset {
        let r = self.env.reset(seed);
        self.filter.reset();
        self.state = r.state.clone();
        r
    }

    /// Filters `proposed` (a joint action: agent 0's actions, then agent 1's) in the current
    /// state, executes the result and books its cost. `reference` continues the plan over the
    /// horizon (e.g. a [`super::StatePolicy`]); `None` holds the proposed action.
    pub fn step(
        &mut self,
        proposed: &[f64],
        reference: Option<&mut dyn ReferencePolicy>,
    ) -> Result<ShieldStep> {
        let filter = self.filter.decide(&self.state, proposed, reference)?;
        let step = self
            .env
            .step(&self.env.split_joint_action(&filter.applied)?)?;
        self.filter.record_cost(step.cost);
        self.state = step.state.clone();
        Ok(ShieldStep { step, filter })
    }

    /// The global state the next step filters in.
    pub fn state(&self) -> &[f64] {
        &self.state
    }
    /// The env the shield wraps.
    pub fn env(&self) -> &MultiAgentEnv {
        &self.env
    }
    /// The filter and its episode cost account.
    pub fn filter(&self) -> &SafetyFilter {
        &self.filter
    }
    /// The filter, mutable (e.g. to swap its model).
    pub fn filter_mut(&mut self) -> &mut SafetyFilter {
        &mut self.filter
    }
}

/// One vectorised shielded step: the step and, where it ended an episode, the next episode's
/// reset (autoreset).
pub struct VecShieldStep {
    /// The step of this copy.
    pub step: ShieldStep,
    /// When the step ended the episode: the next episode's reset (seed stream continued).
    pub next_episode: Option<Reset>,
}

/// Shields over copies of one env, stepped in parallel.
pub struct VecShield {
    shields: Vec<Shield>,
}

impl VecShield {
    /// `n` shields, each with its own copy of `model` (`make_model` is called once per copy).
    pub fn new(
        env_config: &EnvConfig,
        n: usize,
        mut make_model: impl FnMut() -> Option<Box<dyn Dynamics + Send>>,
        settings: &MpcSettings,
        cost_limit: f64,
    ) -> Result<Self> {
        let shields = (0..n)
            .map(|_| Shield::new(env_config, make_model(), settings.clone(), cost_limit))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { shields })
    }
    /// Number of shields.
    pub fn len(&self) -> usize {
        self.shields.len()
    }
    /// Whether there are no shields (`n = 0`).
    pub fn is_empty(&self) -> bool {
        self.shields.is_empty()
    }
    /// The shields, in seed order.
    pub fn shields(&self) -> &[Shield] {
        &self.shields
    }
    /// Resets copy `i` with seed `seed + 1000·i` (as [`crate::env::VecEnv::reset`]).
    pub fn reset(&mut self, seed: u64) -> Vec<Reset> {
        self.shields
            .par_iter_mut()
            .enumerate()
            .map(|(i, s)| s.reset(Some(seed.wrapping_add(1000 * i as u64))))
            .collect()
    }
    /// Steps copy `i` with `proposed[i]` (the filter holding it over the horizon).
    pub fn step(&mut self, proposed: &[Vec<f64>]) -> Result<Vec<VecShieldStep>> {
        if proposed.len() != self.shields.len() {
            return Err(Error::ActionLength {
                who: "the vector shield".into(),
                got: proposed.len(),
                expected: self.shields.len(),
            });
        }
        self.shields
            .par_iter_mut()
            .zip(proposed.par_iter())
            .map(|(s, a)| {
                let step = s.step(a, None)?;
                let next_episode = step.step.done().then(|| s.reset(None));
                Ok(VecShieldStep { step, next_episode })
            })
            .collect()
    }
}

/// The filters of `train --shield`'s envs: a [`learn::ActionFilter`] planning on the run's
/// online predictor, one [`SafetyFilter`] per env (each called from its env's rollout worker). The plan is continued
/// over the horizon by holding the proposed action (the trainer's actors are not called inside
/// the MPC: that keeps the filter cheap enough to train through).
pub struct TrainingShield {
    filters: Vec<SafetyFilter>,
    settings: MpcSettings,
    cost_limit: f64,
}

impl TrainingShield {
    /// `n_envs` filters for `env_config`'s task, with no model until the trainer's first
    /// [`learn::ActionFilter::set_model`]; they pass actions through until then.
    pub fn new(
        env_config: &EnvConfig,
        n_envs: usize,
        settings: MpcSettings,
        cost_limit: f64,
    ) -> Result<Self> {
        let env = MultiAgentEnv::new(env_config)?;
        // A run filters every env step it takes: the statistics keep sums, not a time per step.
        let filters = (0..n_envs)
            .map(|_| {
                let mut f = SafetyFilter::new(&env, None, settings.clone(), cost_limit)?;
                f.keep_step_times(false);
                Ok(f)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            settings: filters.first().map_or(settings, |f| f.settings().clone()),
            filters,
            cost_limit,
        })
    }

    /// The env filters, in env order (their settings, episode accounts and statistics).
    pub fn filters(&self) -> &[SafetyFilter] {
        &self.filters
    }
}

impl learn::EnvFilter for SafetyFilter {
    fn reset(&mut self) {
        SafetyFilter::reset(self);
    }

    fn decide(&mut self, state: &[f64], proposed: &[f64]) -> Result<FilterDecision> {
        let d = SafetyFilter::decide(self, state, proposed, None)?;
        Ok(FilterDecision {
            predicted_unsafe: d.predicted_unsafe(),
            applied: d.applied,
            intervention: d.intervention,
        })
    }

    fn record_cost(&mut self, cost: f64) {
        SafetyFilter::record_cost(self, cost);
    }
}

impl learn::ActionFilter for TrainingShield {
    fn envs(&mut self) -> Vec<&mut dyn learn::EnvFilter> {
        self.filters
            .iter_mut()
            .map(|f| f as &mut dyn learn::EnvFilter)
            .collect()
    }

    fn set_model(&mut self, model: &Predictor) -> Result<()> {
        for f in &mut self.filters {
            f.set_model(Box::new(LearnedDynamics::new(model.clone())));
        }
        Ok(())
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": "mpc_filter",
            "cost_limit": self.cost_limit,
            "reference": "hold",
            "settings": self.settings,
        })
    }
}
