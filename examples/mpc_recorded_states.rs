//! The safety filter's time per control step on the states of one recorded episode, the same
//! states for every build and setting (`bench-mpc` runs a closed loop, whose states differ as soon
//! as a build's rounding does, and the Ant's filtered episode falls within a few dozen steps).
//!
//! The shipped MAPPO policy of the task runs unfiltered from reset seed 7 until the episode ends
//! or 300 steps; then the filter (T = 10, the policy folder's `mpc_settings.json`, and the task's
//! termination band as the shield adds it: the Ant's torso height) plans from each recorded state, three times over.
//!
//! `cargo run --release --example mpc_recorded_states -- [task]` (default `ant-2x4`)

use deepsafempc::env::{EnvConfig, MultiAgentEnv, StepEnd, TaskId};
use deepsafempc::learn::{Predictor, load_policy};
use deepsafempc::mpc::{MpcController, MpcSettings};
use deepsafempc::safe::{LearnedDynamics, StatePolicy, task_limit, task_state_bounds};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let task: TaskId = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "ant-2x4".into())
        .parse()?;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/policies")
        .join(task.name());
    let policy = load_policy(&dir)?;
    let predictor = Predictor::load(&dir)?;
    let mut env = MultiAgentEnv::new(&EnvConfig::new(task))?;
    let mut states = vec![env.reset(Some(7)).state];
    for _ in 0..300 {
        let step = env.step(&policy.act(&env.observations())?)?;
        if step.end != StepEnd::Running {
            break;
        }
        states.push(step.state);
    }
    let shipped = dir.join("mpc_settings.json");
    let mut settings: MpcSettings = if shipped.is_file() {
        serde_json::from_str(&std::fs::read_to_string(shipped)?)?
    } else {
        MpcSettings::default()
    };
    settings.horizon = 10;
    settings.time_budget_ms = 1e9;
    // The task's termination band, as the shield adds it (the Ant's torso height).
    settings.state_bounds = task_state_bounds(&env);
    let limit = task_limit(&env);
    let a_dim: usize = env.action_dims().iter().sum();
    for rep in 0..3 {
        let mut mpc = MpcController::new(settings.clone(), limit, env.state_dim(), a_dim)?;
        let mut model = LearnedDynamics::new(predictor.clone());
        let mut reference = StatePolicy::deterministic(policy.as_ref(), env.n_agents());
        let (mut ms, mut ip, mut qps, mut fallbacks) = (Vec::new(), 0u64, 0u64, 0);
        for s in &states {
            let out = mpc.step(&mut model, &mut reference, s)?;
            ms.push(out.solve_ms);
            ip += out.qp_iterations as u64;
            qps += out.sqp_iterations as u64;
            fallbacks += usize::from(out.status.is_fallback());
        }
        ms.sort_by(f64::total_cmp);
        println!(
            "{} T = 10, pass {rep}: {} states, median {:.3} ms, p99 {:.3} ms, {:.2} IP iterations per QP, {fallbacks} fallbacks (revision {})",
            task.name(),
            ms.len(),
            ms[ms.len() / 2],
            ms[(ms.len() * 99 / 100).min(ms.len() - 1)],
            ip as f64 / qps.max(1) as f64,
            deepsafempc::REVISION
        );
    }
    Ok(())
}
