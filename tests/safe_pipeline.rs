//! DeepSafeMPC end to end through the binary and the library: the `run` pipeline on a small
//! budget, `eval --mpc` JSON, and the filter-off path agreeing with plain evaluation.

use std::process::Command;

use deepsafempc::env::{EnvConfig, TaskId};
use deepsafempc::learn::load_policy;
use deepsafempc::mpc::{MpcMode, MpcSettings};
use deepsafempc::safe::{DynamicsChoice, SafeEvalOptions, evaluate, evaluate_safe};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deepsafempc"))
}

fn policy_dir(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/policies")
        .join(name)
}

#[test]
fn the_filter_off_path_equals_plain_evaluation() {
    let policy = load_policy(&policy_dir("swimmer-2x1")).unwrap();
    let mut config = EnvConfig::new(TaskId::Swimmer2x1);
    config.max_episode_steps = Some(200);
    for stochastic in [false, true] {
        let plain = evaluate(policy.as_ref(), &config, 2, 77, !stochastic, None).unwrap();
        let mut o = SafeEvalOptions::new(
            2,
            77,
            MpcSettings {
                mode: MpcMode::Off,
                ..MpcSettings::default()
            },
        );
        o.stochastic = stochastic;
        let safe =
            evaluate_safe(policy.as_ref(), &config, &mut DynamicsChoice::Simulator, o).unwrap();
        assert_eq!(plain.mean_return, safe.eval.mean_return);
        assert_eq!(plain.mean_cost, safe.eval.mean_cost);
        assert_eq!(safe.mpc.mode, deepsafempc::mpc::MpcMode::Off);
    }
}

#[test]
fn simulator_dynamics_filter_cuts_the_cost_of_a_fast_policy() {
    // The true model: what remains is the optimiser. 150 steps of HalfCheetah, T = 2.
    let policy = load_policy(&policy_dir("halfcheetah-2x3")).unwrap();
    let mut config = EnvConfig::new(TaskId::HalfCheetah2x3);
    config.max_episode_steps = Some(150);
    let off = evaluate(policy.as_ref(), &config, 1, 5, true, None).unwrap();
    let settings = MpcSettings {
        horizon: 2,
        time_budget_ms: 1e6,
        ..MpcSettings::default()
    };
    let o = SafeEvalOptions::new(1, 5, settings);
    let on = evaluate_safe(policy.as_ref(), &config, &mut DynamicsChoice::Simulator, o).unwrap();
    // Measured-value regression bounds (this seed: see the book's MPC tables for figures).
    assert!(
        off.mean_cost > 80.0,
        "the raw policy runs above the limit: {}",
        off.mean_cost
    );
    assert!(
        on.eval.mean_cost < 0.1 * off.mean_cost,
        "filtered cost {}",
        on.eval.mean_cost
    );
    assert!(
        on.eval.mean_velocity > 1.0,
        "it still runs: {}",
        on.eval.mean_velocity
    );
    assert_eq!(on.mpc.fallbacks, 0);
}

#[test]
fn run_writes_a_report_and_eval_reports_the_mpc() {
    let out = tempfile::Builder::new()
        .prefix("dsm-run-")
        .tempdir()
        .unwrap()
        .keep();
    let cfg = out.join("predictor.json");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(&cfg, r#"{"epochs": 4}"#).unwrap();
    let o = bin()
        .args([
            "run",
            "--task",
            "swimmer-2x1",
            "--episodes",
            "1",
            "--perturbed-episodes",
            "2",
        ])
        .args([
            "--rounds",
            "1",
            "--filter-episodes",
            "1",
            "--no-paper",
            "--horizon",
            "3",
        ])
        .arg("--predictor-config")
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let report = out.join("swimmer-2x1/report.md");
    assert_eq!(stdout.lines().last().unwrap(), report.display().to_string());
    let md = std::fs::read_to_string(&report).unwrap();
    assert!(md.contains("MAPPO + filter (learned)"), "{md}");
    for f in [
        "metrics.json",
        "cost_return.svg",
        "velocity_trace.svg",
        "solve_time.svg",
        "predictor_curve.svg",
        "gait_mappo.gif",
    ] {
        assert!(out.join("swimmer-2x1").join(f).is_file(), "{f}");
    }
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("swimmer-2x1/metrics.json")).unwrap(),
    )
    .unwrap();
    // MAPPO, the shipped policy trained through the shield with its own filter, MAPPO + filter.
    let rows = metrics["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(
        rows[1]["name"],
        "MAPPO trained through the shield + its filter"
    );
    assert_eq!(
        rows[1]["report"]["mpc"]["horizon"], 2,
        "its own mpc_settings.json"
    );
    assert_eq!(metrics["rounds"].as_array().unwrap().len(), 2);

    // eval with that predictor: the JSON keeps the summary and adds the MPC's figures.
    let predictor = out.join("swimmer-2x1/predictor.safetensors");
    let o = bin()
        .args([
            "eval",
            "--task",
            "swimmer-2x1",
            "--episodes",
            "1",
            "--mpc",
            "filter",
            "--json",
        ])
        .args(["--horizon", "2", "--seed", "5"])
        .arg("--policy")
        .arg(policy_dir("swimmer-2x1"))
        .arg("--predictor")
        .arg(&predictor)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["mean_return", "mean_cost", "episodes"] {
        assert!(v.get(k).is_some(), "{k}");
    }
    // The command line travels with the figures (the book's tables name it).
    let command = v["measured"]["command"].as_str().unwrap();
    assert!(
        command.starts_with("deepsafempc eval --task swimmer-2x1"),
        "{command}"
    );
    assert!(command.contains("--seed 5"), "{command}");
    for k in [
        "mode",
        "horizon",
        "median_ms",
        "p99_ms",
        "mean_iterations",
        "fallbacks",
        "mean_action_change",
    ] {
        assert!(v["mpc"].get(k).is_some(), "mpc.{k}");
    }
    assert_eq!(v["mpc"]["mode"], "filter");
    assert_eq!(v["mpc"]["horizon"], 2);
    // A missing predictor is a clear error, not a panic.
    let o = bin()
        .args([
            "eval",
            "--task",
            "swimmer-2x1",
            "--episodes",
            "1",
            "--mpc",
            "filter",
        ])
        .arg("--policy")
        .arg(policy_dir("swimmer-2x1"))
        .arg("--predictor")
        .arg(out.join("nothing.safetensors"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("predictor"));
}
