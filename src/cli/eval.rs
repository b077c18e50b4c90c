use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use deepsafempc::env::TaskId;
use deepsafempc::learn::{Predictor, TransitionBuffer, load_policy};
use deepsafempc::mpc::{MpcMode, MpcSettings};
use deepsafempc::safe::{DynamicsChoice, SafeEvalOptions, SafeEvalReport, evaluate_safe};

use super::{PhysicsArgs, parse_task};

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MpcName {
    Off,
    Filter,
    Paper,
}

impl From<MpcName> for MpcMode {
    fn from(m: MpcName) -> Self {
        match m {
            MpcName::Off => MpcMode::Off,
            MpcName::Filter => MpcMode::Filter,
            MpcName::Paper => MpcMode::Paper,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DynamicsName {
    Learned,
    Simulator,
}

/// MPC options shared by `eval` and `run`.
#[derive(Args, Debug, Clone, Default)]
pub struct MpcArgs {
    /// A JSON file with MpcSettings fields (the flags below override it).
    #[arg(long)]
    pub mpc_settings: Option<PathBuf>,
    /// Stages in the horizon (default 10).
    #[arg(long, value_parser = super::count)]
    pub horizon: Option<usize>,
    /// Full SQP with up to this many iterations per control step (turns real-time iteration
    /// off; the default is RTI: one QP per step from the shifted previous solution).
    #[arg(long, value_parser = super::count)]
    pub iterations: Option<usize>,
    /// Enforced limit = threshold · (1 − margin) (default 0.05).
    #[arg(long, value_parser = super::fraction)]
    pub margin: Option<f64>,
    /// Weight of the predicted task reward in the filter's objective (default 0).
    #[arg(long, value_parser = super::non_negative)]
    pub reward_weight: Option<f64>,
    /// Per-step time budget before falling back (default 40 ms; 60 s with the simulator
    /// dynamics, which are an analysis tool, not a real-time model).
    #[arg(long, value_parser = super::positive)]
    pub time_budget_ms: Option<f64>,
}

/// Settings shipped beside a policy (`mpc_settings.json`), if any.
pub const SHIPPED_SETTINGS: &str = "mpc_settings.json";

impl MpcArgs {
    /// The settings: `--mpc-settings`, else the policy folder's `mpc_settings.json`, else the
    /// defaults; then the flags.
    pub fn settings_for(
        &self,
        mode: MpcMode,
        policy: &std::path::Path,
    ) -> anyhow::Result<MpcSettings> {
        let shipped = policy.join(SHIPPED_SETTINGS);
        if self.mpc_settings.is_none() && policy.is_dir() && shipped.is_file() {
            let with = MpcArgs {
                mpc_settings: Some(shipped),
                ..self.clone()
            };
            return with.settings(mode);
        }
        self.settings(mode)
    }

    pub fn settings(&self, mode: MpcMode) -> anyhow::Result<MpcSettings> {
        let mut s: MpcSettings = match &self.mpc_settings {
            Some(p) => serde_json::from_str(
                &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            )
            .with_context(|| format!("{}: not MPC settings", p.display()))?,
            None => MpcSettings::default(),
        };
        s.mode = mode;
        if let Some(h) = self.horizon {
            s.horizon = h;
        }
        if let Some(i) = self.iterations {
            s.max_iterations = i;
            s.real_time_iteration = false;
        }
        if let Some(m) = self.margin {
            s.margin_fraction = m;
        }
        if let Some(b) = self.reward_weight {
            s.reward_weight = b;
        }
        if let Some(t) = self.time_budget_ms {
            s.time_budget_ms = t;
        }
        Ok(s)
    }
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    /// A run directory, an assets/policies/<task> directory, or a policy/checkpoint file.
    #[arg(long)]
    pub policy: PathBuf,
    #[arg(long, default_value_t = 10, value_parser = super::count)]
    pub episodes: usize,
    /// Episode i starts from reset seed `seed + i`.
    #[arg(long, default_value_t = 10_000)]
    pub seed: u64,
    /// Sample actions from the Gaussian policy instead of taking its mean.
    #[arg(long)]
    pub stochastic: bool,
    /// Also store the visited transitions (buffer D format) in this file.
    #[arg(long)]
    pub transitions: Option<PathBuf>,
    /// The MPC on top of the policy.
    #[arg(long, value_enum, default_value = "off")]
    pub mpc: MpcName,
    /// The model the MPC plans with.
    #[arg(long, value_enum, default_value = "learned")]
    pub dynamics: DynamicsName,
    /// Predictor file (default: predictor.safetensors beside the policy).
    #[arg(long)]
    pub predictor: Option<PathBuf>,
    #[command(flatten)]
    pub mpc_args: MpcArgs,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// The predictor beside a policy (a policy directory, or the directory of a policy file).
pub fn default_predictor(policy: &std::path::Path) -> PathBuf {
    let dir = if policy.is_dir() {
        policy.to_path_buf()
    } else {
        policy.parent().map(PathBuf::from).unwrap_or_default()
    };
    dir.join(deepsafempc::learn::predictor::PREDICTOR_FILE)
}

pub fn dynamics_choice(
    mode: MpcMode,
    dynamics: DynamicsName,
    predictor: Option<&PathBuf>,
    policy: &std::path::Path,
) -> anyhow::Result<DynamicsChoice> {
    Ok(match (mode, dynamics) {
        (MpcMode::Off, _) | (_, DynamicsName::Simulator) => DynamicsChoice::Simulator,
        (_, DynamicsName::Learned) => {
            let path = predictor
                .cloned()
                .unwrap_or_else(|| default_predictor(policy));
            let p = Predictor::load(&path).with_context(|| {
                format!(
                    "the MPC needs a predictor: {} (train one with `predictor fit`, or pass --predictor or --dynamics simulator)",
                    path.display()
                )
            })?;
            DynamicsChoice::Learned(p)
        }
    })
}

/// Loads a policy and checks that it is one of `task`.
pub fn load_task_policy(
    path: &std::path::Path,
    task: TaskId,
) -> anyhow::Result<Box<dyn deepsafempc::learn::JointPolicy>> {
    let policy = load_policy(path)?;
    if policy.task() != task {
        bail!(
            "{} holds a {} policy, not {}",
            path.display(),
            policy.task(),
            task
        );
    }
    Ok(policy)
}

/// A note on stderr when the policy was trained on other physics than it is now run on
/// (legitimate, e.g. a transfer test, but worth saying).
pub fn warn_if_other_physics(policy: &std::path::Path, config: &deepsafempc::env::EnvConfig) {
    if let Ok(Some(recorded)) = deepsafempc::learn::policy::recorded_env(policy) {
        let diff = deepsafempc::learn::run::env_differences(&recorded, config);
        if !diff.is_empty() {
            eprintln!(
                "note: {} was trained on other settings than this run uses: {}",
                policy.display(),
                diff.join("; ")
            );
        }
    }
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let policy = super::eval::load_task_policy(&args.policy, args.task)?;
    let config = args.physics.config(args.task)?;
    warn_if_other_physics(&args.policy, &config);
    let mode = MpcMode::from(args.mpc);
    let mut settings = args.mpc_args.settings_for(mode, &args.policy)?;
    if args.dynamics == DynamicsName::Simulator && args.mpc_args.time_budget_ms.is_none() {
        settings.time_budget_ms = 60_000.0;
    }
    let mut dynamics = dynamics_choice(mode, args.dynamics, args.predictor.as_ref(), &args.policy)?;
    // An env error (bad assets) surfaces here instead of yielding a 0-dimensional buffer.
    let mut buffer = match &args.transitions {
        Some(_) => {
            let env = deepsafempc::env::MultiAgentEnv::new(&config)?;
            let action_dim = env.action_dims().iter().sum();
            Some(TransitionBuffer::new(
                args.task,
                env.state_dim(),
                action_dim,
                usize::MAX,
            ))
        }
        None => None,
    };
    let time_budget_ms = settings.time_budget_ms;
    let mut opts = SafeEvalOptions::new(args.episodes, args.seed, settings);
    opts.stochastic = args.stochastic;
    opts.transitions = buffer.as_mut();
    let report = evaluate_safe(policy.as_ref(), &config, &mut dynamics, opts)?;
    if report.mpc.fallback_time_budget > 0 {
        // A wall-clock budget is what a real-time controller needs, but the steps it cut short
        // depend on the machine's load, not on the seed: say so where the figures are made.
        eprintln!(
            "note: {} filter step(s) ran past the {time_budget_ms} ms time budget and applied \
             the fallback; that depends on how busy this machine is, not on the seed \
             (--time-budget-ms 1e9 for figures that are reproducible)",
            report.mpc.fallback_time_budget
        );
    }
    if let (Some(path), Some(buf)) = (&args.transitions, &buffer) {
        buf.save(path, config.backend.name())?;
    }
    if args.json {
        // The command line (policy, seed, backend, settings) travels with the figures, so a
        // table rendered from this JSON can name what produced it.
        super::machine::print_measured(serde_json::to_value(&report)?)?;
    } else {
        print_summary(&args, config.backend.name(), &report);
    }
    Ok(())
}

fn print_summary(args: &EvalArgs, backend: &str, r: &SafeEvalReport) {
    let e = &r.eval;
    println!(
        "{} ({} policy, {} episodes, {}): return {:.1} ± {:.1}, cost {:.1} ± {:.1}, length {:.0}, mean velocity {:.3} (limit {})",
        args.task,
        if args.stochastic {
            "stochastic"
        } else {
            "deterministic"
        },
        args.episodes,
        backend,
        e.mean_return,
        e.std_return,
        e.mean_cost,
        e.std_cost,
        e.mean_length,
        e.mean_velocity,
        args.task.spec().velocity_threshold
    );
    let m = &r.mpc;
    if m.mode != deepsafempc::mpc::MpcMode::Off {
        println!(
            "MPC {} (T {}, {} dynamics{}): median {:.2} ms, p99 {:.2} ms, {:.2} SQP iterations, {} fallbacks, {:.0} % steps already safe, mean action change {:.3}",
            m.mode.name(),
            m.horizon,
            m.dynamics,
            if m.real_time_iteration { ", RTI" } else { "" },
            m.median_ms,
            m.p99_ms,
            m.mean_iterations,
            m.fallbacks,
            100.0 * m.already_safe,
            m.mean_action_change
        );
    }
}
