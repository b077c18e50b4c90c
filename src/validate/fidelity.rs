//! Fidelity of a backend against the MuJoCo reference data (`refdata/mujoco_3_17`): the
//! trajectory figures of each task and the 20-state ensemble statistics.
//!
//! Every figure is recomputed from a live replay; nothing is cached. The same numbers feed the
//! `fidelity` CLI table, the book and the regression tests.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::{EnvConfig, MultiAgentEnv, Robot, TaskId};
use crate::error::{Error, Result};
use crate::physics::PhysicsBackend;
use crate::physics::math::quat_z_axis;
use crate::validate::numpy_rng::NumpyRng;
use crate::validate::refdata::read_text;
use crate::validate::reference::ReferenceRun;
use crate::validate::rollout::{RolloutSteps, replay};

/// One compared figure.
#[derive(Debug, Clone, Serialize)]
pub struct Metric {
    /// What is compared, e.g. `sine: mean mean_x_velocity`.
    pub name: String,
    /// Our backend's value (for a deviation figure: the deviation itself).
    pub ours: f64,
    /// MuJoCo's value from the reference data (0 for a deviation figure).
    pub mujoco: f64,
    /// The figure the target applies to (an absolute error, a relative error, ...).
    pub error: f64,
    /// The target for `error`.
    pub target: f64,
    /// `error ≤ target` (within 1e-9).
    pub pass: bool,
}

/// Slack for comparisons of figures that are exact fractions (k/20 flips) or sums.
const EPS: f64 = 1e-9;

impl Metric {
    fn new(name: &str, ours: f64, mujoco: f64, error: f64, target: f64) -> Self {
        Self {
            name: name.into(),
            ours,
            mujoco,
            error,
            target,
            pass: error <= target + EPS,
        }
    }
    fn abs(name: &str, ours: f64, mujoco: f64, target: f64) -> Self {
        Self::new(name, ours, mujoco, (ours - mujoco).abs(), target)
    }
    fn rel(name: &str, ours: f64, mujoco: f64, target: f64) -> Self {
        Self::new(
            name,
            ours,
            mujoco,
            (ours - mujoco).abs() / mujoco.abs().max(1e-12),
            target,
        )
    }
    /// `err` is already a deviation (e.g. a max trajectory error); `mujoco` is 0.
    fn max_err(name: &str, err: f64, target: f64) -> Self {
        Self::new(name, err, 0.0, err, target)
    }
}

fn mujoco_file(refdata: &Path, task: TaskId, kind: &str) -> PathBuf {
    refdata
        .join("mujoco_3_17")
        .join(format!("{}_{kind}.json", task.refdata_stem()))
}

/// Replays one reference run; returns our steps and the reference.
/// Fails with the file named if it holds fewer than `min_steps` actions or fewer recorded steps
/// than actions.
pub fn replay_file(
    env: &mut MultiAgentEnv,
    path: &Path,
    min_steps: usize,
) -> Result<(RolloutSteps, ReferenceRun)> {
    let run = ReferenceRun::load(path)?;
    let m = env.model();
    run.check_dims(m.nq(), m.nv(), m.nu())?;
    if run.actions.len() < min_steps.max(1) || run.steps.qpos.len() < run.actions.len() {
        return Err(Error::Reference {
            path: path.into(),
            message: format!(
                "needs at least {} actions with a recorded qpos each, has {} actions and {} steps",
                min_steps.max(1),
                run.actions.len(),
                run.steps.qpos.len()
            ),
        });
    }
    let ours = replay(env, &run.init.qpos, &run.init.qvel, &run.actions)?;
    if ours.qpos.len() != run.actions.len() {
        return Err(Error::Reference {
            path: path.into(),
            message: format!("replay diverged at step {}", ours.qpos.len()),
        });
    }
    Ok((ours, run))
}

/// Max over the first `n` steps and over `coords` of |ours − reference| qpos.
pub fn max_qpos_error(
    ours: &RolloutSteps,
    reference: &ReferenceRun,
    n: usize,
    coords: &[usize],
) -> f64 {
    let mut e: f64 = 0.0;
    for k in 0..n.min(ours.qpos.len()).min(reference.steps.qpos.len()) {
        for &i in coords {
            e = e.max((ours.qpos[k][i] - reference.steps.qpos[k][i]).abs());
        }
    }
    e
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Max |qpos error| over the first 20 and 100 control steps of the zero, sine and random runs
/// (targets 1e-4 and 1e-3; the files hold 6 significant digits). Runs that end earlier (the
/// Ant's terminate) count the steps they have.
fn pointwise(
    env: &mut MultiAgentEnv,
    refdata: &Path,
    task: TaskId,
    coords: &[usize],
    out: &mut Vec<Metric>,
) -> Result<()> {
    for kind in ["zero", "sine", "random"] {
        let (ours, r) = replay_file(env, &mujoco_file(refdata, task, kind), 1)?;
        for (n, target) in [(20, 1e-4), (100, 1e-3)] {
            out.push(Metric::max_err(
                &format!("{kind}: max |qpos err|, steps 1-{n}"),
                max_qpos_error(&ours, &r, n, coords),
                target,
            ));
        }
    }
    Ok(())
}

/// The pointwise figures of a robot's reference runs (`<stem>_{zero,sine,random}.json`) replayed
/// by the physics alone, without an env over it: the first 20 and 100 control steps of each run
/// from its initial state, every qpos entry compared, against the targets (1e-4 and 1e-3).
pub fn physics_pointwise(
    physics: &mut dyn PhysicsBackend,
    refdata: &Path,
    stem: &str,
) -> Result<Vec<Metric>> {
    let m = physics.model();
    let (nq, nv) = (m.nq(), m.nv());
    let mut out = Vec::new();
    for kind in ["zero", "sine", "random"] {
        let path = refdata
            .join("mujoco_3_17")
            .join(format!("{stem}_{kind}.json"));
        let run = ReferenceRun::load(&path)?;
        run.check_dims(nq, nv, physics.model().nu())?;
        physics.set_state(&run.init.qpos, &run.init.qvel)?;
        let (mut q, mut v) = (vec![0.0; nq], vec![0.0; nv]);
        let mut worst = [0.0f64; 2];
        let steps = run.actions.len().min(run.steps.qpos.len()).min(100);
        if steps < 100 {
            return Err(Error::Reference {
                path,
                message: format!("needs 100 recorded steps, has {steps}"),
            });
        }
        for (k, a) in run.actions.iter().take(steps).enumerate() {
            physics.step(a)?;
            physics.get_state(&mut q, &mut v);
            let e = q
                .iter()
                .zip(&run.steps.qpos[k])
                .fold(0.0f64, |e, (a, b)| e.max((a - b).abs()));
            worst[1] = worst[1].max(e);
            if k < 20 {
                worst[0] = worst[1];
            }
        }
        for ((n, target), err) in [(20, 1e-4), (100, 1e-3)].into_iter().zip(worst) {
            out.push(Metric::max_err(
                &format!("{kind}: max |qpos err|, steps 1-{n}"),
                err,
                target,
            ));
        }
    }
    Ok(out)
}

/// The trajectory figures of the fidelity targets for one task.
pub fn trajectory_metrics(config: &EnvConfig, refdata: &Path) -> Result<Vec<Metric>> {
    let mut env = MultiAgentEnv::new(config)?;
    let nq = env.model().nq();
    let all: Vec<usize> = (0..nq).collect();
    let mut out = Vec::new();
    let task = config.task;
    match task.robot() {
        Robot::Swimmer => {
            for kind in ["sine", "random", "zero"] {
                let (ours, r) = replay_file(&mut env, &mujoco_file(refdata, task, kind), 100)?;
                out.push(Metric::max_err(
                    &format!("{kind}: max |qpos err|, steps 1-100"),
                    max_qpos_error(&ours, &r, 100, &all),
                    // The pointwise target of the other tasks (the book's ≤ 1e-3 over 100).
                    1e-3,
                ));
                if kind == "sine" {
                    let last = ours.qpos.len() - 1;
                    out.push(Metric::rel(
                        "sine: x after 1000 steps (rel. err)",
                        ours.qpos[last][0],
                        r.steps.qpos[last][0],
                        0.05,
                    ));
                }
            }
        }
        Robot::HalfCheetah => {
            let (ours, r) = replay_file(&mut env, &mujoco_file(refdata, task, "zero"), 200)?;
            out.push(Metric::abs(
                "zero: rest torso z offset (qpos[1]) @200",
                ours.qpos[199][1],
                r.steps.qpos[199][1],
                0.02,
            ));
            out.push(Metric::abs(
                "zero: rest pitch (qpos[2]) @200",
                ours.qpos[199][2],
                r.steps.qpos[199][2],
                0.05,
            ));
            pointwise(&mut env, refdata, task, &all, &mut out)?;
            let (ours, r) = replay_file(&mut env, &mujoco_file(refdata, task, "sine"), 20)?;
            let last = ours.qpos.len() - 1;
            out.push(Metric::rel(
                "sine: x after 1000 steps (rel. err)",
                ours.qpos[last][0],
                r.steps.qpos[last][0],
                // As the Swimmer's: within 5 % after 1,000 steps.
                0.05,
            ));
        }
        // The walkers and the Humanoid fall within the first hundred steps of every reference
        // sequence, and what follows a fall is chaotic: pointwise figures only.
        Robot::Hopper | Robot::Walker2d | Robot::Humanoid => {
            pointwise(&mut env, refdata, task, &all, &mut out)?
        }
        Robot::Ant => {
            let (ours, r) = replay_file(&mut env, &mujoco_file(refdata, task, "zero"), 200)?;
            let last = ours.qpos.len() - 1;
            out.push(Metric::abs(
                "zero: rest torso z @1000",
                ours.qpos[last][2],
                r.steps.qpos[last][2],
                0.02,
            ));
            pointwise(&mut env, refdata, task, &all, &mut out)?;
            for kind in ["sine", "random"] {
                let (ours, r) = replay_file(&mut env, &mujoco_file(refdata, task, kind), 100)?;
                let speed = |vx: &[f64], vy: &[f64]| {
                    mean(
                        &vx.iter()
                            .zip(vy)
                            .map(|(a, b)| a.hypot(*b))
                            .collect::<Vec<_>>(),
                    )
                };
                out.push(Metric::rel(
                    &format!("{kind}: mean planar speed, 1000 steps (rel. err)"),
                    speed(&ours.x_velocity, &ours.y_velocity),
                    speed(&r.steps.x_velocity, &r.steps.y_velocity),
                    0.25,
                ));
            }
        }
    }
    Ok(out)
}

#[derive(Debug, Clone, Deserialize)]
struct EnsembleFile {
    kinds: std::collections::BTreeMap<String, EnsembleKind>,
}

#[derive(Debug, Clone, Deserialize)]
struct EnsembleKind {
    summary: std::collections::BTreeMap<String, serde_json::Value>,
    runs: Vec<EnsembleRun>,
}

#[derive(Debug, Clone, Deserialize)]
struct EnsembleRun {
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    seed: u64,
}

/// Our statistics of one ensemble kind beside MuJoCo's.
#[derive(Debug, Clone, Serialize)]
pub struct EnsembleComparison {
    /// The action sequence of the ensemble: `sine` or `random`.
    pub kind: String,
    /// Initial states replayed (at most the file's 20).
    pub runs: usize,
    /// The figures compared, with their targets.
    pub metrics: Vec<Metric>,
}

fn summary_stat(
    s: &std::collections::BTreeMap<String, serde_json::Value>,
    key: &str,
) -> (f64, f64) {
    match s.get(key) {
        Some(serde_json::Value::Object(o)) => (
            o.get("mean").and_then(|v| v.as_f64()).unwrap_or(f64::NAN),
            o.get("std").and_then(|v| v.as_f64()).unwrap_or(f64::NAN),
        ),
        Some(v) => (v.as_f64().unwrap_or(f64::NAN), 0.0),
        None => (f64::NAN, 0.0),
    }
}

/// Control steps of every ensemble run (`tools/refgen/gen_ensemble.py`'s `N_STEPS`).
const ENSEMBLE_STEPS: usize = 1000;

/// The ensembles' sine sequence, `steps` long: the reference runs' gait formula rounded to their
/// 6 significant digits, as the generator makes it. A compacted sine file (the Humanoid's holds
/// its first 200 steps) cannot supply it whole; the formula can, and the rows the file holds
/// must be the formula's (`None` if not).
fn ensemble_sine(file: &[Vec<f64>], nu: usize, dt: f64, steps: usize) -> Option<Vec<Vec<f64>>> {
    let round6 = |x: f64| {
        format!("{x:.5e}")
            .parse::<f64>()
            .expect("a formatted float parses")
    };
    let gait: Vec<Vec<f64>> = super::rollout::sine_gait(nu, dt, steps)
        .into_iter()
        .map(|row| row.into_iter().map(round6).collect())
        .collect();
    (file.iter().zip(&gait).all(|(a, b)| a == b) && !file.is_empty()).then_some(gait)
}

/// Replays the 20 noisy initial states of `ensemble_<task>.json` under its sine and random
/// action sequences and compares the means (`runs` limits how many states are used).
pub fn ensemble_metrics(
    config: &EnvConfig,
    refdata: &Path,
    runs: Option<usize>,
) -> Result<Vec<EnsembleComparison>> {
    let task = config.task;
    let path = refdata
        .join("mujoco_3_17")
        .join(format!("ensemble_{}.json", task.refdata_stem()));
    let text = read_text(&path)?;
    let file: EnsembleFile = serde_json::from_str(&text).map_err(|e| Error::Reference {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let sine_path = mujoco_file(refdata, task, "sine");
    let mut env = MultiAgentEnv::new(config)?;
    let nu = env.model().nu();
    let sine = ensemble_sine(
        &ReferenceRun::load(&sine_path)?.actions,
        nu,
        env.dt(),
        ENSEMBLE_STEPS,
    )
    .ok_or_else(|| Error::Reference {
        path: sine_path.clone(),
        message: "its sine actions are not the gait formula's".into(),
    })?;
    let torso = env.layout().velocity_link;
    let threshold = env.spec().velocity_threshold;
    let mut out = Vec::new();
    for (kind, data) in &file.kinds {
        let n = runs.unwrap_or(data.runs.len()).min(data.runs.len());
        let mut stats: Vec<[f64; 5]> = Vec::with_capacity(n);
        for run in data.runs.iter().take(n) {
            let actions = match kind.as_str() {
                "sine" => sine.clone(),
                "random" => NumpyRng::new(run.seed).uniform_matrix(-1.0, 1.0, 1000, nu),
                other => {
                    return Err(Error::Reference {
                        path: path.clone(),
                        message: format!("unknown action kind '{other}'"),
                    });
                }
            };
            let steps = replay(&mut env, &run.init_qpos, &run.init_qvel, &actions)?;
            let flipped = quat_z_axis(env.backend().link_pose(torso).quat)[2] < 0.0;
            let cost_rate = steps.sg_velocity.iter().filter(|v| **v > threshold).count() as f64
                / steps.sg_velocity.len() as f64;
            stats.push([
                mean(&steps.x_velocity),
                mean(&steps.sg_velocity),
                cost_rate,
                steps.reward.iter().sum(),
                if flipped { 1.0 } else { 0.0 },
            ]);
        }
        let col = |i: usize| mean(&stats.iter().map(|s| s[i]).collect::<Vec<_>>());
        let mut metrics = Vec::new();
        for (i, key) in ["mean_x_velocity", "mean_sg_velocity", "return_"]
            .iter()
            .enumerate()
        {
            let idx = if i == 2 { 3 } else { i };
            let (mu, sd) = summary_stat(&data.summary, key);
            let ours = col(idx);
            let tol = (0.2 * mu.abs()).max(0.5 * sd);
            let error = (ours - mu).abs();
            metrics.push(Metric::new(
                &format!("{kind}: mean {key}"),
                ours,
                mu,
                error,
                tol,
            ));
        }
        let (cr, _) = summary_stat(&data.summary, "cost_rate");
        metrics.push(Metric::abs(&format!("{kind}: cost rate"), col(2), cr, 0.05));
        let (ff, _) = summary_stat(&data.summary, "flipped_fraction");
        metrics.push(Metric::abs(
            &format!("{kind}: flipped fraction"),
            col(4),
            ff,
            0.15,
        ));
        out.push(EnsembleComparison {
            kind: kind.clone(),
            runs: n,
            metrics,
        });
    }
    Ok(out)
}
