use std::time::Instant;

use clap::Args;
use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// One task (default: one task per robot, partitions of a robot sharing its physics).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Copies in the vectorised env.
    #[arg(long, default_value_t = 8, value_parser = super::count)]
    pub envs: usize,
    /// Control steps per env.
    #[arg(long, default_value_t = 5000, value_parser = super::count)]
    pub steps: usize,
    /// Measure this many times and report the best and the median (the machine is shared, so
    /// single measurements spread by ±30 %).
    #[arg(long, default_value_t = 1, value_parser = super::count)]
    pub repeat: usize,
    #[arg(long)]
    pub json: bool,
    /// Also measure the MuJoCo backend in the same run (needs `--features mujoco`).
    #[arg(long)]
    pub compare_mujoco: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

#[cfg(feature = "mujoco")]
fn mujoco_config(task: TaskId) -> anyhow::Result<EnvConfig> {
    let mut c = EnvConfig::new(task);
    c.backend = deepsafempc::env::BackendKind::Mujoco;
    Ok(c)
}

#[cfg(not(feature = "mujoco"))]
fn mujoco_config(_: TaskId) -> anyhow::Result<EnvConfig> {
    anyhow::bail!(
        "--compare-mujoco needs a build with MuJoCo: run `make mujoco`, then `--features mujoco`"
    )
}

#[derive(Serialize)]
struct Row {
    /// The task's CLI name.
    task: String,
    backend: &'static str,
    single_env_steps_per_s: f64,
    vector_env_steps_per_s: f64,
    single_env_median: f64,
    vector_env_median: f64,
    repeats: usize,
    envs: usize,
    threads: usize,
}

fn random_joint_action(rng: &mut ChaCha8Rng, dims: &[usize]) -> Vec<Vec<f64>> {
    dims.iter()
        .map(|&d| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
        .collect()
}

/// Control steps per second of one env stepped with uniform random actions (reset when done).
pub fn single_env_rate(cfg: &EnvConfig, steps: usize) -> anyhow::Result<f64> {
    let mut env = MultiAgentEnv::new(cfg)?;
    let dims = env.action_dims();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let actions: Vec<_> = (0..steps)
        .map(|_| random_joint_action(&mut rng, &dims))
        .collect();
    env.reset(Some(0));
    let t = Instant::now();
    for a in &actions {
        if env.step(a)?.done() {
            env.reset(None);
        }
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}

/// Total control steps per second of `n` envs stepped together on the rayon pool.
pub fn vector_env_rate(cfg: &EnvConfig, n: usize, steps: usize) -> anyhow::Result<f64> {
    let mut venv = VecEnv::new(cfg, n)?;
    let dims = venv.envs()[0].action_dims();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let batches: Vec<Vec<_>> = (0..steps)
        .map(|_| {
            (0..n)
                .map(|_| random_joint_action(&mut rng, &dims))
                .collect()
        })
        .collect();
    venv.reset(0);
    let t = Instant::now();
    for b in &batches {
        venv.step(b)?;
    }
    Ok((steps * n) as f64 / t.elapsed().as_secs_f64())
}

fn best_and_median(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() - 1], v[v.len() / 2])
}

/// One row: `rate(n, steps)` measured `--repeat` times for one copy over `--steps` steps and
/// for `--envs` copies over `--steps / --envs` (at least 100), best and median of each.
fn measured(
    args: &BenchArgs,
    task: String,
    cfg: &EnvConfig,
    mut rate: impl FnMut(usize, usize) -> anyhow::Result<f64>,
) -> anyhow::Result<Row> {
    let repeats = args.repeat.max(1);
    let (mut single, mut vector) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        single.push(rate(1, args.steps)?);
        vector.push(rate(args.envs, (args.steps / args.envs).max(100))?);
    }
    let (single_best, single_median) = best_and_median(&mut single);
    let (vector_best, vector_median) = best_and_median(&mut vector);
    Ok(Row {
        task,
        backend: cfg.backend.name(),
        single_env_steps_per_s: single_best,
        vector_env_steps_per_s: vector_best,
        single_env_median: single_median,
        vector_env_median: vector_median,
        repeats,
        envs: args.envs,
        threads: rayon::current_num_threads(),
    })
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let tasks: Vec<TaskId> = args
        .task
        .map(|t| vec![t])
        .unwrap_or_else(TaskId::one_per_robot);
    let mut rows = Vec::new();
    for task in tasks {
        let mut configs = vec![args.physics.config(task)?];
        if args.compare_mujoco {
            configs.push(mujoco_config(task)?);
        }
        for cfg in configs {
            rows.push(measured(&args, task.name().into(), &cfg, |n, steps| {
                if n == 1 {
                    single_env_rate(&cfg, steps)
                } else {
                    vector_env_rate(&cfg, n, steps)
                }
            })?);
        }
    }
    if args.json {
        super::machine::print_measured(serde_json::json!({ "tasks": rows }))?;
    } else {
        println!(
            "{:<16} {:>8} {:>22} {:>22}",
            "task", "backend", "1 env: best (median)", "vector: best (median)"
        );
        for r in &rows {
            println!(
                "{:<16} {:>8} {:>13.0} ({:>6.0}) {:>13.0} ({:>6.0})  {} runs, {} envs, {} threads",
                r.task,
                r.backend,
                r.single_env_steps_per_s,
                r.single_env_median,
                r.vector_env_steps_per_s,
                r.vector_env_median,
                r.repeats,
                r.envs,
                r.threads
            );
        }
    }
    Ok(())
}
