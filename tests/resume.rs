//! Resume restores the whole recorded run: physics, environment and training configuration.
//! A resumed run is bit-identical to the uninterrupted one, and a command that contradicts the
//! record is refused with the field named.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use deepsafempc::env::{BackendKind, EnvConfig, TaskId};
use deepsafempc::learn::checkpoint::CHECKPOINT_FILE;
use deepsafempc::learn::run::{METRICS_FILE, read_metrics, read_metrics_log, read_run};
use deepsafempc::learn::tensorfile::TensorFile;
use deepsafempc::learn::{IterationMetrics, LagrangianConfig, MappoConfig, TrainOptions, train};
use deepsafempc::physics::RapierSettings;
use deepsafempc::physics::rapier::Contacts;

fn tmp(name: &str) -> PathBuf {
    // A fresh empty folder; the runs create their own subfolders or files in it.
    common::scratch_dir(&format!("resume-{name}")).join("run")
}

/// Every tensor of two checkpoints, compared bit for bit.
fn assert_same_checkpoint(a: &Path, b: &Path) {
    let (fa, fb) = (
        TensorFile::read(&a.join(CHECKPOINT_FILE)).unwrap(),
        TensorFile::read(&b.join(CHECKPOINT_FILE)).unwrap(),
    );
    let names = fa.names().unwrap();
    assert!(names.len() >= 8, "{names:?}");
    assert_eq!(names, fb.names().unwrap());
    for name in names {
        let len = fa.shape(&name).unwrap().iter().product();
        let (x, y): (Vec<u64>, Vec<u64>) = match fa.f32(&name, len) {
            Ok(x) => (
                x.iter().map(|v| v.to_bits() as u64).collect(),
                fb.f32(&name, len)
                    .unwrap()
                    .iter()
                    .map(|v| v.to_bits() as u64)
                    .collect(),
            ),
            Err(_) => (
                fa.f64(&name, len)
                    .unwrap()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect(),
                fb.f64(&name, len)
                    .unwrap()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect(),
            ),
        };
        assert_eq!(x, y, "tensor {name} differs");
    }
    assert_eq!(fa.meta("progress").unwrap(), fb.meta("progress").unwrap());
}

fn without_timing(dir: &Path) -> Vec<String> {
    read_metrics(dir)
        .unwrap()
        .iter()
        .map(|m| {
            let mut v = serde_json::to_value(m).unwrap();
            let o = v.as_object_mut().unwrap();
            o.retain(|k, _| !k.starts_with("time_") && k != "steps_per_second");
            v.to_string()
        })
        .collect()
}

#[test]
fn a_lagrangian_run_on_non_default_physics_resumes_bit_for_bit() {
    let mut env = EnvConfig::new(TaskId::HalfCheetah2x3);
    env.backend = BackendKind::Rapier(RapierSettings::default().with_warmstart(false));
    env.max_episode_steps = Some(80);
    env.reset_noise_scale = Some(0.2);
    let cfg = MappoConfig {
        n_envs: 2,
        rollout_steps: 40,
        epochs: 2,
        minibatches: 2,
        checkpoint_every: 1,
        transitions_cap: 0,
        lagrangian: Some(LagrangianConfig {
            cost_limit: 1.0,
            ..LagrangianConfig::default()
        }),
        ..MappoConfig::default()
    };
    let opts = |dir: &Path, steps, resume| TrainOptions {
        env: env.clone(),
        cfg: cfg.clone(),
        seed: 11,
        total_steps: steps,
        out_dir: dir.to_path_buf(),
        resume,
    };
    let (full, part) = (tmp("lag-full"), tmp("lag-part"));
    train(&opts(&full, 320, false), &mut |_| {}).unwrap();
    train(&opts(&part, 160, false), &mut |_| {}).unwrap();
    // The record holds the physics.
    let recorded = read_run(&part).unwrap().env_config().unwrap();
    assert_eq!(recorded, env);
    train(&opts(&part, 320, true), &mut |_| {}).unwrap();
    assert_same_checkpoint(&full, &part);
    assert_eq!(without_timing(&full), without_timing(&part));
    assert!(
        read_metrics(&part).unwrap()[3]
            .lagrange_multiplier
            .is_some()
    );

    // The library refuses a resume on other physics, naming the field.
    let mut other = opts(&part, 400, true);
    other.env.reset_noise_scale = Some(0.1);
    let e = train(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(
        e.contains("env.reset_noise_scale") && e.contains("0.2"),
        "{e}"
    );
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deepsafempc"))
}

fn run_ok<S: AsRef<std::ffi::OsStr> + std::fmt::Debug>(args: &[S]) {
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn run_err(args: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn the_cli_resumes_with_the_recorded_physics_and_refuses_contradictions() {
    let dir = tmp("cli");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("cfg.json");
    std::fs::write(&cfg, r#"{"n_envs": 2, "rollout_steps": 50, "epochs": 1}"#).unwrap();
    let (full, part) = (dir.join("full"), dir.join("part"));
    let physics = [
        "--contacts",
        "rapier",
        "--substeps",
        "3",
        "--pgs-iterations",
        "2",
    ];
    let train_args = |out: &Path, steps: &str| {
        let mut v: Vec<std::ffi::OsString> = ["train", "--task", "swimmer-2x1", "--seed", "5"]
            .iter()
            .map(Into::into)
            .collect();
        v.extend([
            "--steps".into(),
            steps.into(),
            "--config".into(),
            cfg.clone().into(),
        ]);
        v.extend(["--out".into(), out.into(), "--json".into()]);
        v.extend(physics.iter().map(Into::into));
        v
    };
    run_ok(&train_args(&full, "200"));
    run_ok(&train_args(&part, "100"));
    let p = part.to_str().unwrap();
    // No physics flag on resume: the recorded ones apply.
    run_ok(&["train", "--resume", p, "--steps", "200", "--json"]);
    assert_same_checkpoint(&full, &part);
    let run = read_run(&part).unwrap();
    // The build that trained it, once: the resume ran the same one.
    assert_eq!(run.built_by, vec![deepsafempc::REVISION.to_string()]);
    match run.env_config().unwrap().backend {
        BackendKind::Rapier(s) => {
            assert_eq!((s.substeps, s.pgs_iterations), (Some(3), Some(2)));
            assert_eq!(s.contacts, Contacts::Rapier);
        }
        other => panic!("{other:?}"),
    }
    // Restating a recorded value is fine; contradicting one names it.
    run_ok(&[
        "train",
        "--resume",
        p,
        "--substeps",
        "3",
        "--seed",
        "5",
        "--json",
    ]);
    for (flag, value, field) in [
        ("--substeps", "2", "substeps"),
        ("--n-envs", "4", "n_envs"),
        ("--checkpoint-every", "7", "checkpoint_every"),
        ("--transitions-cap", "9", "transitions_cap"),
        ("--seed", "6", "seed"),
        ("--contacts", "mujoco", "contacts"),
        ("--task", "halfcheetah-2x3", "task"),
    ] {
        let e = run_err(&["train", "--resume", p, flag, value]);
        assert!(e.contains(field), "{flag}: {e}");
    }
    let e = run_err(&["train", "--resume", p, "--lagrangian", "--cost-limit", "3"]);
    assert!(e.contains("lagrangian"), "{e}");
    // `eval` says when a policy runs on other physics than it was trained on.
    let eval = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--task",
            "swimmer-2x1",
            "--policy",
            p,
            "--episodes",
            "1",
            "--json",
        ];
        args.extend_from_slice(extra);
        let out = bin().args(&args).output().unwrap();
        assert!(out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let other = eval(&[]);
    assert!(
        other.contains("trained on other settings")
            && other.contains("env.backend.rapier.contacts"),
        "{other}"
    );
    assert!(!eval(&physics).contains("trained on other settings"));
}

#[test]
fn only_a_torn_last_metrics_line_is_dropped_and_it_is_reported() {
    let dir = tmp("torn");
    std::fs::create_dir_all(&dir).unwrap();
    let row = serde_json::to_string(&IterationMetrics::default()).unwrap();
    // A row that is not readable is an error unless it is the unterminated last line.
    std::fs::write(
        dir.join(METRICS_FILE),
        format!("{row}\n{{\"iteration\":2,\"env_"),
    )
    .unwrap();
    match read_metrics_log(&dir) {
        Ok(log) => {
            assert_eq!(log.rows.len(), 1);
            assert!(log.torn_last_line.is_some());
        }
        Err(e) => panic!("a torn last line must be tolerated: {e}"),
    }
    std::fs::write(dir.join(METRICS_FILE), format!("garbage\n{row}\n")).unwrap();
    let e = read_metrics_log(&dir).unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");
}

#[test]
fn a_kill_between_the_policy_and_checkpoint_writes_is_repaired_on_resume() {
    use deepsafempc::learn::checkpoint::POLICY_FILE;
    let dir = tmp("repair");
    let cfg = MappoConfig {
        n_envs: 2,
        rollout_steps: 50,
        epochs: 1,
        minibatches: 2,
        transitions_cap: 0,
        checkpoint_every: 10,
        ..MappoConfig::default()
    };
    let opts = |resume| TrainOptions {
        env: EnvConfig::new(TaskId::Swimmer2x1),
        cfg: cfg.clone(),
        seed: 2,
        total_steps: 200,
        out_dir: dir.clone(),
        resume,
    };
    train(&opts(false), &mut |_| {}).unwrap();
    let want = TensorFile::read(&dir.join(POLICY_FILE)).unwrap();
    // The final save's policy write is lost: resuming at the full budget runs no iteration
    // but writes the policy again, equal to what the uninterrupted run wrote.
    std::fs::remove_file(dir.join(POLICY_FILE)).unwrap();
    train(&opts(true), &mut |_| {}).unwrap();
    let got = TensorFile::read(&dir.join(POLICY_FILE)).unwrap();
    let n = want.shape("actor.0").unwrap()[0];
    assert_eq!(
        want.f32("actor.0", n).unwrap(),
        got.f32("actor.0", n).unwrap()
    );
    assert_eq!(
        want.meta("iteration").unwrap(),
        got.meta("iteration").unwrap()
    );
}
