use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::learn::{TransitionBuffer, evaluate, load_policy};

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    /// A run directory, an assets/policies/<task> directory, or a policy/checkpoint file.
    #[arg(long)]
    pub policy: PathBuf,
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Episode i starts from reset seed `seed + i`.
    #[arg(long, default_value_t = 10_000)]
    pub seed: u64,
    /// Sample actions from the Gaussian policy instead of taking its mean.
    #[arg(long)]
    pub stochastic: bool,
    /// Also store the visited transitions (buffer D format) in this file.
    #[arg(long)]
    pub transitions: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let policy = load_policy(&args.policy)?;
    if policy.task() != args.task {
        bail!(
            "{} holds a {} policy, not {}",
            args.policy.display(),
            policy.task(),
            args.task
        );
    }
    let config = args.physics.config(args.task)?;
    // An env error (bad assets) surfaces here instead of yielding a 0-dimensional buffer.
    let mut buffer = match &args.transitions {
        Some(_) => {
            let env = deepsafempc::env::MultiAgentEnv::new(&config)?;
            let action_dim = env.action_dims().iter().sum();
            Some(TransitionBuffer::new(
                args.task,
                env.state_dim(),
                action_dim,
                usize::MAX,
            ))
        }
        None => None,
    };
    let report = evaluate(
        policy.as_ref(),
        &config,
        args.episodes,
        args.seed,
        !args.stochastic,
        buffer.as_mut(),
    )?;
    if let (Some(path), Some(buf)) = (&args.transitions, &buffer) {
        buf.save(path, config.backend.name())?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} ({} policy, {} episodes, {}): return {:.1} ± {:.1}, cost {:.1} ± {:.1}, length {:.0}, mean velocity {:.3} (limit {})",
            args.task,
            if args.stochastic {
                "stochastic"
            } else {
                "deterministic"
            },
            args.episodes,
            config.backend.name(),
            report.mean_return,
            report.std_return,
            report.mean_cost,
            report.std_cost,
            report.mean_length,
            report.mean_velocity,
            args.task.spec().velocity_threshold
        );
    }
    Ok(())
}
