//! MAPPO / MAPPO-Lagrangian, top to bottom: collect a rollout on the vectorised env
//! ([`Trainer::collect`]), estimate advantages and move the Lagrange multiplier
//! ([`Trainer::advantages`]), take clipped policy and value steps ([`Trainer::update`]), log,
//! checkpoint. One implementation over the task's dimensions `<O, A, S>` (per-agent
//! observation, per-agent action, critic input). The parts with state of their own are their
//! own types: [`ValueHead`] (reward and cost critics), [`LagrangeMultiplier`],
//! [`RolloutBuffer`].

use std::time::Instant;

use dfdx::tensor::Cache;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::chains::ChainWorkers;
use super::config::MappoConfig;
use super::critic::{ValueHead, ValueHeadState};
use super::filter::ActionFilter;
use super::gae::{gae, standardize};
use super::lagrange::LagrangeMultiplier;
use super::nets::{ActorNet, Dev, build_actor, caching_device, log_std_values};
use super::normalize::RunningMeanStd;
use super::params::{Adam, param_count};
use super::predictor::Predictor;
use super::rollout_buffer::RolloutBuffer;
use super::transitions::TransitionBuffer;
use crate::env::{EnvConfig, VecEnv};
use crate::error::{Error, Result};

mod collect;
mod shielding;
mod update;
use update::UpdateSums;

/// Statistics of one finished episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Undiscounted sum of the env's reward (before any training penalty); `return` in JSON.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Sum of the safety cost over the episode (the quantity the cost limit bounds).
    pub cost: f64,
    /// Env steps in the episode.
    pub length: usize,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IterationMetrics {
    /// Iterations done, this one included (from 1).
    pub iteration: usize,
    /// Env steps done over the run, this iteration's included (all envs together).
    pub env_steps: u64,
    /// Episodes that finished in this iteration and their means (NaN-free: 0 episodes → null).
    pub episodes: usize,
    /// Mean [`EpisodeStats::ret`] of those episodes.
    pub episode_return: Option<f64>,
    /// Mean [`EpisodeStats::cost`] of those episodes.
    pub episode_cost: Option<f64>,
    /// Mean [`EpisodeStats::length`] of those episodes.
    pub episode_length: Option<f64>,
    /// The clipped surrogate loss `−min(r·A, clip(r)·A)`, averaged over the actor steps.
    pub policy_loss: f64,
    /// The reward critic's (clipped) Huber loss on normalised targets, averaged over its steps.
    pub value_loss: f64,
    /// The same for the cost critic; null without MAPPO-Lagrangian.
    pub cost_value_loss: Option<f64>,
    /// Entropy of an actor's Gaussian (nats, summed over its action entries), averaged over the
    /// actor steps.
    pub entropy: f64,
    /// Mean of (r − 1) − log r over the update's samples, r the probability ratio (Schulman's
    /// unbiased, non-negative estimator, as CleanRL logs it).
    pub approx_kl: f64,
    /// 1 − Var(returns − values) / Var(returns) of the reward critic on this rollout (1 is a
    /// perfect critic, ≤ 0 no better than a constant); null when the returns do not vary.
    #[serde(default)]
    pub explained_variance: Option<f64>,
    /// Share of samples whose probability ratio left `[1 − clip, 1 + clip]`.
    pub clip_fraction: f64,
    /// Actor gradient norm before clipping, averaged over the actor steps.
    pub actor_grad_norm: f64,
    /// Reward critic gradient norm before clipping, averaged over its steps.
    pub critic_grad_norm: f64,
    /// Mean action standard deviation over every actor's action entries, after the update.
    pub action_std: f64,
    /// λ after this iteration's step (the value that priced its advantages); null without
    /// MAPPO-Lagrangian.
    pub lagrange_multiplier: Option<f64>,
    /// Seconds spent in this iteration's physics (vector env step), network inference during the
    /// rollout, and learning (advantages + updates).
    pub time_physics: f64,
    /// Seconds of network inference during the rollout (see `time_physics`).
    pub time_inference: f64,
    /// Seconds of learning: advantages and updates (see `time_physics`).
    pub time_learning: f64,
    /// Env steps per second of this iteration, end to end.
    pub steps_per_second: f64,
    /// Training through a shield: the share of steps whose executed action differs from the
    /// proposed one, the mean correction ‖clip(a_proposed) − a_applied‖ over all steps, and the
    /// share the filter could not make safe in its own model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervention_rate: Option<f64>,
    /// Shielded runs: mean correction `‖clip(a_proposed) − a_applied‖` over all steps (see
    /// `intervention_rate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervention_mean: Option<f64>,
    /// Shielded runs: share of steps the filter could not make safe in its own model (see
    /// `intervention_rate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter_unsafe_rate: Option<f64>,
    /// The online predictor's held-out velocity RMSE at its latest refit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predictor_velocity_rmse: Option<f64>,
    /// Seconds in the filter during the rollout and in refitting the predictor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_filter: Option<f64>,
    /// Shielded runs: seconds this iteration spent refitting the predictor (see `time_filter`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_predictor: Option<f64>,
}

/// The online predictor of a shielded run: the model the filter plans with, refit on buffer D.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ShieldProgress {
    pub predictor: Option<Predictor>,
    pub fits: usize,
    /// Iteration count when it was last fit, and its held-out velocity RMSE.
    pub fitted_at: usize,
    pub val_velocity_rmse: Option<f64>,
}

/// Resumable state that is not a tensor (stored as JSON in the checkpoint's metadata).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainerProgress {
    pub iteration: usize,
    pub env_steps: u64,
    pub seed: u64,
    pub rng_seed: [u8; 32],
    pub rng_word_pos: u128,
    /// MAPPO-Lagrangian's λ and its optimiser.
    pub lagrange: Option<LagrangeMultiplier>,
    pub actor_adam: Vec<Adam>,
    pub critic: ValueHeadState,
    pub cost_critic: Option<ValueHeadState>,
    pub obs_norm_count: Vec<f64>,
    pub state_norm_count: f64,
    /// Shielded runs: the online predictor (weights travel in the checkpoint, exactly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shield: Option<ShieldProgress>,
}

/// The trainer for one task shape.
pub struct Trainer<const O: usize, const A: usize, const S: usize> {
    pub cfg: MappoConfig,
    pub env_config: EnvConfig,
    dev: Dev,
    /// The device of each network (the actors in agent order, the critic, the cost critic):
    /// the tensors of an update step live on its network's device alone.
    net_devices: Vec<Dev>,
    venv: VecEnv,
    n_agents: usize,
    /// Each agent's action size: `A`, or fewer where agents differ (the widest sets `A`; the
    /// others' actors carry unused outputs).
    action_dims: Vec<usize>,
    pub actors: Vec<ActorNet<O, A>>,
    pub critic: ValueHead<S>,
    pub cost_critic: Option<ValueHead<S>>,
    pub lagrange: Option<LagrangeMultiplier>,
    pub obs_norm: Vec<RunningMeanStd>,
    pub state_norm: RunningMeanStd,
    pub progress: TrainerProgress,
    rng: ChaCha8Rng,
    pub transitions: TransitionBuffer,
    /// The safety filter the rollouts execute through (`cfg.shield`).
    filter: Option<Box<dyn ActionFilter>>,
    /// The threads the update's per-network chains run on.
    workers: ChainWorkers,
}

/// Advantages and critic regression targets of one rollout.
struct Targets {
    advantages: Vec<f32>,
    reward_targets: Vec<f32>,
    cost_targets: Vec<f32>,
    explained_variance: Option<f64>,
}

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// A fresh run: networks initialised from `seed`.
    pub fn new(cfg: MappoConfig, env_config: EnvConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let venv = VecEnv::new(&env_config, cfg.n_envs)?;
        let env = &venv.envs()[0];
        let n_agents = env.n_agents();
        let action_dims = env.action_dims();
        if env.obs_dims().iter().any(|&d| d != O) || action_dims.iter().max() != Some(&A) {
            return Err(Error::Config(format!(
                "the trainer for obs {O} / action {A} does not fit {} (obs {:?}, actions {:?}); \
                 training supports the SafePO observation",
                env_config.task.name(),
                env.obs_dims(),
                env.action_dims()
            )));
        }
        let action_dim = env.action_dims().iter().sum();
        let dev = caching_device();
        // One device per network: the update steps networks on different threads, and a
        // device's buffer cache is not safe to share between them (dfdx 0.13 checks, then pops).
        let net_devices: Vec<Dev> = (0..n_agents + 2).map(|_| caching_device()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actors: Vec<ActorNet<O, A>> = net_devices[..n_agents]
            .iter()
            .map(|d| build_actor(d, cfg.actor_gain, cfg.std, &mut rng))
            .collect();
        let critic_dev = &net_devices[n_agents];
        let critic = ValueHead::new("critic", critic_dev, &mut rng, cfg.critic_lr, cfg.adam_eps);
        let lag = cfg.lagrangian.clone();
        let cost_critic = lag.as_ref().map(|l| {
            ValueHead::new(
                "cost_critic",
                &net_devices[n_agents + 1],
                &mut rng,
                l.cost_critic_lr,
                cfg.adam_eps,
            )
        });
        let actor_params = param_count(&actors[0]);
        let progress = TrainerProgress {
            iteration: 0,
            env_steps: 0,
            seed,
            rng_seed: rng.get_seed(),
            rng_word_pos: rng.get_word_pos(),
            lagrange: None,
            actor_adam: (0..n_agents)
                .map(|_| Adam::new(actor_params, cfg.actor_lr, cfg.adam_eps))
                .collect(),
            critic: critic.state.clone(),
            cost_critic: cost_critic.as_ref().map(|c| c.state.clone()),
            obs_norm_count: vec![RunningMeanStd::new(O).count; n_agents],
            state_norm_count: RunningMeanStd::new(S).count,
            shield: cfg.shield.as_ref().map(|_| ShieldProgress::default()),
        };
        let transitions = TransitionBuffer::new(
            env_config.task,
            env.state_dim(),
            action_dim,
            cfg.transitions_cap,
        );
        Ok(Self {
            obs_norm: (0..n_agents).map(|_| RunningMeanStd::new(O)).collect(),
            state_norm: RunningMeanStd::new(S),
            lagrange: lag.as_ref().map(LagrangeMultiplier::new),
            cfg,
            env_config,
            dev,
            net_devices,
            venv,
            n_agents,
            action_dims,
            actors,
            critic,
            cost_critic,
            progress,
            rng,
            transitions,
            filter: None,
            workers: ChainWorkers::new()?,
        })
    }

    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// Copies the parts' own state (generator position, critics' optimisers and normalisers,
    /// λ) into `progress`, before a checkpoint.
    pub fn sync_progress(&mut self) {
        self.progress.rng_seed = self.rng.get_seed();
        self.progress.rng_word_pos = self.rng.get_word_pos();
        self.progress.critic = self.critic.state.clone();
        self.progress.cost_critic = self.cost_critic.as_ref().map(|c| c.state.clone());
        self.progress.lagrange = self.lagrange.clone();
    }

    /// Restores the parts from `progress`, after loading a checkpoint (the critics' Adam
    /// moments come from its tensors, already in `progress`).
    pub fn restore_progress(&mut self) {
        self.rng = ChaCha8Rng::from_seed(self.progress.rng_seed);
        self.rng.set_word_pos(self.progress.rng_word_pos);
        self.critic.state = self.progress.critic.clone();
        if let (Some(c), Some(s)) = (self.cost_critic.as_mut(), &self.progress.cost_critic) {
            c.state = s.clone();
        }
        if self.lagrange.is_some() {
            self.lagrange = self.progress.lagrange.clone();
        }
    }

    /// Runs one iteration (rollout + update) and returns its metrics.
    pub fn iterate(&mut self) -> Result<IterationMetrics> {
        let start = Instant::now();
        let time_predictor = self.maybe_refit()?;
        let collected = self.collect()?;
        self.update_input_normalizers(&collected);
        let (rollout, tally) = (collected.buffer, collected.filter);
        let learn_start = Instant::now();
        let mut metrics = self.update(&rollout)?;
        let n_steps = self.cfg.steps_per_iteration() as u64;
        self.progress.iteration += 1;
        self.progress.env_steps += n_steps;
        metrics.iteration = self.progress.iteration;
        metrics.env_steps = self.progress.env_steps;
        metrics.episodes = rollout.episodes.len();
        let mean = |f: &dyn Fn(&EpisodeStats) -> f64| -> Option<f64> {
            (!rollout.episodes.is_empty()).then(|| {
                rollout.episodes.iter().map(f).sum::<f64>() / rollout.episodes.len() as f64
            })
        };
        metrics.episode_return = mean(&|e| e.ret);
        metrics.episode_cost = mean(&|e| e.cost);
        metrics.episode_length = mean(&|e| e.length as f64);
        metrics.time_physics = rollout.time_physics;
        metrics.time_inference = rollout.time_inference;
        metrics.time_learning = learn_start.elapsed().as_secs_f64();
        metrics.steps_per_second = n_steps as f64 / start.elapsed().as_secs_f64();
        if let Some(sh) = self.progress.shield.as_ref() {
            let n = tally.steps.max(1) as f64;
            metrics.intervention_rate = Some(tally.interventions as f64 / n);
            metrics.intervention_mean = Some(tally.correction_sum / n);
            metrics.filter_unsafe_rate = Some(tally.predicted_unsafe as f64 / n);
            metrics.predictor_velocity_rmse = sh.val_velocity_rmse;
            metrics.time_filter = Some(tally.seconds);
            metrics.time_predictor = Some(time_predictor);
        }
        // The device cache keeps every dropped buffer for reuse, including those built from our
        // input vectors, which no op ever asks for again: without emptying it once per iteration
        // a 1e7-step run grew by ~2 GB per 1e6 steps (and was OOM-killed).
        for d in std::iter::once(&self.dev).chain(&self.net_devices) {
            d.empty_cache();
        }
        Ok(metrics)
    }

    /// GAE advantages (standardised; penalised by λ for MAPPO-Lagrangian after λ's step) and
    /// the critics' targets.
    fn advantages(&mut self, r: &RolloutBuffer) -> Targets {
        let (n, gamma, lam) = (self.cfg.n_envs, self.cfg.gamma, self.cfg.gae_lambda);
        let rv = &r.reward_values;
        let (mut adv, returns) = gae(
            &r.rewards,
            &rv.values,
            &rv.next_values,
            &r.episode_end,
            n,
            gamma,
            lam,
        );
        standardize(&mut adv);
        let explained_variance = explained_variance(&returns, &rv.values);
        let vn = self.cfg.value_norm;
        let mut cost_targets = Vec::new();
        if let (Some(cv), Some(cc), Some(lagrange)) = (
            &r.cost_values,
            self.cost_critic.as_mut(),
            self.lagrange.as_mut(),
        ) {
            let (mut cadv, cret) = gae(
                &r.costs,
                &cv.values,
                &cv.next_values,
                &r.episode_end,
                n,
                gamma,
                lam,
            );
            // SafePO centres the cost advantage without scaling it.
            let mean = cadv.iter().sum::<f64>() / cadv.len() as f64;
            cadv.iter_mut().for_each(|c| *c -= mean);
            lagrange.update(episode_cost_estimate(
                r,
                &self.env_config,
                self.cfg.rollout_steps,
            ));
            lagrange.penalize(&mut adv, &cadv);
            cost_targets = cc.targets(&cret, vn);
        }
        Targets {
            advantages: adv.iter().map(|&x| x as f32).collect(),
            reward_targets: self.critic.targets(&returns, vn),
            cost_targets,
            explained_variance,
        }
    }

    /// The update's means, the action std, λ and the explained variance, as metrics.
    fn summarize(&self, s: &UpdateSums, targets: &Targets) -> Result<IterationMetrics> {
        let (na, nc) = (s.actor_steps.max(1) as f64, s.critic_steps.max(1) as f64);
        let stds: Vec<f64> = self
            .actors
            .iter()
            .flat_map(|a| log_std_values(self.cfg.std, &a.1.as_vec()))
            .map(f64::exp)
            .collect();
        let m = IterationMetrics {
            policy_loss: s.policy_loss / na,
            entropy: s.entropy / na,
            approx_kl: s.approx_kl / na,
            clip_fraction: s.clip_fraction / na,
            actor_grad_norm: s.actor_grad_norm / na,
            value_loss: s.value_loss / nc,
            critic_grad_norm: s.critic_grad_norm / nc,
            cost_value_loss: self.cost_critic.as_ref().map(|_| s.cost_value_loss / nc),
            lagrange_multiplier: self.lagrange.as_ref().map(|l| l.value),
            explained_variance: targets.explained_variance,
            action_std: stds.iter().sum::<f64>() / stds.len() as f64,
            ..IterationMetrics::default()
        };
        if !(m.policy_loss.is_finite() && m.value_loss.is_finite()) {
            return Err(Error::Diverged(format!(
                "loss is not finite (policy {}, value {})",
                m.policy_loss, m.value_loss
            )));
        }
        Ok(m)
    }
}

/// SafePO's Jc, the mean cost of the finished episodes. When iterations are shorter than an
/// episode the finished ones are only early terminations, so the per-step cost rate × the
/// episode limit estimates it instead.
fn episode_cost_estimate(r: &RolloutBuffer, env: &EnvConfig, rollout_steps: usize) -> f64 {
    let limit = env
        .max_episode_steps
        .unwrap_or(env.task.spec().max_episode_steps);
    if r.episodes.is_empty() || rollout_steps < limit {
        r.costs.iter().sum::<f64>() / r.costs.len() as f64 * limit as f64
    } else {
        r.episodes.iter().map(|e| e.cost).sum::<f64>() / r.episodes.len() as f64
    }
}

/// 1 − Var(y − ŷ) / Var(y); `None` when y does not vary.
pub fn explained_variance(y: &[f64], predicted: &[f64]) -> Option<f64> {
    let var = |v: &mut dyn Iterator<Item = f64>| {
        let xs: Vec<f64> = v.collect();
        let n = xs.len().max(1) as f64;
        let mean = xs.iter().sum::<f64>() / n;
        xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n
    };
    let vy = var(&mut y.iter().copied());
    (vy > 0.0).then(|| 1.0 - var(&mut y.iter().zip(predicted).map(|(a, b)| a - b)) / vy)
}
