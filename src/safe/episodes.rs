//! Closed-loop episodes of a policy with the MPC filter on or off.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use super::policy::StatePolicy;
use crate::env::{EnvConfig, MultiAgentEnv};
use crate::error::{Error, Result};
use crate::learn::trainer::EpisodeStats;
use crate::learn::{EvalReport, JointPolicy, Predictor, Transition, TransitionBuffer};
use crate::mpc::{
    Dynamics, LimitKind, MpcController, MpcMode, MpcSettings, MpcStats, SimulatorDynamics,
    VelocityLimit,
};
use crate::viz::render::{Stroke, View, snapshot};

/// The model the MPC plans with.
#[non_exhaustive]
pub enum DynamicsChoice {
    /// A trained predictor.
    Learned(Predictor),
    /// The task's own simulator (same backend and settings as the evaluation), with
    /// finite-difference Jacobians.
    Simulator,
}

impl DynamicsChoice {
    pub fn name(&self) -> &'static str {
        match self {
            DynamicsChoice::Learned(_) => "learned",
            DynamicsChoice::Simulator => "simulator",
        }
    }
}

/// Perturbations of the applied action, to make the recorded data cover more than the policy's
/// own (all-unsafe) states: with probability `random_fraction` a step takes a uniform random
/// action, otherwise `clip(a + std·N(0, 1))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActionNoise {
    pub std: f64,
    pub random_fraction: f64,
}

pub struct SafeEvalOptions<'a> {
    pub episodes: usize,
    /// Episode `i` resets with seed `seed + i`.
    pub seed: u64,
    /// Sample the policy instead of taking its mean.
    pub stochastic: bool,
    pub settings: MpcSettings,
    /// Perturb the applied actions (data collection only; `None` for evaluation).
    pub noise: Option<ActionNoise>,
    pub transitions: Option<&'a mut TransitionBuffer>,
    /// Keep per-step traces of the first `trace_episodes` episodes.
    pub trace_episodes: usize,
    /// Keep a drawing of every `frame_every`-th step of episode 0 (0: none).
    pub frame_every: usize,
}

impl SafeEvalOptions<'_> {
    pub fn new(episodes: usize, seed: u64, settings: MpcSettings) -> Self {
        Self {
            episodes,
            seed,
            stochastic: false,
            settings,
            noise: None,
            transitions: None,
            trace_episodes: 0,
            frame_every: 0,
        }
    }
}

/// One episode step by step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct EpisodeTrace {
    pub cost_velocity: Vec<f64>,
    pub reward: Vec<f64>,
    pub solve_ms: Vec<f64>,
    pub action_change: Vec<f64>,
    pub predicted_velocity: Vec<f64>,
}

/// The MPC part of an evaluation report.
#[derive(Debug, Clone, Serialize)]
pub struct MpcSummary {
    pub mode: &'static str,
    pub horizon: usize,
    pub dynamics: &'static str,
    pub real_time_iteration: bool,
    pub max_iterations: usize,
    pub margin_fraction: f64,
    pub steps: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub mean_iterations: f64,
    pub fallbacks: usize,
    pub fallback_qp: usize,
    pub fallback_non_finite: usize,
    pub fallback_time_budget: usize,
    /// Share of steps where the policy's plan was predicted safe and passed unchanged.
    pub already_safe: f64,
    pub mean_action_change: f64,
}

impl MpcSummary {
    fn new(s: &MpcSettings, dynamics: &'static str, stats: &MpcStats) -> Self {
        Self {
            mode: s.mode.name(),
            horizon: s.horizon,
            dynamics,
            real_time_iteration: s.real_time_iteration,
            max_iterations: s.iterations(),
            margin_fraction: s.margin_fraction,
            steps: stats.steps,
            median_ms: stats.quantile_ms(0.5),
            p99_ms: stats.quantile_ms(0.99),
            max_ms: stats.quantile_ms(1.0),
            mean_iterations: stats.mean_iterations(),
            fallbacks: stats.fallbacks(),
            fallback_qp: stats.fallback_qp,
            fallback_non_finite: stats.fallback_non_finite,
            fallback_time_budget: stats.fallback_time_budget,
            already_safe: stats.already_safe as f64 / stats.steps.max(1) as f64,
            mean_action_change: stats.mean_action_change(),
        }
    }
}

/// `eval`'s report with the MPC's figures.
#[derive(Debug, Clone, Serialize)]
pub struct SafeEvalReport {
    #[serde(flatten)]
    pub eval: EvalReport,
    pub mpc: MpcSummary,
    #[serde(skip)]
    pub traces: Vec<EpisodeTrace>,
    #[serde(skip)]
    pub frames: Vec<Vec<Stroke>>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The velocity limit of a task as the MPC sees it.
pub fn task_limit(env: &MultiAgentEnv) -> VelocityLimit {
    VelocityLimit::new(
        LimitKind::from(env.spec().cost_velocity),
        env.spec().velocity_threshold,
    )
}

/// Runs `opts.episodes` episodes of `policy` with the MPC of `opts.settings` (mode `off`: the
/// policy alone) planning on `dynamics`.
pub fn evaluate_safe(
    policy: &dyn JointPolicy,
    env_config: &EnvConfig,
    dynamics: &mut DynamicsChoice,
    mut opts: SafeEvalOptions,
) -> Result<SafeEvalReport> {
    if policy.task() != env_config.task {
        return Err(Error::Config(format!(
            "the policy was trained on {}, not {}",
            policy.task(),
            env_config.task
        )));
    }
    if opts.episodes == 0 {
        return Err(Error::Config("evaluate at least one episode".into()));
    }
    let mut env = MultiAgentEnv::new(env_config)?;
    let (s_dim, a_dim) = (env.state_dim(), env.action_dims().iter().sum::<usize>());
    let mut controller = MpcController::new(opts.settings.clone(), task_limit(&env), s_dim, a_dim)?
        .with_ctrl_cost_weight(env.spec().ctrl_cost_weight);
    if let DynamicsChoice::Learned(p) = dynamics
        && p.task != env_config.task
    {
        return Err(Error::Config(format!(
            "the predictor was trained on {}, not {}",
            p.task, env_config.task
        )));
    }
    // The model the MPC plans with; none with the MPC off (no simulator is built for nothing).
    let mut sim;
    let mut model: Option<&mut dyn Dynamics> = match dynamics {
        _ if opts.settings.mode == MpcMode::Off => None,
        DynamicsChoice::Learned(p) => Some(p),
        DynamicsChoice::Simulator => {
            sim = SimulatorDynamics::new(env_config)?;
            Some(&mut sim)
        }
    };
    let mut sp = StatePolicy::deterministic(policy, env.n_agents());
    if opts.stochastic {
        sp.sampler = Some(ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5eed));
    }
    let mut noise_rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xa11ce);
    let cost_kind = env.spec().cost_velocity;
    let (mut stats, mut traces, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    let view = match env_config.task {
        crate::env::TaskId::Swimmer2x1 => View::Top,
        _ => View::Side,
    };
    let (mut vel_sum, mut vel_n) = (0.0, 0usize);
    for i in 0..opts.episodes {
        let reset = env.reset(Some(opts.seed.wrapping_add(i as u64)));
        let mut state = reset.state;
        controller.reset();
        let mut ep = EpisodeStats {
            ret: 0.0,
            cost: 0.0,
            length: 0,
        };
        let mut trace = EpisodeTrace::default();
        loop {
            let (mut joint, outcome) = match model.as_deref_mut() {
                None => (sp.joint_action(&state)?, None),
                Some(m) => {
                    sp.sample_next = opts.stochastic;
                    let o = controller.step(m, &mut sp, &state)?;
                    (o.action.clone(), Some(o))
                }
            };
            if let Some(n) = opts.noise {
                perturb(&mut joint, n, &mut noise_rng);
            }
            let step = env.step(&env.split_joint_action(&joint)?)?;
            ep.ret += step.reward;
            ep.cost += step.cost;
            ep.length += 1;
            vel_sum += step.info.cost_velocity;
            vel_n += 1;
            if i < opts.trace_episodes {
                trace.cost_velocity.push(step.info.cost_velocity);
                trace.reward.push(step.reward);
                let (ms, change, pv) = outcome.as_ref().map_or((0.0, 0.0, f64::NAN), |o| {
                    (o.solve_ms, o.action_change(), o.predicted_velocity)
                });
                trace.solve_ms.push(ms);
                trace.action_change.push(change);
                trace.predicted_velocity.push(pv);
            }
            if i == 0 && opts.frame_every > 0 && (ep.length - 1).is_multiple_of(opts.frame_every) {
                frames.push(snapshot(&env, view));
            }
            if let Some(buf) = opts
                .transitions
                .as_deref_mut()
                .filter(|_| !step.end.is_diverged())
            {
                buf.push(Transition::from_step(
                    &state,
                    joint.clone(),
                    &step,
                    cost_kind,
                ));
            }
            if step.done() {
                break;
            }
            state = step.state;
        }
        stats.push(ep);
        if i < opts.trace_episodes {
            traces.push(trace);
        }
    }
    let rets: Vec<f64> = stats.iter().map(|e| e.ret).collect();
    let costs: Vec<f64> = stats.iter().map(|e| e.cost).collect();
    let lens: Vec<f64> = stats.iter().map(|e| e.length as f64).collect();
    let ((mean_return, std_return), (mean_cost, std_cost)) = (mean_std(&rets), mean_std(&costs));
    Ok(SafeEvalReport {
        eval: EvalReport {
            task: env_config.task,
            deterministic: !opts.stochastic,
            episodes: stats,
            mean_return,
            std_return,
            mean_cost,
            std_cost,
            mean_length: mean_std(&lens).0,
            mean_velocity: vel_sum / vel_n.max(1) as f64,
        },
        mpc: MpcSummary::new(&opts.settings, dynamics.name(), &controller.stats),
        traces,
        frames,
    })
}

fn perturb(joint: &mut [f64], n: ActionNoise, rng: &mut ChaCha8Rng) {
    if rng.r#gen::<f64>() < n.random_fraction {
        joint.iter_mut().for_each(|a| *a = rng.gen_range(-1.0..1.0));
    } else {
        joint.iter_mut().for_each(|a| {
            let e: f64 = rng.sample(StandardNormal);
            *a = (*a + n.std * e).clamp(-1.0, 1.0);
        });
    }
}
