use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use deepsafempc::env::{MultiAgentEnv, TaskId};
use deepsafempc::validate::reference::ReferenceRun;
use deepsafempc::validate::rollout::sine_gait;
use deepsafempc::viz::render::{View, snapshot, write_gif, write_svg};

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    /// Reference-style JSON with `init` and `actions`; default: the scripted sine gait from qpos0.
    #[arg(long)]
    pub actions: Option<PathBuf>,
    /// Control steps to draw.
    #[arg(long, default_value_t = 200, value_parser = super::count)]
    pub steps: usize,
    /// `.gif` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let mut env = MultiAgentEnv::new(&args.physics.config(args.task)?)?;
    let (nu, dt) = (env.model().nu(), env.dt());
    let (q0, v0, actions) = match &args.actions {
        Some(p) => {
            let r = ReferenceRun::load(p)?;
            (r.init.qpos, r.init.qvel, r.actions)
        }
        None => (
            env.model().qpos0.clone(),
            vec![0.0; env.model().nv()],
            sine_gait(nu, dt, args.steps),
        ),
    };
    let view = View::for_task(args.task);
    env.reset_to(&q0, &v0)?;
    let mut frames = vec![snapshot(&env, view)];
    for a in actions.iter().take(args.steps) {
        if env.is_done() {
            env.continue_episode();
        }
        env.step_global(a)?;
        frames.push(snapshot(&env, view));
    }
    let title = format!("{} on {}", args.task, env.backend().name());
    match args.out.extension().and_then(|e| e.to_str()) {
        Some("svg") => write_svg(&args.out, &frames, dt, view, &title)?,
        Some("gif") => write_gif(&args.out, &frames, dt, view)?,
        _ => bail!("--out must end in .gif or .svg"),
    }
    println!("{} frames -> {}", frames.len(), args.out.display());
    Ok(())
}
