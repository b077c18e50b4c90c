//! Training runs: a directory with the run description, per-iteration metrics, checkpoints, the
//! policy and the transition buffer; resumable after a kill. The learning curves beside them are
//! drawn from `metrics.jsonl` by the reporting layer ([`crate::viz::curves`], which `train` and
//! `plot` call).
//!
//! ```text
//! DIR/run.json                 task, seed, step budget, backend, configuration
//! DIR/metrics.jsonl            one IterationMetrics per line
//! DIR/checkpoint.safetensors   everything to resume (see checkpoint)
//! DIR/policy.safetensors       actors + input statistics (what eval and the MPC load)
//! DIR/transitions.safetensors  buffer D (see transitions), when transitions_cap > 0
//! DIR/learning_curves.svg      episode return and cost against env steps (+ .csv; viz::curves)
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::checkpoint::CHECKPOINT_FILE;
use super::config::MappoConfig;
use super::filter::ActionFilter;
use super::trainer::{IterationMetrics, Trainer};
use super::transitions::TransitionBuffer;
use crate::env::{EnvConfig, TaskId};
use crate::error::{Error, Result};

/// The [`RunDescription`]'s file name in a run directory.
pub const RUN_FILE: &str = "run.json";
/// The per-iteration metrics' file name in a run directory (one JSON object per line).
pub const METRICS_FILE: &str = "metrics.jsonl";
/// Buffer D's file name in a run directory (written when `transitions_cap > 0`).
pub const TRANSITIONS_FILE: &str = "transitions.safetensors";
/// The learning-curve plot's file name in a run directory.
pub const CURVES_FILE: &str = "learning_curves.svg";
/// The learning curves' data, beside the plot.
pub const CURVES_CSV: &str = "learning_curves.csv";

/// What `run.json` records: everything that changes the run's numbers, enough to resume it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunDescription {
    /// CLI task name, e.g. `halfcheetah-2x3`.
    pub task: String,
    /// The run seed (networks, rollout sampling and env reset seeds all derive from it).
    pub seed: u64,
    /// The env-step budget last asked for (a resume may raise it).
    pub total_steps: u64,
    /// The engine's name (`rapier`, `mujoco`), for people reading the file; `env` is the record.
    pub backend: String,
    /// The engine and the settings that change its numbers in one line, for people reading the
    /// file; absent in runs recorded before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<String>,
    /// The whole environment configuration: task, backend with every physics setting,
    /// observation mode, assets, episode length and reset noise. Absent in runs recorded
    /// before it existed (those ran on the named backend's defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env: Option<EnvConfig>,
    /// Every training hyperparameter.
    pub config: MappoConfig,
    /// A shielded run: the safety filter's own settings ([`super::ActionFilter::describe`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<serde_json::Value>,
    /// The revisions of this crate ([`crate::REVISION`]) that trained the run, in order: one,
    /// or more where a resume ran another build. A record, not a setting: a resume may change it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub built_by: Vec<String>,
}

impl RunDescription {
    /// The environment the run used: the recorded one, or for older files the named backend
    /// with its default settings.
    pub fn env_config(&self) -> Result<EnvConfig> {
        if let Some(env) = &self.env {
            return Ok(env.clone());
        }
        let task: TaskId = self.task.parse()?;
        let mut env = EnvConfig::new(task);
        env.backend = match self.backend.as_str() {
            "rapier" => crate::env::BackendKind::default(),
            #[cfg(feature = "mujoco")]
            "mujoco" => crate::env::BackendKind::Mujoco,
            other => {
                return Err(Error::setting(
                    "run.backend",
                    other,
                    "expected rapier (or mujoco in a build with --features mujoco)",
                ));
            }
        };
        Ok(env)
    }

    /// Every field where `other` differs from this record, as `field: recorded A, requested B`
    /// (the step budget may differ: a resumed run can be extended).
    pub fn differences(&self, other: &RunDescription) -> Vec<String> {
        let mut a = serde_json::to_value(self).expect("run serialises");
        let mut b = serde_json::to_value(other).expect("run serialises");
        for v in [&mut a, &mut b] {
            let o = v.as_object_mut().expect("run is an object");
            // Derived from `env`, or free to change.
            for k in ["total_steps", "backend", "physics", "built_by"] {
                o.remove(k);
            }
        }
        let mut out = Vec::new();
        json_differences("", &a, &b, &mut out);
        out
    }
}

/// Every setting where `requested` differs from `recorded`, as `field: recorded A, requested B`
/// (e.g. to tell a user that a policy is evaluated on other physics than it was trained on).
pub fn env_differences(recorded: &EnvConfig, requested: &EnvConfig) -> Vec<String> {
    let a = serde_json::to_value(recorded).expect("env serialises");
    let b = serde_json::to_value(requested).expect("env serialises");
    let mut out = Vec::new();
    json_differences("env", &a, &b, &mut out);
    out
}

/// Leaf-by-leaf differences between two JSON values, named by their dotted path.
fn json_differences(
    path: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
    out: &mut Vec<String>,
) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let sub = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                let null = Value::Null;
                json_differences(
                    &sub,
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                    out,
                );
            }
        }
        _ if a != b => out.push(format!("{path}: recorded {a}, requested {b}")),
        _ => {}
    }
}

/// A training run to start or continue.
pub struct TrainOptions {
    /// The environment to train on (task, physics backend and settings).
    pub env: EnvConfig,
    /// The training hyperparameters.
    pub cfg: MappoConfig,
    /// The run seed (recorded in `run.json`; a resume must give the same one).
    pub seed: u64,
    /// Stop once this many env steps are done (rounded up to whole iterations).
    pub total_steps: u64,
    /// The run directory (created if missing; layout in the module docs).
    pub out_dir: PathBuf,
    /// Continue from `out_dir`'s checkpoint instead of starting fresh.
    pub resume: bool,
}

/// What a [`train`] call did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    /// Iterations done over the whole run (a resumed run's earlier ones included).
    pub iterations: usize,
    /// Env steps done over the whole run.
    pub env_steps: u64,
    /// Wall-clock seconds of this call's training loop.
    pub wall_seconds: f64,
    /// Env steps per second over the iterations run in this call.
    pub steps_per_second: f64,
    /// Metrics of the last iteration this call ran; `None` when none ran (budget already met).
    pub last: Option<IterationMetrics>,
    /// On resume: the torn last line of `metrics.jsonl` that was dropped (its iteration is
    /// recomputed), if there was one.
    pub torn_metrics_line: Option<String>,
}

pub(crate) use crate::error::io_at as io_err;

/// Writes a text file through a temporary file in the same folder and a rename, so that a kill
/// leaves the old file or the new one, never a torn one.
pub(crate) fn write_text_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Reads `run.json` of a run directory.
pub fn read_run(dir: &Path) -> Result<RunDescription> {
    let path = dir.join(RUN_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    serde_json::from_str(&text).map_err(|e| Error::Checkpoint {
        path,
        message: format!("not a run description: {e}"),
    })
}

/// `metrics.jsonl` as read back.
#[derive(Debug, Clone, Default)]
pub struct MetricsLog {
    /// The records that parsed, in file order.
    pub rows: Vec<IterationMetrics>,
    /// The last line, when it did not parse: a write cut short by a kill. It is dropped (the
    /// iteration is recomputed on resume); any other bad line is an error.
    pub torn_last_line: Option<String>,
}

/// Reads `metrics.jsonl`. Only a torn last line is tolerated (and reported in
/// [`MetricsLog::torn_last_line`]); a bad line elsewhere is an error naming its number.
pub fn read_metrics_log(dir: &Path) -> Result<MetricsLog> {
    let path = dir.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut log = MetricsLog::default();
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str(line) {
            Ok(m) => log.rows.push(m),
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {
                log.torn_last_line = Some(line.to_string());
            }
            Err(e) => {
                return Err(Error::Checkpoint {
                    path,
                    message: format!("line {} is not an iteration record: {e}", i + 1),
                });
            }
        }
    }
    Ok(log)
}

/// The rows of `metrics.jsonl` (see [`read_metrics_log`]).
pub fn read_metrics(dir: &Path) -> Result<Vec<IterationMetrics>> {
    Ok(read_metrics_log(dir)?.rows)
}

/// Trains, calling `on_iteration` after every iteration (progress bars, logging).
pub fn train(
    opts: &TrainOptions,
    on_iteration: &mut dyn FnMut(&IterationMetrics),
) -> Result<TrainSummary> {
    train_with_filter(opts, None, on_iteration)
}

/// [`train`] with the rollouts executed through a safety filter (`opts.cfg.shield` must be
/// set, and `filter` given exactly when it is): `safe::TrainingShield` is the one this crate
/// ships.
pub fn train_with_filter(
    opts: &TrainOptions,
    filter: Option<Box<dyn ActionFilter>>,
    on_iteration: &mut dyn FnMut(&IterationMetrics),
) -> Result<TrainSummary> {
    if opts.cfg.shield.is_some() != filter.is_some() {
        return Err(Error::Config(
            "MappoConfig.shield and a training filter go together: give both or neither".into(),
        ));
    }
    super::dispatch_task!(opts.env.task, train_typed(opts, filter, on_iteration))
}

fn train_typed<const O: usize, const A: usize, const S: usize>(
    opts: &TrainOptions,
    filter: Option<Box<dyn ActionFilter>>,
    on_iteration: &mut dyn FnMut(&IterationMetrics),
) -> Result<TrainSummary> {
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut trainer = Trainer::<O, A, S>::new(opts.cfg.clone(), opts.env.clone(), opts.seed)?;
    let mut description = describe_run(opts, filter.as_deref());
    let metrics_path = dir.join(METRICS_FILE);
    let torn_metrics_line = if opts.resume {
        resume(&mut trainer, opts, &mut description)?
    } else {
        write_text_atomic(&metrics_path, "")?;
        None
    };
    // After a resume's load, so that the filter plans on the restored predictor.
    if let Some(f) = filter {
        trainer.set_filter(f)?;
    }
    write_text_atomic(
        &dir.join(RUN_FILE),
        &serde_json::to_string_pretty(&description).expect("run serialises"),
    )?;
    let start = Instant::now();
    let first_steps = trainer.progress.env_steps;
    let (iterations, last) = iterate_until_done(&mut trainer, opts, on_iteration)?;
    if iterations == 0 {
        save_if_stale(&mut trainer, dir)?;
    }
    let wall = start.elapsed().as_secs_f64();
    let done = trainer.progress.env_steps - first_steps;
    Ok(TrainSummary {
        iterations: trainer.progress.iteration,
        env_steps: trainer.progress.env_steps,
        wall_seconds: wall,
        steps_per_second: done as f64 / wall.max(1e-9),
        last,
        torn_metrics_line,
    })
}

/// Everything that changes a run's numbers, as `run.json` records it.
fn describe_run(opts: &TrainOptions, filter: Option<&dyn ActionFilter>) -> RunDescription {
    RunDescription {
        task: opts.env.task.name().into(),
        seed: opts.seed,
        total_steps: opts.total_steps,
        backend: opts.env.backend.name().into(),
        physics: Some(opts.env.backend.describe()),
        env: Some(opts.env.clone()),
        config: opts.cfg.clone(),
        filter: filter.map(|f| f.describe()),
        built_by: vec![crate::REVISION.into()],
    }
}

/// Restores a run from `opts.out_dir` (it must record the same description): the checkpoint,
/// buffer D, and the metrics log cut back to the checkpoint's iteration. Returns the metrics
/// log's torn last line, if a kill left one.
fn resume<const O: usize, const A: usize, const S: usize>(
    trainer: &mut Trainer<O, A, S>,
    opts: &TrainOptions,
    description: &mut RunDescription,
) -> Result<Option<String>> {
    let dir = &opts.out_dir;
    let recorded = read_run(dir)?;
    // The builds that trained it so far, then this one if it is another.
    description.built_by = recorded.built_by.clone();
    if description.built_by.last().map(String::as_str) != Some(crate::REVISION) {
        description.built_by.push(crate::REVISION.into());
    }
    if recorded.env.is_none() {
        return Err(Error::Checkpoint {
            path: dir.join(RUN_FILE),
            message: "recorded before runs recorded their whole environment: its physics \
                      settings are not known, so it cannot be resumed safely"
                .into(),
        });
    }
    let differences = recorded.differences(description);
    if !differences.is_empty() {
        return Err(Error::Config(format!(
            "resuming {} would change the recorded run: {}",
            dir.display(),
            differences.join("; ")
        )));
    }
    if !dir.join(CHECKPOINT_FILE).exists() {
        return Err(Error::Checkpoint {
            path: dir.join(CHECKPOINT_FILE),
            message: "nothing to resume: no checkpoint in this directory".into(),
        });
    }
    trainer.load(dir)?;
    restore_transitions(
        trainer,
        &dir.join(TRANSITIONS_FILE),
        opts.cfg.transitions_cap,
        &opts.env,
    )?;
    // Iterations after the checkpoint are recomputed (identically): drop their lines.
    let done = trainer.progress.iteration;
    let log = read_metrics_log(dir)?;
    let mut text = String::new();
    for m in log.rows.iter().filter(|m| m.iteration <= done) {
        text.push_str(&serde_json::to_string(m).expect("metrics serialise"));
        text.push('\n');
    }
    write_text_atomic(&dir.join(METRICS_FILE), &text)?;
    Ok(log.torn_last_line)
}

/// Buffer D from its file, when the run keeps one and the file exists, each row's action
/// clamped to what the physics applied (an earlier build's file holds the proposed one where
/// the filter passed it; a current file is unchanged by the clamp).
fn restore_transitions<const O: usize, const A: usize, const S: usize>(
    trainer: &mut Trainer<O, A, S>,
    path: &Path,
    capacity: usize,
    env: &EnvConfig,
) -> Result<()> {
    if capacity == 0 || !path.exists() {
        return Ok(());
    }
    let mut buf = TransitionBuffer::load(path)?;
    let want = &trainer.transitions;
    if (buf.task, buf.state_dim, buf.action_dim) != (want.task, want.state_dim, want.action_dim) {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "transitions are of another task or shape".into(),
        });
    }
    buf.clamp_to_applied(&crate::env::MultiAgentEnv::new(env)?)?;
    buf.capacity = capacity;
    trainer.transitions = buf;
    Ok(())
}

/// Runs iterations until `opts.total_steps`, appending each one's metrics line and saving every
/// `checkpoint_every` iterations and at the end. Returns how many ran and the last metrics.
fn iterate_until_done<const O: usize, const A: usize, const S: usize>(
    trainer: &mut Trainer<O, A, S>,
    opts: &TrainOptions,
    on_iteration: &mut dyn FnMut(&IterationMetrics),
) -> Result<(usize, Option<IterationMetrics>)> {
    let dir = &opts.out_dir;
    let metrics_path = dir.join(METRICS_FILE);
    let mut metrics_file = std::fs::OpenOptions::new()
        .append(true)
        .open(&metrics_path)
        .map_err(io_err(&metrics_path))?;
    let (mut iterations, mut last) = (0, None);
    while trainer.progress.env_steps < opts.total_steps {
        let m = trainer.iterate()?;
        let line = serde_json::to_string(&m).expect("metrics serialise");
        writeln!(metrics_file, "{line}").map_err(io_err(&metrics_path))?;
        iterations += 1;
        let finished = trainer.progress.env_steps >= opts.total_steps;
        // The snapshot before the checkpoint: a kill between the two resumes at the previous
        // checkpoint and writes the snapshot again, where the other order would lose it.
        let every = opts.cfg.snapshot_every;
        if every > 0 && trainer.progress.iteration.is_multiple_of(every) {
            save_snapshot(trainer, dir)?;
        }
        if finished
            || trainer
                .progress
                .iteration
                .is_multiple_of(opts.cfg.checkpoint_every)
        {
            save_all(trainer, dir)?;
        }
        on_iteration(&m);
        last = Some(m);
    }
    Ok((iterations, last))
}

/// When nothing ran: saves if there is no checkpoint yet, or if the policy file is missing or
/// older than the checkpoint (a kill between the two writes of an earlier save).
fn save_if_stale<const O: usize, const A: usize, const S: usize>(
    trainer: &mut Trainer<O, A, S>,
    dir: &Path,
) -> Result<()> {
    let policy_file = dir.join(crate::learn::checkpoint::POLICY_FILE);
    let policy_iteration = crate::learn::tensorfile::TensorFile::read(&policy_file)
        .ok()
        .and_then(|f| f.meta("iteration").ok()?.parse::<usize>().ok());
    if !dir.join(CHECKPOINT_FILE).exists() || policy_iteration != Some(trainer.progress.iteration) {
        save_all(trainer, dir)?;
    }
    Ok(())
}

/// The folder of `train`'s snapshots (`cfg.snapshot_every`), one `<env steps>/` per snapshot.
pub const SNAPSHOTS_DIR: &str = "snapshots";

/// The policy now (and a shielded run's online predictor) in `snapshots/<env steps>/`.
fn save_snapshot<const O: usize, const A: usize, const S: usize>(
    trainer: &Trainer<O, A, S>,
    dir: &Path,
) -> Result<()> {
    let snap = dir
        .join(SNAPSHOTS_DIR)
        .join(trainer.progress.env_steps.to_string());
    std::fs::create_dir_all(&snap).map_err(io_err(&snap))?;
    if let Some(p) = online_predictor(trainer) {
        p.save(&snap.join(super::predictor::PREDICTOR_FILE))?;
    }
    trainer.save_policy(&snap)
}

/// The snapshots a run kept, as (env steps, folder), in step order.
pub fn snapshots(dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let root = dir.join(SNAPSHOTS_DIR);
    if !root.is_dir() {
        return Ok(Vec::new());
    }
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(&root)
        .map_err(io_err(&root))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let steps = e.file_name().to_str()?.parse().ok()?;
            let path = e.path();
            path.join(crate::learn::checkpoint::POLICY_FILE)
                .is_file()
                .then_some((steps, path))
        })
        .collect();
    v.sort();
    Ok(v)
}

fn online_predictor<const O: usize, const A: usize, const S: usize>(
    trainer: &Trainer<O, A, S>,
) -> Option<&super::predictor::Predictor> {
    trainer
        .progress
        .shield
        .as_ref()
        .and_then(|s| s.predictor.as_ref())
}

fn save_all<const O: usize, const A: usize, const S: usize>(
    trainer: &mut Trainer<O, A, S>,
    dir: &Path,
) -> Result<()> {
    if trainer.cfg.transitions_cap > 0 {
        let backend = trainer.env_config.backend.name();
        trainer
            .transitions
            .save(&dir.join(TRANSITIONS_FILE), backend)?;
    }
    // A shielded run's online predictor beside the policy, where `eval --mpc` and the shield's
    // `for_task` look for it (resume reads the copy inside the checkpoint).
    if let Some(p) = online_predictor(trainer) {
        p.save(&dir.join(super::predictor::PREDICTOR_FILE))?;
    }
    // The checkpoint goes last: a run killed in between resumes from the previous one, whose
    // transitions file is then slightly newer, which only affects buffer D.
    trainer.save(dir)
}
