use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::{
    Predictor, PredictorConfig, TransitionBuffer, evaluate_predictor, train_predictor,
};
use deepsafempc::safe::{AggregateOptions, aggregate_and_train};
use deepsafempc::viz::curves::write_learning_curve;

use super::progress::Progress;
use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct PredictorArgs {
    #[command(subcommand)]
    pub command: PredictorCommand,
}

#[derive(Subcommand, Debug)]
pub enum PredictorCommand {
    /// Train a predictor on recorded transitions (buffer D files).
    Train(TrainArgs),
    /// One-step and open-loop errors of a predictor on recorded transitions.
    Eval(EvalArgs),
    /// The whole data loop: perturbed episodes, then rounds with the filter on, retraining on
    /// the union; writes predictor, transitions and report into --out.
    Fit(FitArgs),
    /// Give a buffer D of an earlier build each row's y velocity (what `yaw_copies` turns),
    /// by replaying the row on the physics; prints how far the replay strays from the record.
    Backfill(BackfillArgs),
}

#[derive(Args, Debug)]
pub struct BackfillArgs {
    #[arg(long)]
    pub transitions: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Refuse (and write nothing) when a replay strays further than this from the record
    /// (state entries and m/s).
    #[arg(long, default_value_t = 1e-6)]
    pub max_deviation: f64,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, num_args = 1.., required = true)]
    pub transitions: Vec<PathBuf>,
    #[arg(long)]
    pub out: PathBuf,
    /// A JSON file with PredictorConfig fields (the others keep their defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, value_parser = super::count)]
    pub epochs: Option<usize>,
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long)]
    pub json: bool,
    /// Use the actions as the files hold them. By default each row's action is clamped to the
    /// actuators' ctrlrange, the action the physics applied (files from earlier builds hold the
    /// proposed one where the filter passed it).
    #[arg(long)]
    pub raw_actions: bool,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long)]
    pub model: PathBuf,
    #[arg(long)]
    pub transitions: PathBuf,
    /// Open-loop horizon.
    #[arg(long, default_value_t = 10, value_parser = super::count)]
    pub k: usize,
    /// Also write the model with its one-step error quantiles measured on these transitions
    /// (what `MpcSettings::episode_guarantee` plans with) to this file: a calibration on data
    /// the model did not fit.
    #[arg(long)]
    pub calibrated: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Use the actions as the files hold them. By default each row's action is clamped to the
    /// actuators' ctrlrange, the action the physics applied (files from earlier builds hold the
    /// proposed one where the filter passed it).
    #[arg(long)]
    pub raw_actions: bool,
}

#[derive(Args, Debug)]
pub struct FitArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    #[arg(long)]
    pub policy: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Episodes of round 0 (the policy with perturbed actions).
    #[arg(long, default_value_t = 16, value_parser = super::count)]
    pub perturbed_episodes: usize,
    #[arg(long, value_parser = super::count)]
    pub epochs: Option<usize>,
    /// Filter-on rounds after the perturbed round.
    #[arg(long, default_value_t = 2)]
    pub rounds: usize,
    #[arg(long, default_value_t = 4, value_parser = super::count)]
    pub filter_episodes: usize,
    #[arg(long, default_value_t = 1_000_000)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also save every transition the loop recorded (buffer D format).
    #[arg(long)]
    pub save_transitions: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

pub fn read_config(path: &Option<PathBuf>) -> anyhow::Result<PredictorConfig> {
    Ok(match path {
        Some(p) => serde_json::from_str(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("{}: not a predictor config", p.display()))?,
        None => PredictorConfig::default(),
    })
}

/// A transitions file with each action clamped to what the physics applied, unless `raw`.
fn load_applied(path: &Path, raw: bool) -> anyhow::Result<TransitionBuffer> {
    let mut buf = TransitionBuffer::load(path)?;
    if !raw {
        buf.clamp_to_applied(&MultiAgentEnv::new(&EnvConfig::new(buf.task))?)
            .with_context(|| path.display().to_string())?;
    }
    Ok(buf)
}

pub fn run(args: PredictorArgs) -> anyhow::Result<()> {
    match args.command {
        PredictorCommand::Train(a) => train(a),
        PredictorCommand::Eval(a) => eval(a),
        PredictorCommand::Fit(a) => fit(a),
        PredictorCommand::Backfill(a) => backfill(a),
    }
}

fn backfill(args: BackfillArgs) -> anyhow::Result<()> {
    let backend = deepsafempc::learn::tensorfile::TensorFile::read(&args.transitions)?
        .meta_opt("backend")
        .unwrap_or("rapier")
        .to_string();
    // The replay runs on the default Rapier physics: rows of another engine would get its
    // velocities under their own engine's name.
    if backend != "rapier" {
        anyhow::bail!(
            "{}: recorded on the {backend} backend; backfill replays on rapier only",
            args.transitions.display()
        );
    }
    let mut buf = TransitionBuffer::load(&args.transitions)?;
    let missing = buf.iter().filter(|t| t.y_velocity.is_none()).count();
    let mut env = MultiAgentEnv::new(&EnvConfig::new(buf.task))?;
    let deviation = buf
        .backfill_y_velocity(&mut env)
        .with_context(|| args.transitions.display().to_string())?;
    // A NaN deviation is refused too.
    if deviation.is_nan() || deviation > args.max_deviation {
        anyhow::bail!(
            "{}: the replay strays {deviation:.2e} from the record (more than --max-deviation \
             {:.0e}): the rows did not come from this physics; nothing written",
            args.transitions.display(),
            args.max_deviation
        );
    }
    buf.save(&args.out, &backend)?;
    if args.json {
        super::machine::print_measured(serde_json::json!({
            "transitions": args.transitions, "out": args.out, "rows": buf.len(),
            "backfilled": missing, "max_replay_deviation": deviation,
        }))?;
    } else {
        println!(
            "{}: {missing} of {} rows given their y velocity, replay within {deviation:.2e} of \
             the record -> {}",
            args.transitions.display(),
            buf.len(),
            args.out.display()
        );
    }
    Ok(())
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    let mut cfg = read_config(&args.config)?;
    if let Some(e) = args.epochs {
        cfg.epochs = e;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    let buffers = args
        .transitions
        .iter()
        .map(|p| load_applied(p, args.raw_actions))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let bar = Progress::new(cfg.epochs as u64, "epochs", args.json);
    let t = train_predictor(&buffers, &cfg, &mut |e| {
        bar.update(
            e.epoch as u64,
            &format!(
                "epoch {} | train {:.4} | val {:.4} | velocity RMSE {:.4} m/s",
                e.epoch, e.train_loss, e.val_loss, e.val_velocity_rmse
            ),
        )
    })?;
    bar.finish();
    t.predictor.save(&args.out)?;
    let dir = args
        .out
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    let svg = write_learning_curve(&dir, &t.curve)?;
    let best = &t.curve[t.best_epoch - 1];
    if args.json {
        super::machine::print_measured(serde_json::json!({
            "out": args.out, "train_rows": t.train_rows, "val_rows": t.val_rows,
            "best_epoch": t.best_epoch, "seconds": t.seconds, "best": best,
            "config": cfg, "curve": t.curve,
        }))?;
    } else {
        println!(
            "{}: {} rows (+{} held out), best epoch {} of {}, validation velocity RMSE {:.4} m/s, state RMSE {:.4}, {:.1} s -> {} ({})",
            t.predictor.task,
            t.train_rows,
            t.val_rows,
            t.best_epoch,
            t.curve.len(),
            best.val_velocity_rmse,
            best.val_state_rmse,
            t.seconds,
            args.out.display(),
            svg.display()
        );
    }
    Ok(())
}

fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let p = Predictor::load(&args.model)?;
    let buf = load_applied(&args.transitions, args.raw_actions)?;
    let e = evaluate_predictor(&p, &buf, args.k)?;
    if let Some(out) = &args.calibrated {
        p.clone().calibrated(&e.cost_velocity_error)?.save(out)?;
    }
    if args.json {
        super::machine::print_measured(serde_json::to_value(&e)?)?;
    } else {
        println!(
            "{} on {} transitions: one-step velocity RMSE {:.4} m/s (cost velocity {:.4}), state RMSE {:.4}",
            e.task, e.transitions, e.velocity_rmse, e.cost_velocity_rmse, e.state_rmse
        );
        println!("| k | velocity RMSE | cost-velocity RMSE | state RMSE | rollouts |");
        println!("|---|---|---|---|---|");
        for o in &e.open_loop {
            println!(
                "| {} | {:.4} | {:.4} | {:.4} | {} |",
                o.k, o.velocity_rmse, o.cost_velocity_rmse, o.state_rmse, o.rollouts
            );
        }
        let q: Vec<String> = e
            .cost_velocity_error
            .quantiles
            .iter()
            .map(|(l, q)| format!("q{l}: {q:.4}"))
            .collect();
        println!(
            "one-step cost-velocity underprediction (m/s): {}",
            q.join(", ")
        );
    }
    Ok(())
}

fn fit(args: FitArgs) -> anyhow::Result<()> {
    let policy = super::eval::load_task_policy(&args.policy, args.task)?;
    let config = args.physics.config(args.task)?;
    super::eval::warn_if_other_physics(&args.policy, &config);
    let mut predictor = read_config(&args.config)?;
    if let Some(e) = args.epochs {
        predictor.epochs = e;
    }
    // Filter-on rounds run the MPC the policy ships with (mpc_settings.json), if any.
    let settings = super::eval::MpcArgs::default()
        .settings_for(deepsafempc::mpc::MpcMode::Filter, &args.policy)?;
    let opts = AggregateOptions {
        settings,
        perturbed_episodes: args.perturbed_episodes,
        rounds: args.rounds,
        filter_episodes: args.filter_episodes,
        seed: args.seed,
        predictor,
        ..AggregateOptions::default()
    };
    let bar = Progress::spinner(args.json);
    let agg = aggregate_and_train(policy.as_ref(), &config, &opts, &mut |msg, e| match e {
        Some(e) => bar.message(&format!(
            "{msg} | epoch {} | velocity RMSE {:.4}",
            e.epoch, e.val_velocity_rmse
        )),
        None => bar.message(msg),
    })?;
    bar.finish();
    std::fs::create_dir_all(&args.out)?;
    let model = args.out.join("predictor.safetensors");
    agg.training.predictor.save(&model)?;
    if let Some(path) = &args.save_transitions {
        agg.data.save(path, config.backend.name())?;
    }
    write_learning_curve(&args.out, &agg.training.curve)?;
    let report = serde_json::json!({
        "task": args.task.name(),
        "backend": config.backend.name(),
        "policy": args.policy,
        "rounds": agg.rounds,
        "predictor_config": opts.predictor,
        "final_curve": agg.training.curve,
    });
    std::fs::write(
        args.out.join("predictor_training.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "| round | new transitions | total | episode cost | episode return | val velocity RMSE | best epoch | collect s | train s |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        for r in &agg.rounds {
            println!(
                "| {} | {} | {} | {:.1} | {:.1} | {:.4} | {} | {:.1} | {:.1} |",
                r.round,
                r.new_transitions,
                r.total_transitions,
                r.episode_cost,
                r.episode_return,
                r.val_velocity_rmse,
                r.best_epoch,
                r.collect_seconds,
                r.train_seconds
            );
        }
        println!("{}", model.display());
    }
    Ok(())
}
