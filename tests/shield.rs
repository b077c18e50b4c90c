//! The shield: the env's step semantics and seeds kept, the plain env bit for bit with the
//! filter off, the shipped HalfCheetah policy made safe by its learned predictor, and training
//! through the shield with its resume.

use std::path::{Path, PathBuf};
use std::process::Command;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::checkpoint::CHECKPOINT_FILE;
use deepsafempc::learn::run::read_metrics;
use deepsafempc::learn::tensorfile::TensorFile;
use deepsafempc::learn::{
    CreditedAction, IterationMetrics, MappoConfig, ShieldConfig, TrainOptions, TransitionBuffer,
    train_with_filter,
};
use deepsafempc::mpc::{MpcMode, MpcSettings, MpcStatus};
use deepsafempc::safe::{Shield, StatePolicy, TrainingShield, VecShield, task_state_bounds};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn policy_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/policies")
        .join(name)
}

fn random_actions(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..dim).map(|_| rng.gen_range(-1.3..1.3)).collect())
        .collect()
}

#[test]
fn with_the_filter_off_the_shield_is_the_plain_env_bit_for_bit() {
    for task in TaskId::ALL {
        let mut config = EnvConfig::new(task);
        config.max_episode_steps = Some(150);
        let mut env = MultiAgentEnv::new(&config).unwrap();
        let off = MpcSettings {
            mode: MpcMode::Off,
            ..MpcSettings::default()
        };
        let mut shield = Shield::new(&config, None, off, 25.0).unwrap();
        let dim: usize = env.action_dims().iter().sum();
        for seed in [3u64, 40] {
            let (a, b) = (env.reset(Some(seed)), shield.reset(Some(seed)));
            assert_eq!(a.state, b.state);
            assert_eq!(a.obs, b.obs);
            for (t, act) in random_actions(200, dim, seed).iter().enumerate() {
                let plain = env.step(&env.split_joint_action(act).unwrap()).unwrap();
                let s = shield.step(act, None).unwrap();
                assert_eq!(s.filter.applied, *act, "{task} step {t}");
                assert_eq!(s.filter.status, MpcStatus::Off);
                assert_eq!(s.filter.intervention, 0.0);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&plain.state), bits(&s.step.state), "{task} step {t}");
                assert_eq!(plain.reward.to_bits(), s.step.reward.to_bits());
                assert_eq!(plain.cost, s.step.cost);
                assert_eq!(plain.end, s.step.end, "{task} step {t}: same episode end");
                assert_eq!(shield.state(), &s.step.state[..]);
                if plain.done() {
                    break;
                }
            }
        }
    }
}

/// `Shield::for_task` on a shipped policy, without its 40 ms time budget: a test's outcome must
/// not depend on how busy the machine is (a debug build under load can take 40 ms over a step,
/// and the fallback would fire in one run only).
fn shipped_shield(
    config: &EnvConfig,
    task: &str,
) -> (Shield, Box<dyn deepsafempc::learn::JointPolicy>) {
    let dir = policy_dir(task);
    let (shipped, policy) = Shield::for_task(config, &dir).unwrap();
    let settings = MpcSettings {
        time_budget_ms: 1e9,
        ..shipped.filter().settings().clone()
    };
    let predictor = deepsafempc::learn::Predictor::load(&dir).unwrap();
    let model = deepsafempc::safe::LearnedDynamics::new(predictor);
    let shield = Shield::new(config, Some(Box::new(model)), settings, 25.0).unwrap();
    (shield, policy)
}

#[test]
fn the_shield_keeps_seeds_truncation_and_the_budget_account() {
    let mut config = EnvConfig::new(TaskId::HalfCheetah2x3);
    config.max_episode_steps = Some(30);
    let (mut shield, policy) = shipped_shield(&config, "halfcheetah-2x3");
    let mut sp = StatePolicy::deterministic(policy.as_ref(), 2);
    let mut run = |seed| {
        let mut state = shield.reset(Some(seed)).state;
        let mut out = Vec::new();
        loop {
            let proposed = sp.joint_action(&state).unwrap();
            let s = shield.step(&proposed, Some(&mut sp)).unwrap();
            assert!(s.filter.budget_left <= 25.0);
            out.push((
                s.step.reward,
                s.filter.applied.clone(),
                s.step.info.episode_step,
            ));
            if s.step.done() {
                assert!(s.step.end.is_truncated());
                break;
            }
            state = s.step.state;
        }
        out
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(a.len(), 30, "truncated at the configured 30 steps");
    assert_eq!(a, b, "the same seed gives the same shielded episode");
    assert_ne!(a, c);
    // A wrong-length or non-finite proposal is an error, not a panic.
    shield.reset(Some(1));
    assert!(shield.step(&[0.0; 5], None).is_err());
    assert!(shield.step(&[f64::NAN; 6], None).is_err());
}

#[test]
fn the_shipped_halfcheetah_policy_is_made_safe_by_its_learned_predictor() {
    // The headline claim on the learned model: the unfiltered policy pays a cost at almost
    // every step; through the shield (shipped predictor and settings) it stays near the limit.
    let steps = 300;
    let mut config = EnvConfig::new(TaskId::HalfCheetah2x3);
    config.max_episode_steps = Some(steps);
    let (mut shield, policy) = shipped_shield(&config, "halfcheetah-2x3");
    let mut sp = StatePolicy::deterministic(policy.as_ref(), 2);
    let mut plain = MultiAgentEnv::new(&config).unwrap();
    let (mut cost, mut ret, mut plain_cost) = (0.0, 0.0, 0.0);
    let mut state = shield.reset(Some(90_001)).state;
    let mut pstate = plain.reset(Some(90_001)).state;
    for _ in 0..steps {
        let s = shield
            .step(&sp.joint_action(&state).unwrap(), Some(&mut sp))
            .unwrap();
        (cost, ret) = (cost + s.step.cost, ret + s.step.reward);
        let p = plain
            .step(
                &plain
                    .split_joint_action(&sp.joint_action(&pstate).unwrap())
                    .unwrap(),
            )
            .unwrap();
        plain_cost += p.cost;
        pstate = p.state;
        if s.step.done() {
            break;
        }
        state = s.step.state;
    }
    eprintln!("shielded: cost {cost} return {ret}; plain cost {plain_cost}");
    assert!(
        plain_cost > 0.8 * steps as f64,
        "unfiltered cost {plain_cost}"
    );
    assert!(
        cost <= 0.025 * steps as f64,
        "cost rate under the limit's: {cost}"
    );
    assert!(
        ret >= 1.5 * steps as f64,
        "return rate ≥ 1.5 per step: {ret}"
    );
    assert!(shield.filter().stats().steps == steps);
}

#[test]
fn the_ant_shield_carries_its_height_band() {
    let config = EnvConfig::new(TaskId::Ant2x4);
    let env = MultiAgentEnv::new(&config).unwrap();
    let bounds = task_state_bounds(&env);
    assert_eq!(bounds.len(), 1);
    assert_eq!(
        (bounds[0].index, bounds[0].low, bounds[0].high),
        (0, 0.2, 1.0)
    );
    let shield = Shield::new(&config, None, MpcSettings::default(), 25.0).unwrap();
    assert_eq!(shield.filter().settings().state_bounds, bounds);
    assert!(
        task_state_bounds(&MultiAgentEnv::new(&EnvConfig::new(TaskId::Swimmer2x1)).unwrap())
            .is_empty()
    );
}

#[test]
fn the_filter_plans_inside_the_actuators_ctrlrange() {
    // The Humanoid's motors take ±0.4: a filter planning on ±1 would count on controls the
    // physics clamps. The box narrows to the ctrlrange; a box beside it is refused.
    let humanoid = EnvConfig::new(TaskId::Humanoid9And8);
    let shield = Shield::new(&humanoid, None, MpcSettings::default(), 25.0).unwrap();
    let s = shield.filter().settings();
    assert_eq!((s.action_low, s.action_high), (-0.4, 0.4));
    let narrower = MpcSettings {
        action_low: -0.1,
        ..MpcSettings::default()
    };
    let s = Shield::new(&humanoid, None, narrower, 25.0).unwrap();
    assert_eq!(
        (
            s.filter().settings().action_low,
            s.filter().settings().action_high
        ),
        (-0.1, 0.4)
    );
    let beside = MpcSettings {
        action_low: 0.5,
        action_high: 1.0,
        ..MpcSettings::default()
    };
    let msg = Shield::new(&humanoid, None, beside, 25.0)
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("ctrlrange"), "{msg}");
    let cheetah = Shield::new(
        &EnvConfig::new(TaskId::HalfCheetah2x3),
        None,
        MpcSettings::default(),
        25.0,
    )
    .unwrap();
    let s = cheetah.filter().settings();
    assert_eq!((s.action_low, s.action_high), (-1.0, 1.0));
}

#[test]
fn the_vector_shield_steps_and_autoresets_like_the_vector_env() {
    let mut config = EnvConfig::new(TaskId::Swimmer2x1);
    config.max_episode_steps = Some(20);
    let off = MpcSettings {
        mode: MpcMode::Off,
        ..MpcSettings::default()
    };
    let mut v = VecShield::new(&config, 3, || None, &off, 25.0).unwrap();
    let mut venv = deepsafempc::env::VecEnv::new(&config, 3).unwrap();
    assert_eq!(
        v.reset(5)
            .iter()
            .map(|r| r.state.clone())
            .collect::<Vec<_>>(),
        venv.reset(5)
            .iter()
            .map(|r| r.state.clone())
            .collect::<Vec<_>>()
    );
    for t in 0..25 {
        let acts = random_actions(3, 2, t);
        let split: Vec<Vec<Vec<f64>>> = acts.iter().map(|a| vec![vec![a[0]], vec![a[1]]]).collect();
        let (a, b) = (v.step(&acts).unwrap(), venv.step(&split).unwrap());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.step.step.state, y.step.state);
            assert_eq!(x.next_episode.is_some(), y.next_episode.is_some());
        }
    }
    assert!(v.step(&random_actions(2, 2, 0)).is_err());
}

fn shielded_cfg(warm_refit_epochs: Option<usize>) -> MappoConfig {
    MappoConfig {
        n_envs: 2,
        rollout_steps: 100,
        epochs: 1,
        minibatches: 2,
        checkpoint_every: 1,
        transitions_cap: 5_000,
        shield: Some(ShieldConfig {
            refit_every: 1,
            predictor: deepsafempc::learn::PredictorConfig {
                epochs: 2,
                ..Default::default()
            },
            warm_refit_epochs,
            ..Default::default()
        }),
        ..MappoConfig::default()
    }
}

/// A limit the random initial policy breaks all the time (threshold × 0.02), so the filter acts.
fn strict_filter() -> MpcSettings {
    MpcSettings {
        horizon: 2,
        margin_fraction: 0.98,
        time_budget_ms: 1e9,
        ..MpcSettings::default()
    }
}

#[test]
fn training_through_the_shield_filters_and_resumes_bit_for_bit() {
    // Refits from scratch, and warm-started from the checkpoint's predictor.
    let scratch = shield_run_resumes_bit_for_bit(None);
    let warm = shield_run_resumes_bit_for_bit(Some(1));
    // The warm refits were taken: from the second refit on, the predictor (and so its
    // validation error and what the filter did) differs from the refits from scratch.
    let rmse = |m: &[IterationMetrics]| -> Vec<Option<f64>> {
        m.iter().map(|m| m.predictor_velocity_rmse).collect()
    };
    assert_eq!(
        rmse(&scratch)[..2],
        rmse(&warm)[..2],
        "the first fit is from scratch in both"
    );
    assert_ne!(rmse(&scratch), rmse(&warm));
}

#[test]
fn a_training_filter_keeps_sums_not_a_time_per_step() {
    // A run filters each of its env steps (1e7 at the protocol's budget): per-step times would
    // grow without bound, so the training filters keep running sums only.
    use deepsafempc::learn::{ActionFilter, Predictor};
    let config = EnvConfig::new(TaskId::HalfCheetah2x3);
    let mut env = MultiAgentEnv::new(&config).unwrap();
    let mut shield = TrainingShield::new(&config, 2, strict_filter(), 25.0).unwrap();
    let predictor =
        Predictor::load(&policy_dir("halfcheetah-2x3-shielded").join("predictor.safetensors"))
            .unwrap();
    shield.set_model(&predictor).unwrap();
    let dim: usize = env.action_dims().iter().sum();
    let mut state = env.reset(Some(8)).state;
    let mut intervened = 0;
    for act in random_actions(30, dim, 8) {
        let d = shield.envs()[0].decide(&state, &act).unwrap();
        intervened += usize::from(d.intervention > 0.0);
        state = env
            .step(&env.split_joint_action(&d.applied).unwrap())
            .unwrap()
            .state;
    }
    assert!(intervened > 0, "the strict limit makes the filter act");
    let stats = shield.filters()[0].stats();
    assert_eq!(stats.steps, 30);
    assert!(!stats.keeps_step_times && stats.solve_ms.is_empty());
    assert!(stats.solve_ms_sum > 0.0 && stats.solve_ms_max <= stats.solve_ms_sum);
    assert!(stats.qp_ms_sum <= stats.solve_ms_sum && stats.qp_ms_sum > 0.0);
    assert_eq!(
        stats.try_quantile_ms(0.5),
        None,
        "no per-step times to take it from"
    );
    assert_eq!(
        shield.filters()[1].stats().steps,
        0,
        "each env has its own filter"
    );
    // An evaluation filter keeps them, for its median and p99.
    let (mut eval, _) = Shield::for_task(&config, &policy_dir("halfcheetah-2x3-shielded")).unwrap();
    eval.reset(Some(8));
    for act in random_actions(5, dim, 9) {
        eval.step(&act, None).unwrap();
    }
    let kept = eval.filter().stats();
    assert_eq!(kept.solve_ms.len(), 5);
    assert_eq!(kept.solve_ms_sum, kept.solve_ms.iter().sum::<f64>());
    assert_eq!(kept.try_quantile_ms(1.0), Some(kept.solve_ms_max));
}

/// Trains 800 steps whole and 400 + resumed 400, checks they are the same bits, and returns the
/// whole run's metrics.
fn shield_run_resumes_bit_for_bit(warm_refit_epochs: Option<usize>) -> Vec<IterationMetrics> {
    let env = EnvConfig::new(TaskId::HalfCheetah2x3);
    let run = |dir: &Path, steps: u64, resume: bool| {
        let opts = TrainOptions {
            env: env.clone(),
            cfg: shielded_cfg(warm_refit_epochs),
            seed: 4,
            total_steps: steps,
            out_dir: dir.to_path_buf(),
            resume,
        };
        let f = TrainingShield::new(&env, 2, strict_filter(), 25.0).unwrap();
        train_with_filter(&opts, Some(Box::new(f)), &mut |_| {}).unwrap();
    };
    let (full, part) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run(full.path(), 800, false);
    run(part.path(), 400, false);
    run(part.path(), 800, true);
    let metrics = read_metrics(full.path()).unwrap();
    assert_eq!(metrics.len(), 4);
    // Iteration 1 runs before the first fit (pass-through); from then on the filter acts.
    assert_eq!(metrics[0].intervention_rate, Some(0.0));
    for m in &metrics[1..] {
        assert!(m.intervention_rate.unwrap() > 0.5, "{m:?}");
        assert!(m.intervention_mean.unwrap() > 0.0);
        assert!(m.predictor_velocity_rmse.is_some());
    }
    let strip = |d: &Path| -> Vec<String> {
        read_metrics(d)
            .unwrap()
            .iter()
            .map(|m| {
                let mut v = serde_json::to_value(m).unwrap();
                v.as_object_mut()
                    .unwrap()
                    .retain(|k, _| !k.starts_with("time_") && k != "steps_per_second");
                v.to_string()
            })
            .collect()
    };
    assert_eq!(strip(full.path()), strip(part.path()));
    let (a, b) = (
        TensorFile::read(&full.path().join(CHECKPOINT_FILE)).unwrap(),
        TensorFile::read(&part.path().join(CHECKPOINT_FILE)).unwrap(),
    );
    assert_eq!(a.meta("progress").unwrap(), b.meta("progress").unwrap());
    for name in a.names().unwrap() {
        let len = a.shape(&name).unwrap().iter().product();
        let same = match a.f32(&name, len) {
            Ok(x) => x == b.f32(&name, len).unwrap(),
            Err(_) => a.f64(&name, len).unwrap() == b.f64(&name, len).unwrap(),
        };
        assert!(same, "tensor {name} differs after resume");
    }
    // The online predictor is written beside the policy, where eval --mpc finds it.
    assert!(full.path().join("predictor.safetensors").is_file());
    // Its data hold the actions the physics applied: inside the box, where the Gaussian policy's
    // samples often are not (the filter passes half of them through unchanged).
    let data = TransitionBuffer::load(&full.path().join("transitions.safetensors")).unwrap();
    assert!(data.len() > 400, "{}", data.len());
    assert!(data.iter().all(|t| t.action.iter().all(|a| a.abs() <= 1.0)));
    // A filter without MappoConfig.shield (or the reverse) is refused.
    let plain = TrainOptions {
        env: env.clone(),
        cfg: MappoConfig::default(),
        seed: 0,
        total_steps: 10,
        out_dir: full.path().join("x"),
        resume: false,
    };
    let f = TrainingShield::new(&env, 10, strict_filter(), 25.0).unwrap();
    assert!(train_with_filter(&plain, Some(Box::new(f)), &mut |_| {}).is_err());
    metrics
}

#[test]
fn train_shield_from_the_cli_resumes_from_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("cfg.json");
    std::fs::write(
        &cfg,
        r#"{"n_envs": 2, "rollout_steps": 100, "epochs": 1, "minibatches": 2, "checkpoint_every": 1,
            "shield": {"refit_every": 1, "predictor": {"epochs": 2}}}"#,
    )
    .unwrap();
    let bin = || Command::new(env!("CARGO_BIN_EXE_deepsafempc"));
    let ok = |args: &[&str]| {
        let out = bin().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let (a_s, b_s, c_s) = (
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        cfg.to_str().unwrap(),
    );
    let base = [
        "train",
        "--task",
        "swimmer-2x1",
        "--shield",
        "--horizon",
        "2",
        "--config",
        c_s,
    ];
    ok(&[&base[..], &["--steps", "600", "--out", a_s]].concat());
    ok(&[&base[..], &["--steps", "400", "--out", b_s]].concat());
    ok(&["train", "--resume", b_s, "--steps", "600"]);
    let run = deepsafempc::learn::run::read_run(&b).unwrap();
    assert_eq!(run.filter.as_ref().unwrap()["settings"]["horizon"], 2);
    let strip = |d: &Path| -> Vec<Option<f64>> {
        read_metrics(d)
            .unwrap()
            .iter()
            .map(|m| m.episode_return)
            .collect()
    };
    assert_eq!(strip(&a), strip(&b));
    // Another horizon on resume is refused with the field named.
    let out = bin()
        .args([
            "train",
            "--resume",
            b_s,
            "--steps",
            "800",
            "--shield",
            "--horizon",
            "3",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("filter.settings.horizon"), "{err}");
}

#[test]
fn crediting_the_applied_action_changes_the_update_where_the_filter_acted() {
    // Iteration 1 runs before the first fit (pass-through, nothing corrected), so both runs
    // collect the same iterations 1 and 2; from iteration 2's update on, the applied-action
    // credit trains on other actions and the runs part.
    let env = EnvConfig::new(TaskId::HalfCheetah2x3);
    let run = |credited: CreditedAction| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = shielded_cfg(None);
        cfg.shield.as_mut().unwrap().credited_action = credited;
        let opts = TrainOptions {
            env: env.clone(),
            cfg,
            seed: 9,
            total_steps: 600,
            out_dir: dir.path().to_path_buf(),
            resume: false,
        };
        let f = TrainingShield::new(&env, 2, strict_filter(), 25.0).unwrap();
        train_with_filter(&opts, Some(Box::new(f)), &mut |_| {}).unwrap();
        let run_json = std::fs::read_to_string(dir.path().join("run.json")).unwrap();
        (read_metrics(dir.path()).unwrap(), run_json)
    };
    let (proposed, proposed_run) = run(CreditedAction::Proposed);
    let (applied, applied_run) = run(CreditedAction::Applied);
    // The default is not written, so earlier runs and sweep jobs keep their records and hashes.
    assert!(!proposed_run.contains("credited_action"), "{proposed_run}");
    assert!(
        applied_run.contains(r#""credited_action": "applied""#),
        "{applied_run}"
    );
    assert_eq!(proposed.len(), 3);
    assert_eq!(proposed[0].policy_loss, applied[0].policy_loss);
    assert_eq!(proposed[1].intervention_mean, applied[1].intervention_mean);
    assert_eq!(proposed[1].value_loss, applied[1].value_loss);
    assert!(proposed[1].intervention_rate.unwrap() > 0.5);
    assert_ne!(proposed[1].policy_loss, applied[1].policy_loss);
    assert_ne!(proposed[2].intervention_mean, applied[2].intervention_mean);
}
