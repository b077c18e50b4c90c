//! Training the dynamics predictor in dfdx: standardised inputs and targets, a held-out split
//! by blocks of consecutive rows, Adam on mini-batches, early stopping on the validation loss.

use std::time::Instant;

use dfdx::nn::modules::Linear;
use dfdx::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::fast_tanh::FastTanh;
use super::nets::{Dev, caching_device, orthogonal};
use super::params::{Adam, apply_gradients, read_params, write_params};
use super::predictor::{DenseLayer, PREDICTOR_HIDDEN as H, Predictor, features};
use super::predictor_rescale::{Standardisation, rescaled_layers};
use super::symmetry::YawSymmetry;
use super::transitions::{Transition, TransitionBuffer};
use crate::env::{EnvConfig, MultiAgentEnv, Robot, TaskId};
use crate::error::{Error, Result};

/// Predictor training settings; `Default` is what a fit uses unless told otherwise. Each
/// predictor file records the settings it was trained with (the shipped ones: `lr` 3e-3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictorConfig {
    /// Upper bound on passes over the training rows.
    pub epochs: usize,
    /// Training rows per Adam step (256).
    pub batch_size: usize,
    /// Adam step size at the first epoch (1e-2: on the protocol's tuning runs, on rows as
    /// applied, it lowered the velocity error on another run's data on all three tasks, at 15
    /// and at 60 epochs, against the earlier 3e-3; `tools/predictor_fit_study.py`).
    pub lr: f64,
    /// Step size at the last epoch; in between it follows a cosine (so a short budget still
    /// ends with small steps).
    pub lr_final: f64,
    /// Share of the rows held out, in blocks of `block_rows` consecutive rows so that the
    /// validation steps are not neighbours of training steps.
    pub validation_fraction: f64,
    /// Rows per held-out block (100: a tenth of an episode).
    pub block_rows: usize,
    /// Stop after this many epochs without a better validation loss (the best weights are kept).
    pub patience: usize,
    /// Loss weight of each velocity output relative to a state output: the filter reads the
    /// velocity, so its error matters most.
    pub velocity_weight: f64,
    /// Global gradient-norm clip per step (10).
    pub max_grad_norm: f64,
    /// Seeds the weight initialisation, the validation split and the batch order.
    pub seed: u64,
    /// Copies of each training row turned by a random yaw (uniform over a turn, drawn from
    /// `seed`), for a robot whose dynamics are yaw-symmetric ([`super::symmetry::YawSymmetry`]:
    /// the Swimmer); the held-out rows stay as recorded. 0, the default, adds none. Omitted
    /// from the JSON at 0, so earlier fits record (and sweeps hash) the same configuration.
    #[serde(skip_serializing_if = "is_zero")]
    pub yaw_copies: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// More rotated copies per row than this only multiplies the fit's time and memory (every copy
/// is a row of its own).
const MAX_YAW_COPIES: usize = 64;

impl Default for PredictorConfig {
    fn default() -> Self {
        Self {
            epochs: 60,
            batch_size: 256,
            lr: 1e-2,
            lr_final: 1e-4,
            validation_fraction: 0.1,
            block_rows: 100,
            patience: 8,
            velocity_weight: 4.0,
            max_grad_norm: 10.0,
            seed: 0,
            yaw_copies: 0,
        }
    }
}

impl PredictorConfig {
    /// Checks every setting's range; [`Error::Config`] names the offender.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::Config(format!("predictor: {m}")));
        if self.epochs == 0 || self.batch_size == 0 || self.block_rows == 0 || self.patience == 0 {
            return bad("epochs, batch_size, block_rows and patience must be ≥ 1");
        }
        if !(self.lr.is_finite()
            && self.lr > 0.0
            && self.lr_final.is_finite()
            && self.lr_final > 0.0)
        {
            return bad("lr and lr_final must be finite and > 0");
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 0.5) {
            return bad("validation_fraction must be in (0, 0.5)");
        }
        if !(self.velocity_weight.is_finite() && self.velocity_weight > 0.0) {
            return bad("velocity_weight must be finite and > 0");
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return bad("max_grad_norm must be finite and > 0");
        }
        if self.yaw_copies > MAX_YAW_COPIES {
            return bad(&format!("yaw_copies must be at most {MAX_YAW_COPIES}"));
        }
        Ok(())
    }
}

/// One epoch of the learning curve (raw units for the RMSEs).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochStats {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean over the epoch's batches of the weighted MSE on standardised targets (weights
    /// normalised to mean 1, velocity outputs weighted by `velocity_weight`).
    pub train_loss: f64,
    /// The same loss on the held-out rows after the epoch; early stopping watches it.
    pub val_loss: f64,
    /// Held-out RMSE of the signed velocity components (m/s).
    pub val_velocity_rmse: f64,
    /// Held-out RMSE of the next state over all state entries (raw units).
    pub val_state_rmse: f64,
}

/// A trained predictor with its learning curve.
#[derive(Debug, Clone)]
pub struct PredictorTraining {
    /// The predictor with the best validation loss's weights.
    pub predictor: Predictor,
    /// One entry per epoch run (fewer than `epochs` when early stopping ended it).
    pub curve: Vec<EpochStats>,
    /// The epoch (from 1) whose weights were kept.
    pub best_epoch: usize,
    /// Finite rows trained on.
    pub train_rows: usize,
    /// Finite rows held out for validation.
    pub val_rows: usize,
    /// Wall-clock training time.
    pub seconds: f64,
}

/// Training summary stored in the predictor file.
#[derive(Serialize)]
struct Summary<'a> {
    config: &'a PredictorConfig,
    train_rows: usize,
    val_rows: usize,
    best_epoch: usize,
    best: &'a EpochStats,
    /// Held-out quantiles of the thresholded velocity's underprediction (see
    /// [`CostVelocityError`]).
    cost_velocity_error: CostVelocityError,
    seconds: f64,
}

/// The levels at which [`CostVelocityError`] holds quantiles.
pub const ERROR_QUANTILE_LEVELS: [f64; 6] = [0.5, 0.9, 0.95, 0.99, 0.995, 0.999];

/// How far the thresholded velocity (`|vx|`, `vx` or the planar speed) a step reached exceeded
/// what the predictor predicted for it, `c(v_true) − c(v_pred)` (m/s), on the held-out rows: the
/// error a filter enforcing `c(v_pred) ≤ limit − m` meets as a violation when it exceeds `m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostVelocityError {
    /// `(level, quantile)` at each of [`ERROR_QUANTILE_LEVELS`] (nearest rank).
    pub quantiles: Vec<(f64, f64)>,
    /// Held-out rows they were taken over.
    pub rows: usize,
}

impl CostVelocityError {
    /// The quantile at `level`, if it is one of [`ERROR_QUANTILE_LEVELS`].
    pub fn at(&self, level: f64) -> Option<f64> {
        self.quantiles
            .iter()
            .find(|(l, _)| (l - level).abs() < 1e-12)
            .map(|&(_, q)| q)
    }

    /// The quantiles of `errors` (nearest rank; an empty set gives none).
    pub fn from_errors(mut errors: Vec<f64>) -> Self {
        errors.retain(|e| e.is_finite());
        errors.sort_by(f64::total_cmp);
        let n = errors.len();
        let quantiles = if n == 0 {
            Vec::new()
        } else {
            ERROR_QUANTILE_LEVELS
                .iter()
                .map(|&l| (l, errors[((l * n as f64).ceil() as usize).clamp(1, n) - 1]))
                .collect()
        };
        Self { quantiles, rows: n }
    }
}

/// [`CostVelocityError`] of `predictor` on rows `idx`.
fn cost_velocity_error(predictor: &Predictor, rows: &Rows, idx: &[usize]) -> CostVelocityError {
    let kind = predictor.task.spec().cost_velocity;
    let s = predictor.state_dim;
    let errors = idx
        .iter()
        .filter_map(|&i| {
            let (sa, y) = (&rows.state_action[i], &rows.y[i]);
            let (_, v) = predictor.predict(&sa[..s], &sa[s..]).ok()?;
            Some(kind.from_components(&y[s..]) - kind.from_components(&v))
        })
        .collect();
    CostVelocityError::from_errors(errors)
}

type PredNet<const I: usize, const O: usize> = (
    (Linear<I, H, f32, Dev>, FastTanh),
    (Linear<H, H, f32, Dev>, FastTanh),
    Linear<H, O, f32, Dev>,
);

/// Rows in raw units: the features `x = φ(s, a)`, the targets `y = (s' − s, v)`, and `(s, a)`
/// itself (what the inference-side predictor takes).
struct Rows {
    x: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    state_action: Vec<Vec<f64>>,
}

/// The rows of `buffers` whose features and targets are finite, with the transitions they came
/// from (in the same order).
#[allow(clippy::type_complexity)]
fn collect_rows<'b>(
    buffers: &'b [TransitionBuffer],
    angles: &[usize],
) -> Result<(TaskId, usize, usize, usize, Rows, Vec<&'b Transition>)> {
    let first = buffers
        .first()
        .ok_or_else(|| Error::Config("train the predictor on at least one buffer".into()))?;
    let (task, s, a, v) = (
        first.task,
        first.state_dim,
        first.action_dim,
        first.velocity_dim,
    );
    let mut rows = Rows {
        x: Vec::new(),
        y: Vec::new(),
        state_action: Vec::new(),
    };
    let mut sources = Vec::new();
    // Every buffer's task and shapes were checked against the task's env by the caller
    // (`train_predictor_from`); the velocity width follows from the task.
    for b in buffers {
        for t in b.iter() {
            if rows.push(angles, t) {
                sources.push(t);
            }
        }
    }
    Ok((task, s, a, v, rows, sources))
}

impl Rows {
    /// Appends `t`'s features and targets; `false` (and nothing appended) when one of them is
    /// not finite.
    fn push(&mut self, angles: &[usize], t: &Transition) -> bool {
        let x = features(angles, &t.state, &t.action);
        let y: Vec<f64> = t
            .next_state
            .iter()
            .zip(&t.state)
            .map(|(n, s)| n - s)
            .chain(t.velocity_components.iter().copied())
            .collect();
        if !x.iter().chain(&y).all(|z| z.is_finite()) {
            return false;
        }
        self.x.push(x);
        self.y.push(y);
        self.state_action
            .push(t.state.iter().chain(&t.action).copied().collect());
        true
    }
}

/// Appends `cfg.yaw_copies` turned copies of each row of `train_idx` (its source transition
/// turned by a yaw drawn from its own stream of `cfg.seed`) and adds their indices to
/// `train_idx`. A row without its y velocity (an earlier build's file) is an error: the copies
/// could not be made for every row.
fn add_yaw_copies(
    rows: &mut Rows,
    sources: &[&Transition],
    train_idx: &mut Vec<usize>,
    angles: &[usize],
    symmetry: Option<YawSymmetry>,
    cfg: &PredictorConfig,
) -> Result<()> {
    if cfg.yaw_copies == 0 {
        return Ok(());
    }
    let Some(sym) = symmetry else {
        return Err(Error::Config(
            "predictor: yaw_copies needs a yaw-symmetric robot (the Swimmer)".into(),
        ));
    };
    // Its own stream: the split, initialisation and batch order stay what they are without it.
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x7961_775f_636f_7079);
    let originals = train_idx.clone();
    for &i in &originals {
        for _ in 0..cfg.yaw_copies {
            let phi = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            let turned = sym.rotate(sources[i], phi).ok_or_else(|| {
                Error::Config(
                    "predictor: yaw_copies needs each row's y velocity, which files of earlier \
                     builds lack (give it to them with `deepsafempc predictor backfill`)"
                        .into(),
                )
            })?;
            if rows.push(angles, &turned) {
                train_idx.push(rows.x.len() - 1);
            }
        }
    }
    Ok(())
}

fn mean_std(rows: &[Vec<f64>], idx: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let d = rows[0].len();
    let n = idx.len() as f64;
    let mut mean = vec![0.0; d];
    for &i in idx {
        mean.iter_mut().zip(&rows[i]).for_each(|(m, x)| *m += x / n);
    }
    let mut var = vec![0.0; d];
    for &i in idx {
        var.iter_mut()
            .zip(rows[i].iter().zip(&mean))
            .for_each(|(v, (x, m))| *v += (x - m) * (x - m) / n);
    }
    // A constant input (or output) keeps unit scale instead of dividing by zero.
    let std = var
        .iter()
        .map(|v| if v.sqrt() > 1e-8 { v.sqrt() } else { 1.0 })
        .collect();
    (mean, std)
}

/// Trains a predictor on the union of `buffers` (one task). `progress` sees every epoch.
pub fn train_predictor(
    buffers: &[TransitionBuffer],
    cfg: &PredictorConfig,
    progress: &mut dyn FnMut(&EpochStats),
) -> Result<PredictorTraining> {
    train_predictor_from(buffers, cfg, None, progress)
}

/// [`train_predictor`], starting from `init`'s weights when given (a warm start: the same
/// function re-expressed in the new data's scaling, then `cfg.epochs` of Adam) instead of an
/// orthogonal initialisation. The validation split and batch order come from `cfg.seed` alike.
pub fn train_predictor_from(
    buffers: &[TransitionBuffer],
    cfg: &PredictorConfig,
    init: Option<&Predictor>,
    progress: &mut dyn FnMut(&EpochStats),
) -> Result<PredictorTraining> {
    cfg.validate()?;
    let task = buffers
        .first()
        .ok_or_else(|| Error::Config("train the predictor on at least one buffer".into()))?
        .task;
    let env = MultiAgentEnv::new(&EnvConfig::new(task))?;
    // A file's declared shapes are checked against the task before any row is read.
    let action_dim: usize = env.action_dims().iter().sum();
    if let Some(b) = buffers
        .iter()
        .find(|b| b.task != task || b.state_dim != env.state_dim() || b.action_dim != action_dim)
    {
        return Err(Error::Config(format!(
            "transitions of {} with state {} and action {} do not fit {task} (state {}, action {})",
            b.task,
            b.state_dim,
            b.action_dim,
            env.state_dim(),
            action_dim
        )));
    }
    let angles = env.root_angle_state_indices();
    let symmetry = YawSymmetry::of(&env);
    // One thread: a 256-row product of this 64-wide network is too small to split, and the
    // split's hand-offs cost more than they gave (a HalfCheetah refit took 9.0 s on two threads,
    // 7.3 s on one). gemm's serial path blocks alike, so the weights are the same bits.
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| Error::Config(format!("the predictor's thread: {e}")))?;
    // The fit runs on that pool's thread and sends each epoch back to `progress`, here.
    let (tx, rx) = std::sync::mpsc::channel::<EpochStats>();
    std::thread::scope(|s| {
        let fit = s.spawn(|| {
            let mut send = move |e: &EpochStats| {
                // The receiver lives until the fit returns.
                let _ = tx.send(e.clone());
            };
            // Feature widths: S + A + (one extra per sin/cos-embedded angle).
            // The predictor sees the robot, not the partition.
            one_thread.install(|| match task.robot() {
                Robot::HalfCheetah | Robot::Walker2d => {
                    train_typed::<24, 18>(buffers, &angles, symmetry, cfg, init, &mut send)
                }
                Robot::Swimmer => {
                    train_typed::<11, 9>(buffers, &angles, symmetry, cfg, init, &mut send)
                }
                Robot::Ant => {
                    train_typed::<35, 29>(buffers, &angles, symmetry, cfg, init, &mut send)
                }
                Robot::Hopper => {
                    train_typed::<15, 12>(buffers, &angles, symmetry, cfg, init, &mut send)
                }
                // In: 376 state entries (generalized coordinates and body quantities) + 17
                // actions; out: the state and the cost velocity's two components.
                Robot::Humanoid => {
                    train_typed::<393, 378>(buffers, &angles, symmetry, cfg, init, &mut send)
                }
            })
        });
        rx.iter().for_each(|e| progress(&e));
        fit.join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

fn linear<const I: usize, const O: usize>(
    dev: &Dev,
    gain: f64,
    rng: &mut ChaCha8Rng,
) -> Linear<I, O, f32, Dev> {
    Linear {
        weight: dev.tensor_from_vec(orthogonal(O, I, gain, rng), (Const::<O>, Const::<I>)),
        bias: dev.zeros(),
    }
}

fn normalised(rows: &[Vec<f64>], idx: &[usize], mean: &[f64], std: &[f64]) -> Vec<f32> {
    idx.iter()
        .flat_map(|&i| {
            rows[i]
                .iter()
                .zip(mean.iter().zip(std))
                .map(|(x, (m, s))| ((x - m) / s) as f32)
        })
        .collect()
}

/// Input and output normalisation, fitted on the training rows only.
struct Scaling {
    in_mean: Vec<f64>,
    in_std: Vec<f64>,
    out_mean: Vec<f64>,
    out_std: Vec<f64>,
}

impl Scaling {
    fn fit(rows: &Rows, idx: &[usize]) -> Self {
        let (in_mean, in_std) = mean_std(&rows.x, idx);
        let (out_mean, out_std) = mean_std(&rows.y, idx);
        Scaling {
            in_mean,
            in_std,
            out_mean,
            out_std,
        }
    }

    fn inputs(&self, rows: &Rows, idx: &[usize]) -> Vec<f32> {
        normalised(&rows.x, idx, &self.in_mean, &self.in_std)
    }

    fn targets(&self, rows: &Rows, idx: &[usize]) -> Vec<f32> {
        normalised(&rows.y, idx, &self.out_mean, &self.out_std)
    }
}

/// Splits `n` rows into (training, validation) indices by held-out blocks of consecutive rows
/// (neighbouring transitions are nearly equal, so a row-wise split would validate on the
/// training set).
fn split_blocks(
    n: usize,
    cfg: &PredictorConfig,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<usize>, Vec<usize>)> {
    let mut blocks: Vec<usize> = (0..n.div_ceil(cfg.block_rows)).collect();
    blocks.shuffle(rng);
    let n_val_blocks = ((blocks.len() as f64 * cfg.validation_fraction).round() as usize).max(1);
    if blocks.len() < 2 * n_val_blocks || n < 2 * cfg.batch_size.min(64) {
        return Err(Error::Config(format!(
            "{n} transitions are too few to train and validate a predictor"
        )));
    }
    let in_block = |b: &usize| b * cfg.block_rows..((b + 1) * cfg.block_rows).min(n);
    let val_idx: Vec<usize> = blocks[..n_val_blocks].iter().flat_map(in_block).collect();
    let train_idx: Vec<usize> = blocks[n_val_blocks..].iter().flat_map(in_block).collect();
    Ok((train_idx, val_idx))
}

/// The loss weight of each output: 1 on the state change, `velocity_weight` on the velocity.
fn output_weights(outputs: usize, s_dim: usize, cfg: &PredictorConfig) -> Vec<f32> {
    (0..outputs)
        .map(|j| {
            if j < s_dim {
                1.0
            } else {
                cfg.velocity_weight as f32
            }
        })
        .collect()
}

/// One pass of minibatch Adam over `train_idx` (in its current order) at the learning rate
/// `adam.lr`; returns the mean training loss.
#[allow(clippy::too_many_arguments)]
fn train_epoch<const I: usize, const O: usize>(
    dev: &Dev,
    net: &mut PredNet<I, O>,
    adam: &mut Adam,
    scaled: (&[f32], &[f32]),
    train_idx: &[usize],
    (weights, weight_sum): (&[f32], f32),
    cfg: &PredictorConfig,
    epoch: usize,
) -> Result<f64> {
    let (mut loss_sum, mut batches) = (0.0, 0usize);
    for chunk in train_idx.chunks(cfg.batch_size) {
        let b = chunk.len();
        let x = dev.tensor_from_vec(gather_rows(scaled.0, I, chunk), (b, Const::<I>));
        let t = dev.tensor_from_vec(gather_rows(scaled.1, O, chunk), (b, Const::<O>));
        let w = dev.tensor_from_vec(weights.repeat(b), (b, Const::<O>));
        let grads = net.alloc_grads();
        let y = net.forward(x.traced(grads));
        let loss = ((y - t).square() * w).mean() * (O as f32 / weight_sum);
        loss_sum += loss.as_vec()[0] as f64;
        batches += 1;
        let mut grads = loss.backward();
        if apply_gradients(net, &mut grads, adam, cfg.max_grad_norm).is_none() {
            return Err(Error::Diverged(format!(
                "predictor gradient not finite in epoch {epoch}"
            )));
        }
    }
    Ok(loss_sum / batches.max(1) as f64)
}

/// Rows `idx` of a row-major `width`-column table.
fn gather_rows(table: &[f32], width: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * width);
    for &i in idx {
        out.extend_from_slice(&table[i * width..(i + 1) * width]);
    }
    out
}

/// Cosine decay from `cfg.lr` to `cfg.lr_final` over the epochs.
fn epoch_lr(cfg: &PredictorConfig, epoch: usize) -> f64 {
    let share = (epoch - 1) as f64 / (cfg.epochs.max(2) - 1) as f64;
    cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1.0 + (std::f64::consts::PI * share).cos())
}

/// What the epochs train and validate on.
struct FitData<'a> {
    /// Every row's standardised inputs and targets, row after row (standardised once: the
    /// epochs gather their mini-batches from them).
    scaled: (&'a [f32], &'a [f32]),
    scaling: &'a Scaling,
    /// Validation inputs and targets, normalised.
    val: (&'a [f32], &'a [f32]),
    /// Output loss weights and their sum.
    weights: (&'a [f32], f32),
    s_dim: usize,
}

/// Epochs of Adam with a cosine learning rate until `cfg.epochs` or `cfg.patience` epochs
/// without a better validation loss; leaves the best epoch's weights in `net`. Returns the
/// curve and the best epoch (1-based).
fn fit<const I: usize, const O: usize>(
    dev: &Dev,
    net: &mut PredNet<I, O>,
    rng: &mut ChaCha8Rng,
    train_idx: &mut [usize],
    data: &FitData,
    cfg: &PredictorConfig,
    progress: &mut dyn FnMut(&EpochStats),
) -> Result<(Vec<EpochStats>, usize)> {
    let mut adam = Adam::new(read_params(net).len(), cfg.lr, 1e-8);
    let mut curve = Vec::new();
    let (mut best, mut best_epoch, mut best_params) = (f64::INFINITY, 0, read_params(net));
    for epoch in 1..=cfg.epochs {
        train_idx.shuffle(rng);
        adam.lr = epoch_lr(cfg, epoch);
        let train_loss = train_epoch(
            dev,
            net,
            &mut adam,
            data.scaled,
            train_idx,
            data.weights,
            cfg,
            epoch,
        )?;
        let stats = validate::<I, O>(
            dev,
            net,
            data.val,
            data.weights,
            &data.scaling.out_std,
            data.s_dim,
            epoch,
            train_loss,
        );
        dev.empty_cache();
        if !stats.val_loss.is_finite() {
            return Err(Error::Diverged(format!(
                "predictor validation loss in epoch {epoch}"
            )));
        }
        progress(&stats);
        if stats.val_loss < best {
            (best, best_epoch, best_params) = (stats.val_loss, epoch, read_params(net));
        }
        curve.push(stats);
        if epoch - best_epoch >= cfg.patience {
            break;
        }
    }
    write_params(net, &best_params);
    Ok((curve, best_epoch))
}

fn train_typed<const I: usize, const O: usize>(
    buffers: &[TransitionBuffer],
    angles: &[usize],
    symmetry: Option<YawSymmetry>,
    cfg: &PredictorConfig,
    init: Option<&Predictor>,
    progress: &mut dyn FnMut(&EpochStats),
) -> Result<PredictorTraining> {
    let start = Instant::now();
    let (task, s_dim, a_dim, v_dim, mut rows, sources) = collect_rows(buffers, angles)?;
    if s_dim + a_dim + angles.len() != I || s_dim + v_dim != O {
        return Err(Error::Config(format!(
            "{task}: transitions of shape S {s_dim}, A {a_dim}, V {v_dim} do not fit the predictor"
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let (mut train_idx, val_idx) = split_blocks(rows.x.len(), cfg, &mut rng)?;
    add_yaw_copies(&mut rows, &sources, &mut train_idx, angles, symmetry, cfg)?;
    let scaling = Scaling::fit(&rows, &train_idx);
    let weights = output_weights(O, s_dim, cfg);
    let weight_sum: f32 = weights.iter().sum();

    // A fresh allocation per op took most of an Adam step's time at this network's size.
    let dev = caching_device();
    let mut net: PredNet<I, O> = match init {
        None => {
            let tanh_gain = 5.0 / 3.0;
            (
                (linear(&dev, tanh_gain, &mut rng), FastTanh),
                (linear(&dev, tanh_gain, &mut rng), FastTanh),
                linear(&dev, 1.0, &mut rng),
            )
        }
        Some(p) => warm_net(&dev, p, task, &scaling)?,
    };
    let all_rows: Vec<usize> = (0..rows.x.len()).collect();
    let scaled = (
        scaling.inputs(&rows, &all_rows),
        scaling.targets(&rows, &all_rows),
    );
    let (val_x, val_y) = (
        gather_rows(&scaled.0, I, &val_idx),
        gather_rows(&scaled.1, O, &val_idx),
    );
    let data = FitData {
        scaled: (&scaled.0, &scaled.1),
        scaling: &scaling,
        val: (&val_x, &val_y),
        weights: (&weights, weight_sum),
        s_dim,
    };
    let (curve, best_epoch) = fit(
        &dev,
        &mut net,
        &mut rng,
        &mut train_idx,
        &data,
        cfg,
        progress,
    )?;
    let seconds = start.elapsed().as_secs_f64();
    let mut predictor = Predictor {
        task,
        state_dim: s_dim,
        action_dim: a_dim,
        velocity_dim: v_dim,
        angle_inputs: angles.to_vec(),
        layers: dense_layers(&net),
        input_mean: scaling.in_mean,
        input_std: scaling.in_std,
        output_mean: scaling.out_mean,
        output_std: scaling.out_std,
        training: String::new(),
    };
    let summary = Summary {
        config: cfg,
        train_rows: train_idx.len(),
        val_rows: val_idx.len(),
        best_epoch,
        best: &curve[best_epoch - 1],
        cost_velocity_error: cost_velocity_error(&predictor, &rows, &val_idx),
        seconds,
    };
    predictor.training = serde_json::to_string(&summary).unwrap_or_default();
    Ok(PredictorTraining {
        predictor,
        train_rows: train_idx.len(),
        val_rows: val_idx.len(),
        best_epoch,
        curve,
        seconds,
    })
}

/// `p`'s network in the new data's `scaling`, as dfdx layers (see [`rescaled_layers`]).
fn warm_net<const I: usize, const O: usize>(
    dev: &Dev,
    p: &Predictor,
    task: TaskId,
    scaling: &Scaling,
) -> Result<PredNet<I, O>> {
    if p.task != task {
        return Err(Error::Config(format!(
            "a warm start from a {} predictor on {task} data",
            p.task
        )));
    }
    let to = Standardisation {
        input_mean: &scaling.in_mean,
        input_std: &scaling.in_std,
        output_mean: &scaling.out_mean,
        output_std: &scaling.out_std,
    };
    let layers = rescaled_layers(p, &to)?;
    let shapes = [(I, H), (H, H), (H, O)];
    if layers.len() != 3
        || layers
            .iter()
            .zip(shapes)
            .any(|(l, (i, o))| l.inputs != i || l.outputs != o)
    {
        return Err(Error::Config(
            "a warm start from a predictor of other layer shapes".into(),
        ));
    }
    Ok((
        (linear_from(dev, &layers[0]), FastTanh),
        (linear_from(dev, &layers[1]), FastTanh),
        linear_from(dev, &layers[2]),
    ))
}

/// A dfdx layer holding `l`'s weights (shape checked by the caller).
fn linear_from<const I: usize, const O: usize>(
    dev: &Dev,
    l: &DenseLayer,
) -> Linear<I, O, f32, Dev> {
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    Linear {
        weight: dev.tensor_from_vec(f32s(&l.weight), (Const::<O>, Const::<I>)),
        bias: dev.tensor_from_vec(f32s(&l.bias), (Const::<O>,)),
    }
}

/// The network's weights in f64, as the inference-side predictor holds them.
fn dense_layers<const I: usize, const O: usize>(net: &PredNet<I, O>) -> Vec<DenseLayer> {
    let layer = |w: Vec<f32>, b: Vec<f32>, i: usize, o: usize| DenseLayer {
        inputs: i,
        outputs: o,
        weight: w.into_iter().map(f64::from).collect(),
        bias: b.into_iter().map(f64::from).collect(),
    };
    vec![
        layer(net.0.0.weight.as_vec(), net.0.0.bias.as_vec(), I, H),
        layer(net.1.0.weight.as_vec(), net.1.0.bias.as_vec(), H, H),
        layer(net.2.weight.as_vec(), net.2.bias.as_vec(), H, O),
    ]
}

#[allow(clippy::too_many_arguments)]
fn validate<const I: usize, const O: usize>(
    dev: &Dev,
    net: &PredNet<I, O>,
    (x, y): (&[f32], &[f32]),
    (weights, weight_sum): (&[f32], f32),
    out_std: &[f64],
    s_dim: usize,
    epoch: usize,
    train_loss: f64,
) -> EpochStats {
    let n = x.len() / I;
    let (mut loss, mut vel, mut state) = (0.0, 0.0, 0.0);
    for start in (0..n).step_by(4096) {
        let end = (start + 4096).min(n);
        let xt = dev.tensor_from_vec(x[start * I..end * I].to_vec(), (end - start, Const::<I>));
        let pred = net.forward(xt).as_vec();
        for (p, t) in pred.chunks(O).zip(y[start * O..end * O].chunks(O)) {
            for j in 0..O {
                let e = (p[j] - t[j]) as f64;
                loss += weights[j] as f64 * e * e;
                let raw = e * out_std[j];
                if j < s_dim {
                    state += raw * raw;
                } else {
                    vel += raw * raw;
                }
            }
        }
    }
    let v_dim = O - s_dim;
    EpochStats {
        epoch,
        train_loss,
        val_loss: loss / (n as f64 * weight_sum as f64),
        val_velocity_rmse: (vel / (n * v_dim) as f64).sqrt(),
        val_state_rmse: (state / (n * s_dim) as f64).sqrt(),
    }
}
