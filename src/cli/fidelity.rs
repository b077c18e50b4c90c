use std::path::PathBuf;

use clap::Args;
use deepsafempc::env::TaskId;
use deepsafempc::validate::fidelity::{Metric, ensemble_metrics, trajectory_metrics};
use deepsafempc::validate::refdata::default_refdata_dir;
use serde::Serialize;

use super::{PhysicsArgs, parse_task};

#[derive(Args, Debug)]
pub struct FidelityArgs {
    /// One task (default: one task per robot, partitions of a robot sharing its physics).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Also replay the 20-state ensembles (sine and random), about 40k control steps per task.
    #[arg(long)]
    pub ensemble: bool,
    /// Reference data folder (default: $DEEPSAFEMPC_REFDATA, else the compressed copy in assets/refdata).
    #[arg(long)]
    pub refdata: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

#[derive(Serialize)]
struct TaskReport {
    /// The task's CLI name.
    task: String,
    substeps: Option<usize>,
    trajectories: Vec<Metric>,
    ensembles: Vec<deepsafempc::validate::fidelity::EnsembleComparison>,
}

fn print_metrics(ms: &[Metric]) {
    for m in ms {
        println!(
            "  {:<48} ours {:>10.4}  mujoco {:>10.4}  err {:>8.4}  target {:>8.4}  {}",
            m.name,
            m.ours,
            m.mujoco,
            m.error,
            m.target,
            if m.pass { "ok" } else { "MISS" }
        );
    }
}

pub fn run(args: FidelityArgs) -> anyhow::Result<()> {
    let refdata = args.refdata.clone().unwrap_or_else(default_refdata_dir);
    let tasks: Vec<TaskId> = args
        .task
        .map(|t| vec![t])
        .unwrap_or_else(TaskId::one_per_robot);
    let mut reports = Vec::new();
    for task in tasks {
        let cfg = args.physics.config(task)?;
        let trajectories = trajectory_metrics(&cfg, &refdata)?;
        let ensembles = if args.ensemble {
            ensemble_metrics(&cfg, &refdata, None)?
        } else {
            vec![]
        };
        if !args.json {
            println!("{task} ({})", cfg.backend.describe());
            print_metrics(&trajectories);
            for e in &ensembles {
                println!("  ensemble {} ({} initial states):", e.kind, e.runs);
                print_metrics(&e.metrics);
            }
        }
        reports.push(TaskReport {
            task: task.name().into(),
            substeps: args.physics.substeps,
            trajectories,
            ensembles,
        });
    }
    if args.json {
        super::machine::print_measured(serde_json::json!({ "tasks": reports }))?;
    }
    Ok(())
}
