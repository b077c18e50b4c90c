//! The sweep spec (JSON) and its expansion into jobs.
//!
//! ```json
//! {
//!   "name": "headline",
//!   "grids": [{
//!     "tasks": ["halfcheetah-2x3"], "seeds": [0, 1, 2, 3, 4], "steps": [500000],
//!     "backends": ["rapier"],
//!     "methods": [{"kind": "mappo"}, {"kind": "mappo-lagrangian", "cost_limits": [25]}],
//!     "config": {"n_envs": 10},
//!     "eval": {"episodes": 10, "seed": 10000, "mpc": [{"mode": "filter", "horizons": [10]}]}
//!   }]
//! }
//! ```
//!
//! A grid is the product tasks × seeds × steps × backends × methods (each cost limit of a
//! Lagrangian method its own method); the sweep is the union of its grids' jobs (duplicates
//! dropped), in spec order. Evaluations belong to their job: after training, the deterministic
//! policy alone (`off`), then each MPC mode and horizon (with a predictor fitted to the policy
//! first).

use serde::{Deserialize, Serialize};

use crate::env::TaskId;
use crate::error::{Error, Result};

/// The whole spec.
///
/// ```
/// use deepsafempc::sweep::SweepSpec;
///
/// let spec = SweepSpec::from_json(r#"{
///   "name": "demo",
///   "grids": [{
///     "tasks": ["swimmer-2x1"], "seeds": [0, 1], "steps": [100000],
///     "methods": [{"kind": "mappo-lagrangian", "cost_limits": [25]},
///                 {"kind": "mappo-shielded", "correction_penalty": 0.05}],
///     "eval": {"episodes": 10, "seed": 50000, "mpc": [{"mode": "filter", "horizons": [2]}]}
///   }]
/// }"#)?;
/// let jobs = spec.plan()?;
/// assert_eq!(jobs.len(), 4); // 2 seeds × 2 methods
/// assert!(jobs[0].folder().starts_with("swimmer-2x1-mappo-lag25-s0-"));
/// // Unknown fields and impossible values are refused, naming them.
/// assert!(SweepSpec::from_json(r#"{"name": "x", "grids": [], "extra": 1}"#).is_err());
/// # Ok::<(), deepsafempc::Error>(())
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Names the sweep (the default output folder, job names on the cluster).
    pub name: String,
    /// The grids whose jobs make up the sweep, in order.
    pub grids: Vec<Grid>,
}

/// One product of settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Task names (`halfcheetah-2x3`, `swimmer-2x1`, `ant-2x4`, or the reference-data stems).
    pub tasks: Vec<String>,
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Env-step budgets.
    pub steps: Vec<u64>,
    /// `rapier` (MuJoCo's contacts on Rapier, the default), `rapier-rigid` (Rapier's own
    /// contacts) or `mujoco` (a `--features mujoco` build).
    #[serde(default = "default_backends")]
    pub backends: Vec<SweepBackend>,
    /// Training methods (each Lagrangian cost limit becomes its own method).
    pub methods: Vec<MethodSpec>,
    /// `MappoConfig` fields to override (omitted ones keep their defaults).
    #[serde(default)]
    pub config: serde_json::Map<String, serde_json::Value>,
    /// How each job's policy is evaluated (default: 10 episodes from seed 10,000, no MPC).
    #[serde(default)]
    pub eval: EvalSpec,
    /// The predictor's data loop before MPC evaluations.
    #[serde(default)]
    pub predictor: PredictorPlan,
}

fn default_backends() -> Vec<SweepBackend> {
    vec![SweepBackend::Rapier]
}

/// The physics a job trains and evaluates on (its JSON names: `rapier`, `rapier-rigid`,
/// `mujoco`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepBackend {
    /// MuJoCo's contact model on Rapier (the default).
    Rapier,
    /// Rapier's own contacts.
    RapierRigid,
    /// MuJoCo 3.17 itself (a build with `--features mujoco`).
    Mujoco,
}

impl SweepBackend {
    /// The name in specs, folders and reports.
    pub fn name(self) -> &'static str {
        match self {
            SweepBackend::Rapier => "rapier",
            SweepBackend::RapierRigid => "rapier-rigid",
            SweepBackend::Mujoco => "mujoco",
        }
    }
}

impl std::fmt::Display for SweepBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How an evaluation runs the policy (its JSON names: `off`, `filter`, `paper`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EvalKind {
    /// The deterministic policy alone.
    Off,
    /// Through the MPC safety filter ([`crate::mpc::MpcMode::Filter`]).
    Filter,
    /// The paper's MPC objective ([`crate::mpc::MpcMode::Paper`]).
    Paper,
}

impl EvalKind {
    /// The name in specs, labels and reports.
    pub fn name(self) -> &'static str {
        match self {
            EvalKind::Off => "off",
            EvalKind::Filter => "filter",
            EvalKind::Paper => "paper",
        }
    }

    /// The MPC mode the evaluation runs.
    pub fn mpc_mode(self) -> crate::mpc::MpcMode {
        match self {
            EvalKind::Off => crate::mpc::MpcMode::Off,
            EvalKind::Filter => crate::mpc::MpcMode::Filter,
            EvalKind::Paper => crate::mpc::MpcMode::Paper,
        }
    }
}

impl std::fmt::Display for EvalKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A method of the grid; a Lagrangian method lists its cost limits.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MethodSpec {
    /// Plain MAPPO.
    Mappo,
    /// MAPPO-Lagrangian, one method per cost limit.
    MappoLagrangian {
        /// Episode cost limits the policy may spend (SafePO: 25), each its own method.
        cost_limits: Vec<f64>,
    },
    /// PID-Lagrangian MAPPO (`train --pid-lagrangian`, OmniSafe's CPPO-PID gains), one method
    /// per cost limit.
    MappoPidLagrangian {
        /// Episode cost limits, each its own method.
        cost_limits: Vec<f64>,
    },
    /// MAPPO trained through the shield (`train --shield`): its policy and online predictor.
    MappoShielded {
        /// β of the correction penalty (default: [`crate::learn::ShieldConfig`]'s).
        #[serde(default)]
        correction_penalty: Option<f64>,
        /// `MpcSettings` overrides of the training filter
        /// ([`crate::safe::shield::training_filter_settings`]).
        #[serde(default)]
        filter: serde_json::Map<String, serde_json::Value>,
        /// Warm-started refits of this many epochs
        /// ([`crate::learn::ShieldConfig::warm_refit_epochs`]; default: refits from scratch).
        #[serde(default)]
        warm_refit_epochs: Option<usize>,
    },
}

/// The evaluations of every job of a grid.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSpec {
    /// Deterministic episodes per evaluation, reset seeds `seed, seed + 1, ...`.
    #[serde(default = "ten")]
    pub episodes: usize,
    /// First reset seed of the evaluation episodes (default 10,000).
    #[serde(default = "eval_seed")]
    pub seed: u64,
    /// MPC evaluations besides the policy alone.
    #[serde(default)]
    pub mpc: Vec<MpcEvalSpec>,
    /// Also evaluate the policy alone at every snapshot the training kept
    /// (`MappoConfig::snapshot_every`), on the same episodes: the evaluation learning curve.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub snapshots: bool,
}

impl Default for EvalSpec {
    fn default() -> Self {
        Self {
            episodes: 10,
            seed: 10_000,
            mpc: Vec::new(),
            snapshots: false,
        }
    }
}

fn ten() -> usize {
    10
}

fn eval_seed() -> u64 {
    10_000
}

/// MPC evaluations of one mode, one per horizon.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcEvalSpec {
    /// `filter` or `paper`.
    pub mode: EvalKind,
    /// MPC horizons, each its own evaluation (each ≥ 1).
    pub horizons: Vec<usize>,
    /// `MpcSettings` fields to override (e.g. `margin_fraction`); mode, horizon and the time
    /// budget are the sweep's.
    #[serde(default)]
    pub settings: serde_json::Map<String, serde_json::Value>,
}

/// The predictor's data loop (as `predictor fit`): perturbed episodes, then filter-on rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorPlan {
    /// Round 0's perturbed episodes (16 when the grid omits the plan).
    pub perturbed_episodes: usize,
    /// Filter-on rounds after round 0 (1 when omitted).
    pub rounds: usize,
    /// Episodes per filter-on round (4 when omitted).
    pub filter_episodes: usize,
    /// Seed of the first episode; every episode gets its own (1,000,000 when omitted).
    pub seed: u64,
    /// `PredictorConfig` fields to override.
    #[serde(default)]
    pub config: serde_json::Map<String, serde_json::Value>,
}

impl Default for PredictorPlan {
    fn default() -> Self {
        Self {
            perturbed_episodes: 16,
            rounds: 1,
            filter_episodes: 4,
            seed: 1_000_000,
            config: Default::default(),
        }
    }
}

/// The training method of one job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Method {
    /// Plain MAPPO.
    Mappo,
    /// MAPPO-Lagrangian, or PID-Lagrangian MAPPO.
    MappoLagrangian {
        /// Episode cost the policy may spend before λ grows.
        cost_limit: f64,
        /// λ from the PID controller ([`crate::learn::PidGains`]' defaults) instead of gradient
        /// ascent. Absent when false, so that MAPPO-Lagrangian jobs keep their JSON (and folder).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        pid: bool,
    },
    /// MAPPO trained through the shield (`train --shield`).
    MappoShielded {
        /// β of the learner's correction penalty `r − β‖clip(a_proposed) − a_applied‖²`.
        correction_penalty: f64,
        /// `MpcSettings` overrides of the training filter (absent when none, so that such jobs keep
        /// their hash).
        #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
        filter: serde_json::Map<String, serde_json::Value>,
        /// Warm-started refits of this many epochs (absent for refits from scratch, so that
        /// such jobs keep their JSON (and folder)).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        warm_refit_epochs: Option<usize>,
    },
}

impl Method {
    /// `mappo`, `mappo-lag25`, `mappo-shielded-b1` (with filter overrides
    /// `mappo-shielded-b1-horizon=3`, with warm refits `mappo-shielded-b1-warm2`).
    pub fn label(&self) -> String {
        match self {
            Method::Mappo => "mappo".into(),
            Method::MappoLagrangian {
                cost_limit,
                pid: false,
            } => format!("mappo-lag{cost_limit}"),
            Method::MappoLagrangian {
                cost_limit,
                pid: true,
            } => format!("mappo-pidlag{cost_limit}"),
            Method::MappoShielded {
                correction_penalty,
                filter,
                warm_refit_epochs,
            } => {
                let mut l = format!("mappo-shielded-b{correction_penalty}");
                for (k, v) in filter {
                    l += &format!("-{k}={v}");
                }
                if let Some(k) = warm_refit_epochs {
                    l += &format!("-warm{k}");
                }
                l
            }
        }
    }
}

/// One evaluation of a job's policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalMode {
    /// `off`, `filter` or `paper`.
    pub mpc: EvalKind,
    /// The MPC horizon (0 for `off`).
    pub horizon: usize,
    /// `MpcSettings` overrides (absent when none, so that such jobs keep their JSON (and folder)).
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub settings: serde_json::Map<String, serde_json::Value>,
}

impl EvalMode {
    /// `off`, `filter-h10`, or with settings overrides `filter-h10-margin_fraction=0.1`.
    pub fn label(&self) -> String {
        if self.mpc == EvalKind::Off {
            return "off".into();
        }
        let mut l = format!("{}-h{}", self.mpc, self.horizon);
        for (k, v) in &self.settings {
            l += &format!("-{k}={v}");
        }
        l
    }
}

/// One job: a training run and its evaluations. Its folder is named by [`Job::id`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// Task CLI name, e.g. `halfcheetah-2x3`.
    pub task: String,
    /// Training seed.
    pub seed: u64,
    /// Env-step budget of the training run.
    pub steps: u64,
    /// `rapier`, `rapier-rigid` or `mujoco`.
    pub backend: SweepBackend,
    /// The training method.
    pub method: Method,
    /// `MappoConfig` overrides of the grid.
    pub config: serde_json::Map<String, serde_json::Value>,
    /// Deterministic episodes per evaluation.
    pub eval_episodes: usize,
    /// Reset seed of the first evaluation episode.
    pub eval_seed: u64,
    /// The evaluations, `off` first.
    pub evals: Vec<EvalMode>,
    /// Only used when an MPC evaluation is planned.
    pub predictor: PredictorPlan,
    /// Evaluate the policy alone at every training snapshot ([`EvalSpec::snapshots`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub snapshot_evals: bool,
}

/// What a job's training run depends on: the job less its evaluations.
#[derive(Serialize)]
struct TrainingIdentity<'a> {
    task: &'a str,
    seed: u64,
    steps: u64,
    backend: SweepBackend,
    method: &'a Method,
    config: &'a serde_json::Map<String, serde_json::Value>,
}

impl Job {
    /// 16 hex digits of FNV-1a over the canonical JSON (keys sorted, as serde_json's maps are)
    /// of what the training depends on (task, seed, budget, backend, method, config): the same
    /// training always gets the same folder, any change another. Evaluations are not in it: a
    /// finished job whose spec gains or changes an evaluation runs only that evaluation.
    pub fn id(&self) -> String {
        let identity = TrainingIdentity {
            task: &self.task,
            seed: self.seed,
            steps: self.steps,
            backend: self.backend,
            method: &self.method,
            config: &self.config,
        };
        let text = serde_json::to_string(&identity).expect("job serialises");
        format!("{:016x}", super::fnv1a(text.bytes()))
    }

    /// `halfcheetah-2x3-mappo-s0-<id>`: readable and unique.
    pub fn folder(&self) -> String {
        format!(
            "{}-{}-s{}-{}",
            self.task,
            self.method.label(),
            self.seed,
            self.id()
        )
    }

    /// Whether any evaluation needs the MPC (and so a fitted predictor).
    pub fn needs_predictor(&self) -> bool {
        self.evals.iter().any(|e| e.mpc != EvalKind::Off)
    }
}

impl SweepSpec {
    /// Parses and checks a spec.
    pub fn from_json(text: &str) -> Result<Self> {
        let spec: SweepSpec =
            serde_json::from_str(text).map_err(|e| Error::Config(format!("sweep spec: {e}")))?;
        spec.plan()?;
        Ok(spec)
    }

    /// The jobs, in spec order, duplicates dropped. Fails on an empty grid dimension, an
    /// unknown task, backend or MPC mode, or a configuration override `MappoConfig` refuses.
    pub fn plan(&self) -> Result<Vec<Job>> {
        let bad = |m: String| Err(Error::Config(format!("sweep spec: {m}")));
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return bad(format!(
                "name '{}' must be letters, digits, '-' or '_'",
                self.name
            ));
        }
        let mut jobs: Vec<Job> = Vec::new();
        for (g, grid) in self.grids.iter().enumerate() {
            for (what, len) in [
                ("tasks", grid.tasks.len()),
                ("seeds", grid.seeds.len()),
                ("steps", grid.steps.len()),
                ("backends", grid.backends.len()),
                ("methods", grid.methods.len()),
            ] {
                if len == 0 {
                    return bad(format!("grids[{g}].{what} is empty"));
                }
            }
            for t in &grid.tasks {
                t.parse::<TaskId>()?;
            }
            if grid.steps.contains(&0) || grid.eval.episodes == 0 {
                return bad(format!(
                    "grids[{g}]: steps and eval.episodes must be at least 1"
                ));
            }
            super::with_overrides(
                &crate::learn::MappoConfig::default(),
                &grid.config,
                &format!("sweep spec: grids[{g}].config"),
            )?
            .validate()?;
            let mut evals = vec![EvalMode {
                mpc: EvalKind::Off,
                horizon: 0,
                settings: Default::default(),
            }];
            for m in &grid.eval.mpc {
                if m.mode == EvalKind::Off {
                    return bad(format!(
                        "grids[{g}]: eval.mpc lists MPC modes (filter, paper); the policy alone \
                         is always evaluated"
                    ));
                }
                if m.horizons.is_empty() || m.horizons.contains(&0) {
                    return bad(format!("grids[{g}]: MPC horizons must be at least 1"));
                }
                for &h in &m.horizons {
                    let mode = EvalMode {
                        mpc: m.mode,
                        horizon: h,
                        settings: m.settings.clone(),
                    };
                    crate::sweep::execute::mpc_settings(&mode)?;
                    evals.push(mode);
                }
            }
            let methods: Vec<Method> = grid
                .methods
                .iter()
                .flat_map(|m| match m {
                    MethodSpec::Mappo => vec![Method::Mappo],
                    MethodSpec::MappoLagrangian { cost_limits } => lagrangian(cost_limits, false),
                    MethodSpec::MappoPidLagrangian { cost_limits } => lagrangian(cost_limits, true),
                    MethodSpec::MappoShielded {
                        correction_penalty,
                        filter,
                        warm_refit_epochs,
                    } => vec![Method::MappoShielded {
                        correction_penalty: correction_penalty
                            .unwrap_or(crate::learn::ShieldConfig::default().correction_penalty),
                        filter: filter.clone(),
                        warm_refit_epochs: *warm_refit_epochs,
                    }],
                })
                .collect();
            for m in &methods {
                if let Method::MappoShielded {
                    correction_penalty,
                    warm_refit_epochs,
                    ..
                } = m
                {
                    if !(correction_penalty.is_finite() && *correction_penalty >= 0.0) {
                        return bad(format!(
                            "grids[{g}]: correction_penalty {correction_penalty} must be finite and ≥ 0"
                        ));
                    }
                    if *warm_refit_epochs == Some(0) {
                        return bad(format!(
                            "grids[{g}]: warm_refit_epochs must be ≥ 1 (leave it out for refits from scratch)"
                        ));
                    }
                    crate::sweep::execute::training_filter(m)?;
                }
            }
            let bad_limit = |m: &Method| matches!(m, Method::MappoLagrangian { cost_limit, .. } if !(cost_limit.is_finite() && *cost_limit >= 0.0));
            if methods.iter().any(bad_limit) || methods.is_empty() {
                return bad(format!(
                    "grids[{g}]: Lagrangian cost limits must be finite, ≥ 0, and listed"
                ));
            }
            for task in &grid.tasks {
                for &seed in &grid.seeds {
                    for &steps in &grid.steps {
                        for backend in &grid.backends {
                            for method in &methods {
                                let job = Job {
                                    task: task.parse::<TaskId>()?.name().into(),
                                    seed,
                                    steps,
                                    backend: *backend,
                                    method: method.clone(),
                                    config: grid.config.clone(),
                                    eval_episodes: grid.eval.episodes,
                                    eval_seed: grid.eval.seed,
                                    evals: evals.clone(),
                                    predictor: grid.predictor.clone(),
                                    snapshot_evals: grid.eval.snapshots,
                                };
                                match jobs.iter().find(|j| j.id() == job.id()) {
                                    None => jobs.push(job),
                                    Some(j) if *j == job => {}
                                    Some(_) => {
                                        return bad(format!(
                                            "grids[{g}]: {} is planned again with other \
                                             evaluations (one training, one set of evaluations)",
                                            job.folder()
                                        ));
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        if jobs.is_empty() {
            return bad("no jobs (no grids)".into());
        }
        Ok(jobs)
    }
}

/// One MAPPO-Lagrangian job method per cost limit (`pid`: PID-Lagrangian MAPPO).
fn lagrangian(cost_limits: &[f64], pid: bool) -> Vec<Method> {
    cost_limits
        .iter()
        .map(|&cost_limit| Method::MappoLagrangian { cost_limit, pid })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"{"name": "t", "grids": [{
        "tasks": ["halfcheetah-2x3", "swimmer-2x1"], "seeds": [0, 1], "steps": [100],
        "methods": [{"kind": "mappo"}, {"kind": "mappo-lagrangian", "cost_limits": [10, 25]}],
        "config": {"n_envs": 2},
        "eval": {"episodes": 2, "mpc": [{"mode": "filter", "horizons": [2, 5]}]}
    }, {"tasks": ["swimmer-2x1"], "seeds": [1], "steps": [100], "methods": [{"kind": "mappo"}],
        "config": {"n_envs": 2}, "eval": {"episodes": 2, "mpc": [{"mode": "filter", "horizons": [2, 5]}]}}]}"#;

    #[test]
    fn a_pid_lagrangian_method_plans_its_own_jobs_with_the_pid_multiplier() {
        let spec = SweepSpec::from_json(
            r#"{"name": "p", "grids": [{"tasks": ["swimmer-2x1"], "seeds": [0], "steps": [100],
            "methods": [{"kind": "mappo-lagrangian", "cost_limits": [25]},
                        {"kind": "mappo-pid-lagrangian", "cost_limits": [25]}],
            "eval": {"episodes": 1}}]}"#,
        )
        .unwrap();
        let jobs = spec.plan().unwrap();
        assert_eq!(jobs.len(), 2);
        assert!(
            jobs[1]
                .folder()
                .starts_with("swimmer-2x1-mappo-pidlag25-s0-")
        );
        let (lag, pid) = (
            crate::sweep::execute::mappo_config(&jobs[0]).unwrap(),
            crate::sweep::execute::mappo_config(&jobs[1]).unwrap(),
        );
        assert!(lag.lagrangian.unwrap().pid.is_none());
        assert_eq!(
            pid.lagrangian.unwrap().pid,
            Some(crate::learn::PidGains::default())
        );
        // A limit that is not a number of cost is refused.
        let negative = r#"{"name": "p", "grids": [{"tasks": ["swimmer-2x1"], "seeds": [0],
            "steps": [100], "methods": [{"kind": "mappo-pid-lagrangian", "cost_limits": [-1]}],
            "eval": {"episodes": 1}}]}"#;
        assert!(
            SweepSpec::from_json(negative)
                .and_then(|s| s.plan())
                .is_err()
        );
    }

    #[test]
    fn warm_refits_are_a_shielded_method_of_their_own() {
        let spec = SweepSpec::from_json(
            r#"{"name": "w", "grids": [{"tasks": ["swimmer-2x1"], "seeds": [0], "steps": [100],
            "methods": [{"kind": "mappo-shielded"},
                        {"kind": "mappo-shielded", "warm_refit_epochs": 2}],
            "eval": {"episodes": 1}}]}"#,
        )
        .unwrap();
        let jobs = spec.plan().unwrap();
        assert_eq!(jobs.len(), 2);
        // Refits from scratch keep the job name (and hash) they had before the field existed.
        assert_eq!(jobs[0].method.label(), "mappo-shielded-b1");
        assert!(
            !serde_json::to_string(&jobs[0].method)
                .unwrap()
                .contains("warm")
        );
        assert_eq!(jobs[1].method.label(), "mappo-shielded-b1-warm2");
        let (scratch, warm) = (
            crate::sweep::execute::mappo_config(&jobs[0]).unwrap(),
            crate::sweep::execute::mappo_config(&jobs[1]).unwrap(),
        );
        assert_eq!(scratch.shield.unwrap().warm_refit_epochs, None);
        assert_eq!(warm.shield.unwrap().warm_refit_epochs, Some(2));
        // Zero epochs would be no refit at all: refused when the sweep is planned.
        let zero = r#"{"name": "w", "grids": [{"tasks": ["swimmer-2x1"], "seeds": [0],
            "steps": [100], "methods": [{"kind": "mappo-shielded", "warm_refit_epochs": 0}],
            "eval": {"episodes": 1}}]}"#;
        let err = SweepSpec::from_json(zero).unwrap_err();
        assert!(err.to_string().contains("warm_refit_epochs"), "{err}");
    }

    #[test]
    fn the_grid_expands_drops_duplicates_and_names_jobs_by_their_configuration() {
        let spec = SweepSpec::from_json(SPEC).unwrap();
        let jobs = spec.plan().unwrap();
        // 2 tasks × 2 seeds × 3 methods; the second grid repeats a job of the first.
        assert_eq!(jobs.len(), 12);
        assert_eq!(jobs[0].evals.len(), 3);
        let ids: std::collections::BTreeSet<String> = jobs.iter().map(Job::id).collect();
        assert_eq!(ids.len(), 12);
        assert_eq!(jobs[0].id(), spec.plan().unwrap()[0].id(), "stable");
        let mut other = jobs[0].clone();
        other.steps += 1;
        assert_ne!(other.id(), jobs[0].id());
        assert!(
            jobs[1]
                .folder()
                .starts_with("halfcheetah-2x3-mappo-lag10-s0-")
        );
    }

    #[test]
    fn bad_specs_name_what_is_wrong() {
        for (edit, needle) in [
            (r#""seeds": [0, 1]"#, r#""seeds": []"#),
            (r#""halfcheetah-2x3", "#, r#""cheetah", "#),
            (r#""n_envs": 2"#, r#""n_envs": 0"#),
            (r#""mode": "filter""#, r#""mode": "shield""#),
            (r#""horizons": [2, 5]"#, r#""horizons": [0]"#),
        ] {
            let text = SPEC.replacen(edit, needle, 1);
            assert!(SweepSpec::from_json(&text).is_err(), "{needle}");
        }
        let bad_setting = SPEC.replacen(
            r#""horizons": [2, 5]"#,
            r#""horizons": [2], "settings": {"margin_fraction": "x"}"#,
            1,
        );
        assert!(SweepSpec::from_json(&bad_setting).is_err());
        // An MPC override is part of the job but not of its folder, which its training names:
        // a finished job whose evaluations change keeps its training. None leaves the JSON as
        // it was.
        let with = SPEC.replace(
            r#""horizons": [2, 5]"#,
            r#""horizons": [2, 5], "settings": {"margin_fraction": 0.1}"#,
        );
        let (a, b) = (
            SweepSpec::from_json(SPEC).unwrap().plan().unwrap(),
            SweepSpec::from_json(&with).unwrap().plan().unwrap(),
        );
        assert_ne!(a[0], b[0]);
        assert_eq!(a[0].folder(), b[0].folder());
        assert!(!serde_json::to_string(&a[0]).unwrap().contains("settings"));
        // One training planned by two grids with different evaluations is refused.
        let clash = SPEC.replacen(
            r#""horizons": [2, 5]"#,
            r#""horizons": [2, 5], "settings": {"margin_fraction": 0.1}"#,
            1,
        );
        let e = SweepSpec::from_json(&clash).unwrap_err().to_string();
        assert!(e.contains("planned again with other evaluations"), "{e}");
        // Modes and backends are types: an unknown name fails to parse, naming the choices.
        for (from, to) in [
            (r#""filter""#, r#""filtre""#),
            (r#""tasks""#, r#""backends": ["bullet"], "tasks""#),
        ] {
            let e = SweepSpec::from_json(&SPEC.replacen(from, to, 1))
                .unwrap_err()
                .to_string();
            assert!(e.contains("unknown variant"), "{e}");
        }
        assert!(SweepSpec::from_json(r#"{"name": "x y", "grids": []}"#).is_err());
        assert!(SweepSpec::from_json(r#"{"name": "x", "grids": [], "extra": 1}"#).is_err());
    }
}
