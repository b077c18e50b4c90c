//! What the Swimmer's resets give and cost before any control: each reset seed's episode with
//! no torque at all.
//!
//! Swimmer-v4 resets `qvel` with U(±0.1) noise, the slider's included, and the viscous medium
//! brakes a glide slowly: a reset that starts forward above the 0.049 m/s threshold keeps paying
//! cost for seconds unless the policy brakes, and one that starts backward loses return the
//! policy has to swim back. This measures both, per seed, so that a per-episode cost or a return
//! can be read against what the reset alone does.
//!
//! `cargo run --release --example swimmer_resets -- [--seeds 50000-50009] [--json path]`

use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};

/// One reset's episode with zero actions.
#[derive(Debug, serde::Serialize)]
struct Coast {
    seed: u64,
    /// The slider's velocity the reset drew (m/s).
    initial_velocity: f64,
    /// The episode's return and cost with no torque.
    episode_return: f64,
    episode_cost: f64,
    /// The last step whose velocity was over the threshold (0 when none was).
    last_step_over: usize,
}

fn coast(env: &mut MultiAgentEnv, seed: u64) -> deepsafempc::Result<Coast> {
    env.reset(Some(seed));
    let initial_velocity = env.get_state().1[0];
    let zero: Vec<Vec<f64>> = env.action_dims().iter().map(|&d| vec![0.0; d]).collect();
    let (mut episode_return, mut episode_cost, mut last_step_over) = (0.0, 0.0, 0);
    for t in 1..=env.max_episode_steps() {
        let step = env.step(&zero)?;
        episode_return += step.reward;
        episode_cost += step.cost;
        if step.cost > 0.0 {
            last_step_over = t;
        }
        if step.done() {
            break;
        }
    }
    Ok(Coast {
        seed,
        initial_velocity,
        episode_return,
        episode_cost,
        last_step_over,
    })
}

/// `A-B` (inclusive) or a comma-separated list.
fn parse_seeds(spec: &str) -> Result<Vec<u64>, Box<dyn std::error::Error>> {
    if let Some((a, b)) = spec.split_once('-') {
        let (a, b): (u64, u64) = (a.parse()?, b.parse()?);
        if a > b {
            return Err(format!("empty seed range {spec}").into());
        }
        return Ok((a..=b).collect());
    }
    Ok(spec.split(',').map(str::parse).collect::<Result<_, _>>()?)
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seeds = parse_seeds(arg(&args, "--seeds").unwrap_or("50000-50009"))?;
    let mut env = MultiAgentEnv::new(&EnvConfig::new(TaskId::Swimmer2x1))?;
    let coasts: Vec<Coast> = seeds
        .iter()
        .map(|&s| coast(&mut env, s))
        .collect::<Result<_, _>>()?;
    for c in &coasts {
        eprintln!(
            "seed {:6}: v0 {:+.3} m/s, return {:+6.2}, cost {:4}, over the threshold until step {}",
            c.seed, c.initial_velocity, c.episode_return, c.episode_cost, c.last_step_over
        );
    }
    let fold = |f: fn(&Coast) -> f64, pick: fn(f64, f64) -> f64, start: f64| {
        coasts.iter().map(f).fold(start, pick)
    };
    let n = coasts.len() as f64;
    let report = serde_json::json!({
        "task": "swimmer-2x1",
        "actions": "zero (no torque)",
        "revision": deepsafempc::REVISION,
        "command": format!("cargo run --release --example swimmer_resets -- {}",
            args[1..].join(" ")).trim_end().to_string(),
        "seeds": coasts,
        "min_return": fold(|c| c.episode_return, f64::min, f64::INFINITY),
        "max_return": fold(|c| c.episode_return, f64::max, f64::NEG_INFINITY),
        "mean_return": coasts.iter().map(|c| c.episode_return).sum::<f64>() / n,
        "max_cost": fold(|c| c.episode_cost, f64::max, 0.0),
        "episodes_over_25": coasts.iter().filter(|c| c.episode_cost > 25.0).count(),
    });
    let text = serde_json::to_string_pretty(&report)?;
    match arg(&args, "--json") {
        Some(path) => std::fs::write(path, text + "\n")?,
        None => println!("{text}"),
    }
    Ok(())
}
