use std::path::PathBuf;

use super::progress::Progress;
use anyhow::{Context, bail};
use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::run::read_run;
use deepsafempc::learn::{
    ActionFilter, MappoConfig, ShieldConfig, TrainOptions, train_with_filter,
};
use deepsafempc::mpc::MpcMode;
use deepsafempc::safe::{DEFAULT_COST_LIMIT, TrainingShield};
use deepsafempc::viz::curves::write_learning_curves;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Task to train (required unless --resume).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Env-step budget (joint control steps summed over the parallel envs) [default: 1e7; on
    /// --resume, the run's; it may be raised].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: Option<u64>,
    /// [default: 0]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory (default: out/train/<task>-seed<seed>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its last checkpoint. Task, seed, physics and
    /// the whole configuration come from its run.json; a flag that contradicts them is an error
    /// naming the field (only --steps may change, to extend the run).
    #[arg(long, conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// MAPPO configuration as JSON (omitted fields take the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Train MAPPO-Lagrangian (a cost critic and a multiplier against --cost-limit).
    #[arg(long, group = "lagrangian_method")]
    pub lagrangian: bool,
    /// Train PID-Lagrangian MAPPO: MAPPO-Lagrangian with λ the output of a PID controller on
    /// the episode cost (Stooke et al. 2020; gains OmniSafe's CPPO-PID defaults, K_p 0.1, K_i
    /// 0.01, K_d 0.01; others through --config's `lagrangian.pid`).
    #[arg(long, group = "lagrangian_method")]
    pub pid_lagrangian: bool,
    /// Episode cost limit for --lagrangian or --pid-lagrangian [default: 25].
    #[arg(long, requires = "lagrangian_method", value_parser = super::non_negative)]
    pub cost_limit: Option<f64>,
    /// Parallel environments (overrides the configuration).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub n_envs: Option<u64>,
    /// Checkpoint every K iterations (overrides the configuration).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub checkpoint_every: Option<u64>,
    /// Transitions kept for the predictor (overrides the configuration; 0 keeps none).
    #[arg(long)]
    pub transitions_cap: Option<usize>,
    /// Train through the MPC safety filter: rollouts execute the filtered action, the learner
    /// is penalised for the correction, and the filter plans on a predictor refit online from
    /// the run's buffer D.
    #[arg(long)]
    pub shield: bool,
    /// The training filter's horizon [default: 1: the filter holds the proposed action, so
    /// longer horizons only look further along the same action].
    #[arg(long, requires = "shield", value_parser = super::count)]
    pub horizon: Option<usize>,
    /// The training filter's MPC settings as JSON (any MpcSettings fields; --horizon overrides).
    #[arg(long, requires = "shield")]
    pub shield_settings: Option<PathBuf>,
    /// β: the learner's reward is r − β‖clip(a_proposed) − a_applied‖² [default: 1].
    #[arg(long, requires = "shield", value_parser = super::non_negative)]
    pub correction_penalty: Option<f64>,
    /// Refit the online predictor every K iterations [default: 10].
    #[arg(long, requires = "shield", value_parser = super::count)]
    pub refit_every: Option<usize>,
    /// Warm-start each refit after the first from the last predictor and train it this many
    /// epochs: faster refits, a larger predictor error [default: off, every refit from
    /// scratch].
    #[arg(long, requires = "shield", value_parser = super::count)]
    pub warm_refit_epochs: Option<usize>,
    /// The action the policy gradient credits where the filter corrected the proposal
    /// [default: proposed, the filter as part of the environment].
    #[arg(long, requires = "shield", value_enum)]
    pub credited_action: Option<deepsafempc::learn::CreditedAction>,
    /// Print one JSON summary instead of the progress bar's last line.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// The MAPPO configuration: `base` with the command line's overrides applied.
fn configure(args: &TrainArgs, base: MappoConfig) -> anyhow::Result<MappoConfig> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            serde_json::from_str::<MappoConfig>(&text)
                .with_context(|| format!("{} is not a MAPPO configuration", p.display()))?
        }
        None => base,
    };
    if args.lagrangian || args.pid_lagrangian {
        let mut lag = cfg.lagrangian.unwrap_or_default();
        if let Some(limit) = args.cost_limit {
            lag.cost_limit = limit;
        }
        if args.pid_lagrangian && lag.pid.is_none() {
            lag.pid = Some(deepsafempc::learn::PidGains::default());
        }
        if args.lagrangian && lag.pid.is_some() {
            anyhow::bail!(
                "--lagrangian asks for the gradient-ascent multiplier, but the configuration sets \
                 lagrangian.pid: use --pid-lagrangian for PID-Lagrangian MAPPO"
            );
        }
        cfg.lagrangian = Some(lag);
    }
    if let Some(n) = args.n_envs {
        cfg.n_envs = n as usize;
    }
    if let Some(k) = args.checkpoint_every {
        cfg.checkpoint_every = k as usize;
    }
    if let Some(c) = args.transitions_cap {
        cfg.transitions_cap = c;
    }
    if args.shield {
        let mut sh = cfg.shield.unwrap_or_default();
        if let Some(b) = args.correction_penalty {
            sh.correction_penalty = b;
        }
        if let Some(k) = args.refit_every {
            sh.refit_every = k;
        }
        if let Some(e) = args.warm_refit_epochs {
            sh.warm_refit_epochs = Some(e);
        }
        if let Some(c) = args.credited_action {
            sh.credited_action = c;
        }
        cfg.shield = Some(sh);
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The training shield of a run: recorded settings on resume, else `--shield-settings` or the
/// defaults, then `--horizon`.
fn training_filter(
    args: &TrainArgs,
    recorded: Option<&serde_json::Value>,
    env: &deepsafempc::env::EnvConfig,
    cfg: &MappoConfig,
) -> anyhow::Result<Option<Box<dyn ActionFilter>>> {
    let Some(_sh): Option<&ShieldConfig> = cfg.shield.as_ref() else {
        return Ok(None);
    };
    let mut settings = match (
        &args.shield_settings,
        recorded.and_then(|r| r.get("settings")),
    ) {
        (Some(p), _) => deepsafempc::safe::shield::read_settings(p)?,
        (None, Some(v)) => serde_json::from_value(v.clone())
            .context("run.json: the recorded filter settings are not MPC settings")?,
        (None, None) => deepsafempc::safe::shield::training_filter_settings(),
    };
    settings.mode = MpcMode::Filter;
    if let Some(h) = args.horizon {
        settings.horizon = h;
    }
    let limit = recorded
        .and_then(|r| r.get("cost_limit"))
        .and_then(|v| v.as_f64())
        .unwrap_or(DEFAULT_COST_LIMIT);
    Ok(Some(Box::new(TrainingShield::new(
        env, cfg.n_envs, settings, limit,
    )?)))
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let mut recorded_filter = None;
    let (env, seed, cfg, out, steps) = match &args.resume {
        Some(dir) => {
            // Start from the record; only flags actually given override it, and the library
            // refuses any override that changes the run, naming the field.
            let run = read_run(dir)?;
            let mut recorded = run.env_config()?;
            if let Some(task) = args.task {
                recorded.task = task;
            }
            let env = args.physics.apply(recorded)?;
            let cfg = configure(&args, run.config.clone())?;
            let steps = args.steps.unwrap_or(run.total_steps);
            recorded_filter = run.filter.clone();
            (env, args.seed.unwrap_or(run.seed), cfg, dir.clone(), steps)
        }
        None => {
            let Some(task) = args.task else {
                bail!("--task is required (or --resume DIR)");
            };
            let seed = args.seed.unwrap_or(0);
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from(format!("out/train/{task}-seed{seed}")));
            let cfg = configure(&args, MappoConfig::default())?;
            let steps = args.steps.unwrap_or(10_000_000);
            (args.physics.config(task)?, seed, cfg, out, steps)
        }
    };
    let task = env.task;
    let filter = training_filter(&args, recorded_filter.as_ref(), &env, &cfg)?;
    let opts = TrainOptions {
        env,
        cfg,
        seed,
        total_steps: steps,
        out_dir: out.clone(),
        resume: args.resume.is_some(),
    };
    let bar = Progress::new(steps, "steps", args.json);
    let summary = train_with_filter(&opts, filter, &mut |m| {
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
                + &m.intervention_rate.map_or(String::new(), |r| format!(
                    " | filtered {:.0}% |da| {:.3} | model rmse {}",
                    100.0 * r,
                    m.intervention_mean.unwrap_or(0.0),
                    m.predictor_velocity_rmse
                        .map_or("-".into(), |e| format!("{e:.3}"))
                ))
        );
        bar.update(m.env_steps, &line);
    })?;
    bar.finish_visible();
    // The learner records numbers; the curves are drawn here, by the layer that reports.
    write_learning_curves(&out)?;
    if let Some(line) = &summary.torn_metrics_line {
        eprintln!(
            "note: dropped the torn last line of {}/metrics.jsonl ({} bytes); its iteration was recomputed",
            out.display(),
            line.len()
        );
    }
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
