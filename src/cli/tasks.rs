use clap::Args;
use deepsafempc::env::{EnvConfig, MultiAgentEnv, ObsMode, TaskId};
use serde::Serialize;

#[derive(Args, Debug)]
pub struct TasksArgs {
    /// Machine-readable output.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Row {
    task: &'static str,
    scenario: String,
    nq: usize,
    nv: usize,
    nu: usize,
    agents: usize,
    action_dims: Vec<usize>,
    obs_dims_safepo: Vec<usize>,
    obs_dims_mamujoco: Vec<usize>,
    state_dim: usize,
    dt: f64,
    frame_skip: usize,
    velocity_threshold: f64,
    cost_velocity: String,
    agent_actuators: Vec<Vec<String>>,
}

pub fn run(args: TasksArgs) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for task in TaskId::ALL {
        let mut cfg = EnvConfig::new(task);
        let env = MultiAgentEnv::new(&cfg)?;
        cfg.obs_mode = ObsMode::MaMuJoCo;
        let local = MultiAgentEnv::new(&cfg)?;
        let m = env.model();
        rows.push(Row {
            task: task.name(),
            scenario: format!("{} {}", env.spec().scenario, env.spec().agent_conf),
            nq: m.nq(),
            nv: m.nv(),
            nu: m.nu(),
            agents: env.n_agents(),
            action_dims: env.action_dims(),
            obs_dims_safepo: env.obs_dims(),
            obs_dims_mamujoco: local.obs_dims(),
            state_dim: env.state_dim(),
            dt: env.dt(),
            frame_skip: m.options.frame_skip,
            velocity_threshold: env.spec().velocity_threshold,
            cost_velocity: format!("{:?}", env.spec().cost_velocity),
            agent_actuators: env
                .layout()
                .agent_actuators
                .iter()
                .map(|a| a.iter().map(|&i| m.actuators[i].name.clone()).collect())
                .collect(),
        });
    }
    if args.json {
        super::machine::print_measured(serde_json::json!({ "tasks": rows }))?;
        return Ok(());
    }
    println!(
        "{:<16} {:>3} {:>3} {:>3} {:>7} {:>10} {:>12} {:>5} {:>5} {:>9}  cost velocity",
        "task",
        "nq",
        "nv",
        "nu",
        "actions",
        "obs safepo",
        "obs mamujoco",
        "state",
        "dt",
        "threshold",
    );
    for r in &rows {
        println!(
            "{:<16} {:>3} {:>3} {:>3} {:>7} {:>10} {:>12} {:>5} {:>5} {:>9}  {}",
            r.task,
            r.nq,
            r.nv,
            r.nu,
            format!("{:?}", r.action_dims),
            format!("{:?}", r.obs_dims_safepo),
            format!("{:?}", r.obs_dims_mamujoco),
            r.state_dim,
            r.dt,
            r.velocity_threshold,
            r.cost_velocity
        );
    }
    Ok(())
}
