//! Unit-level checks of the learning pieces: GAE, the PPO and value losses, gradient clipping,
//! Adam, the normalisers, configuration validation.

use crate::learn::config::{MappoConfig, StdParam};
use crate::learn::gae::{gae, standardize};
use crate::learn::loss::{ActorBatch, CriticBatch, actor_loss, value_loss};
use crate::learn::nets::{
    ActorNet, Dev, HALF_LN_2PI, build_actor, build_critic, gaussian_log_prob, log_std_values,
    mlp_forward,
};
use crate::learn::normalize::{RunningMeanStd, ValueNorm};
use crate::learn::params::{Adam, clip_grad_norm, param_count, read_grads, read_params};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn gae_matches_a_hand_computed_case_with_termination_and_truncation() {
    // Two envs, three steps, step-major. Env 0 runs through and is cut at the rollout end
    // (bootstrapped with 10); env 1 terminates at t = 1 and restarts at t = 2.
    let (g, l) = (0.9, 0.5);
    let rewards = [1.0, 2.0, 1.0, 3.0, 1.0, 4.0];
    let values = [0.5, 1.0, 0.5, 2.0, 0.5, 1.5];
    // next values: env0 t0 → V(t1)=0.5, env1 t0 → V(t1)=2.0, env0 t1 → 0.5, env1 t1 terminal → 0,
    // env0 t2 cut → bootstrap 10, env1 t2 cut → bootstrap 3.
    let next = [0.5, 2.0, 0.5, 0.0, 10.0, 3.0];
    let end = [false, false, false, true, true, true];
    let (adv, ret) = gae(&rewards, &values, &next, &end, 2, g, l);
    // Env 0 backwards.
    let d4 = 1.0 + g * 10.0 - 0.5;
    let d2 = 1.0 + g * 0.5 - 0.5;
    let d0 = 1.0 + g * 0.5 - 0.5;
    let a4 = d4;
    let a2 = d2 + g * l * a4;
    let a0 = d0 + g * l * a2;
    // Env 1: t2 is a new episode, t1 terminal.
    let a5 = 4.0 + g * 3.0 - 1.5;
    let a3 = 3.0 + g * 0.0 - 2.0;
    let a1 = (2.0 + g * 2.0 - 1.0) + g * l * a3;
    let want = [a0, a1, a2, a3, a4, a5];
    for (i, (a, w)) in adv.iter().zip(want).enumerate() {
        assert!(close(*a, w, 1e-12), "adv[{i}] = {a}, want {w}");
        assert!(close(ret[i], w + values[i], 1e-12));
    }
}

#[test]
fn standardize_gives_zero_mean_unit_std() {
    let mut x = vec![1.0, 2.0, 3.0, 10.0];
    standardize(&mut x);
    let mean = x.iter().sum::<f64>() / 4.0;
    let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0).sqrt();
    assert!(mean.abs() < 1e-12 && (std - 1.0).abs() < 1e-4);
}

#[test]
fn gradient_clipping_scales_to_the_max_norm_and_leaves_small_gradients() {
    let mut g = vec![3.0f32, 4.0];
    let n = clip_grad_norm(&mut g, 1.0);
    assert!(close(n, 5.0, 1e-9));
    assert!(close(g[0] as f64, 0.6, 1e-5) && close(g[1] as f64, 0.8, 1e-5));
    let mut small = vec![0.3f32, 0.4];
    let n = clip_grad_norm(&mut small, 1.0);
    assert!(close(n, 0.5, 1e-6));
    assert_eq!(small, vec![0.3, 0.4]);
}

#[test]
fn adam_first_step_moves_each_parameter_by_the_learning_rate() {
    // With bias correction, the first Adam step is lr · g / (|g| + ε) ≈ lr · sign(g).
    let mut p = vec![1.0f32, -2.0, 0.5];
    let mut adam = Adam::new(3, 0.1, 1e-8);
    adam.step(&mut p, &[0.5, -3.0, 0.0]);
    assert!(close(p[0] as f64, 0.9, 1e-6));
    assert!(close(p[1] as f64, -1.9, 1e-6));
    assert_eq!(p[2], 0.5);
    assert_eq!(adam.t, 1);
}

fn tiny_actor(seed: u64) -> (Dev, ActorNet<3, 2>) {
    let dev = Dev::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let actor = build_actor::<3, 2>(&dev, 1.0, StdParam::default(), &mut rng);
    (dev, actor)
}

/// Log-probabilities of `actions` under the actor, computed without dfdx's tape.
fn log_probs(dev: &Dev, actor: &ActorNet<3, 2>, obs: &[f32], actions: &[f32]) -> Vec<f32> {
    let mean = mlp_forward(dev, &actor.0, obs.to_vec());
    let ls = log_std_values(StdParam::default(), &actor.1.as_vec());
    mean.chunks(2)
        .zip(actions.chunks(2))
        .map(|(m, a)| {
            let m: Vec<f64> = m.iter().map(|&x| x as f64).collect();
            let a: Vec<f64> = a.iter().map(|&x| x as f64).collect();
            gaussian_log_prob(&a, &m, &ls) as f32
        })
        .collect()
}

#[test]
fn an_agent_narrower_than_its_actor_is_scored_on_its_own_outputs_only() {
    // Agents of unequal sizes (the Humanoid's 9 and 8) share one actor width: an agent of one
    // action on a two-output actor. Its log-probability and entropy are those of the first
    // output's Gaussian, and the second output (its log σ, its mean's weights) takes no
    // gradient, whatever values the unused action column holds.
    let (dev, actor) = tiny_actor(2);
    let obs = [0.1f32, -0.2, 0.3, 1.0, 0.5, -0.5];
    let mean = mlp_forward(&dev, &actor.0, obs.to_vec());
    let ls = log_std_values(StdParam::default(), &actor.1.as_vec());
    let first: Vec<f32> = [0.2f32, -0.4].to_vec();
    let lp: Vec<f32> = (0..2)
        .map(|i| gaussian_log_prob(&[first[i] as f64], &[mean[2 * i] as f64], &ls[..1]) as f32)
        .collect();
    let adv = [1.0f32, -0.5];
    let grads_with = |unused: f32| {
        let actions = [first[0], unused, first[1], -unused];
        let batch = ActorBatch {
            obs: &obs,
            actions: &actions,
            old_log_prob: &lp,
            advantages: &adv,
        };
        let (mut grads, s) = actor_loss(&dev, &actor, 1, &batch, StdParam::default(), 0.2, 0.01);
        (read_grads(&actor, &mut grads), s)
    };
    let (g, s) = grads_with(0.3);
    // Ratio 1 on the first output's density.
    assert!(s.approx_kl.abs() < 1e-6 && s.clip_fraction == 0.0, "{s:?}");
    assert!(close(s.entropy, ls[0] + 0.5 + HALF_LN_2PI, 1e-5), "{s:?}");
    // The log σ parameters come last: the unused output's has no gradient, the used one's has.
    let n = g.len();
    assert_eq!(g[n - 1], 0.0);
    assert_ne!(g[n - 2], 0.0);
    let (g2, s2) = grads_with(-7.0);
    assert_eq!(g, g2, "the unused action column changes nothing");
    assert_eq!(s.policy_loss, s2.policy_loss);
}

/// Four samples of a 3-input, 2-action actor: observations and actions, row after row.
fn four_samples() -> ([f32; 12], [f32; 8]) {
    (
        [
            0.1, -0.2, 0.3, 1.0, 0.5, -0.5, -1.0, 0.0, 0.2, 0.4, 0.4, 0.4,
        ],
        [0.2, -0.1, 0.5, 0.5, -0.3, 0.0, 0.1, 0.9],
    )
}

#[test]
fn ppo_loss_is_the_clipped_surrogate_and_its_gradients_vanish_where_clipped() {
    let (dev, actor) = tiny_actor(1);
    let (obs, actions) = four_samples();
    let lp = log_probs(&dev, &actor, &obs, &actions);
    let adv = [1.0f32, -2.0, 0.5, 1.5];

    // Ratio 1: the loss is −mean(A) − c·H with H = Σ log σ + A·(½ + ½ ln 2π).
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &lp,
        advantages: &adv,
    };
    let (_, s) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.0);
    assert!(close(s.policy_loss, -0.25, 1e-5), "{}", s.policy_loss);
    let ls = log_std_values(StdParam::default(), &actor.1.as_vec());
    let h = ls.iter().sum::<f64>() + 2.0 * (0.5 + HALF_LN_2PI);
    assert!(close(s.entropy, h, 1e-5));
    assert!(s.approx_kl.abs() < 1e-5 && s.clip_fraction == 0.0);

    // Ratio e^0.5 ≈ 1.65 on every sample: A > 0 is clipped to 1.2·A, A < 0 keeps 1.65·A.
    let old: Vec<f32> = lp.iter().map(|x| x - 0.5).collect();
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &old,
        advantages: &adv,
    };
    let (_, s) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.0);
    let r = 0.5f64.exp();
    let want = -(1.2 * 1.0 + r * -2.0 + 1.2 * 0.5 + 1.2 * 1.5) / 4.0;
    assert!(
        close(s.policy_loss, want, 1e-4),
        "{} vs {want}",
        s.policy_loss
    );
    assert_eq!(s.clip_fraction, 1.0);

    // All samples clipped with positive advantages and no entropy bonus: zero gradient.
    let pos = [1.0f32; 4];
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &old,
        advantages: &pos,
    };
    let (mut grads, _) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.0);
    let g = read_grads(&actor, &mut grads);
    assert_eq!(g.len(), param_count(&actor));
    assert!(g.iter().all(|x| *x == 0.0));
    // Unclipped: non-zero gradient.
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &lp,
        advantages: &pos,
    };
    let (mut grads, _) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.0);
    let g = read_grads(&actor, &mut grads);
    assert!(g.iter().any(|x| *x != 0.0));
}

#[test]
fn a_ratio_beyond_f32s_exp_range_leaves_the_gradient_finite() {
    // A credited action far from the mean can make log r exceed ln(f32::MAX) ≈ 88.7: the
    // clamped ratio keeps the loss and the gradient finite (it is clipped: no gradient).
    let (dev, actor) = tiny_actor(1);
    let (obs, actions) = four_samples();
    let lp = log_probs(&dev, &actor, &obs, &actions);
    let old: Vec<f32> = lp.iter().map(|x| x - 100.0).collect();
    let adv = [-1.0f32, -2.0, -0.5, -1.5];
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &old,
        advantages: &adv,
    };
    let (mut grads, s) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.0);
    assert!(
        s.policy_loss.is_finite() && s.approx_kl.is_finite(),
        "{s:?}"
    );
    let g = read_grads(&actor, &mut grads);
    assert!(g.iter().all(|x| x.is_finite()));
}

#[test]
fn ppo_gradient_matches_finite_differences_of_the_std_parameter() {
    // d loss / d p for the std parameter, checked against a central difference.
    let (dev, mut actor) = tiny_actor(2);
    let obs = [0.1f32, -0.2, 0.3, 1.0, 0.5, -0.5];
    let actions = [0.2f32, -0.1, 0.5, 0.5];
    let lp: Vec<f32> = log_probs(&dev, &actor, &obs, &actions)
        .iter()
        .map(|x| x + 0.05)
        .collect();
    let adv = [1.0f32, -0.5];
    let loss_at = |actor: &ActorNet<3, 2>| {
        let batch = ActorBatch {
            obs: &obs,
            actions: &actions,
            old_log_prob: &lp,
            advantages: &adv,
        };
        let (_, s) = actor_loss(&dev, actor, 2, &batch, StdParam::default(), 0.2, 0.01);
        s.policy_loss - 0.01 * s.entropy
    };
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &lp,
        advantages: &adv,
    };
    let (mut grads, _) = actor_loss(&dev, &actor, 2, &batch, StdParam::default(), 0.2, 0.01);
    let g = read_grads(&actor, &mut grads);
    let n = g.len();
    let p0 = actor.1.as_vec();
    let h = 1e-2f32;
    for k in 0..2 {
        let mut p = p0.clone();
        p[k] += h;
        actor.1.copy_from(&p);
        let up = loss_at(&actor);
        p[k] -= 2.0 * h;
        actor.1.copy_from(&p);
        let down = loss_at(&actor);
        actor.1.copy_from(&p0);
        let fd = (up - down) / (2.0 * h as f64);
        let analytic = g[n - 2 + k] as f64;
        assert!(
            (fd - analytic).abs() < 2e-3,
            "std param {k}: fd {fd} vs analytic {analytic}"
        );
    }
}

#[test]
fn value_loss_is_huber_and_clipping_takes_the_larger_error() {
    let dev = Dev::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let critic = build_critic::<2>(&dev, &mut rng);
    let inputs = [0.5f32, -0.5, 1.0, 2.0];
    let v = mlp_forward(&dev, &critic, inputs.to_vec());
    // Targets 1 and 20 away: Huber(δ = 10) gives ½·1 and 10·(20 − 5).
    let targets = [v[0] + 1.0, v[1] + 20.0];
    let batch = CriticBatch {
        inputs: &inputs,
        targets: &targets,
        old_values: &v,
    };
    let (_, plain) = value_loss(&dev, &critic, &batch, None, 10.0);
    assert!(close(plain, (0.5 + 150.0) / 2.0, 1e-4), "{plain}");
    // Old values far below: the clipped prediction (old + 0.2) is further from the target, and
    // the max picks it.
    let old = [v[0] - 5.0, v[1]];
    let batch = CriticBatch {
        inputs: &inputs,
        targets: &targets,
        old_values: &old,
    };
    let (_, clipped) = value_loss(&dev, &critic, &batch, Some(0.2), 10.0);
    let e0 = (targets[0] - (old[0] + 0.2)) as f64; // 5.8
    let want = (0.5 * e0 * e0 + 150.0) / 2.0;
    assert!(close(clipped, want, 1e-4), "{clipped} vs {want}");
}

#[test]
fn value_norm_tracks_the_returns_and_round_trips() {
    let mut vn = ValueNorm::default();
    let data: Vec<f64> = (0..1000).map(|i| 50.0 + (i % 10) as f64).collect();
    vn.update(&data);
    let (m, v) = vn.mean_var();
    // Debiasing makes one batch's statistics exact: mean 54.5, variance 8.25.
    assert!(close(m, 54.5, 1e-6) && close(v, 8.25, 1e-4), "{m} {v}");
    for x in [-3.0, 0.0, 54.5, 100.0] {
        assert!(close(vn.denormalize(vn.normalize(x)), x, 1e-9));
    }
    assert!(vn.normalize(54.5).abs() < 1e-9);
    // The variance floor keeps constant returns finite.
    let mut c = ValueNorm::default();
    c.update(&[3.0; 10]);
    assert!(close(c.mean_var().1, 1e-2, 1e-6));
}

#[test]
fn running_mean_std_merges_batches_like_one_batch() {
    let a: Vec<f64> = (0..40).map(|i| (i as f64).sin() * 3.0 + 1.0).collect();
    let b: Vec<f64> = (0..60).map(|i| (i as f64).cos() * 0.5 - 2.0).collect();
    let mut two = RunningMeanStd::new(2);
    two.update(&a);
    two.update(&b);
    let mut one = RunningMeanStd::new(2);
    one.update(&[a.clone(), b.clone()].concat());
    for i in 0..2 {
        assert!(close(two.mean[i], one.mean[i], 1e-6));
        assert!(close(two.var[i], one.var[i], 1e-6));
    }
    let all = [a, b].concat();
    let col: Vec<f64> = all.iter().step_by(2).copied().collect();
    let mean = col.iter().sum::<f64>() / col.len() as f64;
    assert!(close(one.mean[0], mean, 1e-5));
    let mut x = vec![mean, 1e9];
    one.normalize(&mut x);
    assert!(x[0].abs() < 1e-3 && x[1] == 10.0);
}

#[test]
fn orthogonal_init_has_orthonormal_rows_times_the_gain() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let w = crate::learn::nets::orthogonal(3, 5, 2.0, &mut rng);
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..5)
                .map(|c| w[i * 5 + c] as f64 * w[j * 5 + c] as f64)
                .sum();
            let want = if i == j { 4.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-5, "row {i}·{j} = {d}");
        }
    }
    let dev = Dev::default();
    let actor = build_actor::<3, 2>(&dev, 0.01, StdParam::default(), &mut rng);
    // Output layer gain 0.01: initial mean actions are tiny.
    let out = mlp_forward(&dev, &actor.0, vec![1.0, -1.0, 0.5]);
    assert!(out.iter().all(|x| x.abs() < 0.1));
    assert_eq!(
        read_params(&actor).len(),
        3 * 128 + 128 + 128 * 128 + 128 + 128 * 2 + 2 + 2
    );
}

#[test]
fn invalid_configurations_are_rejected_with_the_field_named() {
    let mut c = MappoConfig::default();
    assert!(c.validate().is_ok());
    c.actor_lr = f64::NAN;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("actor_lr"), "{e}");
    let c = MappoConfig {
        minibatches: 0,
        ..MappoConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("minibatches")
    );
    let bad: Result<MappoConfig, _> = serde_json::from_str(r#"{"actor_learning_rate": 1}"#);
    assert!(bad.is_err(), "unknown fields are rejected");
    let partial: MappoConfig = serde_json::from_str(r#"{"n_envs": 3}"#).unwrap();
    assert_eq!(partial.n_envs, 3);
    assert_eq!(partial.rollout_steps, 1000);
}

#[test]
fn the_plain_log_std_setting_is_exp_of_the_parameter() {
    let dev = Dev::default();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let std = StdParam::Exp { init_log_std: -0.5 };
    let actor = build_actor::<3, 2>(&dev, 0.01, std, &mut rng);
    assert_eq!(log_std_values(std, &actor.1.as_vec()), vec![-0.5, -0.5]);
    let obs = [0.1f32, 0.2, 0.3];
    let actions = [0.0f32, 0.1];
    let mean = mlp_forward(&dev, &actor.0, obs.to_vec());
    let m: Vec<f64> = mean.iter().map(|&x| x as f64).collect();
    let lp = gaussian_log_prob(&[0.0, 0.1], &m, &[-0.5, -0.5]) as f32;
    let batch = ActorBatch {
        obs: &obs,
        actions: &actions,
        old_log_prob: &[lp],
        advantages: &[1.0],
    };
    let (_, s) = actor_loss(&dev, &actor, 2, &batch, std, 0.2, 0.0);
    assert!(close(s.entropy, -1.0 + 2.0 * (0.5 + HALF_LN_2PI), 1e-5));
    assert!(
        s.approx_kl.abs() < 1e-5,
        "ratio 1 at the sampling parameters"
    );
}

/// The plain forward pass against dfdx's on one shipped policy's actors (trained weights and
/// biases), for random inputs as wide as the normalised observations get.
fn plain_forward_matches_dfdx<const O: usize, const A: usize, const S: usize>(
    dir: &std::path::Path,
) -> crate::Result<()> {
    use crate::learn::plain_mlp::PlainMlp;
    use rand::Rng;
    let dev = Dev::default();
    let w = crate::learn::checkpoint::load_policy_weights::<O, A>(
        &dev,
        &dir.join("policy.safetensors"),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (a, actor) in w.actors.iter().enumerate() {
        let Some(plain) = PlainMlp::from_mlp(&actor.0) else {
            eprintln!("no FMA on this CPU: the plain pass is not used, nothing to compare");
            return Ok(());
        };
        for i in 0..500 {
            let scale = [0.1f32, 1.0, 5.0][i % 3];
            let x: Vec<f32> = (0..O)
                .map(|_| scale * rng.gen_range(-3.0f32..3.0))
                .collect();
            let want = mlp_forward(&dev, &actor.0, x.clone());
            let got = plain.forward(&x);
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got),
                bits(&want),
                "{} agent {a} input {i}",
                dir.display()
            );
        }
        // Batches, as the trainer's rollouts evaluate them (one row per env).
        for rows in [2, 10, 16] {
            let x: Vec<f32> = (0..rows * O).map(|_| rng.gen_range(-3.0f32..3.0)).collect();
            let want = mlp_forward(&dev, &actor.0, x.clone());
            assert_eq!(
                f32_bits(&plain.forward_rows(&x)),
                f32_bits(&want),
                "{rows} rows"
            );
        }
    }
    // A critic of the task's state width (one output), with non-zero biases.
    let mut critic = crate::learn::nets::build_critic::<S>(&dev, &mut rng);
    let mut noise =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-0.5f32..0.5)).collect() };
    use dfdx::tensor::TensorFromVec;
    critic.0.0.bias = dev.tensor_from_vec(noise(128), (dfdx::shapes::Const::<128>,));
    critic.1.0.bias = dev.tensor_from_vec(noise(128), (dfdx::shapes::Const::<128>,));
    critic.2.bias = dev.tensor_from_vec(noise(1), (dfdx::shapes::Const::<1>,));
    let plain = PlainMlp::from_mlp(&critic).expect("the actors' pass ran, so this one does");
    for rows in [1, 3, 10] {
        let x: Vec<f32> = (0..rows * S).map(|_| rng.gen_range(-3.0f32..3.0)).collect();
        let want = mlp_forward(&dev, &critic, x.clone());
        assert_eq!(
            f32_bits(&plain.forward_rows(&x)),
            f32_bits(&want),
            "critic, {rows} rows"
        );
    }
    Ok(())
}

fn f32_bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|f| f.to_bits()).collect()
}

#[test]
fn the_plain_actor_forward_is_dfdx_s_bit_for_bit() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/policies");
    for task in crate::env::TaskId::DEEPSAFEMPC {
        let dir = root.join(task.name());
        crate::learn::dispatch_task!(task, plain_forward_matches_dfdx(&dir)).unwrap();
    }
}

#[test]
fn error_quantiles_are_nearest_rank_and_skip_what_is_not_finite() {
    use super::predictor_train::{CostVelocityError, ERROR_QUANTILE_LEVELS};
    let mut errors: Vec<f64> = (1..=1000).map(|i| i as f64 / 1000.0).collect();
    errors.push(f64::NAN);
    errors.reverse();
    let q = CostVelocityError::from_errors(errors);
    assert_eq!(q.rows, 1000);
    assert_eq!(q.quantiles.len(), ERROR_QUANTILE_LEVELS.len());
    assert_eq!(q.at(0.5), Some(0.5));
    assert_eq!(q.at(0.99), Some(0.99));
    assert_eq!(q.at(0.999), Some(0.999));
    assert_eq!(q.at(0.98), None, "only the levels it holds");
    assert!(CostVelocityError::from_errors(vec![]).quantiles.is_empty());
}
