//! Whole training runs on tiny budgets: checkpoints, resume, policies, transitions, learning.

use std::path::{Path, PathBuf};

use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::learn::checkpoint::{CHECKPOINT_FILE, POLICY_FILE};
use deepsafempc::learn::run::{TRANSITIONS_FILE, read_metrics};
use deepsafempc::learn::tensorfile::TensorFile;
use deepsafempc::learn::{
    IterationMetrics, LagrangianConfig, MappoConfig, TrainOptions, TransitionBuffer, load_policy,
    train,
};
use deepsafempc::safe::evaluate;

fn tmp(name: &str) -> PathBuf {
    // A path of its own that does not exist yet (the run creates it).
    tempfile::Builder::new()
        .prefix(&format!("dsm-test-{name}-"))
        .tempdir()
        .unwrap()
        .keep()
        .join("run")
}

fn tiny() -> MappoConfig {
    MappoConfig {
        n_envs: 2,
        rollout_steps: 50,
        epochs: 2,
        minibatches: 2,
        checkpoint_every: 1,
        transitions_cap: 150,
        ..MappoConfig::default()
    }
}

fn opts(task: TaskId, cfg: MappoConfig, steps: u64, dir: &Path, resume: bool) -> TrainOptions {
    TrainOptions {
        env: EnvConfig::new(task),
        cfg,
        seed: 7,
        total_steps: steps,
        out_dir: dir.to_path_buf(),
        resume,
    }
}

/// Metrics without the wall-clock fields.
fn comparable(m: &IterationMetrics) -> String {
    let mut v = serde_json::to_value(m).unwrap();
    for k in [
        "time_physics",
        "time_inference",
        "time_learning",
        "steps_per_second",
    ] {
        v.as_object_mut().unwrap().remove(k);
    }
    v.to_string()
}

#[test]
fn resuming_a_killed_run_gives_the_uninterrupted_result() {
    let cfg = MappoConfig {
        checkpoint_every: 2,
        ..tiny()
    };
    let full = tmp("full");
    train(
        &opts(TaskId::HalfCheetah2x3, cfg.clone(), 400, &full, false),
        &mut |_| {},
    )
    .unwrap();
    // "Killed" after 3 iterations: the last checkpoint is at iteration 2, so iteration 3 is redone.
    let part = tmp("part");
    train(
        &opts(TaskId::HalfCheetah2x3, cfg.clone(), 300, &part, false),
        &mut |_| {},
    )
    .unwrap();
    let cp = TensorFile::read(&part.join(CHECKPOINT_FILE)).unwrap();
    assert!(cp.meta("progress").unwrap().contains("\"iteration\":3"));
    // Put the iteration-2 checkpoint back, as if the process died before iteration 3's save.
    let two = tmp("two");
    train(
        &opts(TaskId::HalfCheetah2x3, cfg.clone(), 200, &two, false),
        &mut |_| {},
    )
    .unwrap();
    std::fs::copy(two.join(CHECKPOINT_FILE), part.join(CHECKPOINT_FILE)).unwrap();
    std::fs::copy(two.join(TRANSITIONS_FILE), part.join(TRANSITIONS_FILE)).unwrap();
    train(
        &opts(TaskId::HalfCheetah2x3, cfg, 400, &part, true),
        &mut |_| {},
    )
    .unwrap();

    let a = TensorFile::read(&full.join(CHECKPOINT_FILE)).unwrap();
    let b = TensorFile::read(&part.join(CHECKPOINT_FILE)).unwrap();
    let n = a.shape("actor.0").unwrap()[0];
    for name in [
        "actor.0",
        "actor.1",
        "actor.0.adam_m",
        "critic",
        "critic.adam_v",
    ] {
        let len = a.shape(name).unwrap()[0];
        assert_eq!(
            a.f32(name, len).unwrap(),
            b.f32(name, len).unwrap(),
            "{name}"
        );
    }
    assert!(n > 1000);
    let ma: Vec<String> = read_metrics(&full)
        .unwrap()
        .iter()
        .map(comparable)
        .collect();
    let mb: Vec<String> = read_metrics(&part)
        .unwrap()
        .iter()
        .map(comparable)
        .collect();
    assert_eq!(ma.len(), 4);
    assert_eq!(ma, mb, "metrics of the resumed run differ");
    let ta = TransitionBuffer::load(&full.join(TRANSITIONS_FILE)).unwrap();
    let tb = TransitionBuffer::load(&part.join(TRANSITIONS_FILE)).unwrap();
    assert_eq!(ta.len(), 150, "the buffer is capped");
    assert!(ta.iter().zip(tb.iter()).all(|(x, y)| x == y));
}

#[test]
fn a_saved_policy_loads_and_acts_like_the_trainer() {
    let dir = tmp("policy");
    let cfg = tiny();
    train(
        &opts(TaskId::Swimmer2x1, cfg, 100, &dir, false),
        &mut |_| {},
    )
    .unwrap();
    let p1 = load_policy(&dir).unwrap();
    let p2 = load_policy(&dir.join(CHECKPOINT_FILE)).unwrap();
    assert_eq!(p1.task(), TaskId::Swimmer2x1);
    assert_eq!(p1.env_steps(), 100);
    let mut env =
        deepsafempc::env::MultiAgentEnv::new(&EnvConfig::new(TaskId::Swimmer2x1)).unwrap();
    let mut obs = env.reset(Some(3)).obs;
    for _ in 0..20 {
        let a1 = p1.act(&obs).unwrap();
        let a2 = p2.act(&obs).unwrap();
        assert_eq!(a1, a2, "policy file and checkpoint disagree");
        assert_eq!(a1.len(), 2);
        obs = env.step(&a1).unwrap().obs;
    }
    // Evaluations are reproducible.
    let e1 = evaluate(
        p1.as_ref(),
        &EnvConfig::new(TaskId::Swimmer2x1),
        2,
        5,
        true,
        None,
    )
    .unwrap();
    let e2 = evaluate(
        p2.as_ref(),
        &EnvConfig::new(TaskId::Swimmer2x1),
        2,
        5,
        true,
        None,
    )
    .unwrap();
    assert_eq!(e1.mean_return, e2.mean_return);
    assert_eq!(e1.episodes.len(), 2);
    assert_eq!(e1.episodes[0].length, 1000);
    // Wrong task and bad observations are typed errors, not panics.
    assert!(
        evaluate(
            p1.as_ref(),
            &EnvConfig::new(TaskId::Ant2x4),
            1,
            0,
            true,
            None
        )
        .is_err()
    );
    assert!(p1.act(&[vec![f64::NAN; 10], vec![0.0; 10]]).is_err());
    assert!(p1.act(&[vec![0.0; 3]]).is_err());
}

#[test]
fn damaged_or_foreign_files_give_errors() {
    let dir = tmp("damaged");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join(POLICY_FILE);
    std::fs::write(&f, b"not a safetensors file").unwrap();
    let e = load_policy(&dir)
        .err()
        .expect("garbage must not load")
        .to_string();
    assert!(e.contains("policy.safetensors"), "{e}");
    assert!(load_policy(&dir.join("missing")).is_err());
    // Resuming where nothing was saved.
    let empty = tmp("empty");
    let r = train(
        &opts(TaskId::Swimmer2x1, tiny(), 100, &empty, true),
        &mut |_| {},
    );
    assert!(r.is_err());
}

#[test]
fn the_lagrange_multiplier_rises_while_the_cost_exceeds_the_limit() {
    // The gradient-ascent multiplier and the PID controller alike.
    for pid in [None, Some(deepsafempc::learn::PidGains::default())] {
        multiplier_rises(pid);
    }
}

fn multiplier_rises(pid: Option<deepsafempc::learn::PidGains>) {
    // A random Swimmer breaks its 0.049 m/s limit on some steps; with a limit of 0 the
    // multiplier can only grow.
    let dir = tmp("lagrange");
    let cfg = MappoConfig {
        rollout_steps: 200,
        transitions_cap: 0,
        lagrangian: Some(LagrangianConfig {
            cost_limit: 0.0,
            pid,
            ..LagrangianConfig::default()
        }),
        ..tiny()
    };
    let mut o = opts(TaskId::Swimmer2x1, cfg, 1200, &dir, false);
    o.env.max_episode_steps = Some(200);
    train(&o, &mut |_| {}).unwrap();
    let m = read_metrics(&dir).unwrap();
    let lambdas: Vec<f64> = m.iter().map(|m| m.lagrange_multiplier.unwrap()).collect();
    assert!(m.iter().all(|m| m.cost_value_loss.is_some()));
    let cost: f64 = m.iter().map(|m| m.episode_cost.unwrap_or(0.0)).sum();
    assert!(cost > 0.0, "the random Swimmer should pay some cost");
    assert!(
        lambdas.windows(2).all(|w| w[1] >= w[0]) && lambdas[lambdas.len() - 1] > 0.1,
        "{lambdas:?}"
    );
}

#[test]
fn a_short_training_run_increases_the_return() {
    // HalfCheetah on 200-step episodes: the first iterations score about −15, the last (seeded)
    // about 300; a clear margin below that must be crossed. Measured-value regression bound.
    let dir = tmp("learning");
    let cfg = MappoConfig {
        n_envs: 4,
        rollout_steps: 200,
        epochs: 5,
        minibatches: 4,
        actor_lr: 1e-3,
        checkpoint_every: 1000,
        transitions_cap: 0,
        ..MappoConfig::default()
    };
    let mut env = EnvConfig::new(TaskId::HalfCheetah2x3);
    env.max_episode_steps = Some(200);
    let o = TrainOptions {
        env,
        cfg,
        seed: 1,
        total_steps: 48_000,
        out_dir: dir.clone(),
        resume: false,
    };
    train(&o, &mut |_| {}).unwrap();
    let m = read_metrics(&dir).unwrap();
    let ret: Vec<f64> = m.iter().map(|m| m.episode_return.unwrap()).collect();
    let first = ret[..5].iter().sum::<f64>() / 5.0;
    let last = ret[ret.len() - 5..].iter().sum::<f64>() / 5.0;
    eprintln!("return over the first 5 iterations {first:.1}, last 5 {last:.1}");
    assert!(
        last > first + 150.0,
        "return {first:.1} -> {last:.1}: {ret:?}"
    );
}

#[test]
fn a_run_is_independent_of_the_learner_thread_count() {
    // The rollout runs each env on a worker of its own and the update each network's mini-batch
    // steps as a chain on its own; with a cost critic (four chains) the weights and every metric
    // must be those of one thread.
    let run_on = |threads: usize| {
        let dir = tmp(&format!("threads{threads}"));
        let cfg = MappoConfig {
            lagrangian: Some(LagrangianConfig::default()),
            ..tiny()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            train(
                &opts(TaskId::HalfCheetah2x3, cfg, 400, &dir, false),
                &mut |_| {},
            )
        })
        .unwrap();
        let metrics: Vec<String> = read_metrics(&dir).unwrap().iter().map(comparable).collect();
        (metrics, std::fs::read(dir.join(POLICY_FILE)).unwrap())
    };
    let one = run_on(1);
    assert_eq!(one.0.len(), 4);
    for threads in [2, 3] {
        let other = run_on(threads);
        assert_eq!(one.0, other.0, "{threads} threads");
        assert!(one.1 == other.1, "{threads} threads: the policies differ");
    }
}

#[test]
fn agents_of_unequal_sizes_train_and_act_on_their_own_actuators() {
    // The Humanoid's agents drive 9 and 8 actuators: both actors are 9 wide, agent 1's last
    // output unused. A run trains, its policy acts with each agent's own size, and evaluates.
    let dir = tmp("humanoid");
    let task = TaskId::Humanoid9And8;
    train(&opts(task, tiny(), 200, &dir, false), &mut |_| {}).unwrap();
    let policy = load_policy(&dir).unwrap();
    let mut env = deepsafempc::env::MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let obs = env.reset(Some(3)).obs;
    let act = policy.act(&obs).unwrap();
    let sizes: Vec<usize> = act.iter().map(Vec::len).collect();
    assert_eq!(sizes, vec![9, 8]);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let sampled: Vec<usize> = policy
        .sample(&obs, &mut rng)
        .unwrap()
        .iter()
        .map(Vec::len)
        .collect();
    assert_eq!(sampled, vec![9, 8]);
    env.step(&act).unwrap();
    let r = evaluate(&*policy, &EnvConfig::new(task), 1, 0, true, None).unwrap();
    assert_eq!(r.episodes.len(), 1);
}
