use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::run::{read_run, write_learning_curves};
use deepsafempc::learn::{LagrangianConfig, MappoConfig, TrainOptions, train};
use indicatif::{ProgressBar, ProgressStyle};

use super::{BackendName, PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Task to train (required unless --resume).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Env-step budget (joint control steps summed over the parallel envs).
    #[arg(long, default_value_t = 10_000_000)]
    pub steps: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run directory (default: out/train/<task>-seed<seed>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its last checkpoint (task, seed and configuration
    /// come from its run.json; --steps may raise the budget).
    #[arg(long, conflicts_with_all = ["task", "config", "lagrangian", "out"])]
    pub resume: Option<PathBuf>,
    /// MAPPO configuration as JSON (omitted fields take the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Train MAPPO-Lagrangian (a cost critic and a multiplier against --cost-limit).
    #[arg(long)]
    pub lagrangian: bool,
    /// Episode cost limit for --lagrangian.
    #[arg(long, default_value_t = 25.0)]
    pub cost_limit: f64,
    /// Parallel environments (overrides the configuration).
    #[arg(long)]
    pub n_envs: Option<usize>,
    /// Checkpoint every K iterations (overrides the configuration).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Transitions kept for the predictor (overrides the configuration; 0 keeps none).
    #[arg(long)]
    pub transitions_cap: Option<usize>,
    /// Print one JSON summary instead of the progress bar's last line.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let (task, seed, cfg, out, physics) = match &args.resume {
        Some(dir) => {
            let run = read_run(dir)?;
            let mut physics = args.physics.clone();
            physics.backend = match run.backend.as_str() {
                "mujoco" => BackendName::Mujoco,
                _ => BackendName::Rapier,
            };
            (
                run.task.parse::<TaskId>()?,
                run.seed,
                run.config,
                dir.clone(),
                physics,
            )
        }
        None => {
            let Some(task) = args.task else {
                bail!("--task is required (or --resume DIR)");
            };
            let mut cfg = match &args.config {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    serde_json::from_str::<MappoConfig>(&text)
                        .with_context(|| format!("{} is not a MAPPO configuration", p.display()))?
                }
                None => MappoConfig::default(),
            };
            if args.lagrangian {
                cfg.lagrangian = Some(LagrangianConfig {
                    cost_limit: args.cost_limit,
                    ..cfg.lagrangian.unwrap_or_default()
                });
            }
            if let Some(n) = args.n_envs {
                cfg.n_envs = n;
            }
            if let Some(k) = args.checkpoint_every {
                cfg.checkpoint_every = k;
            }
            if let Some(c) = args.transitions_cap {
                cfg.transitions_cap = c;
            }
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from(format!("out/train/{task}-seed{}", args.seed)));
            (task, args.seed, cfg, out, args.physics.clone())
        }
    };
    let opts = TrainOptions {
        env: physics.config(task)?,
        cfg,
        seed,
        total_steps: args.steps,
        out_dir: out.clone(),
        resume: args.resume.is_some(),
    };
    let bar = ProgressBar::new(args.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {human_pos}/{human_len} steps  {msg}",
        )?
        .progress_chars("=> "),
    );
    if args.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // Without a terminal (logs, CI) the bar is invisible: print one line per iteration instead.
    let plain_log = bar.is_hidden() && !args.json;
    let summary = train(&opts, &mut |m| {
        bar.set_position(m.env_steps);
        let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
        let line = format!(
            "it {} | {:.0} steps/s | return {} | cost {} | std {:.3}{}",
            m.iteration,
            m.steps_per_second,
            f(m.episode_return),
            f(m.episode_cost),
            m.action_std,
            m.lagrange_multiplier
                .map_or(String::new(), |l| format!(" | lambda {l:.3}"))
        );
        if plain_log {
            eprintln!("{} steps | {line}", m.env_steps);
        }
        bar.set_message(line);
    })?;
    bar.finish();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{task}: {} iterations, {} env steps, {:.0} steps/s this call -> {}",
            summary.iterations,
            summary.env_steps,
            summary.steps_per_second,
            out.display()
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run directory (with run.json and metrics.jsonl).
    pub dir: PathBuf,
}

pub fn plot(args: PlotArgs) -> anyhow::Result<()> {
    let path = write_learning_curves(&args.dir)?;
    println!("{}", path.display());
    Ok(())
}
