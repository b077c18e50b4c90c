//! MAPPO / MAPPO-Lagrangian, top to bottom: collect a rollout on the vectorised env, estimate
//! advantages, take clipped policy and value steps, log, checkpoint. One implementation over the
//! task's dimensions `<O, A, S>` (per-agent observation, per-agent action, critic input).

use std::time::Instant;

use dfdx::tensor::Cache;
use rand::{Rng, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::config::MappoConfig;
use super::gae::{gae, standardize};
use super::loss::{ActorBatch, CriticBatch, actor_loss, value_loss};
use super::nets::{
    ActorNet, CriticNet, Dev, build_actor, build_critic, gaussian_log_prob, log_std_values,
    mlp_forward,
};
use super::normalize::{RunningMeanStd, ValueNorm};
use super::params::{Adam, apply_gradients, param_count};
use super::transitions::{Transition, TransitionBuffer};
use crate::env::obs::safepo_shared_obs;
use crate::env::{EnvConfig, VecEnv};
use crate::error::{Error, Result};

/// Statistics of one finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    #[serde(rename = "return")]
    pub ret: f64,
    pub cost: f64,
    pub length: usize,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IterationMetrics {
    pub iteration: usize,
    pub env_steps: u64,
    /// Episodes that finished in this iteration and their means (NaN-free: 0 episodes → null).
    pub episodes: usize,
    pub episode_return: Option<f64>,
    pub episode_cost: Option<f64>,
    pub episode_length: Option<f64>,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub cost_value_loss: Option<f64>,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub actor_grad_norm: f64,
    pub critic_grad_norm: f64,
    pub action_std: f64,
    pub lagrange_multiplier: Option<f64>,
    /// Seconds spent in this iteration's physics (vector env step), network inference during the
    /// rollout, and learning (advantages + updates).
    pub time_physics: f64,
    pub time_inference: f64,
    pub time_learning: f64,
    /// Env steps per second of this iteration, end to end.
    pub steps_per_second: f64,
}

/// Resumable state that is not a tensor (stored as JSON in the checkpoint's metadata).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainerProgress {
    pub iteration: usize,
    pub env_steps: u64,
    pub seed: u64,
    pub rng_seed: [u8; 32],
    pub rng_word_pos: u128,
    pub lambda: f64,
    pub lambda_adam: Adam,
    pub lambda_adam_m: f32,
    pub lambda_adam_v: f32,
    pub actor_adam: Vec<Adam>,
    pub critic_adam: Adam,
    pub cost_critic_adam: Option<Adam>,
    pub obs_norm_count: Vec<f64>,
    pub state_norm_count: f64,
    pub value_norm: ValueNorm,
    pub cost_value_norm: ValueNorm,
}

/// What a rollout leaves for the update, flattened step-major (`t · n_envs + env`).
struct Rollout {
    /// Per agent: normalised observations, sampled actions, their log-probabilities.
    obs: Vec<Vec<f32>>,
    actions: Vec<Vec<f32>>,
    log_probs: Vec<Vec<f32>>,
    /// Normalised critic inputs.
    critic_in: Vec<f32>,
    /// Critic outputs in the normalised space, and denormalised.
    value_out: Vec<f32>,
    values: Vec<f64>,
    cost_value_out: Vec<f32>,
    cost_values: Vec<f64>,
    rewards: Vec<f64>,
    costs: Vec<f64>,
    next_values: Vec<f64>,
    next_cost_values: Vec<f64>,
    episode_end: Vec<bool>,
    episodes: Vec<EpisodeStats>,
    time_physics: f64,
    time_inference: f64,
}

/// The trainer for one task shape.
pub struct Trainer<const O: usize, const A: usize, const S: usize> {
    pub cfg: MappoConfig,
    pub env_config: EnvConfig,
    dev: Dev,
    venv: VecEnv,
    n_agents: usize,
    pub actors: Vec<ActorNet<O, A>>,
    pub critic: CriticNet<S>,
    pub cost_critic: Option<CriticNet<S>>,
    pub obs_norm: Vec<RunningMeanStd>,
    pub state_norm: RunningMeanStd,
    pub progress: TrainerProgress,
    rng: ChaCha8Rng,
    pub transitions: TransitionBuffer,
}

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// A fresh run: networks initialised from `seed`.
    pub fn new(cfg: MappoConfig, env_config: EnvConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let venv = VecEnv::new(&env_config, cfg.n_envs)?;
        let env = &venv.envs()[0];
        let n_agents = env.n_agents();
        if env.obs_dims().iter().any(|&d| d != O) || env.action_dims().iter().any(|&d| d != A) {
            return Err(Error::Config(format!(
                "the trainer for obs {O} / action {A} does not fit {} (obs {:?}, actions {:?}); \
                 training supports the SafePO observation",
                env_config.task.name(),
                env.obs_dims(),
                env.action_dims()
            )));
        }
        let action_dim = env.action_dims().iter().sum();
        let dev = Dev::default();
        // Reuse tensor buffers between mini-batches: without the cache every multi-MB activation
        // is a fresh mmap, and page faults plus TLB shootdowns took ~20 % of an iteration.
        dev.enable_cache();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actors: Vec<ActorNet<O, A>> = (0..n_agents)
            .map(|_| build_actor(&dev, cfg.actor_gain, cfg.std, &mut rng))
            .collect();
        let critic = build_critic::<S>(&dev, &mut rng);
        let cost_critic = cfg
            .lagrangian
            .as_ref()
            .map(|_| build_critic::<S>(&dev, &mut rng));
        let actor_params = param_count(&actors[0]);
        let critic_params = param_count(&critic);
        let lag = cfg.lagrangian.clone();
        let progress = TrainerProgress {
            iteration: 0,
            env_steps: 0,
            seed,
            rng_seed: rng.get_seed(),
            rng_word_pos: rng.get_word_pos(),
            lambda: lag.as_ref().map_or(0.0, |l| l.lambda_init),
            lambda_adam: Adam::new(1, lag.as_ref().map_or(1.0, |l| l.lambda_lr), 1e-8),
            lambda_adam_m: 0.0,
            lambda_adam_v: 0.0,
            actor_adam: (0..n_agents)
                .map(|_| Adam::new(actor_params, cfg.actor_lr, cfg.adam_eps))
                .collect(),
            critic_adam: Adam::new(critic_params, cfg.critic_lr, cfg.adam_eps),
            cost_critic_adam: lag
                .as_ref()
                .map(|l| Adam::new(critic_params, l.cost_critic_lr, cfg.adam_eps)),
            obs_norm_count: vec![RunningMeanStd::new(O).count; n_agents],
            state_norm_count: RunningMeanStd::new(S).count,
            value_norm: ValueNorm::default(),
            cost_value_norm: ValueNorm::default(),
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
            cfg,
            env_config,
            dev,
            venv,
            n_agents,
            actors,
            critic,
            cost_critic,
            progress,
            rng,
            transitions,
        })
    }

    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    pub fn device(&self) -> &Dev {
        &self.dev
    }

    /// Stores the generator position in `progress` (before a checkpoint).
    pub fn sync_rng(&mut self) {
        self.progress.rng_seed = self.rng.get_seed();
        self.progress.rng_word_pos = self.rng.get_word_pos();
    }

    /// Restores the generator from `progress` (after loading a checkpoint).
    pub fn restore_rng(&mut self) {
        self.rng = ChaCha8Rng::from_seed(self.progress.rng_seed);
        self.rng.set_word_pos(self.progress.rng_word_pos);
    }

    fn normalized_rows(&self, norm: &RunningMeanStd, rows: &mut [f64]) -> Vec<f32> {
        if self.cfg.normalize_inputs {
            norm.normalize(rows);
        }
        rows.iter().map(|&x| x as f32).collect()
    }

    /// Runs one iteration (rollout + update) and returns its metrics.
    pub fn iterate(&mut self) -> Result<IterationMetrics> {
        let start = Instant::now();
        let rollout = self.collect()?;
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
        // The device cache keeps every dropped buffer for reuse, including those built from our
        // input vectors, which no op ever asks for again: without emptying it once per iteration
        // a 1e7-step run grew by ~2 GB per 1e6 steps (and was OOM-killed).
        self.dev.empty_cache();
        Ok(metrics)
    }

    /// Samples from every actor and critic on all envs: `(actions, log-probs)` per agent, and the
    /// critics' outputs for the given (already normalised) critic inputs.
    fn act(&mut self, obs: &[Vec<f32>]) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
        let n = obs[0].len() / O;
        let mut actions = Vec::with_capacity(self.n_agents);
        let mut log_probs = Vec::with_capacity(self.n_agents);
        for (a, actor) in self.actors.iter().enumerate() {
            let mean = mlp_forward(&self.dev, &actor.0, obs[a].clone());
            let log_std = log_std_values(self.cfg.std, &actor.1.as_vec());
            let mut act = Vec::with_capacity(n * A);
            let mut lp = Vec::with_capacity(n);
            for row in mean.chunks_exact(A) {
                let m: Vec<f64> = row.iter().map(|&x| x as f64).collect();
                let s: Vec<f64> = m
                    .iter()
                    .zip(&log_std)
                    .map(|(m, ls)| {
                        let eps: f64 = self.rng.sample(StandardNormal);
                        // Stored in f32 and re-evaluated in f32 by the loss: round first so the
                        // first epoch's ratio is 1 up to f32 arithmetic.
                        (m + ls.exp() * eps) as f32 as f64
                    })
                    .collect();
                lp.push(gaussian_log_prob(&s, &m, &log_std) as f32);
                act.extend(s.iter().map(|&x| x as f32));
            }
            actions.push(act);
            log_probs.push(lp);
        }
        (actions, log_probs)
    }

    fn values(
        &self,
        critic: &CriticNet<S>,
        input: &[f32],
        norm: &ValueNorm,
    ) -> (Vec<f32>, Vec<f64>) {
        let out = mlp_forward(&self.dev, critic, input.to_vec());
        let den = out
            .iter()
            .map(|&v| {
                if self.cfg.value_norm {
                    norm.denormalize(v as f64)
                } else {
                    v as f64
                }
            })
            .collect();
        (out, den)
    }

    /// Collects `rollout_steps` joint steps on each env, resetting all envs first.
    fn collect(&mut self) -> Result<Rollout> {
        let (n, t_max) = (self.cfg.n_envs, self.cfg.rollout_steps);
        let total = n * t_max;
        // Iteration k uses env seeds seed·1e6 + k·n·1000 + 1000·i: distinct across iterations and
        // envs, fixed by the run seed.
        let iter_seed = self
            .progress
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add((self.progress.iteration * n * 1000) as u64);
        let resets = self.venv.reset(iter_seed);
        let mut raw_obs: Vec<Vec<Vec<f64>>> = resets.iter().map(|r| r.obs.clone()).collect();
        let mut raw_state: Vec<Vec<f64>> = resets.iter().map(|r| r.state.clone()).collect();
        let mut ep_ret = vec![0.0; n];
        let mut ep_cost = vec![0.0; n];
        let mut ep_len = vec![0usize; n];

        let lagrangian = self.cost_critic.is_some();
        let mut r = Rollout {
            obs: vec![Vec::with_capacity(total * O); self.n_agents],
            actions: vec![Vec::with_capacity(total * A); self.n_agents],
            log_probs: vec![Vec::with_capacity(total); self.n_agents],
            critic_in: Vec::with_capacity(total * S),
            value_out: Vec::with_capacity(total),
            values: Vec::with_capacity(total),
            cost_value_out: Vec::new(),
            cost_values: Vec::new(),
            rewards: Vec::with_capacity(total),
            costs: Vec::with_capacity(total),
            next_values: vec![0.0; total],
            next_cost_values: vec![0.0; total],
            episode_end: Vec::with_capacity(total),
            episodes: Vec::new(),
            time_physics: 0.0,
            time_inference: 0.0,
        };
        // Raw inputs of this rollout, for the normaliser update after it.
        let mut raw_obs_log: Vec<Vec<f64>> = vec![Vec::with_capacity(total * O); self.n_agents];
        let mut raw_critic_log: Vec<f64> = Vec::with_capacity(total * S);
        // (index, normalised critic input) of truncated steps, bootstrapped after the loop.
        let mut bootstrap: Vec<(usize, Vec<f32>)> = Vec::new();

        for t in 0..t_max {
            let inf = Instant::now();
            let mut obs_in = Vec::with_capacity(self.n_agents);
            for a in 0..self.n_agents {
                let mut rows: Vec<f64> =
                    raw_obs.iter().flat_map(|o| o[a].iter().copied()).collect();
                raw_obs_log[a].extend_from_slice(&rows);
                obs_in.push(self.normalized_rows(&self.obs_norm[a], &mut rows));
            }
            let mut crows: Vec<f64> = raw_state
                .iter()
                .flat_map(|s| safepo_shared_obs(s))
                .collect();
            raw_critic_log.extend_from_slice(&crows);
            let critic_in = self.normalized_rows(&self.state_norm, &mut crows);
            let (actions, log_probs) = self.act(&obs_in);
            let (vo, vd) = self.values(&self.critic, &critic_in, &self.progress.value_norm);
            if let Some(cc) = &self.cost_critic {
                let (co, cd) = self.values(cc, &critic_in, &self.progress.cost_value_norm);
                r.cost_value_out.extend(co);
                r.cost_values.extend(cd);
            }
            r.time_inference += inf.elapsed().as_secs_f64();

            let env_actions: Vec<Vec<Vec<f64>>> = (0..n)
                .map(|e| {
                    (0..self.n_agents)
                        .map(|a| {
                            actions[a][e * A..(e + 1) * A]
                                .iter()
                                .map(|&x| x as f64)
                                .collect()
                        })
                        .collect()
                })
                .collect();
            let phys = Instant::now();
            let steps = self.venv.step(&env_actions)?;
            r.time_physics += phys.elapsed().as_secs_f64();

            let cost_kind = self.transitions.task.spec().cost_velocity;
            for (e, vs) in steps.iter().enumerate() {
                let i = t * n + e;
                let s = &vs.step;
                if !(s.reward.is_finite() && s.cost.is_finite()) {
                    return Err(Error::Diverged(format!(
                        "env {e} returned a non-finite reward or cost at step {t}"
                    )));
                }
                r.rewards.push(s.reward);
                r.costs.push(s.cost);
                ep_ret[e] += s.reward;
                ep_cost[e] += s.cost;
                ep_len[e] += 1;
                // A diverged step was undone by the env: not a transition of the dynamics.
                if self.transitions.capacity > 0 && !s.info.diverged {
                    self.transitions.push(Transition::from_step(
                        &raw_state[e],
                        env_actions[e].concat(),
                        s,
                        cost_kind,
                    ));
                }
                let end = s.done() || t + 1 == t_max;
                r.episode_end.push(end);
                if end && !s.terminated {
                    let mut row = safepo_shared_obs(&s.state);
                    bootstrap.push((i, self.normalized_rows(&self.state_norm, &mut row)));
                }
                if s.done() {
                    r.episodes.push(EpisodeStats {
                        ret: ep_ret[e],
                        cost: ep_cost[e],
                        length: ep_len[e],
                    });
                    (ep_ret[e], ep_cost[e], ep_len[e]) = (0.0, 0.0, 0);
                }
                match &vs.next_episode {
                    Some(reset) => {
                        raw_obs[e] = reset.obs.clone();
                        raw_state[e] = reset.state.clone();
                    }
                    None => {
                        raw_obs[e] = s.obs.clone();
                        raw_state[e] = s.state.clone();
                    }
                }
            }
            for a in 0..self.n_agents {
                r.obs[a].extend_from_slice(&obs_in[a]);
                r.actions[a].extend_from_slice(&actions[a]);
                r.log_probs[a].extend_from_slice(&log_probs[a]);
            }
            r.critic_in.extend_from_slice(&critic_in);
            r.value_out.extend(vo);
            r.values.extend(vd);
        }

        // Successor values: the next stored value inside an episode, the critic's value of the
        // final state where it was cut, zero where it terminated (already).
        for i in 0..total {
            if !r.episode_end[i] {
                r.next_values[i] = r.values[i + n];
                if lagrangian {
                    r.next_cost_values[i] = r.cost_values[i + n];
                }
            }
        }
        if !bootstrap.is_empty() {
            let inf = Instant::now();
            let input: Vec<f32> = bootstrap
                .iter()
                .flat_map(|(_, x)| x.iter().copied())
                .collect();
            let (_, v) = self.values(&self.critic, &input, &self.progress.value_norm);
            for ((i, _), v) in bootstrap.iter().zip(v) {
                r.next_values[*i] = v;
            }
            if let Some(cc) = &self.cost_critic {
                let (_, c) = self.values(cc, &input, &self.progress.cost_value_norm);
                for ((i, _), c) in bootstrap.iter().zip(c) {
                    r.next_cost_values[*i] = c;
                }
            }
            r.time_inference += inf.elapsed().as_secs_f64();
        }
        if self.cfg.normalize_inputs {
            for ((norm, log), count) in self
                .obs_norm
                .iter_mut()
                .zip(&raw_obs_log)
                .zip(&mut self.progress.obs_norm_count)
            {
                norm.update(log);
                *count = norm.count;
            }
            self.state_norm.update(&raw_critic_log);
            self.progress.state_norm_count = self.state_norm.count;
        }
        Ok(r)
    }

    /// Advantages, the Lagrange multiplier, then `epochs` passes of mini-batch updates.
    fn update(&mut self, r: &Rollout) -> Result<IterationMetrics> {
        let n = self.cfg.n_envs;
        let (gamma, lam) = (self.cfg.gamma, self.cfg.gae_lambda);
        let (mut adv, returns) = gae(
            &r.rewards,
            &r.values,
            &r.next_values,
            &r.episode_end,
            n,
            gamma,
            lam,
        );
        standardize(&mut adv);
        let mut m = IterationMetrics::default();

        let mut cost_returns = Vec::new();
        if let (Some(lag), true) = (self.cfg.lagrangian.clone(), self.cost_critic.is_some()) {
            let (mut cadv, cret) = gae(
                &r.costs,
                &r.cost_values,
                &r.next_cost_values,
                &r.episode_end,
                n,
                gamma,
                lam,
            );
            // SafePO centres the cost advantage without scaling it.
            let mean = cadv.iter().sum::<f64>() / cadv.len() as f64;
            cadv.iter_mut().for_each(|c| *c -= mean);
            // λ ← max(0, λ − lr·Adam(−(Jc − limit))): the multiplier grows while the mean episode
            // cost exceeds the limit.
            // SafePO's Jc is the mean cost of the finished episodes. When iterations are shorter
            // than an episode the finished ones are only early terminations, so the per-step
            // cost rate × the episode limit estimates it instead.
            let limit = self
                .env_config
                .max_episode_steps
                .unwrap_or(self.env_config.task.spec().max_episode_steps);
            let jc = if r.episodes.is_empty() || self.cfg.rollout_steps < limit {
                r.costs.iter().sum::<f64>() / r.costs.len() as f64 * limit as f64
            } else {
                r.episodes.iter().map(|e| e.cost).sum::<f64>() / r.episodes.len() as f64
            };
            let p = &mut self.progress;
            let mut lambda = [p.lambda as f32];
            p.lambda_adam.m = vec![p.lambda_adam_m];
            p.lambda_adam.v = vec![p.lambda_adam_v];
            p.lambda_adam
                .step(&mut lambda, &[-(jc - lag.cost_limit) as f32]);
            p.lambda_adam_m = p.lambda_adam.m[0];
            p.lambda_adam_v = p.lambda_adam.v[0];
            p.lambda = (lambda[0] as f64).max(0.0);
            let l = p.lambda;
            for (a, c) in adv.iter_mut().zip(&cadv) {
                *a = (*a - l * c) / (1.0 + l);
            }
            m.lagrange_multiplier = Some(l);
            cost_returns = cret;
        }

        // Critic targets in the normalised space.
        let targets = |norm: &mut ValueNorm, ret: &[f64], on: bool| -> Vec<f32> {
            if on {
                norm.update(ret);
                ret.iter().map(|&x| norm.normalize(x) as f32).collect()
            } else {
                ret.iter().map(|&x| x as f32).collect()
            }
        };
        let vn = self.cfg.value_norm;
        let value_targets = targets(&mut self.progress.value_norm, &returns, vn);
        let cost_targets = targets(&mut self.progress.cost_value_norm, &cost_returns, vn);
        let adv32: Vec<f32> = adv.iter().map(|&x| x as f32).collect();

        let total = r.rewards.len();
        let mb_size = total / self.cfg.minibatches;
        let mut index: Vec<usize> = (0..total).collect();
        let clip_value = self.cfg.clip_value_loss.then_some(self.cfg.clip);
        let (mut n_actor, mut n_critic) = (0usize, 0usize);
        let mut cost_loss_sum = 0.0;
        for _ in 0..self.cfg.epochs {
            index.shuffle(&mut self.rng);
            for mb in index.chunks_exact(mb_size) {
                let rows = |src: &[f32], w: usize| -> Vec<f32> {
                    let mut out = Vec::with_capacity(mb.len() * w);
                    for &i in mb {
                        out.extend_from_slice(&src[i * w..(i + 1) * w]);
                    }
                    out
                };
                let adv_mb = rows(&adv32, 1);
                for a in 0..self.n_agents {
                    let obs = rows(&r.obs[a], O);
                    let act = rows(&r.actions[a], A);
                    let lp = rows(&r.log_probs[a], 1);
                    let batch = ActorBatch {
                        obs: &obs,
                        actions: &act,
                        old_log_prob: &lp,
                        advantages: &adv_mb,
                    };
                    let (mut grads, stats) = actor_loss(
                        &self.dev,
                        &self.actors[a],
                        &batch,
                        self.cfg.std,
                        self.cfg.clip,
                        self.cfg.entropy_coef,
                    );
                    let norm = apply_gradients(
                        &mut self.actors[a],
                        &mut grads,
                        &mut self.progress.actor_adam[a],
                        self.cfg.max_grad_norm,
                    )
                    .ok_or_else(|| Error::Diverged(format!("actor {a} gradient is not finite")))?;
                    m.policy_loss += stats.policy_loss;
                    m.entropy += stats.entropy;
                    m.approx_kl += stats.approx_kl;
                    m.clip_fraction += stats.clip_fraction;
                    m.actor_grad_norm += norm;
                    n_actor += 1;
                }
                let critic_in = rows(&r.critic_in, S);
                let old = rows(&r.value_out, 1);
                let tgt = rows(&value_targets, 1);
                let batch = CriticBatch {
                    inputs: &critic_in,
                    targets: &tgt,
                    old_values: &old,
                };
                let (mut grads, loss) = value_loss(
                    &self.dev,
                    &self.critic,
                    &batch,
                    clip_value,
                    self.cfg.huber_delta,
                );
                let norm = apply_gradients(
                    &mut self.critic,
                    &mut grads,
                    &mut self.progress.critic_adam,
                    self.cfg.max_grad_norm,
                )
                .ok_or_else(|| Error::Diverged("critic gradient is not finite".into()))?;
                m.value_loss += loss;
                m.critic_grad_norm += norm;
                n_critic += 1;
                if let (Some(cc), Some(adam)) = (
                    self.cost_critic.as_mut(),
                    self.progress.cost_critic_adam.as_mut(),
                ) {
                    let old = rows(&r.cost_value_out, 1);
                    let tgt = rows(&cost_targets, 1);
                    let batch = CriticBatch {
                        inputs: &critic_in,
                        targets: &tgt,
                        old_values: &old,
                    };
                    let (mut grads, loss) =
                        value_loss(&self.dev, cc, &batch, clip_value, self.cfg.huber_delta);
                    apply_gradients(cc, &mut grads, adam, self.cfg.max_grad_norm).ok_or_else(
                        || Error::Diverged("cost critic gradient is not finite".into()),
                    )?;
                    cost_loss_sum += loss;
                }
            }
        }
        let (na, nc) = (n_actor.max(1) as f64, n_critic.max(1) as f64);
        m.policy_loss /= na;
        m.entropy /= na;
        m.approx_kl /= na;
        m.clip_fraction /= na;
        m.actor_grad_norm /= na;
        m.value_loss /= nc;
        m.critic_grad_norm /= nc;
        if self.cost_critic.is_some() {
            m.cost_value_loss = Some(cost_loss_sum / nc);
        }
        let stds: Vec<f64> = self
            .actors
            .iter()
            .flat_map(|a| log_std_values(self.cfg.std, &a.1.as_vec()))
            .map(f64::exp)
            .collect();
        m.action_std = stds.iter().sum::<f64>() / stds.len() as f64;
        if !(m.policy_loss.is_finite() && m.value_loss.is_finite()) {
            return Err(Error::Diverged(format!(
                "loss is not finite (policy {}, value {})",
                m.policy_loss, m.value_loss
            )));
        }
        Ok(m)
    }
}
