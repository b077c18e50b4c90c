//! Closed-loop episodes of a policy with the MPC filter on or off.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use super::learned::LearnedDynamics;
use super::policy::StatePolicy;
use super::shield::{DEFAULT_COST_LIMIT, Shield, ShieldStep};
use super::simulator::SimulatorDynamics;
use crate::env::EnvConfig;
use crate::error::{Error, Result};
use crate::learn::trainer::EpisodeStats;
use crate::learn::{EvalReport, JointPolicy, Predictor, Transition, TransitionBuffer};
use crate::mpc::{Dynamics, MpcMode, MpcSettings, MpcStats, MpcStatus};

/// Seeds the sampler of a stochastic policy in evaluation (`seed ^ this`).
pub const POLICY_SAMPLER_SEED: u64 = 0x5eed;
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
    /// `learned` / `simulator`, as reports name the dynamics.
    pub fn name(&self) -> &'static str {
        match self {
            DynamicsChoice::Learned(_) => "learned",
            DynamicsChoice::Simulator => "simulator",
        }
    }
}

/// Perturbations of the applied action, to make the recorded data cover more than the policy's
/// own (all-unsafe) states: with probability `random_fraction` a step takes a uniform random
/// action in the box, otherwise `clip(a + std·w·N(0, 1))` with `w` the box's half-width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActionNoise {
    /// Standard deviation of the Gaussian noise added to each action component, in half-widths
    /// of its box (on a [-1, 1] box, in action units).
    pub std: f64,
    /// Probability per step of replacing the whole joint action by a uniform random one.
    pub random_fraction: f64,
}

/// What [`evaluate_safe`] runs and records.
pub struct SafeEvalOptions<'a> {
    /// Episodes to run (at least 1).
    pub episodes: usize,
    /// Episode `i` resets with seed `seed + i`.
    pub seed: u64,
    /// Sample the policy instead of taking its mean.
    pub stochastic: bool,
    /// The MPC (its `mode` chooses filter on or off).
    pub settings: MpcSettings,
    /// Perturb the applied actions (data collection only; `None` for evaluation).
    pub noise: Option<ActionNoise>,
    /// Where to append the episodes' transitions (diverged steps left out), if anywhere.
    pub transitions: Option<&'a mut TransitionBuffer>,
    /// Keep per-step traces of the first `trace_episodes` episodes.
    pub trace_episodes: usize,
    /// Keep a drawing of every `frame_every`-th step of episode 0 (0: none).
    pub frame_every: usize,
    /// The episode's cost budget the filter may spend (see `MpcSettings::budget_margin_fraction`).
    pub cost_limit: f64,
}

impl SafeEvalOptions<'_> {
    /// `episodes` episodes from `seed`, deterministic, no noise, nothing recorded, the default cost
    /// limit.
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
            cost_limit: DEFAULT_COST_LIMIT,
        }
    }
}

/// One episode step by step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct EpisodeTrace {
    /// The thresholded velocity after each step.
    pub cost_velocity: Vec<f64>,
    /// The shared reward of each step.
    pub reward: Vec<f64>,
    /// Wall-clock time of the filter's control step, in ms.
    pub solve_ms: Vec<f64>,
    /// The part of each step's `solve_ms` spent in its QPs (assembly and Clarabel), in ms.
    pub qp_ms: Vec<f64>,
    /// The filter's intervention `‖Δa‖₂` (0 when the MPC is off).
    pub action_change: Vec<f64>,
    /// The velocity the planning model predicted (NaN when not filtered).
    pub predicted_velocity: Vec<f64>,
}

/// The MPC part of an evaluation report.
#[derive(Debug, Clone, Serialize)]
pub struct MpcSummary {
    /// MPC mode (`off`, `filter`, `paper`).
    pub mode: MpcMode,
    /// Stages in the horizon.
    pub horizon: usize,
    /// The planning model (`learned` / `simulator`).
    pub dynamics: &'static str,
    /// Whether one QP per step (RTI) was run instead of full SQP.
    pub real_time_iteration: bool,
    /// SQP iterations actually allowed per step (1 with RTI).
    pub max_iterations: usize,
    /// The limit enforced is `threshold · (1 − margin_fraction)`.
    pub margin_fraction: f64,
    /// Control steps the filter saw, all episodes.
    pub steps: usize,
    /// Median solve time per step, in ms.
    pub median_ms: f64,
    /// 99th-percentile solve time per step, in ms.
    pub p99_ms: f64,
    /// Slowest step's solve time, in ms.
    pub max_ms: f64,
    /// SQP iterations per control step.
    pub mean_iterations: f64,
    /// Clarabel's interior-point iterations per QP.
    pub mean_qp_iterations: f64,
    /// Steps that applied a fallback action, of any kind.
    pub fallbacks: usize,
    /// Fallbacks because Clarabel returned no solution.
    pub fallback_qp: usize,
    /// Fallbacks because the model predicted a non-finite state.
    pub fallback_non_finite: usize,
    /// Fallbacks because the time budget ran out.
    pub fallback_time_budget: usize,
    /// Share of steps where the policy's plan was predicted safe and passed unchanged.
    pub already_safe: f64,
    /// Steps the filter did not make safe in its own model (fallbacks, plans applied with a
    /// predicted violation), and stalled line searches among them.
    pub predicted_unsafe: usize,
    /// Steps whose line search found no step lowering the merit.
    pub line_search_stalled: usize,
    /// Share of steps whose executed action differs from the policy's.
    pub intervention_rate: f64,
    /// Mean `‖applied − proposed‖₂` per control step.
    pub mean_action_change: f64,
}

impl MpcSummary {
    fn new(s: &MpcSettings, dynamics: &'static str, stats: &MpcStats) -> Self {
        Self {
            mode: s.mode,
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
            mean_qp_iterations: stats.mean_qp_iterations(),
            fallbacks: stats.fallbacks(),
            fallback_qp: stats.fallback_qp,
            fallback_non_finite: stats.fallback_non_finite,
            fallback_time_budget: stats.fallback_time_budget,
            already_safe: stats.already_safe as f64 / stats.steps.max(1) as f64,
            predicted_unsafe: stats.predicted_unsafe,
            line_search_stalled: stats.line_search_stalled,
            intervention_rate: stats.interventions as f64 / stats.steps.max(1) as f64,
            mean_action_change: stats.mean_action_change(),
        }
    }
}

/// `eval`'s report with the MPC's figures.
#[derive(Debug, Clone, Serialize)]
pub struct SafeEvalReport {
    /// The plain evaluation figures (returns, costs, lengths), flattened into the same JSON.
    #[serde(flatten)]
    pub eval: EvalReport,
    /// The filter's settings and statistics.
    pub mpc: MpcSummary,
    /// Per-step traces of the first `trace_episodes` episodes (not serialised).
    #[serde(skip)]
    pub traces: Vec<EpisodeTrace>,
    /// Drawings of episode 0 every `frame_every` steps (not serialised).
    #[serde(skip)]
    pub frames: Vec<Vec<Stroke>>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The model a [`Shield`] plans with for `choice` (none with the MPC off: no simulator is
/// built for nothing).
fn planning_model(
    choice: &DynamicsChoice,
    env_config: &EnvConfig,
    mode: MpcMode,
) -> Result<Option<Box<dyn Dynamics + Send>>> {
    if mode == MpcMode::Off {
        return Ok(None);
    }
    Ok(Some(match choice {
        DynamicsChoice::Learned(p) => {
            if p.task != env_config.task {
                return Err(Error::Config(format!(
                    "the predictor was trained on {}, not {}",
                    p.task, env_config.task
                )));
            }
            Box::new(LearnedDynamics::new(p.clone()))
        }
        DynamicsChoice::Simulator => Box::new(SimulatorDynamics::new(env_config)?),
    }))
}

/// Per-episode bookkeeping of [`evaluate_safe`].
struct Recorder<'a> {
    stats: Vec<EpisodeStats>,
    traces: Vec<EpisodeTrace>,
    frames: Vec<Vec<Stroke>>,
    vel_sum: f64,
    vel_n: usize,
    view: View,
    cost_kind: crate::env::spec::CostVelocity,
    transitions: Option<&'a mut TransitionBuffer>,
}

impl Recorder<'_> {
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        episode: usize,
        opts: &SafeEvalOptions,
        shield: &Shield,
        state: &[f64],
        s: &ShieldStep,
        ep: &mut EpisodeStats,
        trace: &mut EpisodeTrace,
    ) {
        let step = &s.step;
        ep.ret += step.reward;
        ep.cost += step.cost;
        ep.length += 1;
        self.vel_sum += step.info.cost_velocity;
        self.vel_n += 1;
        if episode < opts.trace_episodes {
            let f = &s.filter;
            let filtered = f.status != MpcStatus::Off;
            trace.cost_velocity.push(step.info.cost_velocity);
            trace.reward.push(step.reward);
            trace.solve_ms.push(f.solve_ms);
            trace.qp_ms.push(f.qp_ms);
            trace
                .action_change
                .push(if filtered { f.intervention } else { 0.0 });
            trace.predicted_velocity.push(f.predicted_velocity);
        }
        if episode == 0 && opts.frame_every > 0 && (ep.length - 1).is_multiple_of(opts.frame_every)
        {
            self.frames.push(snapshot(shield.env(), self.view));
        }
        if let Some(buf) = self
            .transitions
            .as_deref_mut()
            .filter(|_| !step.end.is_diverged())
        {
            buf.push(Transition::from_step(
                state,
                shield.env().applied_action(&s.filter.applied),
                step,
                self.cost_kind,
            ));
        }
    }
}

/// Runs `opts.episodes` episodes of `policy` on a [`Shield`] with the MPC of `opts.settings`
/// (mode `off`: the policy alone, the plain env) planning on `dynamics`: the one episode runner
/// of evaluation, the pipeline, `eval` and the predictor's data loop.
pub fn evaluate_safe(
    policy: &dyn JointPolicy,
    env_config: &EnvConfig,
    dynamics: &mut DynamicsChoice,
    opts: SafeEvalOptions,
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
    let model = planning_model(dynamics, env_config, opts.settings.mode)?;
    let mut shield = Shield::new(env_config, model, opts.settings.clone(), opts.cost_limit)?;
    let mut sp = StatePolicy::deterministic(policy, shield.env().n_agents());
    if opts.stochastic {
        sp.sampler = Some(ChaCha8Rng::seed_from_u64(opts.seed ^ POLICY_SAMPLER_SEED));
    }
    let mut noise_rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xa11ce);
    let bounds = shield.env().action_bounds();
    let mut opts = opts;
    let mut rec = Recorder {
        stats: Vec::new(),
        traces: Vec::new(),
        frames: Vec::new(),
        vel_sum: 0.0,
        vel_n: 0,
        view: View::for_task(env_config.task),
        cost_kind: shield.env().spec().cost_velocity,
        transitions: opts.transitions.take(),
    };
    for i in 0..opts.episodes {
        let mut state = shield.reset(Some(opts.seed.wrapping_add(i as u64))).state;
        let mut ep = EpisodeStats {
            ret: 0.0,
            cost: 0.0,
            length: 0,
        };
        let mut trace = EpisodeTrace::default();
        loop {
            let mut proposed = sp.joint_action(&state)?;
            if let Some(n) = opts.noise {
                perturb(&mut proposed, &bounds, n, &mut noise_rng);
            }
            let s = shield.step(&proposed, Some(&mut sp))?;
            rec.step(i, &opts, &shield, &state, &s, &mut ep, &mut trace);
            if s.step.done() {
                break;
            }
            state = s.step.state;
        }
        rec.stats.push(ep);
        if i < opts.trace_episodes {
            rec.traces.push(trace);
        }
    }
    let stats = rec.stats;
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
            mean_velocity: rec.vel_sum / rec.vel_n.max(1) as f64,
        },
        mpc: MpcSummary::new(&opts.settings, dynamics.name(), shield.filter().stats()),
        traces: rec.traces,
        frames: rec.frames,
    })
}

/// [`evaluate_safe`] with the MPC off: the policy alone on the plain env, `episodes` episodes
/// from reset seeds `seed, seed + 1, …`, optionally recording the transitions.
pub fn evaluate(
    policy: &dyn JointPolicy,
    env_config: &EnvConfig,
    episodes: usize,
    seed: u64,
    deterministic: bool,
    transitions: Option<&mut TransitionBuffer>,
) -> Result<EvalReport> {
    let settings = MpcSettings {
        mode: MpcMode::Off,
        ..MpcSettings::default()
    };
    let mut opts = SafeEvalOptions::new(episodes, seed, settings);
    opts.stochastic = !deterministic;
    opts.transitions = transitions;
    Ok(evaluate_safe(policy, env_config, &mut DynamicsChoice::Simulator, opts)?.eval)
}

/// `joint` perturbed within `bounds` (each entry's box): the noise's scale is the box's
/// half-width, so `n.std` means the same on a ±1 box and on the Humanoid's ±0.4.
fn perturb(joint: &mut [f64], bounds: &[[f64; 2]], n: ActionNoise, rng: &mut ChaCha8Rng) {
    debug_assert_eq!(joint.len(), bounds.len());
    if rng.r#gen::<f64>() < n.random_fraction {
        for (a, &[lo, hi]) in joint.iter_mut().zip(bounds) {
            *a = rng.gen_range(lo..hi);
        }
    } else {
        for (a, &[lo, hi]) in joint.iter_mut().zip(bounds) {
            let e: f64 = rng.sample(StandardNormal);
            *a = (*a + n.std * (0.5 * (hi - lo)) * e).clamp(lo, hi);
        }
    }
}
