//! The learned dynamics: an MLP 64-64 (tanh) from (global state, joint action) to the next state
//! and the step's signed velocity components, as plain f64 weights with exact Jacobians.
//!
//! The network predicts normalised outputs `y = ((s' − s), v)` standardised per entry from
//! standardised features `x = φ(s, a)`; the normalisation lives with the weights. `φ` is
//! `(s, a)` except that each planar root angle (an unbounded, winding angle) enters as
//! `(sin θ, cos θ)`, appended after the other state entries.
//!
//! File format (`predictor.safetensors`, metadata `format = deepsafempc.predictor/1`):
//!
//! | tensor | dtype | shape | meaning |
//! |---|---|---|---|
//! | `layer{0,1,2}.weight` | F64 | out × in | `in → 64 → 64 → S + V` |
//! | `layer{0,1,2}.bias` | F64 | out | |
//! | `input_mean`, `input_std` | F64 | S + A + n_angles | standardisation of `φ(s, a)` |
//! | `output_mean`, `output_std` | F64 | S + V | of `(s' − s, v)` |
//!
//! Metadata: `task`, `state_dim`, `action_dim`, `velocity_dim`, `hidden`, `activation` (tanh),
//! `angle_inputs` (comma-separated state indices embedded as sin/cos) and `training` (the JSON
//! training summary).

use std::path::Path;

mod vjp;

use super::tensorfile::{TensorFile, TensorFileWriter, checkpoint_error};
use crate::env::TaskId;
use crate::error::{Error, Result};

/// The `format` metadata of a predictor file.
pub const PREDICTOR_FORMAT: &str = "deepsafempc.predictor/1";
/// Hidden width (the paper's predictor table: 64-64).
pub const PREDICTOR_HIDDEN: usize = 64;
/// The predictor's file name inside a directory (what [`Predictor::load`] looks for there).
pub const PREDICTOR_FILE: &str = "predictor.safetensors";

/// `y = W x + b`, `W` row-major `out × in`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseLayer {
    /// Length of `x` (the row stride of `weight`).
    pub inputs: usize,
    /// Length of `y`.
    pub outputs: usize,
    /// `W`, `outputs × inputs` row-major.
    pub weight: Vec<f64>,
    /// `b`, `outputs` entries.
    pub bias: Vec<f64>,
}

impl DenseLayer {
    fn apply(&self, x: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.outputs, 0.0);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { apply_avx2(self, x, out) };
            return;
        }
        apply_rows(self, x, out);
    }
}

/// `out = W x + b`. Four rows at a time: their four chains of partial sums are independent, so
/// they hide each other's add latency; each row's sums are taken in `dot`'s order, so the result
/// is `dot`'s bit for bit.
#[inline(always)]
fn apply_rows(layer: &DenseLayer, x: &[f64], out: &mut [f64]) {
    let n = layer.inputs;
    let mut blocks = out.chunks_exact_mut(4);
    let mut rows = layer.weight.chunks_exact(4 * n);
    for (y, w) in (&mut blocks).zip(&mut rows) {
        let d = dot4([&w[..n], &w[n..2 * n], &w[2 * n..3 * n], &w[3 * n..]], x);
        y.copy_from_slice(&d);
    }
    let done = layer.outputs - blocks.into_remainder().len();
    for (r, y) in out.iter_mut().enumerate().skip(done) {
        *y = dot(&layer.weight[r * n..(r + 1) * n], x);
    }
    out.iter_mut().zip(&layer.bias).for_each(|(y, b)| *y += b);
}

/// [`apply_rows`] in AVX2's four-wide registers: the same additions and multiplications, each
/// rounded as before (no fused multiply-add), so the same bits as on any other CPU.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn apply_avx2(layer: &DenseLayer, x: &[f64], out: &mut [f64]) {
    apply_rows(layer, x, out)
}

/// `Σ a_i b_i` in four interleaved partial sums, which the compiler turns into SIMD (a single
/// running sum has to be added in order and cannot be).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        acc.iter_mut()
            .zip(x.iter().zip(y))
            .for_each(|(s, (x, y))| *s += x * y);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// [`dot`] of four rows with one `b`, each row's arithmetic exactly `dot`'s.
#[inline(always)]
fn dot4(rows: [&[f64]; 4], b: &[f64]) -> [f64; 4] {
    let mut acc = [[0.0f64; 4]; 4];
    let chunks = b.len() / 4;
    for c in 0..chunks {
        let y = &b[4 * c..4 * c + 4];
        for (acc, row) in acc.iter_mut().zip(&rows) {
            let x = &row[4 * c..4 * c + 4];
            for k in 0..4 {
                acc[k] += x[k] * y[k];
            }
        }
    }
    let mut out = [0.0; 4];
    for ((o, acc), row) in out.iter_mut().zip(&acc).zip(&rows) {
        let tail: f64 = row[4 * chunks..]
            .iter()
            .zip(&b[4 * chunks..])
            .map(|(x, y)| x * y)
            .sum();
        *o = (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail;
    }
    out
}

/// `C = A · B` for row-major `A` (`m × k`), `B` (`k × n`) and `C` (`m × n`), by matrixmultiply's
/// packed kernels (AVX/FMA where the CPU has them, chosen at run time).
fn matmul(a: &[f64], b: &[f64], c: &mut [f64], m: usize, k: usize, n: usize) {
    assert!(
        a.len() == m * k && b.len() == k * n && c.len() == m * n,
        "matmul: shapes ({m}×{k})·({k}×{n}) against lengths {}, {}, {}",
        a.len(),
        b.len(),
        c.len()
    );
    // SAFETY: the lengths are checked above, and the strides (row stride = row length, column
    // stride 1) address exactly those row-major buffers.
    unsafe {
        matrixmultiply::dgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            k as isize,
            1,
            b.as_ptr(),
            n as isize,
            1,
            0.0,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// A trained predictor. Serialisable (f64 round-trips exactly), so a training run's online
/// predictor travels inside its checkpoint.
///
/// ```
/// use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
/// use deepsafempc::learn::Predictor;
///
/// let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
///     .join("assets/policies/halfcheetah-2x3");
/// let model = Predictor::load(&folder)?; // the folder's predictor.safetensors
/// let mut env = MultiAgentEnv::new(&EnvConfig::new(TaskId::HalfCheetah2x3))?;
/// let state = env.reset(Some(1)).state;
/// let action = vec![0.3; model.action_dim];
/// // s' and the cost velocity, and the exact Jacobian of both with respect to (s, a).
/// let (next, velocity) = model.predict(&state, &action)?;
/// let (_, _, jac) = model.predict_with_jacobian(&state, &action)?;
/// assert_eq!(next.len(), state.len());
/// assert_eq!(jac.len(), (model.state_dim + model.velocity_dim) * (model.state_dim + model.action_dim));
/// let truth = env.step_global(&action)?;
/// assert!((velocity[0] - truth.info.x_velocity).abs() < 1.0, "one step, roughly right");
/// # Ok::<(), deepsafempc::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Predictor {
    /// The task whose global state and joint action the predictor models.
    pub task: TaskId,
    /// `S`: the global state's length.
    pub state_dim: usize,
    /// `A`: the joint action's length.
    pub action_dim: usize,
    /// `V`: the signed velocity components predicted (1, or 2 for the Ant).
    pub velocity_dim: usize,
    /// State entries that enter as `(sin, cos)` (see the module docs).
    pub angle_inputs: Vec<usize>,
    /// `[F → 64, 64 → 64, 64 → S + V]`, `F = S + A + angle_inputs.len()`.
    pub layers: Vec<DenseLayer>,
    /// Per-feature mean of `φ(s, a)` over the training data, `F` entries.
    pub input_mean: Vec<f64>,
    /// Per-feature standard deviation of `φ(s, a)`, `F` entries; features are `(φ − mean) / std`.
    pub input_std: Vec<f64>,
    /// Per-entry mean of the raw targets `(s' − s, v)`, `S + V` entries.
    pub output_mean: Vec<f64>,
    /// Per-entry standard deviation of the raw targets; raw = mean + std · network output.
    pub output_std: Vec<f64>,
    /// The training summary as JSON (free-form; empty when unknown).
    pub training: String,
}

/// `φ(s, a)` for the given angle entries (see the module docs).
pub fn features(angles: &[usize], state: &[f64], action: &[f64]) -> Vec<f64> {
    let mut x = Vec::with_capacity(state.len() + action.len() + angles.len());
    features_into(angles, state, action, &mut x);
    x
}

/// [`features`] into `x` (cleared first; no allocation once `x` has the capacity).
fn features_into(angles: &[usize], state: &[f64], action: &[f64], x: &mut Vec<f64>) {
    x.clear();
    x.extend(
        state
            .iter()
            .enumerate()
            .filter(|(i, _)| !angles.contains(i))
            .map(|(_, v)| *v),
    );
    for &i in angles {
        x.push(state[i].sin());
        x.push(state[i].cos());
    }
    x.extend_from_slice(action);
}

/// The buffers a prediction and its Jacobian work in. Kept between calls (as
/// `safe::LearnedDynamics` keeps one for the MPC, which linearises `T` stages per QP), it makes
/// [`Predictor::rollout_into`] allocation-free once it has grown to the plan's size; the values
/// are the same with a fresh or a reused workspace.
#[derive(Debug, Clone, Default)]
pub struct PredictorWorkspace {
    /// One stage's standardised features, hidden activations and network output.
    x: Vec<f64>,
    h1: Vec<f64>,
    h2: Vec<f64>,
    y: Vec<f64>,
    /// Every stage's hidden activations, stage after stage (`T × hidden`), for the Jacobians.
    h1s: Vec<f64>,
    h2s: Vec<f64>,
    /// The Jacobians' chain, the `T` stages' rows stacked: `diag(σ_y) W3 diag(1 − h2²)`, times
    /// `W2 diag(1 − h1²)`, times `W1`.
    m: Vec<f64>,
    m2: Vec<f64>,
    d_features: Vec<f64>,
    /// The row gradients' backward pass (`vjp`): the carried adjoints `λ`, `λ ⊙ σ_y`, and each
    /// batch row's `∂o/∂(s, a)`.
    seeds: Vec<f64>,
    scaled_seeds: Vec<f64>,
    d_raw: Vec<f64>,
}

fn check_output(what: &str, out: &[f64], want: usize) -> Result<()> {
    if out.len() != want {
        return Err(Error::Input(format!(
            "predictor output buffer '{what}' has {} entries, want {want}",
            out.len()
        )));
    }
    Ok(())
}

impl Predictor {
    fn check(&self, state: &[f64], action: &[f64]) -> Result<()> {
        if state.len() != self.state_dim || action.len() != self.action_dim {
            return Err(Error::Input(format!(
                "predictor input: state {} (want {}), action {} (want {})",
                state.len(),
                self.state_dim,
                action.len(),
                self.action_dim
            )));
        }
        if state.iter().chain(action).any(|x| !x.is_finite()) {
            return Err(Error::Input(
                "predictor input has a non-finite entry".into(),
            ));
        }
        Ok(())
    }

    /// The held-out error quantiles its training measured (`None` for files written before
    /// training measured them: refit to use `MpcSettings::episode_guarantee`).
    pub fn cost_velocity_error(&self) -> Option<super::predictor_train::CostVelocityError> {
        let v: serde_json::Value = serde_json::from_str(&self.training).ok()?;
        serde_json::from_value(v.get("cost_velocity_error")?.clone()).ok()
    }

    /// `φ(s, a)`: the state without its angles, `(sin θ, cos θ)` per angle, the action.
    pub fn features(&self, state: &[f64], action: &[f64]) -> Vec<f64> {
        features(&self.angle_inputs, state, action)
    }

    /// The network's forward pass from `(state, action)` into `ws` (activations kept for the
    /// Jacobian), and the raw-unit outputs into `next_state` (`S`) and `velocity` (`V`).
    fn forward(
        &self,
        state: &[f64],
        action: &[f64],
        ws: &mut PredictorWorkspace,
        next_state: &mut [f64],
        velocity: &mut [f64],
    ) {
        features_into(&self.angle_inputs, state, action, &mut ws.x);
        ws.x.iter_mut()
            .zip(self.input_mean.iter().zip(&self.input_std))
            .for_each(|(v, (m, s))| *v = (*v - m) / s);
        self.layers[0].apply(&ws.x, &mut ws.h1);
        super::tanh_f64::tanh_in_place(&mut ws.h1);
        self.layers[1].apply(&ws.h1, &mut ws.h2);
        super::tanh_f64::tanh_in_place(&mut ws.h2);
        self.layers[2].apply(&ws.h2, &mut ws.y);
        let s_dim = self.state_dim;
        let raw = |i: usize| self.output_mean[i] + self.output_std[i] * ws.y[i];
        for (i, (n, s)) in next_state.iter_mut().zip(state).enumerate() {
            *n = s + raw(i);
        }
        for (j, v) in velocity.iter_mut().enumerate() {
            *v = raw(s_dim + j);
        }
    }

    /// `(next state, signed velocity components)`.
    pub fn predict(&self, state: &[f64], action: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        self.check(state, action)?;
        let (mut next, mut velocity) = (vec![0.0; self.state_dim], vec![0.0; self.velocity_dim]);
        let ws = &mut PredictorWorkspace::default();
        self.rollout_into(state, action, ws, &mut next, &mut velocity, None)?;
        Ok((next, velocity))
    }

    /// The prediction and the exact Jacobian of `(s', v)` with respect to `(s, a)`, row-major
    /// `(S + V) × (S + A)`.
    pub fn predict_with_jacobian(
        &self,
        state: &[f64],
        action: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        self.check(state, action)?;
        let (s, v, a) = (self.state_dim, self.velocity_dim, self.action_dim);
        let (mut next, mut velocity) = (vec![0.0; s], vec![0.0; v]);
        let mut jac = vec![0.0; (s + v) * (s + a)];
        let ws = &mut PredictorWorkspace::default();
        self.rollout_into(state, action, ws, &mut next, &mut velocity, Some(&mut jac))?;
        Ok((next, velocity, jac))
    }

    /// Rolls a plan out: from `state`, stage `t` takes `actions[t·A..(t+1)·A]` at the state
    /// stage `t − 1` predicted, and writes its prediction into `next_states` (`T·S`) and
    /// `velocities` (`T·V`) and, with `jacobians` (`T·(S + V)·(S + A)`), its Jacobian as
    /// [`Predictor::predict_with_jacobian`] gives it, bit for bit: the `T` stages' chains are
    /// stacked into two matrix products. Only `state` and `actions` are checked; a non-finite
    /// prediction is carried on, for the caller to judge.
    pub fn rollout_into(
        &self,
        state: &[f64],
        actions: &[f64],
        ws: &mut PredictorWorkspace,
        next_states: &mut [f64],
        velocities: &mut [f64],
        jacobians: Option<&mut [f64]>,
    ) -> Result<()> {
        let (s_dim, a_dim, v_dim) = (self.state_dim, self.action_dim, self.velocity_dim);
        let stages = self.plan_stages(state, actions)?;
        if let Some(jac) = &jacobians {
            check_output("jacobians", jac, stages * (s_dim + v_dim) * (s_dim + a_dim))?;
        }
        let keep = jacobians.is_some();
        self.roll(state, actions, ws, next_states, velocities, keep)?;
        if let Some(jac) = jacobians {
            self.stacked_jacobians(state, next_states, stages, ws, jac);
        }
        Ok(())
    }

    /// The stages of the plan `actions` from `state`, both checked (dimensions, finite).
    fn plan_stages(&self, state: &[f64], actions: &[f64]) -> Result<usize> {
        let a_dim = self.action_dim;
        if a_dim == 0 || actions.is_empty() || !actions.len().is_multiple_of(a_dim) {
            return Err(Error::Input(format!(
                "predictor plan: {} action entries is not a whole number of stages of {a_dim}",
                actions.len()
            )));
        }
        for a in actions.chunks_exact(a_dim) {
            self.check(state, a)?;
        }
        Ok(actions.len() / a_dim)
    }

    /// The forward passes of a checked plan into `next_states` and `velocities`, each stage's
    /// hidden activations kept in `ws` when `keep` (for the derivatives).
    fn roll(
        &self,
        state: &[f64],
        actions: &[f64],
        ws: &mut PredictorWorkspace,
        next_states: &mut [f64],
        velocities: &mut [f64],
        keep: bool,
    ) -> Result<()> {
        let (s_dim, a_dim, v_dim) = (self.state_dim, self.action_dim, self.velocity_dim);
        let stages = actions.len() / a_dim;
        check_output("next_states", next_states, stages * s_dim)?;
        check_output("velocities", velocities, stages * v_dim)?;
        let hid = self.layers[0].outputs;
        ws.h1s.clear();
        ws.h2s.clear();
        for t in 0..stages {
            let (done, rest) = next_states.split_at_mut(t * s_dim);
            let s = if t == 0 {
                state
            } else {
                &done[(t - 1) * s_dim..]
            };
            let a = &actions[t * a_dim..(t + 1) * a_dim];
            let v = &mut velocities[t * v_dim..(t + 1) * v_dim];
            self.forward(s, a, ws, &mut rest[..s_dim], v);
            if keep {
                ws.h1s.extend_from_slice(&ws.h1[..hid]);
                ws.h2s.extend_from_slice(&ws.h2[..hid]);
            }
        }
        Ok(())
    }

    /// The Jacobians of the `stages` stages whose activations `ws` holds; stage `t` was taken at
    /// `state` (`t = 0`) or `next_states[t − 1]`.
    fn stacked_jacobians(
        &self,
        state: &[f64],
        next_states: &[f64],
        stages: usize,
        ws: &mut PredictorWorkspace,
        jac: &mut [f64],
    ) {
        let (l0, l1, l2) = (&self.layers[0], &self.layers[1], &self.layers[2]);
        let (n_in, hid, n_out) = (l0.inputs, l0.outputs, l2.outputs);
        let rows = stages * n_out;
        // M = diag(σ_y) · W3 · diag(1 − h2²), each stage's n_out rows with its own h2.
        ws.m.resize(rows * hid, 0.0);
        for (t, m) in ws.m.chunks_exact_mut(n_out * hid).enumerate() {
            let h2 = &ws.h2s[t * hid..(t + 1) * hid];
            for r in 0..n_out {
                for k in 0..hid {
                    let d2 = 1.0 - h2[k] * h2[k];
                    m[r * hid + k] = self.output_std[r] * l2.weight[r * hid + k] * d2;
                }
            }
        }
        // M ← M · W2 · diag(1 − h1²)
        ws.m2.resize(rows * hid, 0.0);
        matmul(&ws.m, &l1.weight, &mut ws.m2, rows, hid, hid);
        for (i, row) in ws.m2.chunks_exact_mut(hid).enumerate() {
            let h1 = &ws.h1s[(i / n_out) * hid..(i / n_out + 1) * hid];
            row.iter_mut().zip(h1).for_each(|(d, h)| *d *= 1.0 - h * h);
        }
        // ∂y/∂φ = M · W1 · diag(1/σ_x); then the chain rule through φ, plus the identity of
        // s' = s + Δ.
        ws.d_features.resize(rows * n_in, 0.0);
        matmul(&ws.m2, &l0.weight, &mut ws.d_features, rows, hid, n_in);
        let (s_dim, a_dim) = (self.state_dim, self.action_dim);
        let n_raw = s_dim + a_dim;
        for i in 0..rows {
            let (t, r) = (i / n_out, i % n_out);
            let at = if t == 0 {
                state
            } else {
                &next_states[(t - 1) * s_dim..t * s_dim]
            };
            let feat = &mut ws.d_features[i * n_in..(i + 1) * n_in];
            let dst = &mut jac[i * n_raw..(i + 1) * n_raw];
            self.features_to_raw(feat, at, dst);
            if r < s_dim {
                dst[r] += 1.0;
            }
        }
    }

    /// A row `feat` of `∂y/∂x` (by the standardised features) as `∂y/∂(s, a)` into `dst`
    /// (`S + A`), at the stage's input state `at`: through the standardisation and each angle's
    /// `(sin θ, cos θ)`. `feat` is left divided by the features' deviations.
    fn features_to_raw(&self, feat: &mut [f64], at: &[f64], dst: &mut [f64]) {
        let s_dim = self.state_dim;
        feat.iter_mut()
            .zip(&self.input_std)
            .for_each(|(d, s)| *d /= s);
        let mut f = 0;
        for (j, d) in dst.iter_mut().enumerate().take(s_dim) {
            if !self.angle_inputs.contains(&j) {
                *d = feat[f];
                f += 1;
            }
        }
        for &j in &self.angle_inputs {
            let th = at[j];
            dst[j] = feat[f] * th.cos() - feat[f + 1] * th.sin();
            f += 2;
        }
        dst[s_dim..].copy_from_slice(&feat[f..]);
    }

    /// Writes the predictor file (format in the module docs) to `path`, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut w = TensorFileWriter::default();
        for (i, l) in self.layers.iter().enumerate() {
            w.f64(
                format!("layer{i}.weight"),
                &[l.outputs, l.inputs],
                l.weight.clone(),
            );
            w.f64(format!("layer{i}.bias"), &[l.outputs], l.bias.clone());
        }
        let n_in = self.input_mean.len();
        let n_out = self.output_mean.len();
        w.f64("input_mean", &[n_in], self.input_mean.clone());
        w.f64("input_std", &[n_in], self.input_std.clone());
        w.f64("output_mean", &[n_out], self.output_mean.clone());
        w.f64("output_std", &[n_out], self.output_std.clone());
        w.meta("format", PREDICTOR_FORMAT);
        w.meta("task", self.task.name());
        w.meta("state_dim", self.state_dim.to_string());
        w.meta("action_dim", self.action_dim.to_string());
        w.meta("velocity_dim", self.velocity_dim.to_string());
        w.meta("hidden", PREDICTOR_HIDDEN.to_string());
        w.meta("activation", "tanh");
        w.meta(
            "angle_inputs",
            self.angle_inputs
                .iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
        w.meta("training", self.training.clone());
        w.write_atomic(path)
    }

    /// Loads a predictor file, or `DIR/predictor.safetensors`.
    pub fn load(path: &Path) -> Result<Self> {
        let file = if path.is_dir() {
            path.join(PREDICTOR_FILE)
        } else {
            path.to_path_buf()
        };
        let path = file.as_path();
        let f = TensorFile::read(path)?;
        if f.meta("format")? != PREDICTOR_FORMAT {
            return Err(checkpoint_error(path, "not a deepsafempc predictor file"));
        }
        if f.meta("activation")? != "tanh" {
            return Err(checkpoint_error(path, "unsupported activation"));
        }
        let task: TaskId = f.meta("task")?.parse()?;
        let num = |k: &str| -> Result<usize> {
            f.meta(k)?
                .parse()
                .map_err(|_| checkpoint_error(path, format!("metadata '{k}' is not a number")))
        };
        let (s, a, v, h) = (
            num("state_dim")?,
            num("action_dim")?,
            num("velocity_dim")?,
            num("hidden")?,
        );
        let spec = task.spec();
        if v != spec.cost_velocity.components() || h != PREDICTOR_HIDDEN || s == 0 || a == 0 {
            return Err(checkpoint_error(
                path,
                format!("dimensions (S {s}, A {a}, V {v}, hidden {h}) do not fit {task}"),
            ));
        }
        let angle_inputs: Vec<usize> = match f.meta("angle_inputs")? {
            "" => Vec::new(),
            list => list
                .split(',')
                .map(|x| x.parse::<usize>().ok().filter(|&i| i < s))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| checkpoint_error(path, "metadata 'angle_inputs' is malformed"))?,
        };
        let mut unique = angle_inputs.clone();
        unique.sort_unstable();
        unique.dedup();
        if unique.len() != angle_inputs.len() {
            return Err(checkpoint_error(
                path,
                "metadata 'angle_inputs' repeats an index",
            ));
        }
        // Far above any task (27 + 8), so the sizes below cannot overflow.
        if s > 10_000 || a > 10_000 {
            return Err(checkpoint_error(
                path,
                "state or action dimension out of range",
            ));
        }
        let n_feat = s + a + angle_inputs.len();
        let dims = [(n_feat, h), (h, h), (h, s + v)];
        let mut layers = Vec::new();
        for (i, (n_in, n_out)) in dims.into_iter().enumerate() {
            layers.push(DenseLayer {
                inputs: n_in,
                outputs: n_out,
                weight: f.f64(&format!("layer{i}.weight"), n_in * n_out)?,
                bias: f.f64(&format!("layer{i}.bias"), n_out)?,
            });
        }
        let p = Self {
            task,
            state_dim: s,
            action_dim: a,
            velocity_dim: v,
            angle_inputs,
            layers,
            input_mean: f.f64("input_mean", n_feat)?,
            input_std: f.f64("input_std", n_feat)?,
            output_mean: f.f64("output_mean", s + v)?,
            output_std: f.f64("output_std", s + v)?,
            training: f.meta("training").unwrap_or("").to_string(),
        };
        let finite = p
            .layers
            .iter()
            .flat_map(|l| l.weight.iter().chain(&l.bias))
            .chain(&p.input_mean)
            .chain(&p.output_mean)
            .all(|x| x.is_finite());
        let positive = p
            .input_std
            .iter()
            .chain(&p.output_std)
            .all(|x| x.is_finite() && *x > 0.0);
        if !(finite && positive) {
            return Err(checkpoint_error(
                path,
                "weights or normalisation are not finite (or a std is not > 0)",
            ));
        }
        Ok(p)
    }
}
