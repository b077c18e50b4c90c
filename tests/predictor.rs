//! The learned dynamics: exact Jacobians, training on real transitions, the file format, the
//! transitions format and the evaluation of predictors.

use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::predictor::{DenseLayer, PREDICTOR_HIDDEN};
use deepsafempc::learn::{
    Predictor, PredictorConfig, Transition, TransitionBuffer, YawSymmetry, evaluate_predictor,
    train_predictor,
};
use deepsafempc::mpc::{Dynamics, fd_linearize};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_predictor(
    task: TaskId,
    s: usize,
    a: usize,
    v: usize,
    angles: &[usize],
    seed: u64,
) -> Predictor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut layer = |i: usize, o: usize| DenseLayer {
        inputs: i,
        outputs: o,
        weight: (0..i * o).map(|_| rng.gen_range(-0.4..0.4)).collect(),
        bias: (0..o).map(|_| rng.gen_range(-0.1..0.1)).collect(),
    };
    let h = PREDICTOR_HIDDEN;
    let f = s + a + angles.len();
    let layers = vec![layer(f, h), layer(h, h), layer(h, s + v)];
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    let mut vec = |n: usize, lo: f64, hi: f64| (0..n).map(|_| rng.gen_range(lo..hi)).collect();
    Predictor {
        task,
        state_dim: s,
        action_dim: a,
        velocity_dim: v,
        angle_inputs: angles.to_vec(),
        layers,
        input_mean: vec(f, -0.5, 0.5),
        input_std: vec(f, 0.5, 2.0),
        output_mean: vec(s + v, -0.1, 0.1),
        output_std: vec(s + v, 0.1, 1.5),
        training: String::new(),
    }
}

#[test]
fn exact_jacobians_match_finite_differences() {
    for (task, s, a, v, angles) in [
        (TaskId::HalfCheetah2x3, 17, 6, 1, vec![1]),
        (TaskId::Swimmer2x1, 8, 2, 1, vec![0]),
        (TaskId::Ant2x4, 27, 8, 2, vec![]),
    ] {
        let mut p = random_predictor(task, s, a, v, &angles, 7);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut state: Vec<f64> = (0..s).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // A wound-up angle: the embedding must not care.
        for &i in &angles {
            state[i] += 4.0 * std::f64::consts::PI;
        }
        let action: Vec<f64> = (0..a).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let exact = p.linearize(&state, &action).unwrap();
        let fd = fd_linearize(&mut p, &state, &action, 1e-6).unwrap();
        let scale = exact
            .d_state
            .data
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(scale > 0.1, "a non-trivial Jacobian");
        assert!(
            exact.d_state.max_abs_diff(&fd.d_state) < 1e-6,
            "{task}: ∂/∂s"
        );
        assert!(
            exact.d_action.max_abs_diff(&fd.d_action) < 1e-6,
            "{task}: ∂/∂a"
        );
        assert_eq!(exact.prediction, fd.prediction);
        // The next state is s + Δ: the identity is on the diagonal of ∂s'/∂s.
        let mut shifted = state.clone();
        for &i in &angles {
            shifted[i] -= 2.0 * std::f64::consts::PI;
        }
        let (_, v1) = p.predict(&state, &action).unwrap();
        let (_, v2) = p.predict(&shifted, &action).unwrap();
        assert!((v1[0] - v2[0]).abs() < 1e-9, "a full turn changes nothing");
        let mut zero_net = p.clone();
        zero_net.layers[2].weight.iter_mut().for_each(|w| *w = 0.0);
        let lin = zero_net.linearize(&state, &action).unwrap();
        assert_eq!(lin.d_state.get(3, 3), 1.0);
        assert_eq!(lin.d_state.get(3, 4), 0.0);
    }
}

/// Random-action episodes of a task as a buffer.
fn record(task: TaskId, episodes: usize, steps: usize, seed: u64) -> TransitionBuffer {
    let mut config = EnvConfig::new(task);
    config.max_episode_steps = Some(steps);
    let mut env = MultiAgentEnv::new(&config).unwrap();
    let dims = env.action_dims();
    let mut buf = TransitionBuffer::new(task, env.state_dim(), dims.iter().sum(), usize::MAX);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kind = env.spec().cost_velocity;
    for e in 0..episodes {
        let mut state = env.reset(Some(seed + e as u64)).state;
        loop {
            let acts: Vec<Vec<f64>> = dims
                .iter()
                .map(|&d| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
                .collect();
            let step = env.step(&acts).unwrap();
            buf.push(Transition::from_step(&state, acts.concat(), &step, kind));
            if step.done() {
                break;
            }
            state = step.state;
        }
    }
    buf
}

#[test]
fn training_beats_the_mean_predictor_and_the_file_round_trips() {
    let task = TaskId::Swimmer2x1;
    let train = record(task, 6, 400, 11);
    let cfg = PredictorConfig {
        epochs: 25,
        ..PredictorConfig::default()
    };
    let mut epochs = 0;
    let t = train_predictor(&[train], &cfg, &mut |_| epochs += 1).unwrap();
    assert_eq!(epochs, t.curve.len());
    let first = &t.curve[0];
    let best = &t.curve[t.best_epoch - 1];
    assert!(best.val_loss < 0.5 * first.val_loss, "{first:?} → {best:?}");

    // Unseen episodes: one-step velocity error well below the velocity's own spread.
    let test = record(task, 2, 400, 99);
    let vx: Vec<f64> = test.iter().map(|t| t.velocity_components[0]).collect();
    let mean = vx.iter().sum::<f64>() / vx.len() as f64;
    let spread = (vx.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vx.len() as f64).sqrt();
    let e = evaluate_predictor(&t.predictor, &test, 5).unwrap();
    assert!(
        e.velocity_rmse < 0.5 * spread,
        "rmse {} vs spread {spread}",
        e.velocity_rmse
    );
    assert_eq!(e.open_loop.len(), 5);
    assert_eq!(e.open_loop[0].velocity_rmse, e.velocity_rmse);
    assert!(e.open_loop[4].rollouts < e.open_loop[0].rollouts);
    assert!(e.open_loop[4].state_rmse > e.open_loop[0].state_rmse);

    let dir = tempdir("predictor_roundtrip");
    let path = dir.join("p.safetensors");
    t.predictor.save(&path).unwrap();
    let back = Predictor::load(&path).unwrap();
    assert_eq!(back, t.predictor);
    let s = &test.iter().next().unwrap().state;
    let a = &test.iter().next().unwrap().action;
    assert_eq!(
        back.predict(s, a).unwrap(),
        t.predictor.predict(s, a).unwrap()
    );
    // Bad input is an error, not a panic.
    assert!(back.predict(&s[1..], a).is_err());
    let mut nan = s.clone();
    nan[0] = f64::NAN;
    assert!(back.predict(&nan, a).is_err());
}

fn tempdir(name: &str) -> std::path::PathBuf {
    tempfile::Builder::new()
        .prefix(&format!("dsm-predictor-{name}-"))
        .tempdir()
        .unwrap()
        .keep()
}

#[test]
fn damaged_predictor_files_give_typed_errors() {
    let dir = tempdir("predictor_damaged");
    let p = random_predictor(TaskId::HalfCheetah2x3, 17, 6, 1, &[1], 1);
    let good = dir.join("good.safetensors");
    p.save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    assert!(Predictor::load(&truncated).is_err());
    assert!(Predictor::load(&dir.join("missing.safetensors")).is_err());
    let mut bad = p.clone();
    bad.input_std[0] = 0.0;
    let zero_std = dir.join("zero_std.safetensors");
    bad.save(&zero_std).unwrap();
    let msg = Predictor::load(&zero_std).unwrap_err().to_string();
    assert!(msg.contains("std"), "{msg}");
    // A repeated angle index (a hand-edited file) is refused, not a panic later.
    let mut twice = random_predictor(TaskId::HalfCheetah2x3, 17, 6, 1, &[1, 1], 1);
    twice.training.clear();
    let repeated = dir.join("repeated.safetensors");
    twice.save(&repeated).unwrap();
    let msg = Predictor::load(&repeated).unwrap_err().to_string();
    assert!(msg.contains("repeats"), "{msg}");
    // A transitions file is not a predictor.
    let tr = dir.join("transitions.safetensors");
    record(TaskId::Swimmer2x1, 1, 20, 0)
        .save(&tr, "rapier")
        .unwrap();
    let msg = Predictor::load(&tr).unwrap_err().to_string();
    assert!(msg.contains("not a deepsafempc predictor"), "{msg}");
}

#[test]
fn transitions_keep_signed_components_and_refuse_format_1() {
    let dir = tempdir("transitions_v2");
    let buf = record(TaskId::Ant2x4, 1, 30, 5);
    assert_eq!(buf.velocity_dim, 2);
    let path = dir.join("t.safetensors");
    buf.save(&path, "rapier").unwrap();
    let back = TransitionBuffer::load(&path).unwrap();
    assert_eq!(back.len(), buf.len());
    for (a, b) in back.iter().zip(buf.iter()) {
        assert_eq!(a, b);
        let speed = a.velocity_components[0].hypot(a.velocity_components[1]);
        assert!((speed - a.velocity).abs() < 1e-12);
    }
    // Rewrite the metadata as format 1: refused with a message saying what to do.
    let mut bytes = std::fs::read(&path).unwrap();
    let tag = b"transitions/2";
    let at = bytes.windows(tag.len()).position(|w| w == tag).unwrap();
    bytes[at + tag.len() - 1] = b'1';
    let old = dir.join("old.safetensors");
    std::fs::write(&old, &bytes).unwrap();
    let msg = TransitionBuffer::load(&old).unwrap_err().to_string();
    assert!(
        msg.contains("format 1") && msg.contains("re-record"),
        "{msg}"
    );
}

#[test]
fn a_predictor_fits_every_robots_transitions() {
    // The network's widths are fixed per robot at compile time (state + actions + embedded
    // angles in, state + cost-velocity components out): every robot's buffer must fit its own.
    for task in TaskId::one_per_robot() {
        let buf = record(task, 20, 100, 5);
        let cfg = PredictorConfig {
            epochs: 2,
            ..PredictorConfig::default()
        };
        let t =
            train_predictor(&[buf], &cfg, &mut |_| {}).unwrap_or_else(|e| panic!("{task}: {e}"));
        assert_eq!(t.curve.len(), 2, "{task}");
        let s = MultiAgentEnv::new(&EnvConfig::new(task))
            .unwrap()
            .reset(Some(1))
            .state;
        let n: usize = MultiAgentEnv::new(&EnvConfig::new(task))
            .unwrap()
            .action_dims()
            .iter()
            .sum();
        let (next, v) = t.predictor.predict(&s, &vec![0.1; n]).unwrap();
        assert_eq!(next.len(), s.len(), "{task}");
        assert!(v.iter().chain(&next).all(|x| x.is_finite()), "{task}");
    }
}

#[test]
fn an_older_buffers_actions_are_clamped_to_what_the_physics_applied() {
    // Earlier builds recorded the proposed action where the filter passed it: rows outside the
    // ctrlrange, as `record` writes them (uniform ±1 draws on the Humanoid's ±0.4 motors).
    // Clamping gives the action the step ran with, counts the rows it changed, and changes
    // nothing the second time.
    let task = TaskId::Humanoid9And8;
    let env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let mut buf = record(task, 1, 30, 2);
    let before = buf.clone();
    let changed = buf.clamp_to_applied(&env).unwrap();
    assert!(changed > 0 && changed <= buf.len(), "{changed}");
    for (a, b) in buf.iter().zip(before.iter()) {
        assert!(a.action.iter().all(|x| (-0.4..=0.4).contains(x)));
        assert_eq!(a.action, env.applied_action(&b.action));
        assert_eq!((&a.state, &a.next_state), (&b.state, &b.next_state));
    }
    assert_eq!(
        buf.clamp_to_applied(&env).unwrap(),
        0,
        "clamping twice changes nothing"
    );
    // A buffer of another shape is refused, not truncated.
    let ant = MultiAgentEnv::new(&EnvConfig::new(TaskId::Ant2x4)).unwrap();
    let msg = buf.clamp_to_applied(&ant).unwrap_err().to_string();
    assert!(msg.contains("transitions"), "{msg}");
}

#[test]
fn a_yaw_turned_swimmer_transition_is_the_step_the_physics_takes_from_the_turned_state() {
    // The Swimmer is the one task whose dynamics are yaw-symmetric; the others (gravity in the
    // plane of a vertical planar root, a free root's quaternion, body quantities) are not.
    for task in TaskId::ALL {
        let env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
        assert_eq!(
            YawSymmetry::of(&env).is_some(),
            task == TaskId::Swimmer2x1,
            "{task}"
        );
    }
    // Rows of a random-action run, each turned by a yaw, against the physics stepped from the
    // turned state with the same action: the same next state, velocities and cost.
    let task = TaskId::Swimmer2x1;
    let buf = record(task, 2, 60, 11);
    let mut env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let sym = YawSymmetry::of(&env).unwrap();
    let kind = env.spec().cost_velocity;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut worst, mut costs_flipped) = (0.0f64, 0);
    for t in buf.iter().step_by(7) {
        let phi = rng.gen_range(-3.2..3.2);
        let turned = sym.rotate(t, phi).unwrap();
        env.reset(Some(0));
        let (qpos, qvel) = env.generalized_from_state(&turned.state).unwrap();
        env.set_state(&qpos, &qvel).unwrap();
        let step = env
            .step(&env.split_joint_action(&t.action).unwrap())
            .unwrap();
        let truth = Transition::from_step(&turned.state, t.action.clone(), &step, kind);
        for (a, b) in turned.next_state.iter().zip(&truth.next_state) {
            worst = worst.max((a - b).abs());
        }
        worst = worst.max((turned.velocity - truth.velocity).abs());
        worst = worst.max((turned.y_velocity.unwrap() - truth.y_velocity.unwrap()).abs());
        assert_eq!(turned.velocity_components, vec![turned.velocity]);
        assert_eq!(turned.cost, truth.cost);
        costs_flipped += (turned.cost != t.cost) as usize;
    }
    assert!(
        worst < 1e-9,
        "turned rows differ from the physics by {worst}"
    );
    assert!(
        costs_flipped > 0,
        "some turn moves a step across the threshold"
    );
    // A row of an earlier build's file has no y velocity to turn.
    let mut old = buf.iter().next().unwrap().clone();
    old.y_velocity = None;
    assert!(sym.rotate(&old, 0.3).is_none());
}

#[test]
fn yaw_copies_train_only_where_the_robot_and_the_rows_allow_them() {
    let cfg = PredictorConfig {
        epochs: 2,
        yaw_copies: 2,
        ..PredictorConfig::default()
    };
    let plain = PredictorConfig {
        yaw_copies: 0,
        ..cfg.clone()
    };
    let swimmer = record(TaskId::Swimmer2x1, 20, 100, 5);
    let with = train_predictor(std::slice::from_ref(&swimmer), &cfg, &mut |_| {}).unwrap();
    let without = train_predictor(std::slice::from_ref(&swimmer), &plain, &mut |_| {}).unwrap();
    // Three times the training rows, the same held-out rows.
    assert_eq!(
        (with.train_rows, with.val_rows),
        (3 * without.train_rows, without.val_rows)
    );
    assert_ne!(with.predictor.layers, without.predictor.layers);
    // At 0 the setting leaves the JSON (and so every earlier configuration's hash) unchanged.
    assert!(
        !serde_json::to_string(&plain)
            .unwrap()
            .contains("yaw_copies")
    );
    // Refused on a robot without the symmetry, and on rows without their y velocity.
    let cheetah = record(TaskId::HalfCheetah2x3, 20, 100, 5);
    let msg = train_predictor(&[cheetah], &cfg, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(msg.contains("yaw-symmetric"), "{msg}");
    let mut old = TransitionBuffer::new(TaskId::Swimmer2x1, swimmer.state_dim, 2, usize::MAX);
    for t in swimmer.iter() {
        old.push(Transition {
            y_velocity: None,
            ..t.clone()
        });
    }
    let msg = train_predictor(&[old], &cfg, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(msg.contains("y velocity"), "{msg}");
    assert!(
        PredictorConfig {
            yaw_copies: 65,
            ..plain
        }
        .validate()
        .is_err()
    );
}

#[test]
fn backfill_gives_an_earlier_buffer_the_y_velocity_the_steps_had() {
    // A Swimmer buffer as an earlier build wrote it (no y velocity), backfilled by replay: each
    // row gets the y velocity its step recorded, and the replay reproduces the record.
    let task = TaskId::Swimmer2x1;
    let recorded = record(task, 2, 50, 4);
    let mut old = TransitionBuffer::new(task, recorded.state_dim, 2, usize::MAX);
    for t in recorded.iter() {
        old.push(Transition {
            y_velocity: None,
            ..t.clone()
        });
    }
    let mut env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let deviation = old.backfill_y_velocity(&mut env).unwrap();
    assert!(deviation < 1e-9, "{deviation}");
    for (a, b) in old.iter().zip(recorded.iter()) {
        assert!((a.y_velocity.unwrap() - b.y_velocity.unwrap()).abs() < 1e-9);
    }
    // The file keeps the column, and a buffer with a row lacking it writes none.
    let dir = tempdir("backfill");
    old.save(&dir.join("t.safetensors"), "rapier").unwrap();
    let back = TransitionBuffer::load(&dir.join("t.safetensors")).unwrap();
    assert!(back.iter().all(|t| t.y_velocity.is_some()));
    old.push(Transition {
        y_velocity: None,
        ..recorded.iter().next().unwrap().clone()
    });
    old.save(&dir.join("mixed.safetensors"), "rapier").unwrap();
    let mixed = TransitionBuffer::load(&dir.join("mixed.safetensors")).unwrap();
    assert!(mixed.iter().all(|t| t.y_velocity.is_none()));
    // Another task's env cannot replay the rows.
    let mut ant = MultiAgentEnv::new(&EnvConfig::new(TaskId::Ant2x4)).unwrap();
    assert!(old.backfill_y_velocity(&mut ant).is_err());
    // Where the row holds the y velocity already (the Ant's planar-speed components) or the
    // root has no y slide (HalfCheetah), it is read off, not replayed.
    for (task, env) in [
        (TaskId::Ant2x4, &mut ant),
        (TaskId::HalfCheetah2x3, &mut env_of(TaskId::HalfCheetah2x3)),
    ] {
        let recorded = record(task, 1, 40, 6);
        let mut old =
            TransitionBuffer::new(task, recorded.state_dim, recorded.action_dim, usize::MAX);
        for t in recorded.iter() {
            old.push(Transition {
                y_velocity: None,
                ..t.clone()
            });
        }
        assert_eq!(old.backfill_y_velocity(env).unwrap(), 0.0, "{task}");
        for (a, b) in old.iter().zip(recorded.iter()) {
            assert_eq!(a.y_velocity, b.y_velocity, "{task}");
        }
    }
}

fn env_of(task: TaskId) -> MultiAgentEnv {
    MultiAgentEnv::new(&EnvConfig::new(task)).unwrap()
}

#[test]
fn a_buffer_whose_shapes_do_not_fit_its_task_is_refused_before_its_rows_are_read() {
    // A file declaring a state narrower than the task's (the Swimmer's heading, which the fit
    // reads as sin/cos, is entry 0 of 8) must give a typed error, not an index panic; so must
    // buffers of two tasks trained together.
    let mut narrow = TransitionBuffer::new(TaskId::Swimmer2x1, 0, 2, usize::MAX);
    for _ in 0..400 {
        narrow.push(Transition {
            state: vec![],
            action: vec![0.1, -0.1],
            next_state: vec![],
            velocity: 0.0,
            velocity_components: vec![0.0],
            cost: 0.0,
            terminated: false,
            y_velocity: Some(0.0),
        });
    }
    let cfg = PredictorConfig {
        epochs: 1,
        ..PredictorConfig::default()
    };
    let msg = train_predictor(&[narrow], &cfg, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(msg.contains("do not fit swimmer-2x1"), "{msg}");
    let (swimmer, cheetah) = (
        record(TaskId::Swimmer2x1, 2, 100, 1),
        record(TaskId::HalfCheetah2x3, 2, 100, 1),
    );
    let msg = train_predictor(&[swimmer, cheetah], &cfg, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("halfcheetah-2x3") && msg.contains("do not fit"),
        "{msg}"
    );
}
