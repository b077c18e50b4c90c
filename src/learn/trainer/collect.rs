//! The rollout: every env runs its `rollout_steps` on a worker of its own, then the envs' logs
//! are interleaved into the step-major [`RolloutBuffer`].
//!
//! An env's step is inference (its agents' actors and the critics on one row each), the filter's
//! decision (with `--shield`) and the physics; nothing in it reads another env. So the envs run
//! their whole rollouts side by side, with no barrier per step: a step-major loop that ran the
//! networks batched over the envs and then stepped the envs in parallel kept one core idle
//! through the inference and woke the other at every step (HalfCheetah: the vector env stepped
//! at 53 k env steps/s inside training, 88 k in `bench`).
//!
//! The numbers do not depend on how many workers there are or which env ran where: each env
//! samples its actions from its own generator (seeded by the run, the iteration and the env),
//! one row's forward pass is the same bits whatever the batch ([`PlainMlp`]), and the logs are
//! merged, and their sums taken, in the order a serial loop over steps, then envs, would have
//! made them.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

use super::super::config::{CreditedAction, MappoConfig};
use super::super::filter::EnvFilter;
use super::super::nets::{Dev, Mlp, gaussian_log_prob, log_std_values, mlp_forward};
use super::super::normalize::{RunningMeanStd, ValueNorm};
use super::super::plain_mlp::PlainMlp;
use super::super::rollout_buffer::{RolloutBuffer, ValueTrace};
use super::super::transitions::Transition;
use super::{EpisodeStats, Trainer};
use crate::env::obs::safepo_shared_obs;
use crate::env::spec::CostVelocity;
use crate::env::{MultiAgentEnv, Reset};
use crate::error::{Error, Result};

/// A correction smaller than this is no intervention (the filter's pass-through rounding).
const INTERVENED: f64 = 1e-9;

/// The generator stream of the actions' noise (stream 0 of the same seed is left to others).
const ACTION_STREAM: u64 = 1;

/// The filter's figures over a rollout.
#[derive(Default)]
pub(super) struct FilterTally {
    pub(super) steps: usize,
    pub(super) interventions: usize,
    pub(super) correction_sum: f64,
    pub(super) predicted_unsafe: usize,
    pub(super) seconds: f64,
}

/// A rollout as the update and the metrics take it.
pub(super) struct Rollout {
    pub(super) buffer: RolloutBuffer,
    pub(super) filter: FilterTally,
    /// Raw inputs for the normalisers, step-major: per agent observations, critic inputs.
    raw_obs: Vec<Vec<f64>>,
    raw_critic: Vec<f64>,
}

/// One network's forward pass on one row: the plain pass where the CPU has it, else dfdx's on
/// a one-row tensor (the same values either way, and the same whatever the batch).
struct RowNet<'a, const I: usize, const OUT: usize> {
    plain: Option<PlainMlp>,
    net: &'a Mlp<I, OUT>,
}

impl<'a, const I: usize, const OUT: usize> RowNet<'a, I, OUT> {
    fn new(net: &'a Mlp<I, OUT>) -> Self {
        Self {
            plain: PlainMlp::from_mlp(net),
            net,
        }
    }

    /// `dev` is the calling worker's own (dfdx's buffer cache is not shared between threads).
    fn forward(&self, dev: &Dev, row: &[f32]) -> Vec<f32> {
        match &self.plain {
            Some(p) => p.forward(row),
            None => mlp_forward(dev, self.net, row.to_vec()),
        }
    }
}

/// A value head as the rollout reads it: the network and the normaliser of its outputs.
struct RowCritic<'a, const S: usize> {
    net: RowNet<'a, S, 1>,
    norm: Option<&'a ValueNorm>,
}

impl<const S: usize> RowCritic<'_, S> {
    /// (raw output, denormalised value).
    fn value(&self, dev: &Dev, row: &[f32]) -> (f32, f64) {
        let raw = self.net.forward(dev, row)[0];
        let value = self.norm.map_or(raw as f64, |n| n.denormalize(raw as f64));
        (raw, value)
    }
}

/// Everything an env's rollout reads and no env writes.
struct RolloutNets<'a, const O: usize, const A: usize, const S: usize> {
    actors: Vec<RowNet<'a, O, A>>,
    log_stds: Vec<Vec<f64>>,
    /// Each agent's action size: its first outputs of the actor's `A`.
    action_dims: &'a [usize],
    critic: RowCritic<'a, S>,
    cost_critic: Option<RowCritic<'a, S>>,
    obs_norm: &'a [RunningMeanStd],
    state_norm: &'a RunningMeanStd,
    cfg: &'a MappoConfig,
    cost_kind: CostVelocity,
    record_transitions: bool,
}

/// One env's rollout, in its own step order.
#[derive(Default)]
struct EnvLog {
    /// Per agent: normalised observations, sampled (or credited) actions, log-probabilities.
    obs: Vec<Vec<f32>>,
    actions: Vec<Vec<f32>>,
    log_probs: Vec<Vec<f32>>,
    critic_in: Vec<f32>,
    reward_values: ValueTrace,
    cost_values: ValueTrace,
    rewards: Vec<f64>,
    costs: Vec<f64>,
    episode_end: Vec<bool>,
    /// (step, episode) of the episodes that ended, (step, transition) of buffer D's rows, and
    /// (step, reward value, cost value) of the states where an episode was cut.
    episodes: Vec<(usize, EpisodeStats)>,
    transitions: Vec<(usize, Transition)>,
    bootstrap: Vec<(usize, f64, Option<f64>)>,
    raw_obs: Vec<Vec<f64>>,
    raw_critic: Vec<f64>,
    /// Per step with a filter: (correction, predicted unsafe).
    decisions: Vec<(f64, bool)>,
    /// Seconds in inference, the filter, the physics, and the whole rollout.
    inference: f64,
    filter: f64,
    physics: f64,
    total: f64,
}

/// One step's draws from the actors, per agent: actions, log-probability and means.
struct Draw<const A: usize> {
    actions: Vec<[f32; A]>,
    log_probs: Vec<f32>,
    means: Vec<Vec<f32>>,
}

impl<const O: usize, const A: usize, const S: usize> RolloutNets<'_, O, A, S> {
    /// A raw input row normalised (when the run normalises inputs) and rounded to f32.
    fn input(&self, norm: &RunningMeanStd, raw: &[f64]) -> Vec<f32> {
        let mut row = raw.to_vec();
        if self.cfg.normalize_inputs {
            norm.normalize(&mut row);
        }
        row.iter().map(|&x| x as f32).collect()
    }

    /// Samples every actor on its agent's normalised observation.
    fn draw(&self, dev: &Dev, obs: &[Vec<f32>], rng: &mut ChaCha8Rng) -> Draw<A> {
        let mut draw = Draw {
            actions: Vec::with_capacity(obs.len()),
            log_probs: Vec::with_capacity(obs.len()),
            means: Vec::with_capacity(obs.len()),
        };
        let agents = self.actors.iter().zip(&self.log_stds).zip(obs);
        for (((actor, log_std), o), &d) in agents.zip(self.action_dims) {
            let mean = actor.forward(dev, o);
            let m: Vec<f64> = mean.iter().map(|&x| x as f64).collect();
            let s: Vec<f64> = m
                .iter()
                .zip(log_std)
                .map(|(m, ls)| {
                    let eps: f64 = rng.sample(StandardNormal);
                    // Stored in f32 and re-evaluated in f32 by the loss: round first so the
                    // first epoch's ratio is 1 up to f32 arithmetic.
                    (m + ls.exp() * eps) as f32 as f64
                })
                .collect();
            // Every output is drawn (the stream stays the same); the agent's own are its action.
            draw.log_probs
                .push(gaussian_log_prob(&s[..d], &m[..d], &log_std[..d]) as f32);
            draw.actions.push(std::array::from_fn(|i| s[i] as f32));
            draw.means.push(mean);
        }
        draw
    }

    /// With [`CreditedAction::Applied`], on a step the filter corrected: the stored action
    /// becomes the applied one (rounded to f32, as the loss re-evaluates it) and its
    /// log-probability the sampling policy's density there.
    fn credit_applied(&self, draw: &mut Draw<A>, applied: &[Vec<f64>]) {
        for (a, applied) in applied.iter().enumerate() {
            let d = applied.len();
            let m: Vec<f64> = draw.means[a][..d].iter().map(|&x| x as f64).collect();
            let x: Vec<f64> = applied.iter().map(|&x| x as f32 as f64).collect();
            draw.log_probs[a] = gaussian_log_prob(&x, &m, &self.log_stds[a][..d]) as f32;
            for (stored, &v) in draw.actions[a].iter_mut().zip(&x) {
                *stored = v as f32;
            }
        }
    }

    /// The filter's action for the proposal (per agent) and the learner's penalty on the
    /// correction, `β‖clip(a_proposed) − a_applied‖²`; books the decision in `log` and, with
    /// [`CreditedAction::Applied`], credits the applied action in `draw`.
    fn filtered(
        &self,
        filter: &mut dyn EnvFilter,
        state: &[f64],
        proposed: Vec<Vec<f64>>,
        draw: &mut Draw<A>,
        log: &mut EnvLog,
    ) -> Result<(Vec<Vec<f64>>, f64)> {
        let clock = Instant::now();
        let d = filter.decide(state, &proposed.concat())?;
        log.filter += clock.elapsed().as_secs_f64();
        log.decisions.push((d.intervention, d.predicted_unsafe));
        let applied = crate::env::multi_agent::split_by_sizes(&d.applied, self.action_dims);
        let Some(shield) = self.cfg.shield.as_ref() else {
            return Ok((applied, 0.0));
        };
        if d.intervention > INTERVENED && shield.credited_action == CreditedAction::Applied {
            self.credit_applied(draw, &applied);
        }
        Ok((applied, shield.correction_penalty * d.intervention.powi(2)))
    }

    /// Env `e`'s rollout from `first`: `rollout_steps` steps, resetting when an episode ends.
    fn run_env(
        &self,
        e: usize,
        env: &mut MultiAgentEnv,
        first: Reset,
        mut filter: Option<&mut dyn EnvFilter>,
        mut rng: ChaCha8Rng,
    ) -> std::result::Result<EnvLog, (usize, Error)> {
        let start = Instant::now();
        let dev = Dev::default();
        let (t_max, n_agents) = (self.cfg.rollout_steps, self.actors.len());
        let mut log = EnvLog {
            obs: vec![Vec::with_capacity(t_max * O); n_agents],
            actions: vec![Vec::with_capacity(t_max * A); n_agents],
            log_probs: vec![Vec::with_capacity(t_max); n_agents],
            raw_obs: vec![Vec::with_capacity(t_max * O); n_agents],
            ..EnvLog::default()
        };
        let (mut obs, mut state) = (first.obs, first.state);
        let mut open = EpisodeStats::default();
        for t in 0..t_max {
            let inf = Instant::now();
            let inputs: Vec<Vec<f32>> = obs
                .iter()
                .zip(self.obs_norm)
                .map(|(o, norm)| self.input(norm, o))
                .collect();
            let critic_raw = safepo_shared_obs(&state);
            let critic_in = self.input(self.state_norm, &critic_raw);
            let mut draw = self.draw(&dev, &inputs, &mut rng);
            record_value(&self.critic, &dev, &critic_in, &mut log.reward_values);
            if let Some(cc) = &self.cost_critic {
                record_value(cc, &dev, &critic_in, &mut log.cost_values);
            }
            log.inference += inf.elapsed().as_secs_f64();

            let proposed: Vec<Vec<f64>> = draw
                .actions
                .iter()
                .zip(self.action_dims)
                .map(|(a, &d)| a[..d].iter().map(|&x| x as f64).collect())
                .collect();
            let (applied, penalty) = match filter.as_deref_mut() {
                None => (proposed, 0.0),
                Some(f) => self
                    .filtered(f, &state, proposed, &mut draw, &mut log)
                    .map_err(|err| (t, err))?,
            };
            let phys = Instant::now();
            let step = env.step(&applied).map_err(|err| (t, err))?;
            log.physics += phys.elapsed().as_secs_f64();
            if !(step.reward.is_finite() && step.cost.is_finite()) {
                let msg = format!("env {e} returned a non-finite reward or cost at step {t}");
                return Err((t, Error::Diverged(msg)));
            }
            if let Some(f) = filter.as_deref_mut() {
                f.record_cost(step.cost);
                if step.done() {
                    f.reset();
                }
            }

            for (a, input) in inputs.iter().enumerate() {
                log.raw_obs[a].extend_from_slice(&obs[a]);
                log.obs[a].extend_from_slice(input);
                log.actions[a].extend_from_slice(&draw.actions[a]);
                log.log_probs[a].push(draw.log_probs[a]);
            }
            log.raw_critic.extend_from_slice(&critic_raw);
            log.critic_in.extend_from_slice(&critic_in);
            log.rewards.push(step.reward - penalty);
            log.costs.push(step.cost);
            open.ret += step.reward;
            open.cost += step.cost;
            open.length += 1;
            // A diverged step was undone by the env: not a transition of the dynamics.
            if self.record_transitions && !step.end.is_diverged() {
                // The physics clamps the control: the dynamics the predictor learns see that action.
                let action = env.applied_action(&applied.concat());
                let tr = Transition::from_step(&state, action, &step, self.cost_kind);
                log.transitions.push((t, tr));
            }
            let end = step.done() || t + 1 == t_max;
            log.episode_end.push(end);
            if end && !step.end.is_terminated() {
                let inf = Instant::now();
                let input = self.input(self.state_norm, &safepo_shared_obs(&step.state));
                let reward = self.critic.value(&dev, &input).1;
                let cost = self.cost_critic.as_ref().map(|c| c.value(&dev, &input).1);
                log.bootstrap.push((t, reward, cost));
                log.inference += inf.elapsed().as_secs_f64();
            }
            if step.done() {
                log.episodes.push((t, std::mem::take(&mut open)));
                let next = env.reset(None);
                (obs, state) = (next.obs, next.state);
            } else {
                (obs, state) = (step.obs, step.state);
            }
        }
        log.total = start.elapsed().as_secs_f64();
        Ok(log)
    }
}

fn record_value<const S: usize>(
    critic: &RowCritic<S>,
    dev: &Dev,
    input: &[f32],
    trace: &mut ValueTrace,
) {
    let (raw, value) = critic.value(dev, input);
    trace.raw.push(raw);
    trace.values.push(value);
}

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// Collects `rollout_steps` joint steps on each env, resetting all envs first.
    pub(super) fn collect(&mut self) -> Result<Rollout> {
        let n = self.cfg.n_envs;
        // Iteration k uses env seeds seed·1e6 + k·n·1000 + 1000·i: distinct across iterations and
        // envs, fixed by the run seed.
        let iter_seed = self
            .progress
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add((self.progress.iteration * n * 1000) as u64);
        let resets = self.venv.reset(iter_seed);
        let vn = self.cfg.value_norm;
        let nets = RolloutNets::<O, A, S> {
            actors: self.actors.iter().map(|a| RowNet::new(&a.0)).collect(),
            log_stds: self
                .actors
                .iter()
                .map(|a| log_std_values(self.cfg.std, &a.1.as_vec()))
                .collect(),
            action_dims: &self.action_dims,
            critic: RowCritic {
                net: RowNet::new(&self.critic.net),
                norm: vn.then_some(&self.critic.state.norm),
            },
            cost_critic: self.cost_critic.as_ref().map(|c| RowCritic {
                net: RowNet::new(&c.net),
                norm: vn.then_some(&c.state.norm),
            }),
            obs_norm: &self.obs_norm,
            state_norm: &self.state_norm,
            cfg: &self.cfg,
            cost_kind: self.env_config.task.spec().cost_velocity,
            record_transitions: self.transitions.capacity > 0,
        };
        let mut filters: Vec<Option<&mut dyn EnvFilter>> = match self.filter.as_mut() {
            Some(f) => f.envs().into_iter().map(Some).collect(),
            None => (0..n).map(|_| None).collect(),
        };
        for f in filters.iter_mut().flatten() {
            f.reset();
        }
        let wall = Instant::now();
        let logs: Vec<_> = self
            .venv
            .envs_mut()
            .par_iter_mut()
            .zip(resets)
            .zip(filters)
            .enumerate()
            .map(|(e, ((env, first), filter))| {
                let mut rng = ChaCha8Rng::seed_from_u64(iter_seed.wrapping_add(1000 * e as u64));
                rng.set_stream(ACTION_STREAM);
                nets.run_env(e, env, first, filter, rng)
            })
            .collect();
        let wall = wall.elapsed().as_secs_f64();
        // The error a serial loop over steps, then envs, would have met first.
        let mut ok = Vec::with_capacity(n);
        let mut first_err: Option<(usize, usize, Error)> = None;
        for (e, log) in logs.into_iter().enumerate() {
            match log {
                Ok(log) => ok.push(log),
                Err((t, err)) => {
                    if first_err.as_ref().is_none_or(|(t0, _, _)| t < *t0) {
                        first_err = Some((t, e, err));
                    }
                }
            }
        }
        if let Some((_, _, err)) = first_err {
            return Err(err);
        }
        Ok(self.merge(ok, wall))
    }

    /// The envs' logs interleaved step-major (row `t · n_envs + env`), with buffer D's rows, the
    /// finished episodes and the filter's sums in the same order; `wall` (the rollout's seconds)
    /// shared out over physics, inference and the filter as the envs' own clocks split it.
    fn merge(&mut self, logs: Vec<EnvLog>, wall: f64) -> Rollout {
        let (n, t_max, n_agents) = (logs.len(), self.cfg.rollout_steps, self.n_agents);
        let lagrangian = self.cost_critic.is_some();
        let mut b = RolloutBuffer::new(n_agents, n * t_max, [O, A, S], lagrangian);
        let mut raw_obs = vec![Vec::with_capacity(n * t_max * O); n_agents];
        let mut raw_critic = Vec::with_capacity(n * t_max * S);
        let mut tally = FilterTally::default();
        // Per env: its next finished episode and its next row of buffer D.
        let mut cursor = vec![(0usize, 0usize); n];
        for t in 0..t_max {
            for (e, log) in logs.iter().enumerate() {
                for (a, raw) in raw_obs.iter_mut().enumerate() {
                    b.obs[a].extend_from_slice(&log.obs[a][t * O..(t + 1) * O]);
                    b.actions[a].extend_from_slice(&log.actions[a][t * A..(t + 1) * A]);
                    b.log_probs[a].push(log.log_probs[a][t]);
                    raw.extend_from_slice(&log.raw_obs[a][t * O..(t + 1) * O]);
                }
                b.critic_in
                    .extend_from_slice(&log.critic_in[t * S..(t + 1) * S]);
                raw_critic.extend_from_slice(&log.raw_critic[t * S..(t + 1) * S]);
                b.reward_values.raw.push(log.reward_values.raw[t]);
                b.reward_values.values.push(log.reward_values.values[t]);
                if let Some(cv) = b.cost_values.as_mut() {
                    cv.raw.push(log.cost_values.raw[t]);
                    cv.values.push(log.cost_values.values[t]);
                }
                b.rewards.push(log.rewards[t]);
                b.costs.push(log.costs[t]);
                b.episode_end.push(log.episode_end[t]);
                if let Some(&(c, u)) = log.decisions.get(t) {
                    tally.steps += 1;
                    tally.interventions += usize::from(c > INTERVENED);
                    tally.correction_sum += c;
                    tally.predicted_unsafe += usize::from(u);
                }
                let (ep, tr) = &mut cursor[e];
                if log.episodes.get(*ep).is_some_and(|(s, _)| *s == t) {
                    b.episodes.push(log.episodes[*ep].1);
                    *ep += 1;
                }
                if log.transitions.get(*tr).is_some_and(|(s, _)| *s == t) {
                    self.transitions.push(log.transitions[*tr].1.clone());
                    *tr += 1;
                }
            }
        }
        b.link_successors(n);
        for (e, log) in logs.iter().enumerate() {
            for &(t, reward, cost) in &log.bootstrap {
                b.reward_values.next_values[t * n + e] = reward;
                if let (Some(cv), Some(c)) = (b.cost_values.as_mut(), cost) {
                    cv.next_values[t * n + e] = c;
                }
            }
        }
        let sum = |f: fn(&EnvLog) -> f64| logs.iter().map(f).sum::<f64>();
        let share = wall / sum(|l| l.total).max(f64::MIN_POSITIVE);
        b.time_physics = sum(|l| l.physics) * share;
        b.time_inference = sum(|l| l.inference) * share;
        tally.seconds = sum(|l| l.filter) * share;
        Rollout {
            buffer: b,
            filter: tally,
            raw_obs,
            raw_critic,
        }
    }

    /// The observation and critic-input normalisers learn from this rollout's raw inputs.
    pub(super) fn update_input_normalizers(&mut self, r: &Rollout) {
        if !self.cfg.normalize_inputs {
            return;
        }
        for ((norm, log), count) in self
            .obs_norm
            .iter_mut()
            .zip(&r.raw_obs)
            .zip(&mut self.progress.obs_norm_count)
        {
            norm.update(log);
            *count = norm.count;
        }
        self.state_norm.update(&r.raw_critic);
        self.progress.state_norm_count = self.state_norm.count;
    }
}
