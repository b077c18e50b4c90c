//! `soak`: N random-action steps per task with extreme actions and state perturbations, on
//! Rapier and (in a `--features mujoco` build) MuJoCo; reports divergences caught,
//! non-finite outputs (must be 0) and steps/s.

use clap::Args;
use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::validate::soak::{SoakOptions, SoakReport, soak_with_progress};

use super::progress::Progress;
use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct SoakArgs {
    /// One task (default: all three).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Control steps per task and backend.
    #[arg(long, default_value_t = 1_000_000, value_parser = super::count)]
    pub steps: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Chance per step of a random state perturbation.
    #[arg(long, default_value_t = 0.01, value_parser = super::fraction)]
    pub perturb: f64,
    /// Chance per step of an extreme action (up to ±1e6).
    #[arg(long, default_value_t = 0.2, value_parser = super::fraction)]
    pub extreme: f64,
    /// Only the backend given by --backend (default: Rapier, and MuJoCo too in a build that
    /// has it).
    #[arg(long)]
    pub one_backend: bool,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// The configurations to soak: the one the flags give, and MuJoCo beside the default Rapier
/// in a build that has it.
#[cfg_attr(not(feature = "mujoco"), allow(unused_mut))]
fn configs(args: &SoakArgs, task: TaskId) -> anyhow::Result<Vec<EnvConfig>> {
    let mut out = vec![args.physics.config(task)?];
    #[cfg(feature = "mujoco")]
    if !args.one_backend && args.physics.backend.is_none() {
        let mut c = EnvConfig::new(task);
        c.backend = deepsafempc::env::BackendKind::Mujoco;
        out.push(c);
    }
    Ok(out)
}

pub fn run(args: SoakArgs) -> anyhow::Result<()> {
    let tasks = args.task.map_or(TaskId::ALL.to_vec(), |t| vec![t]);
    let mut opts = SoakOptions::new(args.steps, args.seed);
    opts.perturb_probability = args.perturb;
    opts.extreme_probability = args.extreme;
    let mut reports: Vec<SoakReport> = Vec::new();
    for &task in &tasks {
        for cfg in configs(&args, task)? {
            let bar = Progress::new(args.steps as u64, "steps", args.json);
            let name = format!("{task} on {}", cfg.backend.name());
            let r = soak_with_progress(&cfg, &opts, &mut |r| {
                bar.update(
                    r.steps as u64,
                    &format!(
                        "{name}: {} divergences caught, {} non-finite",
                        r.divergences_caught, r.non_finite_outputs
                    ),
                )
            })?;
            bar.finish();
            reports.push(r);
        }
    }
    if args.json {
        super::machine::print_measured(serde_json::json!({ "runs": reports }))?;
        return Ok(());
    }
    println!(
        "{:<16} {:<36} {:>9} {:>8} {:>8} {:>9} {:>10} {:>7} {:>10}",
        "task",
        "backend",
        "steps",
        "episodes",
        "perturb",
        "diverged",
        "non-finite",
        "errors",
        "steps/s"
    );
    for r in &reports {
        println!(
            "{:<16} {:<36} {:>9} {:>8} {:>8} {:>9} {:>10} {:>7} {:>10.0}",
            r.task,
            r.backend,
            r.steps,
            r.episodes,
            r.perturbations,
            r.divergences_caught,
            r.non_finite_outputs,
            r.errors,
            r.steps_per_second
        );
        if let Some(e) = &r.first_error {
            println!("  first error: {e}");
        }
    }
    Ok(())
}
