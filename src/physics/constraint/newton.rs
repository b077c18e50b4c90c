//! MuJoCo's primal Newton solver for the constrained acceleration (`docs/src/mujoco-contacts-spec.md` §5–6;
//! `mj_solNewton`, `PrimalSearch`, `updateBracket`), written to reproduce its iterates, not only
//! its limit: the same warm-start choice, termination tests and bracketing line search.
//!
//! The problem is `min_a ½ (a − a_s)ᵀ M (a − a_s) + Σ_i ½ D_i min(0, J_i a − aref_i)²`, strictly
//! convex and piecewise quadratic, so its minimiser is unique; MuJoCo stops at a scaled
//! tolerance, and following its steps tracks it far closer than any other exact solver would.

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

use super::SolverSettings;
use super::dense::{dot, mat_t_vec, mat_vec, norm};
use super::impedance::MIN_VAL;
use super::rows::Rows;
use super::tree_ldl::{DofTree, TreeLdl};

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolveStatus {
    /// No constraint rows: the acceleration is the unconstrained one.
    Unconstrained,
    /// A termination test passed after this many Newton iterations.
    Converged(usize),
    /// The line search made no progress after this many iterations.
    Stalled(usize),
    /// The iteration limit was reached.
    IterationLimit,
    /// The Hessian could not be factorised (non-finite inputs); the acceleration is the
    /// unconstrained one.
    Singular,
}

/// One line-search evaluation: step, cost change, first and second derivative.
#[derive(Debug, Clone, Copy)]
struct Point {
    alpha: f64,
    cost: f64,
    d0: f64,
    d1: f64,
}

/// Reusable buffers; solves allocate nothing once sized.
#[derive(Debug, Clone, Default)]
pub struct NewtonSolver {
    jar: Vec<f64>,
    force: Vec<f64>,
    jv: Vec<f64>,
    grad: Vec<f64>,
    mgrad: Vec<f64>,
    search: Vec<f64>,
    ma: Vec<f64>,
    mv: Vec<f64>,
    tmp: Vec<f64>,
    hess: Vec<f64>,
    hess_ldl: TreeLdl,
    /// The active rows `hess_ldl` was factored for, within the current solve: `H` depends on
    /// `M` and the active set alone, so an iteration that keeps the set keeps the factor
    /// (MuJoCo updates it incrementally for the rows that changed; none changed is the common
    /// case near convergence).
    hess_active: Vec<bool>,
    hess_valid: bool,
}

/// The line search's view of one direction.
struct Line<'a> {
    d: &'a [f64],
    jaref: &'a [f64],
    jv: &'a [f64],
    qg1: f64,
    qg2: f64,
    c0: f64,
    evals: usize,
}

impl Line<'_> {
    fn eval(&mut self, alpha: f64) -> Point {
        self.evals += 1;
        let (mut cost, mut d0, mut d1) = (
            alpha * alpha * self.qg2 + alpha * self.qg1,
            2.0 * alpha * self.qg2 + self.qg1,
            2.0 * self.qg2,
        );
        for i in 0..self.d.len() {
            let x = self.jaref[i] + alpha * self.jv[i];
            if x < 0.0 {
                cost += 0.5 * self.d[i] * x * x;
                d0 += self.d[i] * x * self.jv[i];
                d1 += self.d[i] * self.jv[i] * self.jv[i];
            }
        }
        Point {
            alpha,
            cost: cost - self.c0,
            d0,
            d1: if d1 <= 0.0 { MIN_VAL } else { d1 },
        }
    }

    fn newton_from(&mut self, p: &Point) -> Point {
        self.eval(p.alpha - p.d0 / p.d1)
    }
}

/// Moves `p` to a candidate whose derivative has the same sign and a smaller magnitude;
/// returns whether it moved (MuJoCo's `updateBracket`).
fn update_bracket(p: &mut Point, candidates: &[Point; 3]) -> bool {
    let mut moved = false;
    for c in candidates {
        if (p.d0 < 0.0 && c.d0 < 0.0 && p.d0 < c.d0) || (p.d0 > 0.0 && c.d0 > 0.0 && p.d0 > c.d0) {
            *p = *c;
            moved = true;
        }
    }
    moved
}

/// Exact line search on the piecewise quadratic; returns (step, improvement).
fn line_search(line: &mut Line, snorm: f64, scale: f64, tol: f64, max_evals: usize) -> (f64, f64) {
    if snorm < MIN_VAL {
        return (0.0, 0.0);
    }
    let gtol = tol * snorm / scale;
    let p0 = line.eval(0.0);
    let mut p1 = line.newton_from(&p0);
    if p1.d0.abs() < gtol && (p1.alpha == 0.0 || p1.cost < 0.0) {
        return (p1.alpha, -p1.cost);
    }
    let dir = if p1.d0 < 0.0 { 1.0 } else { -1.0 };
    let mut p2 = p0;
    while p1.d0 * dir <= -gtol && line.evals < max_evals {
        p2 = p1;
        p1 = line.newton_from(&p1);
        if p1.d0.abs() < gtol && p1.cost < 0.0 {
            return (p1.alpha, -p1.cost);
        }
    }
    if line.evals >= max_evals {
        return (p1.alpha, -p1.cost);
    }
    let mut p2next = p1;
    let mut p1next = line.newton_from(&p1);
    while line.evals < max_evals {
        let pmid = line.eval(0.5 * (p1.alpha + p2.alpha));
        let candidates = [p1next, p2next, pmid];
        let best = candidates
            .iter()
            .filter(|c| c.d0.abs() < gtol)
            .fold(None::<Point>, |b, c| match b {
                Some(b) if b.cost <= c.cost => Some(b),
                _ => Some(*c),
            });
        if let Some(b) = best {
            return (b.alpha, -b.cost);
        }
        let moved1 = update_bracket(&mut p1, &candidates);
        if moved1 {
            p1next = line.newton_from(&p1);
        }
        let moved2 = update_bracket(&mut p2, &candidates);
        if moved2 {
            p2next = line.newton_from(&p2);
        }
        if !moved1 && !moved2 {
            return (pmid.alpha, -pmid.cost);
        }
    }
    if p1.cost <= p2.cost && p1.cost < 0.0 {
        return (p1.alpha, -p1.cost);
    }
    if p2.cost <= p1.cost && p2.cost < 0.0 {
        return (p2.alpha, -p2.cost);
    }
    (0.0, 0.0)
}

impl NewtonSolver {
    /// Solves for `qacc` (and the row forces, left in [`Self::force`]).
    /// `m` is the mass matrix on the pattern of the dof tree `tree`, `m_ldl` its factor,
    /// `a_s = M⁻¹ f_s` the unconstrained acceleration, `warm` MuJoCo's `qacc_warmstart`.
    /// Every row must touch the dofs of one chain of `tree` (a contact on one body, a limit on
    /// one dof), so that the Hessian `M + Σ D_i J_iᵀ J_i` keeps the tree's pattern and its
    /// factorisation stays sparse.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        m: &[f64],
        m_ldl: &TreeLdl,
        tree: &DofTree,
        a_s: &[f64],
        f_s: &[f64],
        rows: &Rows,
        warm: Option<&[f64]>,
        settings: &SolverSettings,
        qacc: &mut [f64],
    ) -> SolveStatus {
        let (nv, n) = (a_s.len(), rows.len());
        qacc.copy_from_slice(a_s);
        self.force.clear();
        self.force.resize(n, 0.0);
        if n == 0 {
            return SolveStatus::Unconstrained;
        }
        for v in [
            &mut self.grad,
            &mut self.mgrad,
            &mut self.search,
            &mut self.ma,
            &mut self.mv,
            &mut self.tmp,
        ] {
            v.resize(nv, 0.0);
        }
        self.jar.resize(n, 0.0);
        self.jv.resize(n, 0.0);
        self.hess.resize(nv * nv, 0.0);
        self.hess_valid = false;
        let scale = 1.0 / (0..nv).map(|k| m[k * nv + k]).sum::<f64>();
        let tol = settings.tolerance;

        if let Some(w) = warm.filter(|_| settings.warmstart) {
            // Keep the warm start unless the unconstrained acceleration is cheaper.
            self.residual(rows, a_s);
            let cost_smooth = self.constraint_cost(rows);
            if self.total_cost(m, a_s, f_s, rows, w) <= cost_smooth {
                qacc.copy_from_slice(w);
            }
        }
        self.gradient(m, f_s, rows, qacc);
        self.mgrad.copy_from_slice(&self.grad);
        m_ldl.solve(tree, &mut self.mgrad);
        let gradient_small = scale * norm(&self.grad) < tol;
        if gradient_small && (0.5 * scale * dot(&self.grad, &self.mgrad)).max(0.0) < tol {
            return SolveStatus::Converged(0);
        }
        if !self.hessian_step(m, tree, rows) {
            qacc.copy_from_slice(a_s);
            return SolveStatus::Singular;
        }
        if gradient_small && (0.5 * scale * dot(&self.grad, &self.mgrad)).max(0.0) < tol {
            return SolveStatus::Converged(0);
        }
        for k in 0..nv {
            self.search[k] = -self.mgrad[k];
        }
        for it in 1..=settings.iterations {
            // Line quantities along `search` from `qacc`.
            mat_vec(m, qacc, &mut self.ma);
            mat_vec(m, &self.search, &mut self.mv);
            mat_vec(&rows.jac, &self.search, &mut self.jv);
            let c0: f64 = (0..n)
                .filter(|&i| self.jar[i] < 0.0)
                .map(|i| 0.5 * rows.d[i] * self.jar[i] * self.jar[i])
                .sum();
            let mut line = Line {
                d: &rows.d,
                jaref: &self.jar,
                jv: &self.jv,
                qg1: dot(&self.search, &self.ma) - dot(f_s, &self.search),
                qg2: 0.5 * dot(&self.search, &self.mv),
                c0,
                evals: 0,
            };
            let (alpha, gain) = line_search(
                &mut line,
                norm(&self.search),
                scale,
                tol * settings.ls_tolerance,
                settings.ls_iterations,
            );
            if alpha == 0.0 {
                return SolveStatus::Stalled(it - 1);
            }
            for k in 0..nv {
                qacc[k] += alpha * self.search[k];
            }
            self.gradient(m, f_s, rows, qacc);
            if !self.hessian_step(m, tree, rows) {
                qacc.copy_from_slice(a_s);
                return SolveStatus::Singular;
            }
            let improvement = scale * gain;
            let gradient = scale * norm(&self.grad);
            let decrement = (0.5 * scale * dot(&self.grad, &self.mgrad)).max(0.0);
            if (improvement > 0.0 && improvement < tol) || gradient < tol || decrement < tol {
                return SolveStatus::Converged(it);
            }
            for k in 0..nv {
                self.search[k] = -self.mgrad[k];
            }
        }
        SolveStatus::IterationLimit
    }

    /// Row forces `f_i = D_i max(0, aref_i − J_i a)` at the last solution.
    pub fn force(&self) -> &[f64] {
        &self.force
    }

    /// `jar = J a − aref`.
    fn residual(&mut self, rows: &Rows, a: &[f64]) {
        mat_vec(&rows.jac, a, &mut self.jar);
        for (j, r) in self.jar.iter_mut().zip(&rows.aref) {
            *j -= r;
        }
    }

    fn constraint_cost(&self, rows: &Rows) -> f64 {
        self.jar
            .iter()
            .zip(&rows.d)
            .filter(|(j, _)| **j < 0.0)
            .map(|(j, d)| 0.5 * d * j * j)
            .sum()
    }

    fn total_cost(&mut self, m: &[f64], a_s: &[f64], f_s: &[f64], rows: &Rows, a: &[f64]) -> f64 {
        self.residual(rows, a);
        mat_vec(m, a, &mut self.tmp);
        let gauss: f64 = (0..a.len())
            .map(|k| 0.5 * (self.tmp[k] - f_s[k]) * (a[k] - a_s[k]))
            .sum();
        gauss + self.constraint_cost(rows)
    }

    /// Residual, forces and gradient `M a − f_s − Jᵀ f` at `a`.
    fn gradient(&mut self, m: &[f64], f_s: &[f64], rows: &Rows, a: &[f64]) {
        self.residual(rows, a);
        for i in 0..rows.len() {
            self.force[i] = if self.jar[i] < 0.0 {
                -rows.d[i] * self.jar[i]
            } else {
                0.0
            };
        }
        mat_t_vec(&rows.jac, &self.force, &mut self.tmp);
        mat_vec(m, a, &mut self.grad);
        for k in 0..a.len() {
            self.grad[k] -= f_s[k] + self.tmp[k];
        }
    }

    /// `mgrad = H⁻¹ grad` with `H = M + Σ_active D_i J_iᵀ J_i`; `false` if `H` is not SPD.
    fn hessian_step(&mut self, m: &[f64], tree: &DofTree, rows: &Rows) -> bool {
        let same_active = self.hess_valid
            && self.hess_active.len() == rows.len()
            && self
                .hess_active
                .iter()
                .zip(&self.jar)
                .all(|(&a, &j)| a == (j < 0.0));
        if !same_active && !self.factor_hessian(m, tree, rows) {
            return false;
        }
        self.mgrad.copy_from_slice(&self.grad);
        self.hess_ldl.solve(tree, &mut self.mgrad);
        true
    }

    /// Builds and factors `H` for the rows active at `jar`.
    fn factor_hessian(&mut self, m: &[f64], tree: &DofTree, rows: &Rows) -> bool {
        let nv = self.grad.len();
        self.hess.copy_from_slice(m);
        for i in 0..rows.len() {
            if self.jar[i] < 0.0 {
                let row = &rows.jac[i * nv..(i + 1) * nv];
                let d = rows.d[i];
                // `max(1)`: a model without dofs has empty rows (chunks of 0 would panic).
                for (r, (h_row, &j_r)) in self.hess.chunks_exact_mut(nv.max(1)).zip(row).enumerate()
                {
                    if j_r != 0.0 {
                        let s = d * j_r;
                        for (h, &j_c) in h_row[..=r].iter_mut().zip(row) {
                            *h += s * j_c;
                        }
                    }
                }
            }
        }
        // Only the lower triangle is read by the factorisation.
        debug_assert!(
            tree.holds_pattern_lower(&self.hess),
            "a constraint row couples two branches of the dof tree"
        );
        self.hess_active.clear();
        self.hess_active.extend(self.jar.iter().map(|&j| j < 0.0));
        self.hess_valid = self.hess_ldl.factor(tree, &self.hess);
        self.hess_valid
    }
}
