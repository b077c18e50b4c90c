use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepsafempc::env::{AssetSource, TaskId};
use deepsafempc::physics::mjcf::to_mjcf;

use super::parse_task;

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[arg(long, value_parser = parse_task)]
    pub task: TaskId,
    /// Output MJCF file.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let model = AssetSource::Embedded.load(args.task.spec().asset)?;
    std::fs::write(&args.out, to_mjcf(&model))
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{} -> {}", args.task, args.out.display());
    Ok(())
}
