//! What the MPC knows of the world: `s' = f(s, a)` and the step's signed velocity components
//! `v = g(s, a)`, with their Jacobians.

use super::linalg::Matrix;
use super::sensitivity::{PlanSensitivity, check_stage_jacobians, condense_stages};
use super::{MpcError, MpcResult, check_vector};

/// One step's prediction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prediction {
    /// `s' = f(s, a)`, `S` entries.
    pub next_state: Vec<f64>,
    /// The signed velocity components the cost reads (vx; or vx, vy for the Ant).
    pub velocity: Vec<f64>,
}

/// A prediction with its Jacobians. Rows: the `S` next-state entries, then the `V` velocity
/// components.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Linearization {
    /// The prediction at the linearization point.
    pub prediction: Prediction,
    /// `(S + V) × S`: ∂(s', v)/∂s.
    pub d_state: Matrix,
    /// `(S + V) × A`: ∂(s', v)/∂a.
    pub d_action: Matrix,
}

/// A discrete-time model of the joint dynamics.
///
/// `&mut self` because a simulator-backed model moves its world to answer; the answers must
/// still be functions of the arguments alone (the MPC calls a model as often as it needs, and
/// a model whose answer depends on its call history plans differently with every change of
/// that count).
pub trait Dynamics {
    /// `S`: the length of the state vector.
    fn state_dim(&self) -> usize;
    /// `A`: the length of the joint action vector (all agents' actions concatenated).
    fn action_dim(&self) -> usize;
    /// `V`: how many signed velocity components a prediction carries (1, or 2 for the Ant).
    fn velocity_dim(&self) -> usize;
    /// One step from `state` under `action`: the next state and the velocity the cost reads.
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction>;
    /// The `level`-quantile (e.g. 0.99) of how far the thresholded velocity a real step reaches
    /// exceeds the one this model predicts for it (m/s; 0 for an exact model), as measured on
    /// data the model did not fit; `None` when the model does not know it (or not at `level`).
    /// [`super::MpcSettings::episode_guarantee`] needs it.
    fn cost_velocity_error(&self, level: f64) -> Option<f64> {
        let _ = level;
        None
    }
    /// The prediction and its Jacobians; by default central finite differences.
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        fd_linearize(self, state, action, 1e-5)
    }
    /// [`Dynamics::predict`] into `out`, whose buffers a model may reuse. The default assigns
    /// `predict`'s answer; a model that overrides it (as `safe::LearnedDynamics` does) lets the
    /// MPC roll plans out without allocating per stage.
    fn predict_into(
        &mut self,
        state: &[f64],
        action: &[f64],
        out: &mut Prediction,
    ) -> MpcResult<()> {
        *out = self.predict(state, action)?;
        Ok(())
    }
    /// Linearises along the rollout of a plan: from `state`, stage `t` takes the action
    /// `actions[t·A..(t+1)·A]` at the state stage `t − 1` predicted, and `out[t]` receives that
    /// stage's [`Linearization`] (`out` is resized to the plan's `T` stages; its buffers may be
    /// reused). A prediction with a non-finite entry ends the plan with [`MpcError::NonFinite`],
    /// one of the wrong length with [`MpcError::Dimension`]. The default calls
    /// [`Dynamics::linearize`] stage by stage; a model may linearise every stage at once (the
    /// learned predictor stacks the `T` Jacobian products into two matrix products).
    ///
    /// ```
    /// use deepsafempc::mpc::{DoubleIntegrator, Dynamics, Linearization};
    ///
    /// let mut model = DoubleIntegrator { axes: 1, dt: 0.1, gain: 1.0 };
    /// let mut stages: Vec<Linearization> = Vec::new();
    /// model.linearize_plan(&[0.0, 1.0], &[0.5, -0.5, 0.0], &mut stages)?; // T = 3, A = 1
    /// let after_first = model.predict(&[0.0, 1.0], &[0.5])?.next_state;
    /// assert_eq!(stages[0].prediction.next_state, after_first);
    /// assert_eq!(stages[1].prediction, model.predict(&after_first, &[-0.5])?);
    /// assert!(model.linearize_plan(&[0.0, 1.0], &[], &mut stages).is_err()); // no stage
    /// # Ok::<(), deepsafempc::mpc::MpcError>(())
    /// ```
    fn linearize_plan(
        &mut self,
        state: &[f64],
        actions: &[f64],
        out: &mut Vec<Linearization>,
    ) -> MpcResult<()> {
        let stages = plan_stages(self.action_dim(), actions)?;
        out.resize_with(stages, Linearization::default);
        for t in 0..stages {
            let a = &actions[t * self.action_dim()..(t + 1) * self.action_dim()];
            let lin = match t {
                0 => self.linearize(state, a)?,
                _ => self.linearize(&out[t - 1].prediction.next_state, a)?,
            };
            check_prediction(&lin.prediction, self.state_dim(), self.velocity_dim())?;
            out[t] = lin;
        }
        Ok(())
    }
    /// The plan's predictions and, for every stage, the sensitivities of its output rows `rows`
    /// (indices into its `(s', v)`: `r < S` a next-state entry, `S + c` velocity component `c`)
    /// to every action of the plan, into `out` (see [`PlanSensitivity`]; its buffers may be
    /// reused). Errors as [`Dynamics::linearize_plan`]'s, and [`MpcError::Dimension`] for a row
    /// out of range. The default condenses [`Dynamics::linearize_plan`]'s stage Jacobians by the
    /// adjoint recursion; a model that can take vector–Jacobian products may skip forming them
    /// (the learned predictor does: the QP reads 1–3 of its 18–29 rows per stage).
    ///
    /// ```
    /// use deepsafempc::mpc::{DoubleIntegrator, Dynamics, PlanSensitivity};
    ///
    /// let mut model = DoubleIntegrator { axes: 1, dt: 0.1, gain: 1.0 };
    /// let mut out = PlanSensitivity::default();
    /// // The velocity (row S + 0 = 2) of each of three stages, by the three actions.
    /// model.plan_sensitivity(&[0.0, 1.0], &[0.5, -0.5, 0.0], &[2], &mut out)?;
    /// assert_eq!(out.row(0, 0), &[0.1, 0.0, 0.0]); // v₁ = v₀ + dt·u₀
    /// assert_eq!(out.row(2, 0), &[0.1, 0.1, 0.1]); // v₃ moves with every action
    /// assert!(model.plan_sensitivity(&[0.0, 1.0], &[0.5], &[3], &mut out).is_err());
    /// # Ok::<(), deepsafempc::mpc::MpcError>(())
    /// ```
    fn plan_sensitivity(
        &mut self,
        state: &[f64],
        actions: &[f64],
        rows: &[usize],
        out: &mut PlanSensitivity,
    ) -> MpcResult<()> {
        let mut lins = std::mem::take(&mut out.linearizations);
        let dims = (self.state_dim(), self.action_dim(), self.velocity_dim());
        let done = self
            .linearize_plan(state, actions, &mut lins)
            .and_then(|()| check_stage_jacobians(&lins, dims, rows));
        out.linearizations = lins;
        done?;
        condense_stages(rows, out);
        Ok(())
    }
}

/// How many stages of `action_dim` entries `actions` holds, or why it holds none or a ragged
/// number.
pub fn plan_stages(action_dim: usize, actions: &[f64]) -> MpcResult<usize> {
    let a = action_dim.max(1);
    if action_dim == 0 || actions.is_empty() || !actions.len().is_multiple_of(a) {
        return Err(MpcError::Dimension {
            what: "plan (whole stages of one joint action each)",
            expected: a * (actions.len() / a).max(1),
            got: actions.len(),
        });
    }
    Ok(actions.len() / action_dim)
}

/// A prediction a plan can go on from: `S` next-state and `V` velocity entries, all finite
/// ([`MpcError::Dimension`] or [`MpcError::NonFinite`] otherwise).
pub fn check_prediction(p: &Prediction, state_dim: usize, velocity_dim: usize) -> MpcResult<()> {
    if p.next_state.len() != state_dim || p.velocity.len() != velocity_dim {
        return Err(MpcError::Dimension {
            what: "prediction (next state + velocity)",
            expected: state_dim + velocity_dim,
            got: p.next_state.len() + p.velocity.len(),
        });
    }
    if p.next_state
        .iter()
        .chain(&p.velocity)
        .any(|x| !x.is_finite())
    {
        return Err(MpcError::NonFinite("predicted state"));
    }
    Ok(())
}

fn stack(p: &Prediction) -> Vec<f64> {
    p.next_state.iter().chain(&p.velocity).copied().collect()
}

/// Central finite differences with step `h` on every state and action entry (`2(S + A) + 1`
/// predictions).
pub fn fd_linearize<D: Dynamics + ?Sized>(
    dynamics: &mut D,
    state: &[f64],
    action: &[f64],
    h: f64,
) -> MpcResult<Linearization> {
    let (s_dim, a_dim) = (dynamics.state_dim(), dynamics.action_dim());
    check_vector("state", state, s_dim)?;
    check_vector("action", action, a_dim)?;
    if !(h.is_finite() && h > 0.0) {
        return Err(MpcError::Settings(format!(
            "finite-difference step {h} must be > 0"
        )));
    }
    let prediction = dynamics.predict(state, action)?;
    let rows = s_dim + dynamics.velocity_dim();
    let mut d_state = Matrix::zeros(rows, s_dim);
    let mut d_action = Matrix::zeros(rows, a_dim);
    let (mut s, mut a) = (state.to_vec(), action.to_vec());
    for j in 0..s_dim + a_dim {
        // Each entry is set from its original value (not stepped back by ±h), so the
        // unperturbed entries stay bit-exact from column to column.
        let at = |s: &mut Vec<f64>, a: &mut Vec<f64>, delta: f64| {
            if j < s_dim {
                s[j] = state[j] + delta
            } else {
                a[j - s_dim] = action[j - s_dim] + delta
            }
        };
        at(&mut s, &mut a, h);
        let plus = stack(&dynamics.predict(&s, &a)?);
        at(&mut s, &mut a, -h);
        let minus = stack(&dynamics.predict(&s, &a)?);
        at(&mut s, &mut a, 0.0);
        if plus.len() != rows || minus.len() != rows {
            return Err(MpcError::Dimension {
                what: "prediction (next state + velocity)",
                expected: rows,
                got: plus.len().min(minus.len()),
            });
        }
        for r in 0..rows {
            let d = (plus[r] - minus[r]) / (2.0 * h);
            if j < s_dim {
                d_state.set(r, j, d);
            } else {
                d_action.set(r, j - s_dim, d);
            }
        }
    }
    Ok(Linearization {
        prediction,
        d_state,
        d_action,
    })
}

/// Point masses on `axes` independent axes: state `(p₁..p_n, v₁..v_n)`, action = accelerations
/// (times `gain`), velocity output = the velocity at the end of the step. Exact, linear; for
/// tests and examples.
#[derive(Debug, Clone, PartialEq)]
pub struct DoubleIntegrator {
    /// Number of independent axes `n` (state `2n`, action and velocity `n`).
    pub axes: usize,
    /// Step length in seconds.
    pub dt: f64,
    /// Acceleration per unit of action.
    pub gain: f64,
}

impl Dynamics for DoubleIntegrator {
    fn state_dim(&self) -> usize {
        2 * self.axes
    }
    fn action_dim(&self) -> usize {
        self.axes
    }
    fn velocity_dim(&self) -> usize {
        self.axes
    }
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction> {
        check_vector("state", state, 2 * self.axes)?;
        check_vector("action", action, self.axes)?;
        let n = self.axes;
        let (dt, g) = (self.dt, self.gain);
        let mut next = vec![0.0; 2 * n];
        for i in 0..n {
            let (p, v, acc) = (state[i], state[n + i], g * action[i]);
            next[i] = p + dt * v + 0.5 * dt * dt * acc;
            next[n + i] = v + dt * acc;
        }
        let velocity = next[n..].to_vec();
        Ok(Prediction {
            next_state: next,
            velocity,
        })
    }
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        let prediction = self.predict(state, action)?;
        let n = self.axes;
        let (dt, g) = (self.dt, self.gain);
        let mut d_state = Matrix::zeros(3 * n, 2 * n);
        let mut d_action = Matrix::zeros(3 * n, n);
        for i in 0..n {
            d_state.set(i, i, 1.0);
            d_state.set(i, n + i, dt);
            d_state.set(n + i, n + i, 1.0);
            d_state.set(2 * n + i, n + i, 1.0);
            d_action.set(i, i, 0.5 * dt * dt * g);
            d_action.set(n + i, i, dt * g);
            d_action.set(2 * n + i, i, dt * g);
        }
        Ok(Linearization {
            prediction,
            d_state,
            d_action,
        })
    }
}
