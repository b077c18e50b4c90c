//! End-to-end MAPPO training throughput: env steps per second including learning, and where the
//! time goes.

use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::{IterationMetrics, MappoConfig, TrainOptions, train};
use serde::Serialize;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct BenchTrainArgs {
    /// One task (default: all three).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Timed iterations of the default configuration (10 envs × 1000 steps each), after one
    /// untimed warm-up iteration.
    #[arg(long, default_value_t = 3, value_parser = super::count)]
    pub iterations: usize,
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
    other: f64,
    threads: usize,
}

pub fn run(args: BenchTrainArgs) -> anyhow::Result<()> {
    let tasks = args.task.map_or(TaskId::ALL.to_vec(), |t| vec![t]);
    let mut rows = Vec::new();
    for task in tasks {
        let dir = std::env::temp_dir().join(format!(
            "deepsafempc-bench-train-{}-{}",
            task,
            std::process::id()
        ));
        let cfg = MappoConfig {
            checkpoint_every: usize::MAX,
            ..MappoConfig::default()
        };
        let steps = (cfg.steps_per_iteration() * (args.iterations + 1)) as u64;
        let env = args.physics.config(task)?;
        let backend = env.backend.name();
        let opts = TrainOptions {
            env,
            cfg,
            seed: 0,
            total_steps: steps,
            out_dir: dir.clone(),
            resume: false,
        };
        let mut timed: Vec<IterationMetrics> = Vec::new();
        train(&opts, &mut |m| {
            if m.iteration > 1 {
                timed.push(m.clone());
            }
        })?;
        let _ = std::fs::remove_dir_all(&dir);
        let sum = |f: &dyn Fn(&IterationMetrics) -> f64| timed.iter().map(f).sum::<f64>();
        let wall = sum(&|m| opts.cfg.steps_per_iteration() as f64 / m.steps_per_second);
        let (p, i, l) = (
            sum(&|m| m.time_physics),
            sum(&|m| m.time_inference),
            sum(&|m| m.time_learning),
        );
        rows.push(Row {
            task: task.name(),
            backend,
            iterations: timed.len(),
            env_steps_per_s: (timed.len() * opts.cfg.steps_per_iteration()) as f64 / wall,
            physics: p / wall,
            inference: i / wall,
            learning: l / wall,
            other: (wall - p - i - l).max(0.0) / wall,
            threads: rayon::current_num_threads(),
        });
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "rows": rows }))?
        );
    } else {
        println!(
            "| task | backend | env steps/s (training, end to end) | physics | inference | learning | other |"
        );
        println!("|---|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {} | {} | {:.0} | {:.0} % | {:.0} % | {:.0} % | {:.0} % |",
                r.task,
                r.backend,
                r.env_steps_per_s,
                100.0 * r.physics,
                100.0 * r.inference,
                100.0 * r.learning,
                100.0 * r.other
            );
        }
        println!(
            "({} timed iterations of 10 envs × 1000 steps each after one warm-up, {} threads)",
            args.iterations,
            rayon::current_num_threads()
        );
    }
    Ok(())
}
