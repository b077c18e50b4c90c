//! One SQP iteration's QP in condensed form (the states eliminated), solved by Clarabel.
//!
//! Variables `x = (d, σ)`: the step `d ∈ R^{T·A}` on the action sequence `ū` (or, with move
//! blocking, one `A`-vector per block of stages, `R^{B·A}`) and, in filter mode, one slack
//! `σ_t ≥ 0` per stage. Along the current rollout the stage-`t` velocity is linear in `d`:
//! `v_t ≈ v̄_t + G_t d`, with `G_t` zero beyond stage `t`'s own block.
//!
//! Filter: `min Σ_t w_t‖ū_t + d_t − r_t‖² + μ Σ_t ‖d_t‖² + ρ Σσ_t + ½ε Σσ_t²` (`d_t` stage
//! `t`'s block's step) subject to the limit on
//! `v̄_t + G_t d` relaxed by `σ_t` and `−1 ≤ ū + d ≤ 1`, optionally with the task reward's
//! economic term `−β Σ_t (v_t[0] − c‖ū_t + d_t‖²)`. The Hessian is diagonal.
//! Paper: `min Σ_t ‖v̄_t + G_t d‖² + μ Σ_t ‖d_t‖²` subject to the action box only (Gauss–Newton on the
//! predicted squared speed); the Hessian is dense.

use clarabel::solver::{SolverStatus, SupportedConeT};

use super::constraint::{LimitKind, StateBound, VelocityLimit};
use super::linalg::Matrix;
pub use super::qp_solver::QpWorkspace;
use super::qp_solver::Triplets;

/// The data of one condensed QP.
#[derive(Debug, Clone)]
pub struct CondensedQp<'a> {
    /// `T`: the number of stages.
    pub horizon: usize,
    /// `A`: the joint action's length per stage.
    pub action_dim: usize,
    /// Each stage's block of the step (`MpcSettings::stage_blocks`): the QP's step `d` has one
    /// `A`-vector per block, which every stage of the block takes (`0, 1, …, T − 1`: one per
    /// stage). Nondecreasing from 0 in steps of at most one.
    pub block_of: &'a [usize],
    /// Current iterate `ū`, `T·A`.
    pub actions: &'a [f64],
    /// Reference (the policy's actions), `T·A`.
    pub reference: &'a [f64],
    /// Stage weights `w_t`, `T`.
    pub weights: &'a [f64],
    /// `v̄_t`, `V` entries per stage, stage after stage (`T·V`).
    pub velocity: &'a [f64],
    /// `V`: the velocity components per stage.
    pub velocity_dim: usize,
    /// `G_t = ∂v_t/∂d` (`V × B·A` for `B` blocks) per stage.
    pub sensitivity: &'a [Matrix],
    /// The velocity limit every stage must meet (up to its slack; filter mode only).
    pub limit: VelocityLimit,
    /// Linear bounds on predicted state components, sharing stage `t`'s slack.
    pub state_bounds: &'a [StateBound],
    /// Per stage: `s̄_{t+1}` at the bounded components (in `state_bounds` order).
    pub bounded_states: &'a [Vec<f64>],
    /// Per stage: their sensitivities to the step, one row per bound (`∂s_{t+1}[i]/∂d`).
    pub state_sensitivity: &'a [Matrix],
    /// Lower side of the action box on `ū + d` (every entry).
    pub action_low: f64,
    /// Upper side of the action box on `ū + d` (every entry).
    pub action_high: f64,
    /// `μ`: the proximal weight on `Σ_t ‖d_t‖²` (a block's step counted once per stage it
    /// moves), keeping the step near the current iterate.
    pub proximal_weight: f64,
    /// Per stage: `ρ_t`, the linear penalty on the slack `σ_t`.
    pub slack_penalty: &'a [f64],
    /// Per stage: `ε_t`, the quadratic penalty `½ε_t σ_t²` (keeps the Hessian positive
    /// definite in the slacks).
    pub slack_quadratic: &'a [f64],
    /// The economic term: `−β Σ_t (v_t[0] − c‖a_t‖²)`, the task's own reward (forward velocity
    /// less control cost) predicted over the horizon. `β = 0` is the pure filter.
    pub reward_weight: f64,
    /// `c`: the task's control-cost weight in the economic term.
    pub ctrl_cost_weight: f64,
}

/// What Clarabel returned, in our terms.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The step `d`, one `A`-vector per block (`T·A` without move blocking).
    pub step: Vec<f64>,
    /// The slacks `σ_t`, one per stage (empty in paper mode).
    pub slack: Vec<f64>,
    /// `½xᵀPx + qᵀx` at the solution.
    pub objective: f64,
    /// Clarabel's interior-point iterations.
    pub iterations: u32,
    /// `Solved` or `AlmostSolved`.
    pub status: SolverStatus,
}

/// A dense linear form `g·d` of stage `stage` that two rows bound: `±(value + g·d) − σ ≤ side`.
struct Lifted<'a> {
    stage: usize,
    gradient: &'a [f64],
    value: f64,
    /// The right-hand sides of the `+` and the `−` row.
    sides: [f64; 2],
}

/// Clarabel's status when it produced no usable solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("Clarabel: {0:?}")]
pub struct QpFailure(pub String);

/// Tolerances and limits for Clarabel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSolverSettings {
    /// Clarabel's absolute and relative gap tolerance and its feasibility tolerance.
    pub tolerance: f64,
    /// Clarabel's iteration cap.
    pub max_iterations: u32,
    /// Clarabel's iterative refinement of each KKT solve.
    pub iterative_refinement: bool,
}

/// The length of a QP's step under the block layout `block_of` (one `A`-vector per block).
pub(super) fn step_len(block_of: &[usize], action_dim: usize) -> usize {
    block_of.last().map_or(0, |b| (b + 1) * action_dim)
}

impl CondensedQp<'_> {
    /// `block_of` as its doc asks (one entry per stage, from 0, rising by 0 or 1), so that every
    /// step entry moves at least one stage: a malformed one is an error, not a panic or a step
    /// entry with no cost and no bound.
    /// The plan's entries (`actions`, `reference`) must be `T·A` long for the same reason.
    fn check_blocks(&self) -> Result<(), QpFailure> {
        let b = self.block_of;
        let rises = b.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1);
        if b.len() != self.horizon || b.first() != Some(&0) || !rises {
            return Err(QpFailure(format!(
                "block_of {b:?}: want one block per stage of the horizon {}, from 0, rising by 0 or 1",
                self.horizon
            )));
        }
        let plan = self.horizon * self.action_dim;
        if self.actions.len() != plan || self.reference.len() != plan {
            return Err(QpFailure(format!(
                "actions and reference have {} and {} entries, want T·A = {plan}",
                self.actions.len(),
                self.reference.len()
            )));
        }
        Ok(())
    }

    /// The step's length, `B·A`.
    fn n_step(&self) -> usize {
        step_len(self.block_of, self.action_dim)
    }

    /// The step entries stage `t`'s linearised forms can depend on: those of its block and
    /// the ones before.
    fn cols(&self, t: usize) -> usize {
        (self.block_of[t] + 1) * self.action_dim
    }

    /// The step entry that stage-action entry `k` (of `T·A`) moves with.
    fn step_index(&self, k: usize) -> usize {
        self.block_of[k / self.action_dim] * self.action_dim + k % self.action_dim
    }

    /// Stage `t`'s `v̄_t`.
    fn stage_velocity(&self, t: usize) -> &[f64] {
        &self.velocity[t * self.velocity_dim..(t + 1) * self.velocity_dim]
    }

    /// Action box rows `d_j ≤ high − ū_i` and `−d_j ≤ ū_i − low` for every stage entry `i` that
    /// moves with step entry `j` (the tightest of a block's), appended to `a` and `b`.
    fn box_rows(&self, a: &mut Triplets, b: &mut Vec<f64>) {
        let mut room = vec![(f64::INFINITY, f64::INFINITY); self.n_step()];
        for (k, &u) in self.actions.iter().enumerate() {
            let r = &mut room[self.step_index(k)];
            *r = (r.0.min(self.action_high - u), r.1.min(u - self.action_low));
        }
        for (j, (up, down)) in room.into_iter().enumerate() {
            a.push(b.len(), j, 1.0);
            b.push(up);
            a.push(b.len(), j, -1.0);
            b.push(down);
        }
    }

    /// The dense linear forms `g·d` that two rows share (the two sides of `|v_t| ≤ limit`, both
    /// sides of a two-sided state bound): each gets a variable `y = g·d` of its own, defined by
    /// one equality row, so the dense gradient enters the KKT matrix once instead of twice and
    /// the two inequalities are sparse rows on `y`. Same QP, about half the dense rows.
    fn lifted_forms(&self) -> Vec<Lifted<'_>> {
        let mut forms = Vec::with_capacity(self.horizon * (1 + self.state_bounds.len()));
        for t in 0..self.horizon {
            if self.limit.kind == LimitKind::Abs {
                forms.push(Lifted {
                    stage: t,
                    gradient: self.sensitivity[t].row(0),
                    value: self.stage_velocity(t)[0],
                    sides: [self.limit.limit, self.limit.limit],
                });
            }
            for (k, bound) in self.state_bounds.iter().enumerate() {
                if bound.high.is_finite() && bound.low.is_finite() {
                    forms.push(Lifted {
                        stage: t,
                        gradient: self.state_sensitivity[t].row(k),
                        value: self.bounded_states[t][k],
                        sides: [bound.high, -bound.low],
                    });
                }
            }
        }
        forms
    }

    /// State-bound rows `±(s̄ + G_s d) − σ_t ≤ ±bound` for a bound with one finite side (a
    /// two-sided bound is a [`Lifted`] form).
    fn one_sided_state_bound_rows(&self, a: &mut Triplets, b: &mut Vec<f64>) {
        let n = self.n_step();
        for t in 0..self.horizon {
            for (k, bound) in self.state_bounds.iter().enumerate() {
                if bound.high.is_finite() && bound.low.is_finite() {
                    continue;
                }
                let s = self.bounded_states[t][k];
                let g = self.state_sensitivity[t].row(k);
                for (sign, side) in [(1.0, bound.high), (-1.0, -bound.low)] {
                    if !side.is_finite() {
                        continue;
                    }
                    for (j, &gj) in g.iter().enumerate().take(self.cols(t)) {
                        a.push(b.len(), j, sign * gj);
                    }
                    a.push(b.len(), n + t, -1.0);
                    b.push(side - sign * s);
                }
            }
        }
    }

    /// Solves the filter QP.
    pub fn solve_filter(
        &self,
        solver: QpSolverSettings,
        workspace: &mut QpWorkspace,
    ) -> Result<QpSolution, QpFailure> {
        self.check_blocks()?;
        let (t_len, n) = (self.horizon, self.n_step());
        let lifted = self.lifted_forms();
        // x = (d, σ, y): the step, the stage slacks, the lifted forms.
        let nx = n + t_len + lifted.len();
        let mut p = Triplets::with_capacity(nx);
        let mut q = vec![0.0; nx];
        let (beta, c) = (self.reward_weight, self.ctrl_cost_weight);
        let mut diagonal = vec![0.0; n];
        for (k, (&u, &r)) in self.actions.iter().zip(self.reference).enumerate() {
            let (w, j) = (self.weights[k / self.action_dim], self.step_index(k));
            diagonal[j] += 2.0 * (w + self.proximal_weight + beta * c);
            q[j] += 2.0 * w * (u - r) + 2.0 * beta * c * u;
        }
        for (j, &d) in diagonal.iter().enumerate() {
            p.push(j, j, d);
        }
        if beta != 0.0 {
            for g in self.sensitivity {
                q.iter_mut().zip(g.row(0)).for_each(|(q, g)| *q -= beta * g);
            }
        }
        for t in 0..t_len {
            p.push(n + t, n + t, self.slack_quadratic[t]);
            q[n + t] = self.slack_penalty[t];
        }
        let hint = workspace.sizes();
        let (mut a, mut b) = (Triplets::with_capacity(hint.0), Vec::with_capacity(hint.1));
        let cols = |t: usize| self.cols(t);
        let y = |f: usize| n + t_len + f;
        // Equality rows: g·d − y = 0.
        for (f, form) in lifted.iter().enumerate() {
            let row = b.len();
            for (j, &gj) in form.gradient.iter().enumerate().take(cols(form.stage)) {
                a.push(row, j, gj);
            }
            a.push(row, y(f), -1.0);
            b.push(0.0);
        }
        let zero = b.len();
        self.box_rows(&mut a, &mut b);
        for t in 0..t_len {
            a.push(b.len(), n + t, -1.0);
            b.push(0.0);
        }
        // The lifted forms' two sides: ±(value + y) − σ ≤ side.
        for (f, form) in lifted.iter().enumerate() {
            for (sign, side) in [1.0, -1.0].into_iter().zip(form.sides) {
                a.push(b.len(), y(f), sign);
                a.push(b.len(), n + form.stage, -1.0);
                b.push(side - sign * form.value);
            }
        }
        // The one-sided limit: v̄ + G d − σ ≤ limit.
        if self.limit.kind == LimitKind::Upper {
            for t in 0..t_len {
                let g = self.sensitivity[t].row(0);
                for (j, &gj) in g.iter().enumerate().take(cols(t)) {
                    a.push(b.len(), j, gj);
                }
                a.push(b.len(), n + t, -1.0);
                b.push(self.limit.limit - self.stage_velocity(t)[0]);
            }
        }
        self.one_sided_state_bound_rows(&mut a, &mut b);
        let nonneg = b.len() - zero;
        let mut cones = Vec::with_capacity(2 + t_len);
        if zero > 0 {
            cones.push(SupportedConeT::ZeroConeT(zero));
        }
        cones.push(SupportedConeT::NonnegativeConeT(nonneg));
        if self.limit.kind == LimitKind::Norm {
            // (limit + σ_t, v̄_t + G_t d) ∈ SOC: s = b − A x.
            for t in 0..t_len {
                a.push(b.len(), n + t, -1.0);
                b.push(self.limit.limit);
                for (k, vk) in self.stage_velocity(t).iter().enumerate() {
                    let g = self.sensitivity[t].row(k);
                    let row = b.len();
                    for (j, &gj) in g.iter().enumerate().take(cols(t)) {
                        a.push(row, j, -gj);
                    }
                    b.push(*vk);
                }
                cones.push(SupportedConeT::SecondOrderConeT(1 + self.velocity_dim));
            }
        }
        let m = b.len();
        let sol = workspace.solve(p, q, a, (m, nx), b, &cones, solver)?;
        Ok(QpSolution {
            step: sol.0[..n].to_vec(),
            slack: sol.0[n..n + t_len].to_vec(),
            objective: sol.1,
            iterations: sol.2,
            status: sol.3,
        })
    }

    /// Solves the paper-mode QP (Gauss–Newton on Σ‖v_t‖², box only).
    pub fn solve_paper(
        &self,
        solver: QpSolverSettings,
        workspace: &mut QpWorkspace,
    ) -> Result<QpSolution, QpFailure> {
        self.check_blocks()?;
        let n = self.n_step();
        let mut hess = Matrix::zeros(n, n);
        let mut q = vec![0.0; n];
        let stages = self.velocity.chunks_exact(self.velocity_dim.max(1));
        for (g, v) in self.sensitivity.iter().zip(stages) {
            for (k, vk) in v.iter().enumerate().take(g.rows) {
                let row = g.row(k);
                for (i, &ri) in row.iter().enumerate() {
                    if ri == 0.0 {
                        continue;
                    }
                    q[i] += 2.0 * ri * vk;
                    for (j, &rj) in row.iter().enumerate().skip(i) {
                        hess.data[i * n + j] += 2.0 * ri * rj;
                    }
                }
            }
        }
        // μ‖d_t‖² on every stage: a block's step counts once per stage it moves.
        let mut stages_moved = vec![0.0; n];
        (0..self.actions.len()).for_each(|k| stages_moved[self.step_index(k)] += 1.0);
        let mut p = Triplets::with_capacity(n * (n + 1) / 2);
        for (j, &moved) in stages_moved.iter().enumerate() {
            for i in 0..=j {
                let mut v = hess.get(i, j);
                if i == j {
                    v += 2.0 * self.proximal_weight * moved;
                }
                p.push(i, j, v);
            }
        }
        let (mut a, mut b) = (Triplets::with_capacity(2 * n), Vec::with_capacity(2 * n));
        self.box_rows(&mut a, &mut b);
        let m = b.len();
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let sol = workspace.solve(p, q, a, (m, n), b, &cones, solver)?;
        Ok(QpSolution {
            step: sol.0,
            slack: Vec::new(),
            objective: sol.1,
            iterations: sol.2,
            status: sol.3,
        })
    }
}
