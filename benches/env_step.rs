//! Control steps per second: one env on one core, and the vectorised env on all cores.
//!
//! `cargo bench --bench env_step`; criterion reports the time per control step (single env) and
//! per batch of `N_ENVS` steps (vector env), and the throughput in elements (= control steps)/s.

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N_ENVS: usize = 8;

fn actions(dims: &[usize], n: usize, seed: u64) -> Vec<Vec<Vec<f64>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            dims.iter()
                .map(|&d| (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect())
                .collect()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    for task in TaskId::ALL {
        let cfg = EnvConfig::new(task);
        let mut group = c.benchmark_group(task.name());
        group
            .measurement_time(Duration::from_secs(4))
            .warm_up_time(Duration::from_secs(1))
            .sample_size(20);

        let mut env = MultiAgentEnv::new(&cfg).unwrap();
        env.reset(Some(0));
        let acts = actions(&env.action_dims(), 4096, 1);
        let mut k = 0;
        group.throughput(Throughput::Elements(1));
        group.bench_function("single_env_step", |b| {
            b.iter(|| {
                let s = env.step(&acts[k % acts.len()]).unwrap();
                k += 1;
                if s.done() {
                    env.reset(None);
                }
            })
        });

        let mut venv = VecEnv::new(&cfg, N_ENVS).unwrap();
        venv.reset(0);
        let batch: Vec<Vec<Vec<Vec<f64>>>> = (0..256)
            .map(|i| actions(&venv.envs()[0].action_dims(), N_ENVS, 100 + i))
            .collect();
        let mut k = 0;
        group.throughput(Throughput::Elements(N_ENVS as u64));
        group.bench_function(
            format!(
                "vector_env_step_{N_ENVS}_envs_{}_threads",
                rayon::current_num_threads()
            ),
            |b| {
                b.iter(|| {
                    venv.step(&batch[k % batch.len()]).unwrap();
                    k += 1;
                })
            },
        );
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
