//! The predictor's data: what the filter will visit must be in it. The shipped policy alone
//! only visits states above the limit, so round 0 records perturbed episodes (noisy and random
//! actions reach slow states), and each later round records episodes with the filter on
//! (planning on the previous round's predictor) and retrains on the union (DAgger-style).

use std::time::Instant;

use serde::Serialize;

use super::episodes::{ActionNoise, DynamicsChoice, SafeEvalOptions, evaluate_safe};
use crate::env::{EnvConfig, MultiAgentEnv};
use crate::error::{Error, Result};
use crate::learn::predictor_train::EpochStats;
use crate::learn::{
    JointPolicy, PredictorConfig, PredictorTraining, TransitionBuffer, train_predictor,
};
use crate::mpc::{MpcMode, MpcSettings};

/// How the predictor's data loop collects and trains; defaults are the shipped pipeline's.
#[derive(Debug, Clone)]
pub struct AggregateOptions {
    /// Round 0: `perturbed_episodes` episodes of the policy with these perturbations, cycled.
    pub perturbed: Vec<ActionNoise>,
    /// Episodes in round 0 (default 16, two per perturbation).
    pub perturbed_episodes: usize,
    /// Filter-on rounds after round 0.
    pub rounds: usize,
    /// Episodes per filter-on round.
    pub filter_episodes: usize,
    /// Perturbation during filter-on episodes (a little keeps the data from collapsing onto
    /// one trajectory).
    pub filter_noise: Option<ActionNoise>,
    /// The MPC the filter-on rounds run (mode forced to `filter`).
    pub settings: MpcSettings,
    /// How the predictor is trained after every round.
    pub predictor: PredictorConfig,
    /// Episode seeds start here; every episode gets its own.
    pub seed: u64,
}

impl Default for AggregateOptions {
    fn default() -> Self {
        let n = |std, random_fraction| ActionNoise {
            std,
            random_fraction,
        };
        Self {
            perturbed: vec![
                n(0.0, 0.0),
                n(0.1, 0.0),
                n(0.3, 0.0),
                n(0.6, 0.0),
                n(0.2, 0.3),
                n(0.0, 1.0),
                n(0.3, 0.1),
                n(1.0, 0.0),
            ],
            perturbed_episodes: 16,
            rounds: 2,
            filter_episodes: 4,
            filter_noise: Some(n(0.05, 0.0)),
            settings: MpcSettings::default(),
            predictor: PredictorConfig::default(),
            seed: 1_000_000,
        }
    }
}

/// What one round collected and what the retrained predictor reached.
#[derive(Debug, Clone, Serialize)]
pub struct AggregateRound {
    /// 0 for the perturbed round, then 1..=`rounds`.
    pub round: usize,
    /// Transitions this round added.
    pub new_transitions: usize,
    /// Transitions in the union the predictor was retrained on.
    pub total_transitions: usize,
    /// Mean episode cost and return of this round's episodes (filter-on rounds: with the
    /// previous predictor).
    pub episode_cost: f64,
    /// Mean episode return of this round's episodes (see `episode_cost`).
    pub episode_return: f64,
    /// The retrained predictor's best validation epoch (1-based).
    pub best_epoch: usize,
    /// Validation RMSE of the predicted velocity at the best epoch (raw units, m/s).
    pub val_velocity_rmse: f64,
    /// Validation RMSE of the predicted state at the best epoch (raw units).
    pub val_state_rmse: f64,
    /// Wall-clock seconds spent training the predictor.
    pub train_seconds: f64,
    /// Wall-clock seconds spent recording this round's episodes.
    pub collect_seconds: f64,
}

/// The result of the data loop.
pub struct Aggregated {
    /// The predictor trained after the last round.
    pub training: PredictorTraining,
    /// Every transition recorded, all rounds.
    pub data: TransitionBuffer,
    /// One row per round, round 0 first.
    pub rounds: Vec<AggregateRound>,
}

/// Runs round 0 and `opts.rounds` filter-on rounds; `progress` gets a line per phase and every
/// training epoch.
pub fn aggregate_and_train(
    policy: &dyn JointPolicy,
    env_config: &EnvConfig,
    opts: &AggregateOptions,
    progress: &mut dyn FnMut(&str, Option<&EpochStats>),
) -> Result<Aggregated> {
    if opts.perturbed.is_empty() || opts.perturbed_episodes == 0 {
        return Err(Error::Config(
            "round 0 needs at least one perturbed episode".into(),
        ));
    }
    let env = MultiAgentEnv::new(env_config)?;
    let a_dim = env.action_dims().iter().sum();
    let mut data = TransitionBuffer::new(env_config.task, env.state_dim(), a_dim, usize::MAX);
    let mut rounds = Vec::new();
    let mut seed = opts.seed;
    // Round 0.
    let t0 = Instant::now();
    let (mut cost, mut ret) = (0.0, 0.0);
    let n0 = opts.perturbed_episodes;
    for (i, noise) in opts.perturbed.iter().cycle().take(n0).enumerate() {
        progress(&format!("round 0: perturbed episode {}/{n0}", i + 1), None);
        let mut o = SafeEvalOptions::new(1, seed, off(&opts.settings));
        o.noise = Some(*noise).filter(|n| n.std > 0.0 || n.random_fraction > 0.0);
        o.transitions = Some(&mut data);
        let r = evaluate_safe(policy, env_config, &mut DynamicsChoice::Simulator, o)?;
        cost += r.eval.mean_cost / n0 as f64;
        ret += r.eval.mean_return / n0 as f64;
        seed += 1;
    }
    let collect = t0.elapsed().as_secs_f64();
    let mut training = train(&data, opts, progress, 0)?;
    rounds.push(round_row(
        0,
        data.len(),
        data.len(),
        cost,
        ret,
        &training,
        collect,
    ));
    for round in 1..=opts.rounds {
        let t0 = Instant::now();
        let before = data.len();
        progress(
            &format!(
                "round {round}: {} episodes with the filter on",
                opts.filter_episodes
            ),
            None,
        );
        let mut settings = opts.settings.clone();
        settings.mode = MpcMode::Filter;
        let mut o = SafeEvalOptions::new(opts.filter_episodes.max(1), seed, settings);
        o.noise = opts.filter_noise;
        o.transitions = Some(&mut data);
        let mut model = DynamicsChoice::Learned(training.predictor.clone());
        let r = evaluate_safe(policy, env_config, &mut model, o)?;
        seed += opts.filter_episodes.max(1) as u64;
        let collect = t0.elapsed().as_secs_f64();
        training = train(&data, opts, progress, round)?;
        rounds.push(round_row(
            round,
            data.len() - before,
            data.len(),
            r.eval.mean_cost,
            r.eval.mean_return,
            &training,
            collect,
        ));
    }
    Ok(Aggregated {
        training,
        data,
        rounds,
    })
}

fn off(s: &MpcSettings) -> MpcSettings {
    MpcSettings {
        mode: MpcMode::Off,
        ..s.clone()
    }
}

fn train(
    data: &TransitionBuffer,
    opts: &AggregateOptions,
    progress: &mut dyn FnMut(&str, Option<&EpochStats>),
    round: usize,
) -> Result<PredictorTraining> {
    let label = format!(
        "round {round}: training the predictor on {} transitions",
        data.len()
    );
    progress(&label, None);
    train_predictor(std::slice::from_ref(data), &opts.predictor, &mut |e| {
        progress(&label, Some(e))
    })
}

fn round_row(
    round: usize,
    new: usize,
    total: usize,
    cost: f64,
    ret: f64,
    t: &PredictorTraining,
    collect_seconds: f64,
) -> AggregateRound {
    let best = &t.curve[t.best_epoch - 1];
    AggregateRound {
        round,
        new_transitions: new,
        total_transitions: total,
        episode_cost: cost,
        episode_return: ret,
        best_epoch: t.best_epoch,
        val_velocity_rmse: best.val_velocity_rmse,
        val_state_rmse: best.val_state_rmse,
        train_seconds: t.seconds,
        collect_seconds,
    }
}
