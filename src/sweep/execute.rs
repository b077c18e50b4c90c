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

use super::spec::{EvalMode, Job, Method};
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
    pub mode: String,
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
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

use crate::learn::run::write_text_atomic as write_atomic;

/// The job's environment.
pub fn env_config(job: &Job) -> Result<EnvConfig> {
    let task: TaskId = job.task.parse()?;
    let mut env = EnvConfig::new(task);
    env.backend = match job.backend.as_str() {
        "rapier" => BackendKind::default(),
        "rapier-rigid" => {
            BackendKind::Rapier(RapierSettings::default().with_contacts(Contacts::Rapier))
        }
        #[cfg(feature = "mujoco")]
        "mujoco" => BackendKind::Mujoco,
        other => {
            return Err(Error::setting(
                "job.backend",
                other,
                "rapier, rapier-rigid, or mujoco in a build with --features mujoco",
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
/// last. Each step whose output exists is skipped, so a killed job redoes only what is missing.
pub fn run_job(job: &Job, dir: &Path, progress: &mut dyn FnMut(&str)) -> Result<JobOutcome> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let job_path = dir.join(JOB_FILE);
    let text = serde_json::to_string_pretty(job).expect("job serialises");
    match std::fs::read_to_string(&job_path) {
        Ok(existing) if existing != text => {
            return Err(Error::Config(format!(
                "{} holds another job; a job's folder is named by its configuration",
                dir.display()
            )));
        }
        Ok(_) => {}
        Err(_) => write_atomic(&job_path, &text)?,
    }
    if dir.join(RESULT_FILE).is_file() {
        return Ok(JobOutcome::AlreadyDone);
    }
    let env = env_config(job)?;
    let train_dir = dir.join("train");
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
        out_dir: train_dir.clone(),
        resume,
    };
    let filter: Option<Box<dyn crate::learn::ActionFilter>> = match training_filter(&job.method)? {
        Some(settings) => Some(Box::new(TrainingShield::new(
            &env,
            opts.cfg.n_envs,
            settings,
            DEFAULT_COST_LIMIT,
        )?)),
        None => None,
    };
    crate::learn::run::train_with_filter(&opts, filter, &mut |m| {
        progress(&format!("training: {} env steps", m.env_steps));
    })?;
    let policy = crate::learn::load_policy(&train_dir)?;
    let predictor = if job.needs_predictor() {
        Some(fitted_predictor(job, &env, policy.as_ref(), dir, progress)?)
    } else {
        None
    };
    let mut evals = Vec::new();
    for mode in &job.evals {
        progress(&format!("evaluating {}", mode.label()));
        evals.push(evaluate_mode(
            job,
            &env,
            policy.as_ref(),
            predictor.as_ref(),
            mode,
            dir,
        )?);
    }
    let result = JobResult {
        id: job.id(),
        job: job.clone(),
        curve: read_metrics(&train_dir)?
            .iter()
            .map(|m| (m.env_steps, m.episode_return, m.episode_cost))
            .collect(),
        evals,
        policy_checksum: policy_checksum(&train_dir)?,
    };
    write_atomic(
        &dir.join(RESULT_FILE),
        &serde_json::to_string_pretty(&result).expect("result serialises"),
    )?;
    Ok(JobOutcome::Done)
}

/// MPC settings of the sweep's evaluations: the mode and horizon asked for, and no time budget,
/// so that no fallback depends on how busy the machine is.
pub(crate) fn mpc_settings(mode: &EvalMode) -> Result<MpcSettings> {
    let mut s: MpcSettings = super::with_overrides(
        &MpcSettings::default(),
        &mode.settings,
        "sweep MPC settings",
    )?;
    s.mode = match mode.mpc.as_str() {
        "filter" => MpcMode::Filter,
        "paper" => MpcMode::Paper,
        _ => MpcMode::Off,
    };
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
    if path.is_file() {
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
    let first = job
        .evals
        .iter()
        .find(|e| e.mpc != "off")
        .cloned()
        .unwrap_or(EvalMode {
            mpc: "filter".into(),
            horizon: MpcSettings::default().horizon,
            settings: Default::default(),
        });
    let mut settings = mpc_settings(&first)?;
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
    agg.training.predictor.save(&path)?;
    Ok(agg.training.predictor)
}

fn evaluate_mode(
    job: &Job,
    env: &EnvConfig,
    policy: &dyn crate::learn::JointPolicy,
    predictor: Option<&Predictor>,
    mode: &EvalMode,
    dir: &Path,
) -> Result<EvalResult> {
    let mut dynamics = match predictor {
        Some(p) if mode.mpc != "off" => DynamicsChoice::Learned(p.clone()),
        _ => DynamicsChoice::Simulator,
    };
    let opts = SafeEvalOptions::new(job.eval_episodes, job.eval_seed, mpc_settings(mode)?);
    let report = evaluate_safe(policy, env, &mut dynamics, opts)?;
    write_atomic(
        &dir.join(format!("eval_{}.json", mode.label())),
        &serde_json::to_string_pretty(&report).expect("report serialises"),
    )?;
    let e = &report.eval;
    Ok(EvalResult {
        mode: mode.mpc.clone(),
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
