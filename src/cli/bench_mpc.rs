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
    /// Control steps timed per configuration: closed-loop episodes from reset seed 30000 on (an
    /// episode that ends early is followed by the next seed's) until this many, the last one
    /// truncated.
    #[arg(long, default_value_t = 1000, value_parser = super::count)]
    pub steps: usize,
    /// Transitions for the predictor-training benchmark (0: skip it).
    #[arg(long, default_value_t = 100_000)]
    pub train_rows: usize,
    /// Also time T = 10 real-time iteration with these move-blocking block lengths (e.g.
    /// `1,2,7`; `MpcSettings::move_blocking`), a row of its own.
    #[arg(long, value_delimiter = ',', value_parser = super::count)]
    pub move_blocking: Vec<usize>,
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
    /// `rti`, `sqp-5`, or `rti-blocks-1-2-7` for move blocking.
    solver: String,
    steps: usize,
    /// Episodes the steps came from (more than one where an episode ended early).
    episodes: usize,
    median_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    /// The median of the steps' QP times (assembly and Clarabel, each step's sorted on their
    /// own, so not the QP part of the median step), and the QPs' share of all the steps' time.
    median_qp_ms: f64,
    qp_share: f64,
    mean_iterations: f64,
    mean_qp_iterations: f64,
    fallbacks: usize,
    /// Mean cost per episode (the last one truncated).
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
        let config = args.physics.config(task)?;
        let base = overridden(
            super::eval::MpcArgs::default().settings_for(MpcMode::Filter, &dir)?,
            args.overrides.as_deref(),
        )?;
        let mut configs: Vec<(usize, String, MpcSettings)> = args
            .horizons
            .iter()
            .map(|&h| {
                let s = MpcSettings {
                    horizon: h,
                    ..base.clone()
                };
                (h, "rti".to_string(), s)
            })
            .collect();
        if !args.move_blocking.is_empty() {
            let blocks: Vec<String> = args.move_blocking.iter().map(|b| b.to_string()).collect();
            configs.push((
                10,
                format!("rti-blocks-{}", blocks.join("-")),
                MpcSettings {
                    horizon: 10,
                    move_blocking: args.move_blocking.clone(),
                    ..base.clone()
                },
            ));
        }
        configs.push((
            10,
            "sqp-5".to_string(),
            MpcSettings {
                horizon: 10,
                real_time_iteration: false,
                max_iterations: 5,
                ..base.clone()
            },
        ));
        for (h, solver, settings) in configs {
            let row = time_steps(
                policy.as_ref(),
                &config,
                &predictor,
                (h, solver, &settings),
                args.steps,
            )?;
            if !args.json {
                eprintln!(
                    "{} T={} {}: median {:.3} ms (QPs {:.3} ms, {:.0} % of all steps' time), p99 {:.3} ms, {:.1} IP iterations per QP",
                    row.task,
                    row.horizon,
                    row.solver,
                    row.median_ms,
                    row.median_qp_ms,
                    100.0 * row.qp_share,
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
        "| task | T | solver | steps (episodes) | median ms | of it in QPs (median ms) | QPs' share | p99 ms | max ms | SQP iterations | IP iterations per QP | fallbacks | episode cost |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} ({}) | {:.3} | {:.3} | {:.0} % | {:.3} | {:.3} | {:.2} | {:.1} | {} | {:.0} |",
            r.task,
            r.horizon,
            r.solver,
            r.steps,
            r.episodes,
            r.median_ms,
            r.median_qp_ms,
            100.0 * r.qp_share,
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

/// One configuration's row (`(horizon, solver label, settings)`): closed-loop episodes from reset
/// seed 30000 on until `steps` control steps (each episode truncated to what is left), their
/// solve times pooled.
fn time_steps(
    policy: &dyn deepsafempc::learn::JointPolicy,
    config: &deepsafempc::env::EnvConfig,
    predictor: &Predictor,
    (horizon, solver, settings): (usize, String, &MpcSettings),
    steps: usize,
) -> anyhow::Result<Row> {
    let mut stats = deepsafempc::mpc::MpcStats::default();
    let mut qp_ms = Vec::new();
    let (mut iterations, mut qps, mut fallbacks, mut costs) = (0.0, 0.0, 0, Vec::new());
    // Each episode keeps the task's own length (or the config's), cut where the count is met.
    let natural = config
        .max_episode_steps
        .unwrap_or(config.task.spec().max_episode_steps);
    while stats.steps < steps {
        let mut config = config.clone();
        config.max_episode_steps = Some(natural.min(steps - stats.steps));
        let mut model = DynamicsChoice::Learned(predictor.clone());
        let mut opts = SafeEvalOptions::new(1, 30_000 + costs.len() as u64, settings.clone());
        opts.trace_episodes = 1;
        let r = evaluate_safe(policy, &config, &mut model, opts)?;
        let n = r.mpc.steps as f64;
        iterations += r.mpc.mean_iterations * n;
        qps += r.mpc.mean_qp_iterations * r.mpc.mean_iterations * n;
        fallbacks += r.mpc.fallbacks;
        stats.steps += r.mpc.steps;
        stats
            .solve_ms
            .extend(r.traces.iter().flat_map(|t| t.solve_ms.iter().copied()));
        qp_ms.extend(r.traces.iter().flat_map(|t| t.qp_ms.iter().copied()));
        costs.push(r.eval.mean_cost);
        anyhow::ensure!(r.mpc.steps > 0, "an episode of no control steps");
    }
    Ok(Row {
        task: config.task.name(),
        horizon,
        solver,
        steps: stats.steps,
        episodes: costs.len(),
        median_ms: stats.quantile_ms(0.5),
        p99_ms: stats.quantile_ms(0.99),
        max_ms: stats.quantile_ms(1.0),
        median_qp_ms: deepsafempc::mpc::quantile(&qp_ms, 0.5),
        qp_share: qp_ms.iter().sum::<f64>()
            / stats.solve_ms.iter().sum::<f64>().max(f64::MIN_POSITIVE),
        mean_iterations: iterations / stats.steps as f64,
        mean_qp_iterations: qps / iterations.max(1.0),
        fallbacks,
        episode_cost: costs.iter().sum::<f64>() / costs.len() as f64,
    })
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
