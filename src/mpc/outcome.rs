//! What a control step returns ([`MpcOutcome`], ending in an [`MpcStatus`]) and the running
//! statistics a controller keeps over its steps ([`MpcStats`]).

use serde::Serialize;

/// How a control step ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum MpcStatus {
    /// Mode `off`: the policy's action.
    Off,
    /// The policy's plan was predicted safe over the whole horizon; its action is applied as is.
    AlreadySafe,
    /// The step fell below `step_tolerance`.
    Converged,
    /// `max_iterations` (or the single RTI iteration) ran out.
    IterationLimit,
    /// No backtracking step lowered the merit; the last accepted plan is applied.
    LineSearchStalled,
    /// Clarabel returned no solution: fallback action applied.
    FallbackQp,
    /// The dynamics predicted a non-finite state: fallback action applied.
    FallbackNonFinite,
    /// The time budget ran out: fallback action applied.
    FallbackTimeBudget,
}

impl MpcStatus {
    /// Whether a fallback action was applied instead of a solved plan.
    pub fn is_fallback(self) -> bool {
        matches!(
            self,
            MpcStatus::FallbackQp | MpcStatus::FallbackNonFinite | MpcStatus::FallbackTimeBudget
        )
    }
}

/// One control step's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[non_exhaustive]
pub struct MpcOutcome {
    /// The joint action to apply.
    pub action: Vec<f64>,
    /// The policy's action in this state.
    pub policy_action: Vec<f64>,
    /// How the step ended.
    pub status: MpcStatus,
    /// SQP iterations run (each one QP); 0 when off or already safe.
    pub sqp_iterations: usize,
    /// Clarabel's interior-point iterations, summed over this step's QPs.
    pub qp_iterations: u32,
    /// Wall-clock time of the whole control step, in milliseconds.
    pub solve_ms: f64,
    /// The part of `solve_ms` spent assembling and solving this step's QPs (assembly and
    /// Clarabel; the rest is the model's rollouts and linearisation, and the line search).
    pub qp_ms: f64,
    /// Largest predicted excess over the enforced limit along the applied plan.
    pub predicted_violation: f64,
    /// The predicted thresholded velocity of the first stage under the applied action.
    pub predicted_velocity: f64,
}

impl MpcOutcome {
    /// `‖action − policy_action‖₂`.
    pub fn action_change(&self) -> f64 {
        self.action
            .iter()
            .zip(&self.policy_action)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }
}

/// Running statistics over control steps.
///
/// Everything is a running sum, except the per-step solve times that the quantiles are taken
/// from: those are kept unless [`MpcStats::keep_step_times`] turns them off (a training filter
/// steps every env step of a run, 1e7 of them at the protocol's budget).
#[derive(Debug, Clone, Serialize)]
#[non_exhaustive]
pub struct MpcStats {
    /// Control steps recorded.
    pub steps: usize,
    /// Each step's [`MpcOutcome::solve_ms`], in order, while step times are kept (see
    /// [`MpcStats::keep_step_times`]; empty otherwise).
    pub solve_ms: Vec<f64>,
    /// [`MpcOutcome::solve_ms`] summed over every recorded step.
    pub solve_ms_sum: f64,
    /// The largest [`MpcOutcome::solve_ms`] recorded.
    pub solve_ms_max: f64,
    /// Whether [`MpcStats::record`] appends to [`MpcStats::solve_ms`].
    pub keeps_step_times: bool,
    /// [`MpcOutcome::qp_ms`] summed over steps (a sum, not a per-step record: a training filter
    /// records every env step of a run).
    pub qp_ms_sum: f64,
    /// SQP iterations (QPs solved), summed over steps.
    pub sqp_iterations: usize,
    /// Clarabel's interior-point iterations, summed over every QP.
    pub qp_iterations: u64,
    /// Steps ending in [`MpcStatus::FallbackQp`].
    pub fallback_qp: usize,
    /// Steps ending in [`MpcStatus::FallbackNonFinite`].
    pub fallback_non_finite: usize,
    /// Steps ending in [`MpcStatus::FallbackTimeBudget`].
    pub fallback_time_budget: usize,
    /// Steps ending in [`MpcStatus::AlreadySafe`] (the policy's plan passed unchanged).
    pub already_safe: usize,
    /// Line searches that found no step lowering the merit (the last accepted plan applied).
    pub line_search_stalled: usize,
    /// Steps the filter did not make safe in its own model: fallbacks, and plans applied with a
    /// predicted violation of a constraint (a stalled line search, a slack the QP had to use).
    pub predicted_unsafe: usize,
    /// Steps whose applied action differs from the policy's (‖Δa‖ > 1e-9).
    pub interventions: usize,
    /// Sum over steps of [`MpcOutcome::action_change`].
    pub action_change_sum: f64,
}

impl Default for MpcStats {
    fn default() -> Self {
        Self {
            steps: 0,
            solve_ms: Vec::new(),
            solve_ms_sum: 0.0,
            solve_ms_max: 0.0,
            keeps_step_times: true,
            qp_ms_sum: 0.0,
            sqp_iterations: 0,
            qp_iterations: 0,
            fallback_qp: 0,
            fallback_non_finite: 0,
            fallback_time_budget: 0,
            already_safe: 0,
            line_search_stalled: 0,
            predicted_unsafe: 0,
            interventions: 0,
            action_change_sum: 0.0,
        }
    }
}

impl MpcStats {
    /// Whether to keep each step's solve time for [`MpcStats::quantile_ms`] (on by default).
    /// Turning it off drops the times kept so far; the sums, the maximum and the counts go on.
    pub fn keep_step_times(&mut self, keep: bool) {
        self.keeps_step_times = keep;
        if !keep {
            self.solve_ms = Vec::new();
        }
    }

    /// Adds one control step's outcome.
    pub fn record(&mut self, o: &MpcOutcome) {
        self.steps += 1;
        if self.keeps_step_times {
            self.solve_ms.push(o.solve_ms);
        }
        self.solve_ms_sum += o.solve_ms;
        self.solve_ms_max = self.solve_ms_max.max(o.solve_ms);
        self.qp_ms_sum += o.qp_ms;
        self.sqp_iterations += o.sqp_iterations;
        self.qp_iterations += u64::from(o.qp_iterations);
        let change = o.action_change();
        self.action_change_sum += change;
        self.interventions += usize::from(change > 1e-9);
        self.predicted_unsafe += usize::from(o.status.is_fallback() || o.predicted_violation > 0.0);
        match o.status {
            MpcStatus::FallbackQp => self.fallback_qp += 1,
            MpcStatus::FallbackNonFinite => self.fallback_non_finite += 1,
            MpcStatus::FallbackTimeBudget => self.fallback_time_budget += 1,
            MpcStatus::AlreadySafe => self.already_safe += 1,
            MpcStatus::LineSearchStalled => self.line_search_stalled += 1,
            _ => {}
        }
    }
    /// Steps that applied a fallback action, of any kind.
    pub fn fallbacks(&self) -> usize {
        self.fallback_qp + self.fallback_non_finite + self.fallback_time_budget
    }
    /// The `q`-quantile (0..1) of the solve times, nearest rank; `None` unless every recorded
    /// step's time was kept (see [`MpcStats::keep_step_times`]: a quantile over some of the
    /// steps would pass for one over all of them).
    pub fn try_quantile_ms(&self, q: f64) -> Option<f64> {
        (self.solve_ms.len() == self.steps).then(|| quantile(&self.solve_ms, q))
    }
    /// The `q`-quantile (0..1) of the solve times, nearest rank (0 with none kept; see
    /// [`MpcStats::try_quantile_ms`] to tell the two apart).
    pub fn quantile_ms(&self, q: f64) -> f64 {
        self.try_quantile_ms(q).unwrap_or(0.0)
    }
    /// Mean solve time per recorded step (0 with none).
    pub fn mean_ms(&self) -> f64 {
        self.solve_ms_sum / self.steps.max(1) as f64
    }
    /// The share of the steps' summed time spent in their QPs (0 with no time recorded).
    pub fn qp_share(&self) -> f64 {
        let total = self.solve_ms_sum;
        if total > 0.0 {
            self.qp_ms_sum / total
        } else {
            0.0
        }
    }
    /// SQP iterations per control step.
    pub fn mean_iterations(&self) -> f64 {
        self.sqp_iterations as f64 / self.steps.max(1) as f64
    }
    /// Interior-point iterations per QP solved.
    pub fn mean_qp_iterations(&self) -> f64 {
        self.qp_iterations as f64 / self.sqp_iterations.max(1) as f64
    }
    /// Mean `‖action − policy_action‖₂` per control step.
    pub fn mean_action_change(&self) -> f64 {
        self.action_change_sum / self.steps.max(1) as f64
    }
}

/// The `q`-quantile (0..1) of `values`, nearest rank (as [`MpcStats::quantile_ms`] takes it); 0
/// for none.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}
