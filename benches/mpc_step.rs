//! MPC time per control step on the shipped policies and predictors, T = 1, 3, 10 (RTI) and
//! T = 10 with 5 SQP iterations, from states of a real episode.
//! `cargo bench --bench mpc_step`

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::{Predictor, load_policy};
use deepsafempc::mpc::{LimitKind, MpcController, MpcSettings, VelocityLimit};
use deepsafempc::safe::{LearnedDynamics, StatePolicy};

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/policies");
    for task in TaskId::ALL {
        let dir = root.join(task.name());
        let (Ok(policy), Ok(predictor)) = (load_policy(&dir), Predictor::load(&dir)) else {
            eprintln!("{}: no shipped policy + predictor, skipped", task.name());
            continue;
        };
        let mut env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
        // States from the policy's own episode (all above the limit: the filter is active).
        let mut states = vec![env.reset(Some(7)).state];
        for _ in 0..200 {
            let obs = env.observations();
            let s = env.step(&policy.act(&obs).unwrap()).unwrap();
            states.push(s.state);
        }
        let limit = VelocityLimit::new(
            LimitKind::from(env.spec().cost_velocity),
            env.spec().velocity_threshold,
        );
        let a_dim: usize = env.action_dims().iter().sum();
        let configs = [
            ("rti_T1", 1, true),
            ("rti_T3", 3, true),
            ("rti_T10", 10, true),
            ("sqp5_T10", 10, false),
        ];
        for (name, horizon, rti) in configs {
            let settings = MpcSettings {
                horizon,
                real_time_iteration: rti,
                ..MpcSettings::default()
            };
            let mut mpc = MpcController::new(settings, limit, env.state_dim(), a_dim).unwrap();
            let mut model = LearnedDynamics::new(predictor.clone());
            let mut sp = StatePolicy::deterministic(policy.as_ref(), env.n_agents());
            let mut i = 0;
            c.bench_function(&format!("mpc_step/{}/{name}", task.name()), |b| {
                b.iter(|| {
                    i = (i + 1) % states.len();
                    mpc.step(&mut model, &mut sp, &states[i]).unwrap()
                })
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
