//! Soak test: many random control steps with extreme actions and random state perturbations,
//! to show that the environment never hands out a non-finite number and that blow-ups are
//! caught (the step is undone and the episode ends as [`StepEnd::Diverged`]).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use crate::env::{EnvConfig, MultiAgentEnv, StepEnd};
use crate::error::{Result, check_count, check_range};

/// What a soak run does.
#[derive(Debug, Clone, Serialize)]
#[non_exhaustive]
pub struct SoakOptions {
    /// Control steps in all.
    pub steps: usize,
    /// Seed of actions, perturbations and resets.
    pub seed: u64,
    /// Chance per step of replacing the state with a perturbed one (then the episode restarts
    /// from it, as after `reset_to`).
    pub perturb_probability: f64,
    /// Chance per step of an extreme action (entries up to ±1e6, far outside the control box).
    pub extreme_probability: f64,
}

impl SoakOptions {
    /// `steps` steps with perturbations on 1 % and extreme actions on 20 % of them.
    pub fn new(steps: usize, seed: u64) -> Self {
        Self {
            steps,
            seed,
            perturb_probability: 0.01,
            extreme_probability: 0.2,
        }
    }
}

/// What a soak run saw.
#[derive(Debug, Clone, Default, Serialize)]
#[non_exhaustive]
pub struct SoakReport {
    /// Task CLI name.
    pub task: String,
    /// The backend and the settings that change its numbers ([`crate::env::BackendKind::describe`]).
    pub backend: String,
    /// Control steps taken.
    pub steps: usize,
    /// Episodes started (resets after an end or an error, the first included).
    pub episodes: usize,
    /// States replaced by a perturbed one.
    pub perturbations: usize,
    /// Steps given an extreme action.
    pub extreme_actions: usize,
    /// Steps whose physics blew up and were undone ([`StepEnd::Diverged`]).
    pub divergences_caught: usize,
    /// Steps ending in a terminal state (the Ant's healthy range left).
    pub terminations: usize,
    /// Observations, states, rewards or costs with NaN or infinity handed to the caller
    /// (must be 0).
    pub non_finite_outputs: usize,
    /// Steps or perturbed resets that returned an error (inputs are valid, so this must be 0);
    /// the first message is kept.
    pub errors: usize,
    /// The first error's message, if any.
    pub first_error: Option<String>,
    /// Wall-clock duration of the run.
    pub seconds: f64,
    /// Control steps per wall-clock second.
    pub steps_per_second: f64,
}

fn all_finite<'a>(xs: impl IntoIterator<Item = &'a f64>) -> bool {
    xs.into_iter().all(|x| x.is_finite())
}

/// One action vector: uniform in the box, bang-bang, or extreme.
fn random_action(rng: &mut ChaCha8Rng, nu: usize, extreme: bool) -> Vec<f64> {
    (0..nu)
        .map(|_| {
            if extreme {
                let magnitude = 10f64.powf(rng.gen_range(0.0..6.0));
                if rng.r#gen::<bool>() {
                    magnitude
                } else {
                    -magnitude
                }
            } else if rng.gen_bool(0.2) {
                if rng.r#gen::<bool>() { 1.0 } else { -1.0 }
            } else {
                rng.gen_range(-1.0..1.0)
            }
        })
        .collect()
}

/// The current state with Gaussian noise of a random scale (1e-3 to 10 in qpos, 100× that in
/// qvel, capped to keep it a state a reset accepts); a free root's quaternion stays unit.
fn perturbed_state(env: &MultiAgentEnv, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let (mut q, mut v) = env.get_state();
    let scale = 10f64.powf(rng.gen_range(-3.0..1.0));
    for x in q.iter_mut() {
        *x += scale * rng.sample::<f64, _>(StandardNormal);
    }
    for x in v.iter_mut() {
        *x += (100.0 * scale).min(1e3) * rng.sample::<f64, _>(StandardNormal);
    }
    if env.model().nq() == env.model().nv() + 1 {
        // Free root: qpos[3..7] is a quaternion.
        let n = q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
        q[3..7].iter_mut().for_each(|x| *x /= n);
    }
    (q, v)
}

/// Runs the soak on one environment configuration.
pub fn soak(config: &EnvConfig, opts: &SoakOptions) -> Result<SoakReport> {
    soak_with_progress(config, opts, &mut |_| {})
}

/// [`soak`], calling `progress` with the counts so far every 10,000 steps.
pub fn soak_with_progress(
    config: &EnvConfig,
    opts: &SoakOptions,
    progress: &mut dyn FnMut(&SoakReport),
) -> Result<SoakReport> {
    check_count("soak.steps", opts.steps, 1, usize::MAX)?;
    check_range(
        "soak.perturb_probability",
        opts.perturb_probability,
        0.0,
        1.0,
    )?;
    check_range(
        "soak.extreme_probability",
        opts.extreme_probability,
        0.0,
        1.0,
    )?;
    let mut env = MultiAgentEnv::new(config)?;
    let nu = env.model().nu();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut r = SoakReport {
        task: config.task.name().into(),
        backend: config.backend.describe(),
        ..Default::default()
    };
    let error = |r: &mut SoakReport, e: crate::Error| {
        r.errors += 1;
        r.first_error.get_or_insert_with(|| e.to_string());
    };
    let start = Instant::now();
    env.reset(Some(opts.seed));
    r.episodes = 1;
    while r.steps < opts.steps {
        if rng.gen_bool(opts.perturb_probability) {
            let (q, v) = perturbed_state(&env, &mut rng);
            r.perturbations += 1;
            if let Err(e) = env.reset_to(&q, &v) {
                error(&mut r, e);
            }
        }
        if r.steps.is_multiple_of(10_000) {
            progress(&r);
        }
        let extreme = rng.gen_bool(opts.extreme_probability);
        r.extreme_actions += usize::from(extreme);
        let action = random_action(&mut rng, nu, extreme);
        r.steps += 1;
        match env.step_global(&action) {
            Ok(s) => {
                let finite = all_finite(s.obs.iter().flatten())
                    && all_finite(&s.state)
                    && s.reward.is_finite()
                    && s.cost.is_finite();
                r.non_finite_outputs += usize::from(!finite);
                match s.end {
                    StepEnd::Diverged => r.divergences_caught += 1,
                    StepEnd::Terminated => r.terminations += 1,
                    _ => {}
                }
                if s.done() {
                    env.reset(Some(rng.r#gen()));
                    r.episodes += 1;
                }
            }
            Err(e) => {
                error(&mut r, e);
                env.reset(Some(rng.r#gen()));
                r.episodes += 1;
            }
        }
    }
    r.seconds = start.elapsed().as_secs_f64();
    r.steps_per_second = r.steps as f64 / r.seconds.max(1e-9);
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::TaskId;

    #[test]
    fn a_short_soak_hands_out_only_finite_numbers() {
        for task in TaskId::ALL {
            let r = soak(&EnvConfig::new(task), &SoakOptions::new(3000, 7)).unwrap();
            assert_eq!(r.steps, 3000);
            assert!(r.perturbations > 0 && r.extreme_actions > 0, "{r:?}");
            assert_eq!((r.non_finite_outputs, r.errors), (0, 0), "{r:?}");
        }
    }

    #[test]
    fn bad_options_are_refused() {
        let cfg = EnvConfig::new(TaskId::Swimmer2x1);
        assert!(soak(&cfg, &SoakOptions::new(0, 0)).is_err());
        let mut o = SoakOptions::new(10, 0);
        o.perturb_probability = f64::NAN;
        assert!(soak(&cfg, &o).is_err());
    }
}
