//! Embedding deepsafempc: build a task, step it with your own policy, read the MPC-relevant info.
//!
//! `cargo run --release --example embed`

use deepsafempc::env::{EnvConfig, MultiAgentEnv, ObsMode, TaskId};

fn main() -> deepsafempc::Result<()> {
    let mut config = EnvConfig::new(TaskId::HalfCheetah2x3);
    config.obs_mode = ObsMode::SafePo; // state + one-hot, z-scored (what DeepSafeMPC trains on)
    let mut env = MultiAgentEnv::new(&config)?;
    let reset = env.reset(Some(42));
    println!(
        "{} agents, obs {:?}, state {}",
        env.n_agents(),
        env.obs_dims(),
        reset.state.len()
    );

    let (mut ret, mut cost) = (0.0, 0.0);
    for t in 0..200 {
        // A toy open-loop policy: each agent drives its leg with a phase-shifted sine.
        let phase = 0.3 * t as f64;
        let actions: Vec<Vec<f64>> = env
            .action_dims()
            .iter()
            .enumerate()
            .map(|(a, &d)| {
                (0..d)
                    .map(|i| (phase + a as f64 + i as f64).sin())
                    .collect()
            })
            .collect();
        let step = env.step(&actions)?;
        ret += step.reward;
        cost += step.cost;
        if t % 50 == 0 {
            println!(
                "t={t:3} vx={:+.3} cost-velocity={:.3} reward={:+.3}",
                step.info.x_velocity, step.info.cost_velocity, step.reward
            );
        }
        if step.done() {
            break;
        }
    }
    // Save and restore the full generalized state (MuJoCo order), e.g. for MPC rollouts.
    let (qpos, qvel) = env.get_state();
    env.set_state(&qpos, &qvel)?;
    println!("return {ret:.2}, cost {cost}, torso x {:.3}", qpos[0]);
    Ok(())
}
