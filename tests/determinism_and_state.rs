//! Seeded determinism, state get/set round trips, and the vectorised env.

mod common;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_actions(env: &MultiAgentEnv, seed: u64, n: usize) -> Vec<Vec<Vec<f64>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            env.action_dims()
                .iter()
                .map(|&d| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
                .collect()
        })
        .collect()
}

/// Steps on past a termination (the walkers fall under random actions within a few dozen
/// steps), as the reference generator does: these tests are about the physics' state.
fn step_on(env: &mut MultiAgentEnv, a: &[Vec<f64>]) -> deepsafempc::env::Step {
    let s = env.step(a).unwrap();
    if s.end.is_terminated() {
        env.continue_episode();
    }
    s
}

fn run(task: TaskId, seed: u64, n: usize) -> Vec<(Vec<Vec<f64>>, f64, f64)> {
    let mut env = common::env(task);
    env.reset(Some(seed));
    let acts = random_actions(&env, seed, n);
    let mut out = Vec::new();
    for a in &acts {
        let s = env.step(a).unwrap();
        out.push((s.obs.clone(), s.reward, s.cost));
        if s.done() {
            break;
        }
    }
    out
}

#[test]
fn same_seed_same_episode_other_seed_other_episode() {
    for task in TaskId::ALL {
        let a = run(task, 7, 60);
        let b = run(task, 7, 60);
        let c = run(task, 8, 60);
        assert_eq!(a, b, "{task}: same seed must reproduce bit for bit");
        assert_ne!(a, c, "{task}: another seed must differ");
    }
}

#[test]
fn set_state_round_trips_and_restores_the_future() {
    for task in TaskId::ALL {
        let mut env = common::env(task);
        env.reset(Some(11));
        let acts = random_actions(&env, 3, 40);
        for a in &acts[..20] {
            step_on(&mut env, a);
        }
        let (q, v) = env.get_state();
        let future: Vec<f64> = acts[20..]
            .iter()
            .map(|a| step_on(&mut env, a).reward)
            .collect();
        // Restore into a fresh env: same future, whatever the history.
        let mut other = common::env(task);
        other.reset(Some(99));
        step_on(&mut other, &acts[0]);
        other.set_state(&q, &v).unwrap();
        let (q2, v2) = other.get_state();
        for (x, y) in q.iter().zip(&q2).chain(v.iter().zip(&v2)) {
            assert!((x - y).abs() < 1e-12, "{task}: round trip {x} vs {y}");
        }
        let replay: Vec<f64> = acts[20..]
            .iter()
            .map(|a| step_on(&mut other, a).reward)
            .collect();
        // A third env restored to the same state must agree with the second bit for bit.
        let mut third = common::env(task);
        third.reset(Some(5));
        third.set_state(&q, &v).unwrap();
        let again: Vec<f64> = acts[20..]
            .iter()
            .map(|a| step_on(&mut third, a).reward)
            .collect();
        assert_eq!(replay, again, "{task}: two restores of one state");
        // Against the run that was never restored: the restore resets the constraint solver's
        // warm start to MuJoCo's reset value, so the two agree to the solver's tolerance. The
        // first step's reward is left out where the velocity differences the torso's frame
        // (the Ant): a restore evaluates the kinematics at the restored state, where a running
        // episode holds them where its last step's final forward evaluation left them, as
        // MuJoCo's `set_state` and `mj_step` do.
        let skip = usize::from(!matches!(
            env.spec().velocity_point,
            deepsafempc::env::VelocityPoint::RootSlides(..)
        ));
        for (x, y) in future.iter().zip(&replay).skip(skip) {
            assert!(
                (x - y).abs() < 1e-6 * (1.0 + y.abs()),
                "{task}: restored future {x} vs {y}"
            );
        }
    }
}

#[test]
fn without_warm_start_every_step_is_a_function_of_the_state_alone() {
    use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv};
    use deepsafempc::physics::RapierSettings;
    for task in TaskId::ALL {
        let mut cfg = EnvConfig::new(task);
        cfg.backend = BackendKind::Rapier(RapierSettings::default().with_warmstart(false));
        let mut env = MultiAgentEnv::new(&cfg).unwrap();
        env.reset(Some(4));
        let acts = random_actions(&env, 8, 35);
        for a in &acts[..20] {
            step_on(&mut env, a);
        }
        let (q, v) = env.get_state();
        let mut future: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for a in &acts[20..] {
            step_on(&mut env, a);
            future.push(env.get_state());
        }
        let mut other = MultiAgentEnv::new(&cfg).unwrap();
        other.reset(Some(123));
        other.set_state(&q, &v).unwrap();
        for (a, expected) in acts[20..].iter().zip(&future) {
            step_on(&mut other, a);
            assert_eq!(
                &other.get_state(),
                expected,
                "{task}: restored future differs"
            );
        }
    }
}

#[test]
fn ant_state_uses_a_w_first_unit_quaternion() {
    let mut env = common::env(TaskId::Ant2x4);
    let mut q = env.model().qpos0.clone();
    let v = vec![
        0.0, 0.0, 0.0, 0.3, -0.2, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ];
    let half = 0.3f64;
    q[3..7].copy_from_slice(&[half.cos(), 0.0, 0.0, half.sin()]); // yaw 0.6 rad
    env.reset_to(&q, &v).unwrap();
    let (q2, v2) = env.get_state();
    for i in 0..7 {
        assert!((q[i] - q2[i]).abs() < 1e-12, "qpos[{i}]");
    }
    // qvel[3..6] is the angular velocity in the body frame (MuJoCo's free joint).
    for i in 3..6 {
        assert!(
            (v[i] - v2[i]).abs() < 1e-12,
            "qvel[{i}] {} vs {}",
            v[i],
            v2[i]
        );
    }
}

#[test]
fn vector_env_is_independent_of_the_thread_count() {
    let cfg = EnvConfig::new(TaskId::HalfCheetah2x3);
    let collect = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut venv = VecEnv::new(&cfg, 4).unwrap();
            venv.reset(5);
            let acts: Vec<Vec<Vec<Vec<f64>>>> = (0..30)
                .map(|k| {
                    (0..4)
                        .map(|e| random_actions(&venv.envs()[e], 100 * k + e as u64, 1).remove(0))
                        .collect()
                })
                .collect();
            let mut out = Vec::new();
            for a in &acts {
                for r in venv.step(a).unwrap() {
                    out.push((r.step.reward, r.step.obs.clone()));
                }
            }
            out
        })
    };
    let one = collect(1);
    let two = collect(2);
    assert_eq!(one, two);
    // Copies are seeded differently (seed + 1000·i).
    assert_ne!(one[0].1, one[1].1);
}

#[test]
fn vector_env_resets_finished_episodes() {
    let mut cfg = EnvConfig::new(TaskId::Swimmer2x1);
    cfg.max_episode_steps = Some(3);
    let mut venv = VecEnv::new(&cfg, 2).unwrap();
    venv.reset(0);
    let a = vec![vec![vec![0.1], vec![-0.1]]; 2];
    for k in 1..=4 {
        let r = venv.step(&a).unwrap();
        assert_eq!(r[0].next_episode.is_some(), k == 3, "step {k}");
        assert_eq!(r[0].step.end.is_truncated(), k == 3);
    }
}

#[test]
fn the_same_arrays_and_metadata_write_the_same_bytes() {
    use deepsafempc::learn::tensorfile::{TensorFile, TensorFileWriter};
    // Each writer's metadata map iterates in its own order; the files must not.
    let dir = common::scratch_dir("tensorfile-bytes");
    let write = |name: &str| {
        let mut w = TensorFileWriter::default();
        w.f64(
            "weights",
            &[2, 3],
            vec![0.5, -1.0, 2.0, 1e-300, f64::MAX, 3.25],
        );
        w.f32("bias", &[3], vec![1.0, -0.0, 7.5]);
        for k in 0..12 {
            w.meta(
                &format!("key{k}"),
                format!("{{\"value\": {k}, \"text\": \"é\\n\"}}"),
            );
        }
        let path = dir.join(name);
        w.write_atomic(&path).unwrap();
        path
    };
    let (a, b) = (write("a.safetensors"), write("b.safetensors"));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let f = TensorFile::read(&a).unwrap();
    assert_eq!(
        f.meta("key7").unwrap(),
        "{\"value\": 7, \"text\": \"é\\n\"}"
    );
    assert_eq!(f.f64("weights", 6).unwrap()[4], f64::MAX);
    std::fs::remove_dir_all(&dir).ok();
}
