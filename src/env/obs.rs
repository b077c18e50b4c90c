//! The two observation forms.
//!
//! - [`ObsMode::SafePo`]: what SafePO's `ShareEnv` (and so DeepSafeMPC) feeds the actors: the
//!   global state followed by a one-hot agent id, z-scored over its own entries (population
//!   std, no epsilon). The critic gets the state z-scored the same way with std + 1e-8.
//! - [`ObsMode::MaMuJoCo`]: Gymnasium-Robotics' local `obsk = 1` observation.

use serde::Serialize;

/// Which observation the actors get (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[non_exhaustive]
pub enum ObsMode {
    /// SafePO's z-scored `state ++ one_hot(agent)` (the default).
    #[default]
    #[cfg_attr(feature = "cli", value(name = "safepo"))]
    SafePo,
    /// MaMuJoCo's local `obsk = 1` observation.
    #[cfg_attr(feature = "cli", value(name = "mamujoco"))]
    MaMuJoCo,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// `z(state ++ one_hot(agent))`. The one-hot makes the spread non-zero, so no epsilon is needed.
pub fn safepo_actor_obs(state: &[f64], agent: usize, n_agents: usize) -> Vec<f64> {
    let mut o = Vec::with_capacity(state.len() + n_agents);
    o.extend_from_slice(state);
    o.extend((0..n_agents).map(|i| if i == agent { 1.0 } else { 0.0 }));
    let (mean, std) = mean_std(&o);
    o.iter_mut().for_each(|x| *x = (*x - mean) / std);
    o
}

/// `(state − mean) / (std + 1e-8)` over the state's own entries.
pub fn safepo_shared_obs(state: &[f64]) -> Vec<f64> {
    let (mean, std) = mean_std(state);
    state.iter().map(|x| (x - mean) / (std + 1e-8)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actor_obs_is_standardised_and_agents_differ_only_in_the_id() {
        let s = [0.5, -1.0, 2.0, 0.0];
        let a0 = safepo_actor_obs(&s, 0, 2);
        let a1 = safepo_actor_obs(&s, 1, 2);
        let (m, sd) = mean_std(&a0);
        assert!(m.abs() < 1e-12 && (sd - 1.0).abs() < 1e-12);
        assert_eq!(&a0[..4], &a1[..4]);
        assert_eq!(a0[4], a1[5]);
        assert_eq!(a0[5], a1[4]);
    }

    #[test]
    fn shared_obs_survives_a_constant_state() {
        let z = safepo_shared_obs(&[3.0, 3.0, 3.0]);
        assert!(z.iter().all(|x| *x == 0.0));
    }
}
