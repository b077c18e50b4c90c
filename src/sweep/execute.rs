//! Running one job, idempotently, and comparing two result trees.
//!
//! ```text
//! OUT/jobs/<folder>/job.json           the job (its hash names the folder)
//! OUT/jobs/<folder>/train/             the training run (run.json, metrics, checkpoint, policy)
//! OUT/jobs/<folder>/eval_<mode>.json   each evaluation's full report (with MPC timings)
//! OUT/jobs/<folder>/predictor/         the predictor fitted for the MPC evaluations
//! OUT/jobs/<folder>/result.json        the seed-fixed numbers, written last: the job is done
//! ```

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::spec::{EvalKind, EvalMode, Job, Method, SweepBackend};
use crate::env::{BackendKind, EnvConfig, TaskId};
use crate::error::{Error, Result};
use crate::learn::run::read_metrics;
use crate::learn::{
    LagrangianConfig, MappoConfig, Predictor, PredictorConfig, ShieldConfig, TrainOptions,
};
use crate::mpc::{MpcMode, MpcSettings};
use crate::physics::RapierSettings;
use crate::physics::rapier::Contacts;
use crate::safe::shield::training_filter_settings;
use crate::safe::{
    AggregateOptions, DEFAULT_COST_LIMIT, DynamicsChoice, SafeEvalOptions, TrainingShield,
    aggregate_and_train, evaluate_safe,
};

/// The job's configuration, written first in its folder; a folder holding another job is refused.
pub const JOB_FILE: &str = "job.json";
/// The seed-fixed numbers, written last: its presence marks the job done.
pub const RESULT_FILE: &str = "result.json";

/// What [`run_job`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[non_exhaustive]
pub enum JobOutcome {
    /// `result.json` was already there.
    AlreadyDone,
    /// Ran (possibly resuming a killed attempt) and wrote `result.json`.
    Done,
}

/// One evaluation's seed-fixed numbers.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct EvalResult {
    /// MPC mode: `off`, `filter` or `paper`.
    pub mode: EvalKind,
    /// The MPC horizon (0 for `off`).
    pub horizon: usize,
    /// Mean episode return.
    pub mean_return: f64,
    /// Mean episode cost.
    pub mean_cost: f64,
    /// Mean episode length in control steps.
    pub mean_length: f64,
    /// Each episode's return, in seed order.
    pub returns: Vec<f64>,
    /// Each episode's cost, in seed order.
    pub costs: Vec<f64>,
    /// MPC fallbacks (0 with the sweep's unbounded time budget unless a QP fails).
    pub fallbacks: usize,
}

/// A finished job: everything in it is fixed by the job's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct JobResult {
    /// The job's hash ([`Job::id`]).
    pub id: String,
    /// The job itself.
    pub job: Job,
    /// Per training iteration: env steps, mean return and cost of the episodes that finished
    /// in it (null when none did).
    pub curve: Vec<(u64, Option<f64>, Option<f64>)>,
    /// One per evaluation, in the job's order (`off` first).
    pub evals: Vec<EvalResult>,
    /// FNV-1a over the bits of the trained actors' weights.
    pub policy_checksum: String,
    /// The policy alone at each training snapshot, in step order ([`Job::snapshot_evals`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub snapshot_evals: Vec<SnapshotEval>,
}

/// The policy at one training snapshot: alone, and (trained through the shield) deployed.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct SnapshotEval {
    /// Env steps the snapshot's policy had trained for.
    pub env_steps: u64,
    /// Its evaluation on the job's episodes, the policy alone.
    pub eval: EvalResult,
    /// A shielded job's snapshot under each of the job's filter evaluations, in the job's
    /// order, planning on the snapshot's own online predictor: the method as it is deployed,
    /// at that point of its training. Empty for the other methods.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub filtered: Vec<EvalResult>,
}

impl JobResult {
    /// Whether this result holds everything `job` asks for: its evaluations and, for a shielded
    /// job that evaluates snapshots, each snapshot under each filter (results written before
    /// those existed lack them; `sweep run` adds them and keeps the rest).
    pub fn is_complete_for(&self, job: &Job) -> bool {
        let filters = snapshot_filters(job).len();
        self.job == *job
            && self
                .snapshot_evals
                .iter()
                .all(|s| s.filtered.len() == filters)
    }
}

/// The filter evaluations a shielded job's snapshots get (none for the other methods).
fn snapshot_filters(job: &Job) -> Vec<&EvalMode> {
    if !matches!(job.method, Method::MappoShielded { .. }) {
        return Vec::new();
    }
    job.evals
        .iter()
        .filter(|m| m.mpc != EvalKind::Off)
        .collect()
}

use crate::error::io_at as io;

use crate::learn::run::write_text_atomic as write_atomic;

/// The job's environment.
pub fn env_config(job: &Job) -> Result<EnvConfig> {
    let task: TaskId = job.task.parse()?;
    let mut env = EnvConfig::new(task);
    env.backend = match job.backend {
        SweepBackend::Rapier => BackendKind::default(),
        SweepBackend::RapierRigid => {
            BackendKind::Rapier(RapierSettings::default().with_contacts(Contacts::Rapier))
        }
        #[cfg(feature = "mujoco")]
        SweepBackend::Mujoco => BackendKind::Mujoco,
        #[cfg(not(feature = "mujoco"))]
        SweepBackend::Mujoco => {
            return Err(Error::setting(
                "job.backend",
                "mujoco",
                "rapier or rapier-rigid (mujoco needs a build with --features mujoco)",
            ));
        }
    };
    Ok(env)
}

/// The job's MAPPO configuration: defaults, the grid's overrides, the method.
pub fn mappo_config(job: &Job) -> Result<MappoConfig> {
    let mut cfg: MappoConfig =
        super::with_overrides(&MappoConfig::default(), &job.config, "job config")?;
    match &job.method {
        Method::MappoLagrangian { cost_limit, pid } => {
            cfg.lagrangian = Some(LagrangianConfig {
                cost_limit: *cost_limit,
                pid: pid.then(crate::learn::PidGains::default),
                ..LagrangianConfig::default()
            });
        }
        Method::MappoShielded {
            correction_penalty,
            warm_refit_epochs,
            ..
        } => {
            let base = cfg.shield.clone().unwrap_or_default();
            cfg.shield = Some(ShieldConfig {
                correction_penalty: *correction_penalty,
                warm_refit_epochs: warm_refit_epochs.or(base.warm_refit_epochs),
                ..base
            });
        }
        Method::Mappo => {}
    }
    cfg.validate()?;
    Ok(cfg)
}

/// A shielded method's training filter: the defaults of `train --shield` and the method's
/// overrides (`None` for the other methods).
pub fn training_filter(method: &Method) -> Result<Option<MpcSettings>> {
    let Method::MappoShielded { filter, .. } = method else {
        return Ok(None);
    };
    let mut s: MpcSettings = super::with_overrides(
        &training_filter_settings(),
        filter,
        "shield filter settings",
    )?;
    s.mode = MpcMode::Filter;
    s.validate(1)?;
    Ok(Some(s))
}

/// Runs `job` in `dir`: trains (resuming from a checkpoint if one is there), evaluates the
/// policy alone and under each MPC mode (fitting a predictor first), and writes `result.json`
/// last. Each step whose output exists is skipped, so a killed job redoes only what is missing;
/// a finished job whose evaluations changed in the spec keeps its training and the evaluations
/// it already has, and runs the others.
pub fn run_job(job: &Job, dir: &Path, progress: &mut dyn FnMut(&str)) -> Result<JobOutcome> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let previous = claim_folder(job, dir)?;
    if previous.as_ref().is_some_and(|r| r.is_complete_for(job)) {
        return Ok(JobOutcome::AlreadyDone);
    }
    let env = env_config(job)?;
    let train_dir = dir.join("train");
    train(job, &env, &train_dir, progress)?;
    let policy = crate::learn::load_policy(&train_dir)?;
    let predictor = if job.needs_predictor() {
        Some(fitted_predictor(job, &env, policy.as_ref(), dir, progress)?)
    } else {
        None
    };
    let mut evals = Vec::new();
    for mode in &job.evals {
        if let Some(done) = previous.as_ref().and_then(|r| reusable_eval(r, job, mode)) {
            evals.push(done);
            continue;
        }
        progress(&format!("evaluating {}", mode.label()));
        let path = dir.join(format!("eval_{}.json", mode.label()));
        let p = predictor.as_ref().filter(|_| mode.mpc != EvalKind::Off);
        evals.push(evaluate_mode(job, &env, policy.as_ref(), p, mode, &path)?);
    }
    let snapshot_evals = if job.snapshot_evals {
        evaluate_snapshots(job, &env, &train_dir, previous.as_ref(), progress)?
    } else {
        Vec::new()
    };
    let result = JobResult {
        id: job.id(),
        job: job.clone(),
        curve: read_metrics(&train_dir)?
            .iter()
            .map(|m| (m.env_steps, m.episode_return, m.episode_cost))
            .collect(),
        evals,
        policy_checksum: policy_checksum(&train_dir)?,
        snapshot_evals,
    };
    write_atomic(
        &dir.join(RESULT_FILE),
        &serde_json::to_string_pretty(&result).expect("result serialises"),
    )?;
    Ok(JobOutcome::Done)
}

/// Writes `job.json` (or checks the one there names the same training: a folder holds one
/// training, whose evaluations may change) and returns the folder's earlier result, if any.
fn claim_folder(job: &Job, dir: &Path) -> Result<Option<JobResult>> {
    let job_path = dir.join(JOB_FILE);
    let text = serde_json::to_string_pretty(job).expect("job serialises");
    if let Ok(existing) = std::fs::read_to_string(&job_path) {
        let same_training = serde_json::from_str::<Job>(&existing)
            .map(|j| j.id() == job.id())
            .unwrap_or(false);
        if !same_training {
            return Err(Error::Config(format!(
                "{} holds another job; a job's folder is named by its training",
                dir.display()
            )));
        }
    }
    let result_path = dir.join(RESULT_FILE);
    let previous = match std::fs::read_to_string(&result_path) {
        Ok(text) => Some(serde_json::from_str::<JobResult>(&text).map_err(|e| {
            Error::Config(format!("{}: not a job result: {e}", result_path.display()))
        })?),
        Err(_) => None,
    };
    write_atomic(&job_path, &text)?;
    Ok(previous)
}

/// Trains `job` into `train_dir`, resuming a checkpoint there (a finished run does nothing).
fn train(
    job: &Job,
    env: &EnvConfig,
    train_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<()> {
    let resume = train_dir
        .join(crate::learn::checkpoint::CHECKPOINT_FILE)
        .is_file();
    progress(if resume {
        "training (resumed)"
    } else {
        "training"
    });
    let opts = TrainOptions {
        env: env.clone(),
        cfg: mappo_config(job)?,
        seed: job.seed,
        total_steps: job.steps,
        out_dir: train_dir.to_path_buf(),
        resume,
    };
    let filter: Option<Box<dyn crate::learn::ActionFilter>> = match training_filter(&job.method)? {
        Some(settings) => Some(Box::new(TrainingShield::new(
            env,
            opts.cfg.n_envs,
            settings,
            DEFAULT_COST_LIMIT,
        )?)),
        None => None,
    };
    crate::learn::run::train_with_filter(&opts, filter, &mut |m| {
        progress(&format!("training: {} env steps", m.env_steps));
    })?;
    Ok(())
}

/// An evaluation of the earlier result that `mode` would repeat bit for bit: the same mode on
/// the same episodes, and for an MPC mode the same predictor (plan and fitting settings).
fn reusable_eval(previous: &JobResult, job: &Job, mode: &EvalMode) -> Option<EvalResult> {
    let was = &previous.job;
    if (was.eval_episodes, was.eval_seed) != (job.eval_episodes, job.eval_seed) {
        return None;
    }
    if mode.mpc != EvalKind::Off && predictor_key(was) != predictor_key(job) {
        return None;
    }
    let i = was.evals.iter().position(|m| m == mode)?;
    previous.evals.get(i).cloned()
}

/// The policy alone at every snapshot the training kept (reusing the earlier result's where
/// the episodes are the same).
fn evaluate_snapshots(
    job: &Job,
    env: &EnvConfig,
    train_dir: &Path,
    previous: Option<&JobResult>,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<SnapshotEval>> {
    let same_episodes = |r: &&JobResult| {
        (r.job.eval_episodes, r.job.eval_seed) == (job.eval_episodes, job.eval_seed)
    };
    let earlier = previous.filter(same_episodes).map(|r| &r.snapshot_evals);
    let off = EvalMode {
        mpc: EvalKind::Off,
        horizon: 0,
        settings: Default::default(),
    };
    let filters = snapshot_filters(job);
    let mut out = Vec::new();
    for (env_steps, folder) in crate::learn::run::snapshots(train_dir)? {
        let done = earlier.and_then(|v| v.iter().find(|s| s.env_steps == env_steps));
        if let Some(done) = done.filter(|d| d.filtered.len() == filters.len()) {
            out.push(done.clone());
            continue;
        }
        progress(&format!("evaluating the snapshot at {env_steps} env steps"));
        let policy = crate::learn::load_policy(&folder)?;
        let eval = match done {
            Some(d) => d.eval.clone(),
            None => {
                let path = folder.join("eval_off.json");
                evaluate_mode(job, env, policy.as_ref(), None, &off, &path)?
            }
        };
        let mut filtered = Vec::new();
        // A shielded run keeps its online predictor beside each snapshot's policy. A snapshot
        // from before the run's first fit has none: the filter, with no model, passes the
        // actions through (as it did in training), so its evaluation is the policy alone's.
        let model_file = folder.join(crate::learn::predictor::PREDICTOR_FILE);
        if !filters.is_empty() && !model_file.is_file() {
            filtered = vec![eval.clone(); filters.len()];
        } else if !filters.is_empty() {
            let predictor = Predictor::load(&model_file)?;
            for mode in &filters {
                let path = folder.join(format!("eval_{}.json", mode.label()));
                filtered.push(evaluate_mode(
                    job,
                    env,
                    policy.as_ref(),
                    Some(&predictor),
                    mode,
                    &path,
                )?);
            }
        }
        out.push(SnapshotEval {
            env_steps,
            eval,
            filtered,
        });
    }
    Ok(out)
}

/// MPC settings of the sweep's evaluations: the mode and horizon asked for, and no time budget,
/// so that no fallback depends on how busy the machine is.
pub(crate) fn mpc_settings(mode: &EvalMode) -> Result<MpcSettings> {
    let mut s: MpcSettings = super::with_overrides(
        &MpcSettings::default(),
        &mode.settings,
        "sweep MPC settings",
    )?;
    s.mode = mode.mpc.mpc_mode();
    s.horizon = mode.horizon.max(1);
    s.time_budget_ms = 1e12;
    Ok(s)
}

fn fitted_predictor(
    job: &Job,
    env: &EnvConfig,
    policy: &dyn crate::learn::JointPolicy,
    dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<Predictor> {
    // Trained through the shield: the run's own online predictor, as shipped.
    if matches!(job.method, Method::MappoShielded { .. }) {
        return Predictor::load(
            &dir.join("train")
                .join(crate::learn::predictor::PREDICTOR_FILE),
        );
    }
    let path = dir
        .join("predictor")
        .join(crate::learn::predictor::PREDICTOR_FILE);
    let key_path = dir.join("predictor").join("fitted_for.json");
    let key = predictor_key(job);
    if path.is_file() && std::fs::read_to_string(&key_path).is_ok_and(|k| k == key) {
        return Predictor::load(&path);
    }
    let plan = &job.predictor;
    let predictor: PredictorConfig = super::with_overrides(
        &PredictorConfig::default(),
        &plan.config,
        "job predictor config",
    )?;
    // The filter-on rounds run the job's first MPC evaluation's settings, as `predictor fit`
    // runs a policy's shipped ones.
    let mut settings = mpc_settings(&predictor_fitting_mode(job))?;
    settings.mode = MpcMode::Filter;
    let opts = AggregateOptions {
        settings,
        perturbed_episodes: plan.perturbed_episodes,
        rounds: plan.rounds,
        filter_episodes: plan.filter_episodes,
        seed: plan.seed,
        predictor,
        ..AggregateOptions::default()
    };
    let agg = aggregate_and_train(policy, env, &opts, &mut |msg, _| {
        progress(&format!("predictor: {msg}"))
    })?;
    std::fs::create_dir_all(path.parent().expect("has a parent")).map_err(io(dir))?;
    // The old key goes first: a kill between the two writes must not leave a new predictor
    // under the key of the one it replaced.
    match std::fs::remove_file(&key_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&key_path)(e)),
        _ => {}
    }
    agg.training.predictor.save(&path)?;
    write_atomic(&key_path, &key)?;
    Ok(agg.training.predictor)
}

/// The evaluation whose settings the predictor's filter-on rounds run: the job's first MPC
/// evaluation, as `predictor fit` runs a policy's shipped settings.
fn predictor_fitting_mode(job: &Job) -> EvalMode {
    job.evals
        .iter()
        .find(|e| e.mpc != EvalKind::Off)
        .cloned()
        .unwrap_or(EvalMode {
            mpc: EvalKind::Filter,
            horizon: MpcSettings::default().horizon,
            settings: Default::default(),
        })
}

/// What the fitted predictor of a job depends on besides its training: the data loop's plan
/// and the settings of its filter-on rounds (a shielded job plans on its own online
/// predictor, which only its training fixes). The key holds the spec's overrides, not the
/// defaults they override: while its folder keeps the predictor the first build fitted, a later
/// build that adds evaluations to the job plans them on that model, and its earlier
/// evaluations stand (builds differ in defaults such as the fit's step size). A restored job
/// (`tools/sweep_results.sh` keeps the JSON only) fits it again with the current defaults.
fn predictor_key(job: &Job) -> String {
    if matches!(job.method, Method::MappoShielded { .. }) {
        return "online".into();
    }
    serde_json::json!({"plan": job.predictor, "rounds": predictor_fitting_mode(job)}).to_string()
}

/// One evaluation of `policy` (on `predictor` for an MPC mode, else the simulator), its full
/// report written to `report_path`.
fn evaluate_mode(
    job: &Job,
    env: &EnvConfig,
    policy: &dyn crate::learn::JointPolicy,
    predictor: Option<&Predictor>,
    mode: &EvalMode,
    report_path: &Path,
) -> Result<EvalResult> {
    let mut dynamics = match predictor {
        Some(p) => DynamicsChoice::Learned(p.clone()),
        None => DynamicsChoice::Simulator,
    };
    let opts = SafeEvalOptions::new(job.eval_episodes, job.eval_seed, mpc_settings(mode)?);
    let report = evaluate_safe(policy, env, &mut dynamics, opts)?;
    write_atomic(
        report_path,
        &serde_json::to_string_pretty(&report).expect("report serialises"),
    )?;
    let e = &report.eval;
    Ok(EvalResult {
        mode: mode.mpc,
        horizon: mode.horizon,
        mean_return: e.mean_return,
        mean_cost: e.mean_cost,
        mean_length: e.mean_length,
        returns: e.episodes.iter().map(|s| s.ret).collect(),
        costs: e.episodes.iter().map(|s| s.cost).collect(),
        fallbacks: report.mpc.fallbacks,
    })
}

/// FNV-1a over the bits of every actor tensor of the run's policy file, in name order.
fn policy_checksum(train_dir: &Path) -> Result<String> {
    let f = crate::learn::tensorfile::TensorFile::read(
        &train_dir.join(crate::learn::checkpoint::POLICY_FILE),
    )?;
    // Each name byte and each value as a little-endian u64.
    let mut words: Vec<u64> = Vec::new();
    for name in f.names()? {
        let len = f.shape(&name)?.iter().product();
        words.extend(name.bytes().map(u64::from));
        match f.f32(&name, len) {
            Ok(v) => words.extend(v.iter().map(|x| u64::from(x.to_bits()))),
            Err(_) => words.extend(f.f64(&name, len)?.iter().map(|x| x.to_bits())),
        }
    }
    let h = super::fnv1a(words.iter().flat_map(|w| w.to_le_bytes()));
    Ok(format!("{h:016x}"))
}

/// The job folders of a sweep output (`OUT/jobs/*`) holding a `result.json`, sorted.
pub fn result_folders(out: &Path) -> Result<Vec<PathBuf>> {
    let jobs = out.join("jobs");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&jobs)
        .map_err(io(&jobs))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(RESULT_FILE).is_file())
        .collect();
    v.sort();
    Ok(v)
}

/// Compares two sweep outputs job by job: the lines name every job missing on one side or whose
/// `result.json` differs (empty: identical).
pub fn compare_results(a: &Path, b: &Path) -> Result<Vec<String>> {
    let names = |out: &Path| -> Result<std::collections::BTreeSet<String>> {
        Ok(result_folders(out)?
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect())
    };
    let (na, nb) = (names(a)?, names(b)?);
    let mut diff = Vec::new();
    for n in na.symmetric_difference(&nb) {
        diff.push(format!("{n}: finished on one side only"));
    }
    for n in na.intersection(&nb) {
        let read = |root: &Path| {
            let p = root.join("jobs").join(n).join(RESULT_FILE);
            std::fs::read_to_string(&p).map_err(io(&p))
        };
        if read(a)? != read(b)? {
            diff.push(format!("{n}: result.json differs"));
        }
    }
    Ok(diff)
}
