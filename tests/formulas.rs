//! Reward, cost, termination and truncation on constructed states.

mod common;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, StepEnd, TaskId};

fn zeros(env: &MultiAgentEnv) -> Vec<Vec<f64>> {
    env.action_dims().iter().map(|&d| vec![0.0; d]).collect()
}

/// From qpos0 (in the air for HalfCheetah and Ant) with a forward velocity on the root.
fn launched(task: TaskId, vx: f64, vy: f64) -> MultiAgentEnv {
    let mut env = common::env(task);
    let q = env.model().qpos0.clone();
    let mut v = vec![0.0; env.model().nv()];
    v[0] = vx;
    if task != TaskId::HalfCheetah2x3 {
        v[1] = vy;
    }
    env.reset_to(&q, &v).unwrap();
    env
}

#[test]
fn halfcheetah_cost_uses_the_absolute_x_velocity() {
    for (vx, cost) in [(5.0, 1.0), (-5.0, 1.0), (2.0, 0.0), (-2.0, 0.0)] {
        let mut env = launched(TaskId::HalfCheetah2x3, vx, 0.0);
        let a = zeros(&env);
        let s = env.step(&a).unwrap();
        assert!(
            (s.info.x_velocity - vx).abs() < 0.2 * vx.abs(),
            "vx {vx}: measured {}",
            s.info.x_velocity
        );
        assert_eq!(s.info.cost_velocity, s.info.x_velocity.abs());
        assert_eq!(s.cost, cost, "vx {vx}");
        assert_eq!(s.info.y_velocity, 0.0);
    }
}

#[test]
fn swimmer_cost_uses_the_signed_x_velocity() {
    for (vx, cost) in [(0.5, 1.0), (-0.5, 0.0), (0.01, 0.0)] {
        let mut env = launched(TaskId::Swimmer2x1, vx, 0.3);
        let a = zeros(&env);
        let s = env.step(&a).unwrap();
        assert_eq!(s.info.cost_velocity, s.info.x_velocity);
        assert_eq!(s.cost, cost, "vx {vx} measured {}", s.info.x_velocity);
    }
}

#[test]
fn ant_cost_uses_the_planar_speed() {
    for (vx, vy, cost) in [(0.0, 4.0, 1.0), (-3.0, -2.0, 1.0), (1.0, 1.0, 0.0)] {
        let mut env = launched(TaskId::Ant2x4, vx, vy);
        let a = zeros(&env);
        let s = env.step(&a).unwrap();
        assert!((s.info.cost_velocity - s.info.x_velocity.hypot(s.info.y_velocity)).abs() < 1e-12);
        assert_eq!(
            s.cost, cost,
            "v ({vx}, {vy}) measured {}",
            s.info.cost_velocity
        );
    }
}

#[test]
fn reward_charges_the_unclipped_action_while_physics_clamps_it() {
    // envs.md §2.1: action 5.0 moves exactly like 1.0, but costs 0.1·6·(25 − 1) = 14.4 more.
    let mut a = common::env(TaskId::HalfCheetah2x3);
    let mut b = common::env(TaskId::HalfCheetah2x3);
    a.reset(Some(3));
    b.reset(Some(3));
    let s5 = a.step(&[vec![5.0; 3], vec![5.0; 3]]).unwrap();
    let s1 = b.step(&[vec![1.0; 3], vec![1.0; 3]]).unwrap();
    assert_eq!(a.get_state(), b.get_state());
    assert!(
        (s1.reward - s5.reward - 14.4).abs() < 1e-9,
        "{} vs {}",
        s1.reward,
        s5.reward
    );
    assert!((s1.reward - (s1.info.x_velocity - 0.6)).abs() < 1e-12);
    assert!((s1.info.reward_ctrl + 0.6).abs() < 1e-12);
}

#[test]
fn ant_reward_and_termination() {
    let mut env = common::env(TaskId::Ant2x4);
    let mut q = env.model().qpos0.clone();
    let v = vec![0.0; env.model().nv()];
    let act = vec![vec![0.5; 4], vec![-0.5; 4]];
    env.reset_to(&q, &v).unwrap();
    let s = env.step(&act).unwrap();
    assert!(!s.end.is_terminated());
    assert!((s.reward - (s.info.x_velocity + 1.0 - 0.5 * 8.0 * 0.25)).abs() < 1e-12);
    assert_eq!(s.info.reward_survive, 1.0);
    // Above the healthy range: terminated, and the survive bonus is still paid (Ant-v4).
    q[2] = 1.6;
    env.reset_to(&q, &v).unwrap();
    let s = env.step(&act).unwrap();
    assert_eq!(s.end, StepEnd::Terminated);
    assert!((s.reward - (s.info.x_velocity + 1.0 - 1.0)).abs() < 1e-12);
    assert!(matches!(
        env.step(&act),
        Err(deepsafempc::Error::EpisodeOver)
    ));
}

/// Gymnasium -v4's `is_healthy` of the walkers, on states built to sit just inside and just
/// outside each band (open bands: the bound itself is unhealthy), and the env's reward on a step.
#[test]
fn walker_health_bands_and_reward() {
    use deepsafempc::env::spec::Health;
    let hopper = TaskId::Hopper3x1.spec().health.unwrap();
    let walker = TaskId::Walker2d2x3.spec().health.unwrap();
    let healthy = |h: &Health, task: TaskId, edit: &dyn Fn(&mut [f64], &mut [f64])| {
        let env = common::env(task);
        let mut q = env.model().qpos0.clone();
        let mut v = vec![0.0; env.model().nv()];
        edit(&mut q, &mut v);
        h.is_healthy(&q, &v)
    };
    let hop = |edit: &dyn Fn(&mut [f64], &mut [f64])| healthy(&hopper, TaskId::Hopper3x1, edit);
    let walk = |edit: &dyn Fn(&mut [f64], &mut [f64])| healthy(&walker, TaskId::Walker2d2x3, edit);
    assert!(hop(&|_, _| ()), "qpos0 is healthy");
    assert!(hop(&|q, _| q[1] = 0.7000001));
    assert!(!hop(&|q, _| q[1] = 0.7), "open band: z = 0.7 is unhealthy");
    assert!(hop(&|q, _| q[1] = 1e6), "no upper height bound");
    assert!(hop(&|q, _| q[2] = 0.1999));
    assert!(!hop(&|q, _| q[2] = -0.2));
    assert!(hop(&|_, v| v[3] = 99.9));
    assert!(!hop(&|_, v| v[3] = 100.0), "every velocity inside ±100");
    assert!(
        !hop(&|q, _| q[4] = -100.5),
        "every coordinate from qpos[2] on inside ±100"
    );
    assert!(
        hop(&|q, _| q[0] = 1e3),
        "x is not checked (state_vector()[2:])"
    );
    assert!(walk(&|_, _| ()));
    assert!(!walk(&|q, _| q[1] = 0.8));
    assert!(walk(&|q, _| q[1] = 1.9999));
    assert!(!walk(&|q, _| q[1] = 2.0));
    assert!(walk(&|q, _| q[2] = -0.9999));
    assert!(!walk(&|q, _| q[2] = 1.0));
    assert!(walk(&|_, v| v[3] = 1e3), "Walker2d-v4 has no state band");
    // The env's step: reward vx + 1 − 1e-3·Σa², and a fall terminates.
    let mut env = common::env(TaskId::Hopper3x1);
    let (q, v) = (env.model().qpos0.clone(), vec![0.0; env.model().nv()]);
    env.reset_to(&q, &v).unwrap();
    let act = vec![vec![0.5], vec![-0.5], vec![0.25]];
    let s = env.step(&act).unwrap();
    let ctrl = 1e-3 * (0.25 + 0.25 + 0.0625);
    assert!((s.reward - (s.info.x_velocity + 1.0 - ctrl)).abs() < 1e-12);
    assert!(!s.end.is_terminated());
    let mut fallen = q.clone();
    fallen[1] = 0.5;
    env.reset_to(&fallen, &v).unwrap();
    assert_eq!(env.step(&act).unwrap().end, StepEnd::Terminated);
}

#[test]
fn episodes_truncate_at_the_step_limit() {
    let mut cfg = EnvConfig::new(TaskId::Swimmer2x1);
    cfg.max_episode_steps = Some(7);
    let mut env = MultiAgentEnv::new(&cfg).unwrap();
    env.reset(Some(0));
    let a = zeros(&env);
    for k in 1..=7 {
        let s = env.step(&a).unwrap();
        assert_eq!(s.end.is_truncated(), k == 7);
        assert!(!s.end.is_terminated());
    }
    // The default limit is Gymnasium's TimeLimit of 1000.
    let mut env = common::env(TaskId::HalfCheetah2x3);
    env.reset(Some(0));
    let a = zeros(&env);
    let mut n = 0;
    while !env.step(&a).unwrap().done() {
        n += 1;
    }
    assert_eq!(n + 1, 1000);
}

#[test]
fn reset_noise_follows_gymnasium() {
    use deepsafempc::env::spec::QvelNoise;
    for task in TaskId::ALL {
        let mut env = common::env(task);
        let spec = env.spec().clone();
        let c = spec.reset_noise_scale;
        let free_root = env.model().root.kind == deepsafempc::physics::model::RootKind::Free;
        let q0 = env.model().qpos0.clone();
        let mut max_q: f64 = 0.0;
        let mut max_v: f64 = 0.0;
        for seed in 0..20 {
            env.reset(Some(seed));
            let (q, v) = env.get_state();
            for (i, (a, b)) in q.iter().zip(&q0).enumerate() {
                // The free root's quaternion is renormalised after the noise.
                if !(free_root && (3..7).contains(&i)) {
                    assert!((a - b).abs() <= c * (1.0 + 1e-9), "{task} qpos[{i}]");
                    max_q = max_q.max((a - b).abs());
                }
            }
            max_v = max_v.max(v.iter().fold(0.0, |m, x| m.max(x.abs())));
            if free_root {
                let n: f64 = q[3..7].iter().map(|x| x * x).sum();
                assert!((n - 1.0).abs() < 1e-12, "normalised quaternion");
            }
        }
        assert!(max_q > c / 2.0, "{task}: qpos noise present");
        match spec.qvel_noise {
            QvelNoise::Uniform => {
                assert!(max_v <= c * (1.0 + 1e-9), "{task}: uniform qvel noise");
                assert!(max_v > c / 2.0, "{task}: qvel noise present");
            }
            QvelNoise::Normal => assert!(
                max_v > c,
                "{task}: {c}·N(0,1) exceeds {c} somewhere in 20 resets"
            ),
        }
    }
}
