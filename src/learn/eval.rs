//! Evaluation of a joint policy: whole episodes, return and cost statistics.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::policy::JointPolicy;
use super::trainer::EpisodeStats;
use super::transitions::{Transition, TransitionBuffer};
use crate::env::{EnvConfig, MultiAgentEnv, TaskId};
use crate::error::{Error, Result};

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Serialised as the CLI name (`halfcheetah-2x3`).
    #[serde(serialize_with = "task_name")]
    pub task: TaskId,
    pub deterministic: bool,
    pub episodes: Vec<EpisodeStats>,
    pub mean_return: f64,
    pub std_return: f64,
    pub mean_cost: f64,
    pub std_cost: f64,
    pub mean_length: f64,
    /// Mean over all steps of the cost-relevant velocity.
    pub mean_velocity: f64,
}

fn task_name<S: serde::Serializer>(t: &TaskId, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(t.name())
}

fn mean_std(v: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = v.clone().count().max(1) as f64;
    let mean = v.clone().sum::<f64>() / n;
    let var = v.map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Runs `episodes` episodes (episode `i` reset with seed `seed + i`) with the mean action
/// (`deterministic`) or sampled actions, optionally recording the transitions.
pub fn evaluate(
    policy: &dyn JointPolicy,
    env_config: &EnvConfig,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    mut transitions: Option<&mut TransitionBuffer>,
) -> Result<EvalReport> {
    if policy.task() != env_config.task {
        return Err(Error::Config(format!(
            "the policy was trained on {}, not {}",
            policy.task().name(),
            env_config.task.name()
        )));
    }
    if episodes == 0 {
        return Err(Error::Config("evaluate at least one episode".into()));
    }
    let mut env = MultiAgentEnv::new(env_config)?;
    let cost_kind = env.spec().cost_velocity;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut stats = Vec::with_capacity(episodes);
    let (mut vel_sum, mut vel_n) = (0.0, 0usize);
    for i in 0..episodes {
        let reset = env.reset(Some(seed.wrapping_add(i as u64)));
        let mut obs = reset.obs;
        let mut state = reset.state;
        let mut ep = EpisodeStats {
            ret: 0.0,
            cost: 0.0,
            length: 0,
        };
        loop {
            let act = if deterministic {
                policy.act(&obs)?
            } else {
                policy.sample(&obs, &mut rng)?
            };
            let step = env.step(&act)?;
            ep.ret += step.reward;
            ep.cost += step.cost;
            ep.length += 1;
            vel_sum += step.info.cost_velocity;
            vel_n += 1;
            if let Some(buf) = transitions
                .as_deref_mut()
                .filter(|_| !step.end.is_diverged())
            {
                buf.push(Transition::from_step(
                    &state,
                    act.concat(),
                    &step,
                    cost_kind,
                ));
            }
            if step.done() {
                break;
            }
            obs = step.obs;
            state = step.state;
        }
        stats.push(ep);
    }
    let (mean_return, std_return) = mean_std(stats.iter().map(|e| e.ret));
    let (mean_cost, std_cost) = mean_std(stats.iter().map(|e| e.cost));
    let (mean_length, _) = mean_std(stats.iter().map(|e| e.length as f64));
    Ok(EvalReport {
        task: env_config.task,
        deterministic,
        episodes: stats,
        mean_return,
        std_return,
        mean_cost,
        std_cost,
        mean_length,
        mean_velocity: vel_sum / vel_n.max(1) as f64,
    })
}
