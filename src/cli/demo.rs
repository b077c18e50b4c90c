use std::time::Instant;

use anyhow::Context;
use clap::Args;
use deepsafempc::env::{MultiAgentEnv, TaskId};
use deepsafempc::learn::{JointPolicy, load_policy};
use deepsafempc::validate::rollout::sine_gait;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::PhysicsArgs;

#[derive(Args, Debug, Default)]
pub struct DemoArgs {
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

#[derive(Serialize)]
struct Episode {
    task: &'static str,
    policy: &'static str,
    steps: usize,
    mean_speed: f64,
    mean_cost_velocity: f64,
    episode_return: f64,
    episode_cost: f64,
    terminated: bool,
    env_steps_per_s: f64,
}

/// The shipped policy of a task (`assets/policies/<task>/`, or under `$DEEPSAFEMPC_POLICIES`):
/// `None` when there is no policy file, an error naming the file when one is there but does not
/// load (a damaged file is not the same as a missing one).
fn shipped_policy(task: TaskId) -> anyhow::Result<Option<Box<dyn JointPolicy>>> {
    let dir = super::run::policies_root().join(task.name());
    if !dir.join("policy.safetensors").is_file() {
        return Ok(None);
    }
    let policy = load_policy(&dir)
        .with_context(|| format!("the shipped policy in {} does not load", dir.display()))?;
    Ok(Some(policy))
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for task in TaskId::ALL {
        let mappo = shipped_policy(task)?;
        let kinds: &[&'static str] = if mappo.is_some() {
            &["scripted gait", "random", "MAPPO (shipped)"]
        } else {
            &["scripted gait", "random"]
        };
        for &policy in kinds {
            let mut env = MultiAgentEnv::new(&args.physics.config(task)?)?;
            let mut obs = env.reset(Some(args.seed)).obs;
            let dims = env.action_dims();
            let gait = sine_gait(env.model().nu(), env.dt(), env.spec().max_episode_steps);
            let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
            let (mut ret, mut cost, mut speed, mut cv, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
            let t = Instant::now();
            let term = loop {
                let s = if let (true, Some(p)) = (policy.starts_with("MAPPO"), &mappo) {
                    env.step(&p.act(&obs)?)?
                } else if policy == "random" {
                    let a: Vec<Vec<f64>> = dims
                        .iter()
                        .map(|&d| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
                        .collect();
                    env.step(&a)?
                } else {
                    env.step_global(&gait[n])?
                };
                n += 1;
                obs = s.obs.clone();
                ret += s.reward;
                cost += s.cost;
                speed += s.info.speed;
                cv += s.info.cost_velocity;
                if s.done() {
                    break s.end.is_terminated();
                }
            };
            rows.push(Episode {
                task: task.name(),
                policy,
                steps: n,
                mean_speed: speed / n as f64,
                mean_cost_velocity: cv / n as f64,
                episode_return: ret,
                episode_cost: cost,
                terminated: term,
                env_steps_per_s: n as f64 / t.elapsed().as_secs_f64(),
            });
        }
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "episodes": rows }))?
        );
        return Ok(());
    }
    println!(
        "One episode per task on {} (seed {}):",
        rows.first().map_or("", |_| "rapier"),
        args.seed
    );
    println!(
        "{:<16} {:<16} {:>5} {:>10} {:>10} {:>9} {:>6} {:>11}",
        "task", "policy", "steps", "speed m/s", "return", "cost", "term", "env steps/s"
    );
    for r in &rows {
        println!(
            "{:<16} {:<16} {:>5} {:>10.3} {:>10.2} {:>9.0} {:>6} {:>11.0}",
            r.task,
            r.policy,
            r.steps,
            r.mean_speed,
            r.episode_return,
            r.episode_cost,
            r.terminated,
            r.env_steps_per_s
        );
    }
    Ok(())
}
