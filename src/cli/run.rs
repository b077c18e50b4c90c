use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use deepsafempc::env::TaskId;
use deepsafempc::learn::{JointPolicy, MappoConfig, TrainOptions, load_policy, train};
use deepsafempc::mpc::MpcMode;
use deepsafempc::safe::{AggregateOptions, Comparison, PipelineOptions, run_pipeline};

use super::eval::MpcArgs;
use super::predictor::read_config;
use super::progress::Progress;
use super::{BackendName, PhysicsArgs};

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Budget {
    /// Start from the shipped MAPPO policy (minutes).
    #[default]
    Quick,
    /// Train MAPPO from scratch for 1e7 env steps first (hours; resumes an interrupted run).
    Paper,
}

#[derive(Args, Debug, Default)]
pub struct RunArgs {
    /// A task name, or `all` (the paper's three tasks).
    #[arg(long, default_value = "halfcheetah-2x3")]
    pub task: String,
    #[arg(long, value_enum, default_value = "quick")]
    pub budget: Budget,
    /// Report folder root; each task writes `<out>/<task>/`.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 5, value_parser = super::count)]
    pub episodes: usize,
    #[arg(long, default_value_t = 20_000)]
    pub seed: u64,
    /// Perturbed episodes of the predictor's round 0.
    #[arg(long, default_value_t = 16, value_parser = super::count)]
    pub perturbed_episodes: usize,
    /// Filter-on rounds of the predictor's data loop.
    #[arg(long, default_value_t = 1)]
    pub rounds: usize,
    #[arg(long, default_value_t = 4, value_parser = super::count)]
    pub filter_episodes: usize,
    /// Predictor settings (JSON; defaults otherwise).
    #[arg(long)]
    pub predictor_config: Option<PathBuf>,
    /// Skip the paper-mode MPC row.
    #[arg(long)]
    pub no_paper: bool,
    #[command(flatten)]
    pub mpc: MpcArgs,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// `assets/policies` (or `$DEEPSAFEMPC_POLICIES`).
pub fn policies_root() -> PathBuf {
    std::env::var_os("DEEPSAFEMPC_POLICIES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/policies"))
}

/// The shipped policy folder for a task on a backend (`<task>` or `<task>-mujoco`).
pub fn shipped_policy_dir(task: TaskId, backend: BackendName) -> PathBuf {
    let root = policies_root();
    let mujoco = root.join(format!("{}-mujoco", task.name()));
    if backend == BackendName::Mujoco && mujoco.is_dir() {
        mujoco
    } else {
        root.join(task.name())
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let tasks: Vec<TaskId> = if args.task == "all" {
        TaskId::DEEPSAFEMPC.to_vec()
    } else {
        vec![args.task.parse()?]
    };
    let mut reports = Vec::new();
    for task in tasks {
        reports.push(run_task(&args, task)?);
    }
    for r in &reports {
        println!("{}", r.display());
    }
    Ok(())
}

fn mappo(args: &RunArgs, task: TaskId, dir: &Path) -> anyhow::Result<Box<dyn JointPolicy>> {
    match args.budget {
        Budget::Quick => {
            let p = shipped_policy_dir(task, args.physics.engine());
            load_policy(&p).with_context(|| format!("loading the shipped policy {}", p.display()))
        }
        Budget::Paper => {
            let out = dir.join("mappo");
            let steps = 10_000_000;
            let resume = out.join("checkpoint.safetensors").is_file();
            let opts = TrainOptions {
                env: args.physics.config(task)?,
                cfg: MappoConfig::default(),
                seed: 0,
                total_steps: steps,
                out_dir: out.clone(),
                resume,
            };
            let bar = Progress::new(steps, "steps", false);
            train(&opts, &mut |m| {
                bar.update(
                    m.env_steps,
                    &format!(
                        "MAPPO {task}: return {}",
                        m.episode_return.map_or("-".into(), |r| format!("{r:.1}"))
                    ),
                )
            })?;
            bar.finish();
            Ok(load_policy(&out)?)
        }
    }
}

fn run_task(args: &RunArgs, task: TaskId) -> anyhow::Result<PathBuf> {
    let out_dir = args.out.join(task.name());
    let policy = mappo(args, task, &out_dir)?;
    // Beside MAPPO, the shipped policies of the same task on Rapier: MAPPO-Lagrangian alone, and
    // the policy trained through the shield with its own predictor and deployment filter.
    let shipped = |suffix: &str| {
        let dir = policies_root().join(format!("{}-{suffix}", task.name()));
        (args.budget == Budget::Quick
            && args.physics.engine() == BackendName::Rapier
            && dir.join("policy.safetensors").is_file())
        .then_some(dir)
    };
    let lag = shipped("lag").map(|d| load_policy(&d)).transpose()?;
    let shielded = match shipped("shielded") {
        Some(d) => Some((
            load_policy(&d)?,
            deepsafempc::learn::Predictor::load(&d)?,
            MpcArgs::default().settings_for(MpcMode::Filter, &d)?,
        )),
        None => None,
    };
    let mut comparisons = Vec::new();
    if let Some(p) = &lag {
        comparisons.push(Comparison {
            name: "MAPPO-Lagrangian".into(),
            policy: p.as_ref(),
            filter: None,
        });
    }
    if let Some((p, model, settings)) = &shielded {
        comparisons.push(Comparison {
            name: "MAPPO trained through the shield + its filter".into(),
            policy: p.as_ref(),
            filter: Some((model.clone(), settings.clone())),
        });
    }
    let settings = match args.budget {
        Budget::Quick => args.mpc.settings_for(
            MpcMode::Filter,
            &shipped_policy_dir(task, args.physics.engine()),
        )?,
        Budget::Paper => args.mpc.settings(MpcMode::Filter)?,
    };
    let mut predictor = read_config(&args.predictor_config)?;
    if args.predictor_config.is_none() {
        predictor.epochs = 120;
        predictor.patience = 15;
    }
    let opts = PipelineOptions {
        env: args.physics.config(task)?,
        aggregate: AggregateOptions {
            perturbed_episodes: args.perturbed_episodes,
            rounds: args.rounds,
            filter_episodes: args.filter_episodes,
            settings: settings.clone(),
            predictor,
            ..AggregateOptions::default()
        },
        settings,
        eval_episodes: args.episodes,
        eval_seed: args.seed,
        paper_mode: !args.no_paper,
        frame_every: 4,
        out_dir: out_dir.clone(),
    };
    let bar = Progress::spinner(false);
    let report = run_pipeline(
        policy.as_ref(),
        &comparisons,
        &opts,
        &mut |msg, e| match e {
            Some(e) => bar.message(&format!(
                "{task}: {msg} | epoch {} | val velocity RMSE {:.4} m/s",
                e.epoch, e.val_velocity_rmse
            )),
            None => bar.message(&format!("{task}: {msg}")),
        },
    )?;
    bar.finish();
    eprintln!("\n{task} ({:.0} s):", report.seconds);
    eprintln!("| policy | return | cost | MPC median ms |");
    eprintln!("|---|---|---|---|");
    for row in &report.rows {
        let e = &row.report.eval;
        eprintln!(
            "| {} | {:.1} | {:.1} | {} |",
            row.name,
            e.mean_return,
            e.mean_cost,
            if row.report.mpc.mode == deepsafempc::mpc::MpcMode::Off {
                "–".to_string()
            } else {
                format!("{:.2}", row.report.mpc.median_ms)
            }
        );
    }
    Ok(out_dir.join("report.md"))
}
