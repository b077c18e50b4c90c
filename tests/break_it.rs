//! Tests that try to break it: mutated URDFs and sidecars, truncated and bit-flipped
//! safetensors (policies, checkpoints, transitions, predictors), malformed configuration and
//! action JSON. Every case must come back as a value or a typed error: a panic fails the test,
//! an abort kills it. Cases are generated from fixed seeds, so a run is reproducible; the
//! counts below are what the book's Hardening chapter reports.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use deepsafempc::env::{AssetSource, EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::{
    MappoConfig, Predictor, PredictorConfig, TrainOptions, TransitionBuffer, load_policy, train,
};
use deepsafempc::mpc::MpcSettings;
use deepsafempc::physics::RobotModel;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

/// Counts outcomes by name, so that a run shows that the mutations reach both sides (a model
/// that still loads and runs, and one that is refused).
fn tally(what: &'static str) {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    static COUNTS: Mutex<BTreeMap<&'static str, usize>> = Mutex::new(BTreeMap::new());
    let mut c = COUNTS.lock().unwrap_or_else(|e| e.into_inner());
    *c.entry(what).or_default() += 1;
    eprintln!("outcomes so far: {c:?}");
}

/// Cases per property (each `proptest!` block below states its own).
fn config(cases: u32, seed: u64) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        ..Config::default()
    }
}

fn scratch(tag: &str) -> PathBuf {
    common::scratch_dir(&format!("break-{tag}"))
}

/// A copy of the shipped assets with `file` replaced by `text`.
fn assets_with(file: &str, text: &str) -> PathBuf {
    let dir = scratch("assets");
    for entry in std::fs::read_dir(common::assets_dir()).unwrap() {
        let p = entry.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::write(dir.join(file), text).unwrap();
    dir
}

/// Loads the model; when it loads, builds the task on it and steps it with extreme actions.
/// Returns whether the model loaded (the mutation kept it valid).
fn load_and_run(dir: &Path, stem: &str, task: TaskId) -> bool {
    let loaded = RobotModel::load_sidecar(dir.join(format!("{stem}.sim.json"))).is_ok();
    tally(if loaded {
        "model loaded"
    } else {
        "model refused"
    });
    if loaded {
        let mut cfg = EnvConfig::new(task);
        cfg.assets = AssetSource::Dir(dir.to_path_buf());
        if let Ok(mut env) = MultiAgentEnv::new(&cfg) {
            env.reset(Some(1));
            let nu = env.model().nu();
            for k in 0..5 {
                let a = vec![if k % 2 == 0 { 1e6 } else { -1e6 }; nu];
                if let Ok(s) = env.step_global(&a) {
                    assert!(s.obs.iter().flatten().all(|x| x.is_finite()));
                    if s.done() {
                        break;
                    }
                } else {
                    break;
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(dir);
    loaded
}

const TASKS: [(TaskId, &str, &str); 3] = [
    (TaskId::HalfCheetah2x3, "half_cheetah", "half_cheetah.urdf"),
    (TaskId::Swimmer2x1, "swimmer", "swimmer.urdf"),
    (TaskId::Ant2x4, "ant", "ant.urdf"),
];

/// Replacements for a number in a text file.
const BAD_NUMBERS: [&str; 10] = [
    "nan", "-1", "1e400", "-inf", "abc", "", "1e-300", "-0", "0", "1e30",
];

/// One textual mutation: truncate, delete a line, duplicate a line, replace the k-th number,
/// or (URDF) point a joint's parent at another link (cycles, self-loops, orphans).
fn mutate_text(text: &str, op: usize, a: usize, b: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match op % 5 {
        0 => text[..text
            .char_indices()
            .nth(a % text.len())
            .map_or(0, |(i, _)| i)]
            .to_string(),
        1 => {
            let i = a % lines.len();
            lines
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != i)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
        }
        2 => {
            let i = a % lines.len();
            let mut v = lines.clone();
            v.insert(i, lines[i]);
            v.join("\n")
        }
        3 => {
            let re_numbers: Vec<(usize, usize)> = number_spans(text);
            if re_numbers.is_empty() {
                return text.to_string();
            }
            let (s, e) = re_numbers[a % re_numbers.len()];
            format!(
                "{}{}{}",
                &text[..s],
                BAD_NUMBERS[b % BAD_NUMBERS.len()],
                &text[e..]
            )
        }
        _ => {
            let links: Vec<&str> = text
                .split("<link name=\"")
                .skip(1)
                .filter_map(|s| s.split('"').next())
                .collect();
            let parents: Vec<usize> = text
                .match_indices("<parent link=\"")
                .map(|(i, _)| i)
                .collect();
            if links.is_empty() || parents.is_empty() {
                return text.to_string();
            }
            let at = parents[a % parents.len()] + "<parent link=\"".len();
            let end = at + text[at..].find('"').unwrap();
            format!("{}{}{}", &text[..at], links[b % links.len()], &text[end..])
        }
    }
}

/// Byte spans of the numbers in a text (digits with sign, point and exponent).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let mut s = i;
            if s > 0 && b[s - 1] == b'-' {
                s -= 1;
            }
            let mut e = i;
            while e < b.len() && (b[e].is_ascii_digit() || b".eE-+".contains(&b[e])) {
                e += 1;
            }
            out.push((s, e));
            i = e;
        } else {
            i += 1;
        }
    }
    out
}

/// Runs `cases` generated cases of `body` (which says whether its case loaded) from a fixed
/// seed and returns (cases run, cases that loaded): the counts the Hardening chapter reports.
fn run_counted<S: Strategy>(
    cases: u32,
    seed: u64,
    strategy: S,
    body: impl Fn(S::Value) -> bool,
) -> (usize, usize) {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let (run, loaded) = (AtomicUsize::new(0), AtomicUsize::new(0));
    proptest::test_runner::TestRunner::new(config(cases, seed))
        .run(&strategy, |v| {
            run.fetch_add(1, Ordering::Relaxed);
            if body(v) {
                loaded.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    (run.into_inner(), loaded.into_inner())
}

#[test]
fn mutated_urdfs_give_errors_not_panics() {
    let strategy = (0usize..3, 0usize..5, any::<usize>(), any::<usize>());
    let counts = run_counted(96, 1, strategy, |(t, op, a, b)| {
        let (task, stem, file) = TASKS[t];
        let text = std::fs::read_to_string(common::assets_dir().join(file)).unwrap();
        let dir = assets_with(file, &mutate_text(&text, op, a, b));
        load_and_run(&dir, stem, task)
    });
    eprintln!("mutated URDFs: {counts:?} (cases, loaded)");
    both_outcomes(counts, 96);
}

/// Every leaf of a JSON value, by path (object keys and array indices).
fn leaves(v: &serde_json::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                path.push(k.clone());
                out.push(path.clone());
                leaves(x, path, out);
                path.pop();
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                out.push(path.clone());
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// Replaces (or removes, for `how == 0`) the value at `path` with a hostile one.
fn mutate_json(root: &mut serde_json::Value, path: &[String], how: usize) {
    use serde_json::json;
    let bad = [
        json!(null),
        json!("x"),
        json!(-1),
        json!(0),
        json!(1e308),
        json!(-1e308),
        json!([]),
        json!({}),
        json!(true),
        json!(1e-320),
        json!(u64::MAX),
    ];
    let (last, parents) = path.split_last().unwrap();
    let mut node = root;
    for p in parents {
        node = match node {
            serde_json::Value::Object(m) => m.get_mut(p).unwrap(),
            serde_json::Value::Array(a) => &mut a[p.parse::<usize>().unwrap()],
            _ => unreachable!(),
        };
    }
    match node {
        serde_json::Value::Object(m) if how == 0 => {
            m.remove(last);
        }
        serde_json::Value::Array(a) if how == 0 => {
            a.remove(last.parse::<usize>().unwrap());
        }
        serde_json::Value::Object(m) => {
            m.insert(last.clone(), bad[how % bad.len()].clone());
        }
        serde_json::Value::Array(a) => {
            a[last.parse::<usize>().unwrap()] = bad[how % bad.len()].clone();
        }
        _ => unreachable!(),
    }
}

fn mutated(json_text: &str, pick: usize, how: usize) -> String {
    let mut v: serde_json::Value = serde_json::from_str(json_text).unwrap();
    let mut all = Vec::new();
    leaves(&v, &mut Vec::new(), &mut all);
    let path = all[pick % all.len()].clone();
    mutate_json(&mut v, &path, how);
    serde_json::to_string_pretty(&v).unwrap()
}

#[test]
fn mutated_sidecars_give_errors_not_panics() {
    let strategy = (
        0usize..3,
        any::<usize>(),
        0usize..12,
        any::<usize>(),
        any::<bool>(),
    );
    let counts = run_counted(192, 2, strategy, |(t, pick, how, cut, truncate)| {
        let (task, stem, _) = TASKS[t];
        let file = format!("{stem}.sim.json");
        let text = std::fs::read_to_string(common::assets_dir().join(&file)).unwrap();
        let text = if truncate {
            text[..cut % text.len()].to_string()
        } else {
            mutated(&text, pick, how)
        };
        let dir = assets_with(&file, &text);
        load_and_run(&dir, stem, task)
    });
    eprintln!("mutated sidecars: {counts:?} (cases, loaded)");
    both_outcomes(counts, 192);
}

/// Every case ran, and the fixed-seed mutations reached both outcomes: some damaged files are
/// refused and some still load (and are then used, which the case itself checks). How many of
/// each is a property of the seed, not of the loader, so it is not pinned.
fn both_outcomes((cases, loaded): (usize, usize), expected: usize) {
    assert_eq!(cases, expected, "every case ran");
    assert!(
        loaded > 0 && loaded < cases,
        "{loaded} of {cases} loaded: the mutations must reach both the refusal and the use"
    );
}

/// One trained-run folder (policy, checkpoint, transitions) and a shipped predictor, made once.
fn artefacts() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("run");
        let cfg = MappoConfig {
            n_envs: 2,
            rollout_steps: 50,
            epochs: 1,
            minibatches: 2,
            transitions_cap: 100,
            ..MappoConfig::default()
        };
        let opts = TrainOptions {
            env: EnvConfig::new(TaskId::Swimmer2x1),
            cfg,
            seed: 3,
            total_steps: 100,
            out_dir: dir.clone(),
            resume: false,
        };
        train(&opts, &mut |_| {}).unwrap();
        let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("assets/policies/swimmer-2x1/predictor.safetensors");
        std::fs::copy(shipped, dir.join("predictor.safetensors")).unwrap();
        dir
    })
}

/// Damages `bytes`: truncation, bit flips, or a rewritten header length.
fn damage(bytes: &[u8], how: usize, a: usize, b: u64) -> Vec<u8> {
    let mut v = bytes.to_vec();
    match how % 3 {
        0 => v.truncate(a % v.len()),
        1 => {
            for k in 0..(1 + (b % 8) as usize) {
                let i = (a.wrapping_add(k.wrapping_mul(7919))) % v.len();
                v[i] ^= 1 << ((b >> (3 * k)) % 8);
            }
        }
        _ => v[..8].copy_from_slice(&b.to_le_bytes()),
    }
    v
}

/// Loads a damaged copy of `file` from the run folder with `load`; what loads is then used.
/// Damages `file` of a trained run and uses what still loads; returns whether it loaded (the
/// policy only; other files report `false`).
fn load_damaged(file: &str, how: usize, a: usize, b: u64) -> bool {
    let mut loaded = false;
    let src = artefacts();
    let dir = scratch("damaged");
    for f in std::fs::read_dir(src).unwrap() {
        let p = f.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
    // The policy damaged is a shipped one, so that its bytes, and so which damage still loads,
    // are fixed (the small run above is trained while other tests run, and the load count of
    // its damaged copies moved between 24 and 25 from run to run).
    let original = if file == "policy.safetensors" {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("assets/policies/swimmer-2x1/policy.safetensors")
    } else {
        src.join(file)
    };
    let bytes = std::fs::read(original).unwrap();
    std::fs::write(dir.join(file), damage(&bytes, how, a, b)).unwrap();
    let env = common::env(TaskId::Swimmer2x1);
    match file {
        "policy.safetensors" => {
            let p = load_policy(&dir);
            tally(if p.is_ok() {
                "policy loaded"
            } else {
                "policy refused"
            });
            if let Ok(p) = p {
                loaded = true;
                let obs: Vec<Vec<f64>> = env.obs_dims().iter().map(|&d| vec![0.5; d]).collect();
                // A policy that loads acts with finite actions of its agents' sizes, or says why
                // not: never a silent NaN.
                match p.act(&obs) {
                    Ok(actions) => {
                        let dims: Vec<usize> = actions.iter().map(Vec::len).collect();
                        assert_eq!(dims, env.action_dims(), "{how} {a} {b}");
                        assert!(
                            actions.iter().flatten().all(|x| x.is_finite()),
                            "{actions:?}"
                        );
                    }
                    Err(e) => assert!(!e.to_string().is_empty()),
                }
            }
        }
        "transitions.safetensors" => {
            if let Ok(t) = TransitionBuffer::load(&dir.join(file)) {
                // Every row it holds has the declared shape.
                assert_eq!(t.iter().count(), t.len());
                for row in t.iter() {
                    assert_eq!(
                        (row.state.len(), row.next_state.len()),
                        (t.state_dim, t.state_dim)
                    );
                    assert_eq!(row.action.len(), t.action_dim);
                    assert_eq!(row.velocity_components.len(), t.velocity_dim);
                }
            }
        }
        "predictor.safetensors" => {
            if let Ok(p) = Predictor::load(&dir.join(file)) {
                // A predictor that loads predicts states of its own size, or says why not.
                match p.predict(&vec![0.0; p.state_dim], &vec![0.0; p.action_dim]) {
                    Ok((next, v)) => {
                        assert_eq!((next.len(), v.len()), (p.state_dim, p.velocity_dim));
                    }
                    Err(e) => assert!(!e.to_string().is_empty()),
                }
            }
        }
        _ => {
            // The checkpoint: resuming without extending the budget loads and validates it.
            let opts = TrainOptions {
                env: EnvConfig::new(TaskId::Swimmer2x1),
                cfg: deepsafempc::learn::run::read_run(&dir).unwrap().config,
                seed: 3,
                total_steps: 100,
                out_dir: dir.clone(),
                resume: true,
            };
            // Resuming either succeeds (and leaves a policy that loads) or names what is wrong.
            match train(&opts, &mut |_| {}) {
                Ok(_) => assert!(load_policy(&dir).is_ok(), "a resumed run left no policy"),
                Err(e) => assert!(!e.to_string().is_empty()),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    loaded
}

#[test]
fn damaged_policy_files_give_errors_not_panics() {
    let counts = run_counted(
        64,
        3,
        (0usize..3, any::<usize>(), any::<u64>()),
        |(how, a, b)| load_damaged("policy.safetensors", how, a, b),
    );
    eprintln!("damaged policies: {counts:?} (cases, loaded)");
    both_outcomes(counts, 64);
}

proptest! {
    #![proptest_config(config(64, 3))]
    #[test]
    fn damaged_checkpoints_give_errors_not_panics(how in 0usize..3, a in any::<usize>(), b in any::<u64>()) {
        load_damaged("checkpoint.safetensors", how, a, b);
    }
    #[test]
    fn damaged_transitions_give_errors_not_panics(how in 0usize..3, a in any::<usize>(), b in any::<u64>()) {
        load_damaged("transitions.safetensors", how, a, b);
    }
    #[test]
    fn damaged_predictors_give_errors_not_panics(how in 0usize..3, a in any::<usize>(), b in any::<u64>()) {
        load_damaged("predictor.safetensors", how, a, b);
    }
}

proptest! {
    #![proptest_config(config(128, 4))]
    #[test]
    fn malformed_configuration_json_gives_errors_not_panics(kind in 0usize..3, pick in any::<usize>(), how in 0usize..12) {
        match kind {
            0 => {
                let text = mutated(&serde_json::to_string(&MappoConfig::default()).unwrap(), pick, how);
                if let Ok(c) = serde_json::from_str::<MappoConfig>(&text) {
                    let _ = c.validate();
                }
            }
            1 => {
                let text = mutated(&serde_json::to_string(&PredictorConfig::default()).unwrap(), pick, how);
                if let Ok(c) = serde_json::from_str::<PredictorConfig>(&text) {
                    let _ = c.validate();
                }
            }
            _ => {
                let text = mutated(&serde_json::to_string(&MpcSettings::default()).unwrap(), pick, how);
                if let Ok(s) = serde_json::from_str::<MpcSettings>(&text) {
                    // Settings that validate build a controller: validation is the contract.
                    if s.validate(6).is_ok() {
                        let limit = deepsafempc::mpc::VelocityLimit::new(deepsafempc::mpc::LimitKind::Abs, 1.0);
                        prop_assert!(deepsafempc::mpc::MpcController::new(s, limit, 6, 6).is_ok());
                    }
                }
            }
        }
    }

    #[test]
    fn malformed_actions_give_typed_errors(t in 0usize..3, lens in proptest::collection::vec(0usize..12, 0..5), fill in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1e300), Just(1e300), -2.0f64..2.0]) {
        let mut env = common::env(TASKS[t].0);
        env.reset(Some(0));
        let actions: Vec<Vec<f64>> = lens.iter().map(|&n| vec![fill; n]).collect();
        match env.step(&actions) {
            Ok(s) => prop_assert!(s.obs.iter().flatten().all(|x| x.is_finite())),
            Err(e) => prop_assert!(matches!(
                e,
                deepsafempc::Error::ActionLength { .. } | deepsafempc::Error::NonFiniteAction { .. }
            ), "{e}"),
        }
        // Malformed JSON text for an action file.
        let text = format!("{{\"init\": {{\"qpos\": [1, 2], \"qvel\": []}}, \"actions\": [[{fill}], {lens:?}]}}");
        let path = scratch("actions").join("a.json");
        std::fs::write(&path, text).unwrap();
        if let Ok(run) = deepsafempc::validate::reference::ReferenceRun::load(&path) {
            let m = env.model();
            prop_assert!(run.check_dims(m.nq(), m.nv(), m.nu()).is_err());
        }
    }
}
