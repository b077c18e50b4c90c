//! What a condensed QP reads of a linearised plan: a few output rows per stage, differentiated
//! by every earlier action of the plan.
//!
//! The QP sees stage `t`'s velocity components and bounded state entries, `R` rows of the
//! `S + V` a model predicts, as functions of the plan's actions `u_0..u_t`. A model that knows
//! only its stage Jacobians gets them by the adjoint recursion (the default of
//! [`super::Dynamics::plan_sensitivity`]); a model that can take vector–Jacobian products (the
//! learned predictor: one backward pass per row and stage) computes them without forming the
//! `(S + V) × (S + A)` Jacobians: at `T = 10`, 55 backward rows through the network instead of
//! 180 on HalfCheetah.

use super::dynamics::{Linearization, Prediction};
use super::{MpcError, MpcResult};

/// A plan's predictions and the sensitivities of chosen output rows of every stage to the plan's
/// actions. For stage `t` and the `j`-th requested row `r` (an index into the stage's `(s', v)`:
/// `r < S` a next-state entry, `S + c` velocity component `c`), [`PlanSensitivity::row`] holds
/// `∂o_{t,r}/∂u_k` for every stage `k` of the plan, `T·A` entries (zero for `k > t`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanSensitivity {
    /// Stage by stage, the predictions along the plan.
    pub predictions: Vec<Prediction>,
    stages: usize,
    rows: usize,
    action_dim: usize,
    gradients: Vec<f64>,
    /// The stage Jacobians the default (adjoint) computation works from, and its adjoint
    /// buffers, kept for reuse.
    pub(super) linearizations: Vec<Linearization>,
    adjoint: Vec<f64>,
    next_adjoint: Vec<f64>,
}

impl PlanSensitivity {
    /// `T`, the plan's stages.
    pub fn stages(&self) -> usize {
        self.stages
    }
    /// `R`, the rows per stage.
    pub fn rows_per_stage(&self) -> usize {
        self.rows
    }
    /// Stage `t`'s `j`-th row: `T·A` entries, `∂o_{t,r}/∂u_k` at `k·A..(k + 1)·A`.
    pub fn row(&self, t: usize, j: usize) -> &[f64] {
        let width = self.stages * self.action_dim;
        let start = (t * self.rows + j) * width;
        &self.gradients[start..start + width]
    }
    /// [`PlanSensitivity::row`], writable.
    pub fn row_mut(&mut self, t: usize, j: usize) -> &mut [f64] {
        let width = self.stages * self.action_dim;
        let start = (t * self.rows + j) * width;
        &mut self.gradients[start..start + width]
    }
    /// Shapes the buffers for `stages` stages of `rows` rows over `action_dim` actions, all
    /// gradients zero; the predictions are resized (their buffers kept).
    pub fn reset(&mut self, stages: usize, rows: usize, action_dim: usize) {
        (self.stages, self.rows, self.action_dim) = (stages, rows, action_dim);
        self.gradients.clear();
        self.gradients
            .resize(stages * rows * stages * action_dim, 0.0);
        self.predictions.resize_with(stages, Prediction::default);
    }
    /// All `T·R·T·A` gradient entries, row `(t, j)` at `(t·R + j)·T·A` (what a model that
    /// computes them in one pass writes into, after [`PlanSensitivity::reset`]).
    pub fn gradients_mut(&mut self) -> &mut [f64] {
        &mut self.gradients
    }
    /// Every gradient entry finite.
    pub fn is_finite(&self) -> bool {
        self.gradients.iter().all(|x| x.is_finite())
    }
}

/// That every stage Jacobian of `lins` is `(S + V) × S` by `(S + A)` wide and finite, and every
/// row of `rows` one of the `S + V`.
pub(super) fn check_stage_jacobians(
    lins: &[Linearization],
    dims: (usize, usize, usize),
    rows: &[usize],
) -> MpcResult<()> {
    let (s_dim, a_dim, v_dim) = dims;
    check_rows(rows, s_dim + v_dim)?;
    for lin in lins {
        let (ds, da) = (&lin.d_state, &lin.d_action);
        if (ds.rows, ds.cols, da.rows, da.cols) != (s_dim + v_dim, s_dim, s_dim + v_dim, a_dim) {
            return Err(MpcError::Dimension {
                what: "Jacobian entries (∂/∂s and ∂/∂a)",
                expected: (s_dim + v_dim) * (s_dim + a_dim),
                got: ds.data.len() + da.data.len(),
            });
        }
        if !(ds.is_finite() && da.is_finite()) {
            return Err(MpcError::NonFinite("Jacobian"));
        }
    }
    Ok(())
}

/// That every requested row is one of a stage's `outputs` (`S + V`).
pub fn check_rows(rows: &[usize], outputs: usize) -> MpcResult<()> {
    match rows.iter().find(|&&r| r >= outputs) {
        Some(&r) => Err(MpcError::Dimension {
            what: "output row index (into s' then v)",
            expected: outputs,
            got: r,
        }),
        None => Ok(()),
    }
}

/// The rows `rows` of every stage of `out.linearizations` (one [`Linearization`] per stage,
/// each taken where the stage before left the plan) into `out`, by the adjoint recursion: row
/// `r` of stage `t` gives `∂o/∂u_t` as row `r` of `J_a(t)`; with `λ = ∂o/∂s_t`, row `r` of
/// `J_s(t)`, each earlier stage `k` gives `∂o/∂u_k = λ·J_a(k)` and passes `λ ← λ·J_s(k)` on
/// (their next-state rows). Per row that is `t·S·(S + A)` products, where carrying the whole
/// state's sensitivity forwards costs `(S + V)·S·A` per earlier stage for every stage.
pub(super) fn condense_stages(rows: &[usize], out: &mut PlanSensitivity) {
    let lins = std::mem::take(&mut out.linearizations);
    let stages = lins.len();
    let a_dim = lins.first().map_or(0, |l| l.d_action.cols);
    out.reset(stages, rows.len(), a_dim);
    let mut lambda = std::mem::take(&mut out.adjoint);
    let mut next = std::mem::take(&mut out.next_adjoint);
    for t in 0..stages {
        for (j, &r) in rows.iter().enumerate() {
            let g = out.row_mut(t, j);
            g[t * a_dim..(t + 1) * a_dim]
                .iter_mut()
                .zip(lins[t].d_action.row(r))
                .for_each(|(b, &x)| *b += x);
            lambda.clear();
            lambda.extend_from_slice(lins[t].d_state.row(r));
            for k in (0..t).rev() {
                let jac = &lins[k];
                let block = &mut g[k * a_dim..(k + 1) * a_dim];
                for (i, &l) in lambda.iter().enumerate() {
                    if l != 0.0 {
                        let row = jac.d_action.row(i);
                        block.iter_mut().zip(row).for_each(|(b, &x)| *b += l * x);
                    }
                }
                if k == 0 {
                    break;
                }
                next.clear();
                next.resize(lambda.len(), 0.0);
                for (i, &l) in lambda.iter().enumerate() {
                    if l != 0.0 {
                        let row = jac.d_state.row(i);
                        next.iter_mut().zip(row).for_each(|(b, &x)| *b += l * x);
                    }
                }
                std::mem::swap(&mut lambda, &mut next);
            }
        }
    }
    for (p, lin) in out.predictions.iter_mut().zip(&lins) {
        copy_prediction(&lin.prediction, p);
    }
    (out.linearizations, out.adjoint, out.next_adjoint) = (lins, lambda, next);
}

/// `from` into `to`, reusing `to`'s buffers.
pub(crate) fn copy_prediction(from: &Prediction, to: &mut Prediction) {
    to.next_state.clear();
    to.next_state.extend_from_slice(&from.next_state);
    to.velocity.clear();
    to.velocity.extend_from_slice(&from.velocity);
}
