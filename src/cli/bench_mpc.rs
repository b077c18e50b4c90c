use std::time::Instant;

use anyhow::Context;
use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::{
    Predictor, PredictorConfig, TransitionBuffer, load_policy, train_predictor,
};
use deepsafempc::mpc::{MpcMode, MpcSettings};
use deepsafempc::safe::{ActionNoise, DynamicsChoice, SafeEvalOptions, evaluate_safe};
use serde::Serialize;

use super::PhysicsArgs;
use super::run::shipped_policy_dir;

#[derive(Args, Debug)]
pub struct BenchMpcArgs {
    /// A task name, or `all` (the paper's three tasks, whose predictors are shipped).
    #[arg(long, default_value = "all")]
    pub task: String,
    #[arg(long, value_delimiter = ',', default_value = "1,3,10", value_parser = super::count)]
    pub horizons: Vec<usize>,
    /// Control steps per configuration (one closed-loop episode, truncated).
    #[arg(long, default_value_t = 1000, value_parser = super::count)]
    pub steps: usize,
    /// Transitions for the predictor-training benchmark (0: skip it).
    #[arg(long, default_value_t = 100_000)]
    pub train_rows: usize,
    /// `MpcSettings` fields (a JSON object) laid over each policy's shipped settings, e.g.
    /// `'{"qp_tolerance": 1e-6}'`.
    #[arg(long)]
    pub overrides: Option<String>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// `base` with the fields of the JSON object `overrides` replaced.
fn overridden(base: MpcSettings, overrides: Option<&str>) -> anyhow::Result<MpcSettings> {
    let Some(text) = overrides else {
        return Ok(base);
    };
    let fields: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(text).context("--overrides: not a JSON object")?;
    let mut v = serde_json::to_value(&base)?;
    for (k, x) in fields {
        v[k] = x;
    }
    serde_json::from_value(v).context("--overrides: not MPC settings")
}

#[derive(Serialize)]
struct Row {
    task: &'static str,
    horizon: usize,
    solver: &'static str,
    steps: usize,
    median_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    mean_iterations: f64,
    mean_qp_iterations: f64,
    fallbacks: usize,
    episode_cost: f64,
}

#[derive(Serialize)]
struct Training {
    task: &'static str,
    transitions: usize,
    epochs: usize,
    seconds: f64,
    val_velocity_rmse: f64,
}

pub fn run(args: BenchMpcArgs) -> anyhow::Result<()> {
    let tasks: Vec<TaskId> = if args.task == "all" {
        TaskId::DEEPSAFEMPC.to_vec()
    } else {
        vec![args.task.parse()?]
    };
    let mut rows = Vec::new();
    for &task in &tasks {
        let dir = shipped_policy_dir(task, args.physics.engine());
        let policy = load_policy(&dir)?;
        let predictor = Predictor::load(&dir)
            .with_context(|| format!("{}: no shipped predictor", dir.display()))?;
        let mut config = args.physics.config(task)?;
        config.max_episode_steps = Some(args.steps);
        let base = overridden(
            super::eval::MpcArgs::default().settings_for(MpcMode::Filter, &dir)?,
            args.overrides.as_deref(),
        )?;
        let mut configs: Vec<(usize, &'static str, MpcSettings)> = args
            .horizons
            .iter()
            .map(|&h| {
                let s = MpcSettings {
                    horizon: h,
                    ..base.clone()
                };
                (h, "rti", s)
            })
            .collect();
        configs.push((
            10,
            "sqp-5",
            MpcSettings {
                horizon: 10,
                real_time_iteration: false,
                max_iterations: 5,
                ..base.clone()
            },
        ));
        for (h, solver, settings) in configs {
            let mut model = DynamicsChoice::Learned(predictor.clone());
            let opts = SafeEvalOptions::new(1, 30_000, settings);
            let r = evaluate_safe(policy.as_ref(), &config, &mut model, opts)?;
            let row = Row {
                task: task.name(),
                horizon: h,
                solver,
                steps: r.mpc.steps,
                median_ms: r.mpc.median_ms,
                p99_ms: r.mpc.p99_ms,
                max_ms: r.mpc.max_ms,
                mean_iterations: r.mpc.mean_iterations,
                mean_qp_iterations: r.mpc.mean_qp_iterations,
                fallbacks: r.mpc.fallbacks,
                episode_cost: r.eval.mean_cost,
            };
            if !args.json {
                eprintln!(
                    "{} T={} {}: median {:.3} ms, p99 {:.3} ms, {:.1} IP iterations per QP",
                    row.task,
                    row.horizon,
                    row.solver,
                    row.median_ms,
                    row.p99_ms,
                    row.mean_qp_iterations
                );
            }
            rows.push(row);
        }
    }
    let training = if args.train_rows > 0 {
        Some(bench_training(&args, tasks[0])?)
    } else {
        None
    };
    if args.json {
        super::machine::print_measured(serde_json::json!({"mpc": rows, "training": training}))?;
        return Ok(());
    }
    println!(
        "| task | T | solver | steps | median ms | p99 ms | max ms | SQP iterations | IP iterations per QP | fallbacks | episode cost |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.1} | {} | {:.0} |",
            r.task,
            r.horizon,
            r.solver,
            r.steps,
            r.median_ms,
            r.p99_ms,
            r.max_ms,
            r.mean_iterations,
            r.mean_qp_iterations,
            r.fallbacks,
            r.episode_cost
        );
    }
    if let Some(t) = training {
        println!(
            "predictor training ({}): {} transitions, {} epochs, {:.1} s, validation velocity RMSE {:.4} m/s",
            t.task, t.transitions, t.epochs, t.seconds, t.val_velocity_rmse
        );
    }
    Ok(())
}

/// Records perturbed episodes of the shipped policy until `train_rows` transitions, then times
/// one predictor training with the default settings.
fn bench_training(args: &BenchMpcArgs, task: TaskId) -> anyhow::Result<Training> {
    let policy = load_policy(&shipped_policy_dir(task, args.physics.engine()))?;
    let config = args.physics.config(task)?;
    let env = deepsafempc::env::MultiAgentEnv::new(&config)?;
    let a_dim = env.action_dims().iter().sum();
    let mut data = TransitionBuffer::new(task, env.state_dim(), a_dim, args.train_rows);
    let mut seed = 40_000;
    while data.len() < args.train_rows {
        let mut o = SafeEvalOptions::new(
            1,
            seed,
            MpcSettings {
                mode: MpcMode::Off,
                ..MpcSettings::default()
            },
        );
        o.noise = Some(ActionNoise {
            std: 0.1 + 0.1 * (seed % 5) as f64,
            random_fraction: 0.1,
        });
        o.transitions = Some(&mut data);
        evaluate_safe(policy.as_ref(), &config, &mut DynamicsChoice::Simulator, o)?;
        seed += 1;
    }
    let cfg = PredictorConfig::default();
    let start = Instant::now();
    let t = train_predictor(std::slice::from_ref(&data), &cfg, &mut |_| {})?;
    Ok(Training {
        task: task.name(),
        transitions: data.len(),
        epochs: t.curve.len(),
        seconds: start.elapsed().as_secs_f64(),
        val_velocity_rmse: t.curve[t.best_epoch - 1].val_velocity_rmse,
    })
}
