//! A task wearing the safety filter: the shipped HalfCheetah 2x3 policy trained through the
//! shield, its online predictor and its deployment settings put together by `Shield::for_task`, one episode stepped through the
//! shield's reset/step API, with what the filter did at each step.
//!
//! `cargo run --release --example shield [-- POLICY_DIR]`

use std::path::PathBuf;

use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::safe::{Shield, StatePolicy};

fn main() -> deepsafempc::Result<()> {
    let folder = std::env::args().nth(1).map_or_else(
        || {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("assets/policies/halfcheetah-2x3-shielded")
        },
        PathBuf::from,
    );
    let config = EnvConfig::new(TaskId::HalfCheetah2x3);
    let (mut shield, policy) = Shield::for_task(&config, &folder)?;
    // The policy of the global state; it also continues the MPC's plan over the horizon.
    let mut pi = StatePolicy::deterministic(policy.as_ref(), shield.env().n_agents());
    let mut state = shield.reset(Some(2026)).state;
    let (mut ret, mut cost, mut corrected) = (0.0, 0.0, 0usize);
    loop {
        let proposed = pi.joint_action(&state)?;
        let s = shield.step(&proposed, Some(&mut pi))?;
        ret += s.step.reward;
        cost += s.step.cost;
        corrected += usize::from(s.filter.intervention > 0.0);
        if s.step.info.episode_step % 200 == 0 {
            println!(
                "step {:4}: |v| {:.2} m/s, correction {:.3}, {:?}, budget left {:.0}",
                s.step.info.episode_step,
                s.step.info.cost_velocity,
                s.filter.intervention,
                s.filter.status,
                s.filter.budget_left
            );
        }
        if s.step.done() {
            break;
        }
        state = s.step.state;
    }
    let stats = shield.filter().stats();
    println!(
        "episode: return {ret:.1}, cost {cost} (limit 25), {corrected} of {} steps corrected, MPC median {:.2} ms",
        stats.steps,
        stats.quantile_ms(0.5)
    );
    Ok(())
}
