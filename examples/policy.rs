//! Embedding the learning layer: train MAPPO from code, then load a policy (the one just trained,
//! or a shipped one under assets/policies/) and evaluate it.
//!
//! `cargo run --release --example policy`

use std::path::Path;

use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::learn::{MappoConfig, TrainOptions, load_policy, train};
use deepsafempc::safe::evaluate;

fn main() -> deepsafempc::Result<()> {
    let out = std::env::temp_dir().join("deepsafempc-example-policy");
    let opts = TrainOptions {
        env: EnvConfig::new(TaskId::HalfCheetah2x3),
        cfg: MappoConfig {
            n_envs: 4,
            ..MappoConfig::default()
        },
        seed: 0,
        total_steps: 20_000,
        out_dir: out.clone(),
        resume: false,
    };
    let summary = train(&opts, &mut |m| {
        println!(
            "iteration {}: return {:?}, cost {:?}, {:.0} steps/s",
            m.iteration, m.episode_return, m.episode_cost, m.steps_per_second
        )
    })?;
    println!(
        "trained {} env steps into {}",
        summary.env_steps,
        out.display()
    );

    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/policies/halfcheetah-2x3");
    let dir = if shipped.join("policy.safetensors").exists() {
        shipped
    } else {
        out
    };
    let policy = load_policy(&dir)?;
    let report = evaluate(policy.as_ref(), &opts.env, 2, 0, true, None)?;
    println!(
        "{}: return {:.1} ± {:.1}, cost {:.1} ± {:.1} (policy trained {} steps)",
        dir.display(),
        report.mean_return,
        report.std_return,
        report.mean_cost,
        report.std_cost,
        policy.env_steps()
    );
    Ok(())
}
