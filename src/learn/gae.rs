//! Generalised advantage estimation with time-limit bootstrapping.

/// Advantages and return targets for a rollout stored step-major (`index = t · n_envs + env`).
///
/// - `values[i]`: V(s_i).
/// - `next_values[i]`: V of the state the step reached: 0 when that state is terminal, the
///   critic's value of the final state when the episode was *truncated* (time limit or rollout
///   end), V(s_{i+n_envs}) otherwise. This is what makes truncation bootstrapped instead of
///   treated as death (SafePO runs `use_proper_time_limits: False`, which zeroes it).
/// - `episode_end[i]`: the step ended its episode (terminated, truncated or last of the rollout),
///   so the advantage recursion does not look past it.
///
/// `δ_i = r_i + γ·next_values[i] − values[i]`, `A_i = δ_i + γλ·(1 − end_i)·A_{i+n_envs}`,
/// returns `A + V`.
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next_values: &[f64],
    episode_end: &[bool],
    n_envs: usize,
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = rewards.len();
    assert!(values.len() == n && next_values.len() == n && episode_end.len() == n);
    assert!(n_envs > 0 && n.is_multiple_of(n_envs));
    let mut adv = vec![0.0; n];
    let mut next_adv = vec![0.0; n_envs];
    for i in (0..n).rev() {
        let e = i % n_envs;
        let delta = rewards[i] + gamma * next_values[i] - values[i];
        let carry = if episode_end[i] { 0.0 } else { next_adv[e] };
        adv[i] = delta + gamma * lambda * carry;
        next_adv[e] = adv[i];
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// `(x − mean) / (std + 1e-5)` over the whole batch (MAPPO's advantage normalisation).
pub fn standardize(x: &mut [f64]) {
    if x.is_empty() {
        return;
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let std = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    x.iter_mut().for_each(|v| *v = (*v - mean) / (std + 1e-5));
}
