use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepsafempc::env::{MultiAgentEnv, TaskId};
use deepsafempc::validate::reference::ReferenceRun;
use deepsafempc::validate::rollout::replay_reference;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct RolloutArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    /// A JSON file with `init.qpos`, `init.qvel` and `actions` (global, actuator order), e.g. a
    /// refdata trajectory.
    #[arg(long)]
    pub actions: PathBuf,
    /// Output JSON: `header`, `init`, `actions` and `steps.{qpos,qvel,x_velocity,...}`.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

pub fn run(args: RolloutArgs) -> anyhow::Result<()> {
    let run = ReferenceRun::load(&args.actions)?;
    let mut env = MultiAgentEnv::new(&args.physics.config(args.task)?)?;
    let out = replay_reference(&mut env, &run)
        .with_context(|| format!("replaying {}", args.actions.display()))?;
    let text = serde_json::to_string(&out)?;
    std::fs::write(&args.out, text).with_context(|| format!("writing {}", args.out.display()))?;
    let n = out.steps.qpos.len();
    let last = out.steps.qpos.last().cloned().unwrap_or_default();
    println!(
        "{}: {} steps on {}, return {:.3}, cost {}, final x {:.4} -> {}",
        args.task,
        n,
        out.header.backend,
        out.steps.reward.iter().sum::<f64>(),
        out.steps.cost.iter().sum::<f64>(),
        last.first().copied().unwrap_or(f64::NAN),
        args.out.display()
    );
    Ok(())
}
