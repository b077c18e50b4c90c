//! End-to-end MAPPO training throughput: env steps per second including learning, and where the
//! time goes.

use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::{
    ActionFilter, IterationMetrics, MappoConfig, ShieldConfig, TrainOptions, train_with_filter,
};
use deepsafempc::safe::shield::training_filter_settings;
use deepsafempc::safe::{DEFAULT_COST_LIMIT, TrainingShield};
use serde::Serialize;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct BenchTrainArgs {
    /// One task (default: the paper's three).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Timed iterations of the default configuration (10 envs × 1000 steps each), after one
    /// untimed warm-up iteration.
    #[arg(long, default_value_t = 3, value_parser = super::count)]
    pub iterations: usize,
    /// Train through the default training shield (`train --shield`). `refit_every` warm-up
    /// iterations fill buffer D, so that the first timed iteration starts with a refit on the
    /// full buffer, as every refit of a long run is; that refit's time is reported and
    /// amortised separately (one per `refit_every` iterations), not counted in the timed
    /// iterations.
    #[arg(long)]
    pub shield: bool,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

#[derive(Serialize)]
struct Row {
    task: &'static str,
    backend: &'static str,
    iterations: usize,
    env_steps_per_s: f64,
    /// Fractions of the timed wall time.
    physics: f64,
    inference: f64,
    learning: f64,
    /// The shield's share (0 without `--shield`).
    filter: f64,
    other: f64,
    /// Mean seconds of the timed predictor refits, on the full buffer D (0 without `--shield`).
    refit_seconds: f64,
    /// The transitions that refit trained on (0 without `--shield`).
    refit_rows: usize,
    /// Env steps/s with one refit per `refit_every` iterations added to the timed wall time.
    env_steps_per_s_with_refits: f64,
    threads: usize,
}

pub fn run(args: BenchTrainArgs) -> anyhow::Result<()> {
    let tasks = args.task.map_or(TaskId::DEEPSAFEMPC.to_vec(), |t| vec![t]);
    let mut rows = Vec::new();
    for task in tasks {
        let dir = std::env::temp_dir().join(format!(
            "deepsafempc-bench-train-{}-{}",
            task,
            std::process::id()
        ));
        let cfg = MappoConfig {
            checkpoint_every: usize::MAX,
            shield: args.shield.then(ShieldConfig::default),
            ..MappoConfig::default()
        };
        let warm_up = cfg.shield.as_ref().map_or(1, |s| s.refit_every);
        let refit_rows = if args.shield {
            cfg.transitions_cap.min(warm_up * cfg.steps_per_iteration())
        } else {
            0
        };
        let steps = (cfg.steps_per_iteration() * (args.iterations + warm_up)) as u64;
        let env = args.physics.config(task)?;
        let backend = env.backend.name();
        let filter: Option<Box<dyn ActionFilter>> = if args.shield {
            Some(Box::new(TrainingShield::new(
                &env,
                cfg.n_envs,
                training_filter_settings(),
                DEFAULT_COST_LIMIT,
            )?))
        } else {
            None
        };
        let opts = TrainOptions {
            env,
            cfg,
            seed: 0,
            total_steps: steps,
            out_dir: dir.clone(),
            resume: false,
        };
        let mut timed: Vec<IterationMetrics> = Vec::new();
        train_with_filter(&opts, filter, &mut |m| {
            if m.iteration > warm_up {
                timed.push(m.clone());
            }
        })?;
        let _ = std::fs::remove_dir_all(&dir);
        let sum = |f: &dyn Fn(&IterationMetrics) -> f64| timed.iter().map(f).sum::<f64>();
        // The refits (the first timed iteration's, and every `refit_every`-th after it) come
        // off the timed wall time and back in at their real rate, at their mean time.
        let refit_total = sum(&|m| m.time_predictor.unwrap_or(0.0));
        let refits = timed
            .iter()
            .filter(|m| m.time_predictor.unwrap_or(0.0) > 0.0)
            .count();
        let refit_seconds = refit_total / refits.max(1) as f64;
        let wall =
            sum(&|m| opts.cfg.steps_per_iteration() as f64 / m.steps_per_second) - refit_total;
        let (p, i, l, f) = (
            sum(&|m| m.time_physics),
            sum(&|m| m.time_inference),
            sum(&|m| m.time_learning),
            sum(&|m| m.time_filter.unwrap_or(0.0)),
        );
        let steps_timed = (timed.len() * opts.cfg.steps_per_iteration()) as f64;
        let refit_every = opts.cfg.shield.as_ref().map_or(1, |s| s.refit_every) as f64;
        let amortised = refit_seconds * timed.len() as f64 / refit_every;
        rows.push(Row {
            task: task.name(),
            backend,
            iterations: timed.len(),
            env_steps_per_s: steps_timed / wall,
            physics: p / wall,
            inference: i / wall,
            learning: l / wall,
            filter: f / wall,
            other: (wall - p - i - l - f).max(0.0) / wall,
            refit_seconds,
            refit_rows,
            env_steps_per_s_with_refits: steps_timed / (wall + amortised),
            threads: rayon::current_num_threads(),
        });
    }
    if args.json {
        super::machine::print_measured(serde_json::json!({ "rows": rows }))?;
    } else {
        println!(
            "| task | backend | env steps/s (training, end to end) | with refits | physics | inference | learning | shield | other | refit s |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {} | {} | {:.0} | {:.0} | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {:.1} |",
                r.task,
                r.backend,
                r.env_steps_per_s,
                r.env_steps_per_s_with_refits,
                100.0 * r.physics,
                100.0 * r.inference,
                100.0 * r.learning,
                100.0 * r.filter,
                100.0 * r.other,
                r.refit_seconds
            );
        }
        println!(
            "({} timed iterations of 10 envs × 1000 steps each after {}, {} threads)",
            args.iterations,
            if args.shield {
                "the warm-up iterations that fill buffer D"
            } else {
                "one warm-up iteration"
            },
            rayon::current_num_threads()
        );
    }
    Ok(())
}
