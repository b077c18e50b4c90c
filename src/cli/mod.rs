//! Subcommands. Each prints a human-readable table, or JSON with `--json`.

mod bench;
mod bench_mpc;
mod bench_train;
mod crosscheck;
mod demo;
mod eval;
mod export;
mod fidelity;
mod machine;
mod predictor;
mod progress;
mod render;
mod rollout;
mod run;
mod soak;
mod sweep;
mod tasks;
mod train;

use clap::{Args, Parser, Subcommand, ValueEnum};
use deepsafempc::env::{BackendKind, EnvConfig, ObsMode, TaskId};
use deepsafempc::physics::RapierSettings;
use deepsafempc::physics::rapier::Contacts;
use deepsafempc::physics::sidecar::{RapierIntegrator, RapierLimits};

#[derive(Parser, Debug)]
#[command(
    name = "deepsafempc",
    version,
    about = "DeepSafeMPC in pure Rust: safe multi-agent velocity tasks on Rapier"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Table of tasks and their dimensions.
    Tasks(tasks::TasksArgs),
    /// Replay a reference file's init state and actions; write the trajectory as JSON.
    Rollout(rollout::RolloutArgs),
    /// Draw the robot's capsules over time (side view) as an animated GIF or SVG.
    Render(render::RenderArgs),
    /// Control steps per second, single env and vectorised.
    Bench(bench::BenchArgs),
    /// MPC time per control step (T = 1, 3, 10, per task) and predictor training time.
    BenchMpc(bench_mpc::BenchMpcArgs),
    /// MAPPO training throughput end to end (env steps/s including learning) and its split.
    BenchTrain(bench_train::BenchTrainArgs),
    /// Compare the backend with the MuJoCo reference data (trajectories and ensembles).
    Fidelity(fidelity::FidelityArgs),
    /// DeepSafeMPC end to end (the default): shipped MAPPO policy, the predictor's data loop,
    /// evaluation with and without the safety filter, a report folder.
    Run(run::RunArgs),
    /// One episode per task with a scripted gait, random actions and the shipped policy.
    Demo(demo::DemoArgs),
    /// Write the MuJoCo model (MJCF) generated from the task's URDF + sidecar assets.
    ExportMjcf(export::ExportArgs),
    /// Rapier against MuJoCo live on the same states and actions, with SVG overlays (needs the
    /// `mujoco` feature).
    Crosscheck(crosscheck::CrosscheckArgs),
    /// Train MAPPO (or MAPPO-Lagrangian with --lagrangian) on a task; resumable.
    Train(train::TrainArgs),
    /// Evaluate a trained policy: mean ± std of episode return and cost.
    Eval(eval::EvalArgs),
    /// Redraw a run's learning curves (return and cost against env steps) as SVG.
    Plot(train::PlotArgs),
    /// The dynamics predictor: train, evaluate, or fit with the whole data loop.
    Predictor(predictor::PredictorArgs),
    /// Random actions (extreme ones included) and state perturbations for N steps per task on
    /// each backend: divergences caught, non-finite outputs (must be 0), steps/s.
    Soak(soak::SoakArgs),
    /// Sweeps over tasks, seeds, methods, budgets and backends: plan, run locally, emit Slurm or
    /// Kubernetes jobs, compare outputs.
    Sweep(sweep::SweepArgs),
    /// Statistics over seeds of finished sweep jobs: mean, median, IQM with bootstrap intervals,
    /// probability of improvement, learning curves with bands.
    Report(sweep::ReportArgs),
    /// Print this command-line reference as markdown, rendered from the clap definitions (the
    /// book's `docs/src/cli-reference.md`).
    #[command(hide = true)]
    CliReference,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendName {
    #[default]
    Rapier,
    /// MuJoCo 3.17.0 (needs a build with `--features mujoco`).
    Mujoco,
}

/// Physics options shared by the subcommands.
#[derive(Args, Debug, Clone, Default)]
pub struct PhysicsArgs {
    /// Physics engine [default: rapier; on --resume, the run's].
    #[arg(long, value_enum)]
    pub backend: Option<BackendName>,
    /// Rapier steps per MuJoCo timestep (default: the asset's `rapier.substeps`).
    #[arg(long, value_parser = count)]
    pub substeps: Option<usize>,
    /// Rapier time integration (default: the asset's `rapier.integrator`).
    #[arg(long, value_enum)]
    pub integrator: Option<IntegratorName>,
    /// Rapier PGS iterations per solver step (Rapier default 1).
    #[arg(long, value_parser = count)]
    pub pgs_iterations: Option<usize>,
    /// Rapier stabilization iterations (Rapier default 1).
    #[arg(long)]
    pub stabilization_iterations: Option<usize>,
    /// Rapier allowed penetration in m (Rapier default 0.005).
    #[arg(long, value_parser = non_negative)]
    pub allowed_linear_error: Option<f64>,
    /// Rapier max corrective velocity in m/s (Rapier default 3).
    #[arg(long, value_parser = non_negative)]
    pub max_corrective_velocity: Option<f64>,
    /// Joint limits under Euler: Rapier's hard constraints or MuJoCo-style soft ones (default:
    /// the asset's `rapier.limits`).
    #[arg(long, value_enum)]
    pub limits: Option<LimitsName>,
    /// Rapier floor-contact softness: natural frequency (Hz) and damping ratio (Rapier: 60 10).
    #[arg(long, num_args = 2, value_names = ["HZ", "ZETA"], value_parser = non_negative)]
    pub contact_softness: Option<Vec<f64>>,
    /// Contact and limit model on Rapier: MuJoCo's soft constraints (default) or Rapier's rigid
    /// contacts and its own step (the other Rapier flags apply to `rapier` only).
    /// [default: mujoco]
    #[arg(long, value_enum)]
    pub contacts: Option<ContactsName>,
    /// MuJoCo contacts: start each constraint solve from the unconstrained acceleration instead
    /// of the previous step's, making every step a function of (qpos, qvel, ctrl) alone.
    #[arg(long)]
    pub no_warmstart: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ContactsName {
    #[default]
    Mujoco,
    Rapier,
}

impl From<ContactsName> for Contacts {
    fn from(c: ContactsName) -> Self {
        match c {
            ContactsName::Mujoco => Contacts::Mujoco,
            ContactsName::Rapier => Contacts::Rapier,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitsName {
    Hard,
    Soft,
}

impl From<LimitsName> for RapierLimits {
    fn from(l: LimitsName) -> Self {
        match l {
            LimitsName::Hard => RapierLimits::Hard,
            LimitsName::Soft => RapierLimits::Soft,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegratorName {
    Euler,
    Rk4,
}

impl From<IntegratorName> for RapierIntegrator {
    fn from(i: IntegratorName) -> Self {
        match i {
            IntegratorName::Euler => RapierIntegrator::Euler,
            IntegratorName::Rk4 => RapierIntegrator::Rk4,
        }
    }
}

impl PhysicsArgs {
    /// The engine asked for (Rapier unless `--backend` says otherwise).
    pub fn engine(&self) -> BackendName {
        self.backend.unwrap_or_default()
    }

    /// The task's environment on these physics options over the defaults.
    pub fn config(&self, task: TaskId) -> anyhow::Result<EnvConfig> {
        self.apply(EnvConfig::new(task))
    }

    /// `base` with the options given on the command line applied; options not given keep
    /// `base`'s values (how `train --resume` keeps the recorded physics).
    pub fn apply(&self, base: EnvConfig) -> anyhow::Result<EnvConfig> {
        let mut c = base;
        let engine = self.backend.unwrap_or(match c.backend {
            BackendKind::Rapier(_) => BackendName::Rapier,
            _ => BackendName::Mujoco,
        });
        match engine {
            BackendName::Rapier => {
                let mut s = match &c.backend {
                    BackendKind::Rapier(s) => s.clone(),
                    _ => RapierSettings::default(),
                };
                self.apply_rapier(&mut s);
                c.backend = BackendKind::Rapier(s);
            }
            BackendName::Mujoco => {
                if let Some(flag) = self.rapier_flag_given() {
                    anyhow::bail!(
                        "{flag} applies to the Rapier backend only, not --backend mujoco"
                    );
                }
                #[cfg(feature = "mujoco")]
                {
                    c.backend = BackendKind::Mujoco;
                }
                #[cfg(not(feature = "mujoco"))]
                anyhow::bail!(
                    "this binary was built without MuJoCo: run `make mujoco`, then `cargo run --release --features mujoco -- ...`"
                );
            }
        }
        c.obs_mode = ObsMode::SafePo;
        Ok(c)
    }

    fn apply_rapier(&self, s: &mut RapierSettings) {
        fn set<T: Copy>(slot: &mut Option<T>, given: Option<T>) {
            if given.is_some() {
                *slot = given;
            }
        }
        set(&mut s.substeps, self.substeps);
        set(&mut s.integrator, self.integrator.map(Into::into));
        set(&mut s.pgs_iterations, self.pgs_iterations);
        set(
            &mut s.stabilization_iterations,
            self.stabilization_iterations,
        );
        set(&mut s.allowed_linear_error, self.allowed_linear_error);
        set(&mut s.max_corrective_velocity, self.max_corrective_velocity);
        set(&mut s.limits, self.limits.map(Into::into));
        set(
            &mut s.contact_softness,
            self.contact_softness.as_deref().map(|v| (v[0], v[1])),
        );
        if let Some(c) = self.contacts {
            s.contacts = c.into();
        }
        if self.no_warmstart {
            s.warmstart = Some(false);
        }
    }

    /// The first Rapier-only option given, by its flag.
    fn rapier_flag_given(&self) -> Option<&'static str> {
        [
            (self.substeps.is_some(), "--substeps"),
            (self.integrator.is_some(), "--integrator"),
            (self.pgs_iterations.is_some(), "--pgs-iterations"),
            (
                self.stabilization_iterations.is_some(),
                "--stabilization-iterations",
            ),
            (
                self.allowed_linear_error.is_some(),
                "--allowed-linear-error",
            ),
            (
                self.max_corrective_velocity.is_some(),
                "--max-corrective-velocity",
            ),
            (self.limits.is_some(), "--limits"),
            (self.contact_softness.is_some(), "--contact-softness"),
            (self.contacts.is_some(), "--contacts"),
            (self.no_warmstart, "--no-warmstart"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

/// A count: a whole number ≥ 1 (steps, episodes, envs, iterations, horizons).
pub fn count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("expected a whole number ≥ 1".into()),
    }
}

/// A finite number (no NaN, no infinity).
pub fn finite(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err("expected a finite number".into()),
    }
}

/// A finite number ≥ 0.
pub fn non_negative(s: &str) -> Result<f64, String> {
    match finite(s) {
        Ok(x) if x >= 0.0 => Ok(x),
        _ => Err("expected a finite number ≥ 0".into()),
    }
}

/// A finite number > 0.
pub fn positive(s: &str) -> Result<f64, String> {
    match finite(s) {
        Ok(x) if x > 0.0 => Ok(x),
        _ => Err("expected a finite number > 0".into()),
    }
}

/// A fraction in [0, 1).
pub fn fraction(s: &str) -> Result<f64, String> {
    match finite(s) {
        Ok(x) if (0.0..1.0).contains(&x) => Ok(x),
        _ => Err("expected a number in [0, 1)".into()),
    }
}

pub fn parse_task(s: &str) -> Result<TaskId, String> {
    s.parse::<TaskId>().map_err(|e| e.to_string())
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        // No subcommand: `run` with its defaults (clap fills them in, so they live in one place).
        None => match Cli::parse_from(["deepsafempc", "run"]).command {
            Some(Command::Run(a)) => run::run(a),
            _ => unreachable!("`run` parses as the run subcommand"),
        },
        Some(Command::Run(a)) => run::run(a),
        Some(Command::CliReference) => {
            print!("{}", clap_markdown::help_markdown::<Cli>());
            Ok(())
        }
        Some(Command::Demo(a)) => demo::run(a),
        Some(Command::Tasks(a)) => tasks::run(a),
        Some(Command::Rollout(a)) => rollout::run(a),
        Some(Command::Render(a)) => render::run(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::BenchTrain(a)) => bench_train::run(a),
        Some(Command::BenchMpc(a)) => bench_mpc::run(a),
        Some(Command::Fidelity(a)) => fidelity::run(a),
        Some(Command::ExportMjcf(a)) => export::run(a),
        Some(Command::Crosscheck(a)) => crosscheck::run(a),
        Some(Command::Train(a)) => train::run(a),
        Some(Command::Eval(a)) => eval::run(a),
        Some(Command::Plot(a)) => train::plot(a),
        Some(Command::Predictor(a)) => predictor::run(a),
        Some(Command::Soak(a)) => soak::run(a),
        Some(Command::Sweep(a)) => sweep::run(a),
        Some(Command::Report(a)) => sweep::report(a),
    }
}
