//! The binary's subcommands: JSON layouts and the rollout file format.

mod common;

use std::process::Command;

use deepsafempc::env::TaskId;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deepsafempc"))
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{args:?}: {e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn tasks_json_lists_every_task() {
    let v = run_json(&["tasks", "--json"]);
    let names: Vec<&str> = v["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["task"].as_str().unwrap())
        .collect();
    let want: Vec<&str> = TaskId::ALL.iter().map(|t| t.name()).collect();
    assert_eq!(names, want);
    assert_eq!(v["tasks"][2]["state_dim"], 27);
}

#[test]
fn bench_json_has_the_documented_fields() {
    let v = run_json(&[
        "bench",
        "--task",
        "swimmer-2x1",
        "--steps",
        "200",
        "--envs",
        "2",
        "--json",
    ]);
    let t = &v["tasks"][0];
    assert_eq!(t["task"], "swimmer-2x1");
    for k in [
        "single_env_steps_per_s",
        "vector_env_steps_per_s",
        "threads",
    ] {
        assert!(t[k].as_f64().unwrap() > 0.0, "{k}");
    }
    // The record a generated table names its machine and command from.
    let m = &v["measured"];
    assert_eq!(
        m["command"],
        "deepsafempc bench --task swimmer-2x1 --steps 200 --envs 2 --json"
    );
    assert!(m["logical_cpus"].as_u64().unwrap() >= 1);
    assert!(!m["cpu"].as_str().unwrap().is_empty());
    assert!(m["cpu_mhz"].as_f64().unwrap() >= 0.0);
    assert!(["avx512f", "avx2", "sse4_2", "other"].contains(&m["simd"].as_str().unwrap()));
    assert!(m["unix_time"].as_u64().unwrap() > 1_700_000_000);
}

#[test]
fn rollout_replays_a_reference_file_in_its_layout() {
    let src = common::refdata().join("mujoco_3_17/halfcheetah_sine.json");
    let out = common::scratch_dir("rollout").join("rollout.json");
    let status = bin()
        .args(["rollout", "--task", "halfcheetah-2x3", "--actions"])
        .arg(&src)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let v = common::json(out);
    let steps = &v["steps"];
    for k in [
        "qpos",
        "qvel",
        "x_velocity",
        "y_velocity",
        "sg_velocity",
        "reward",
        "cost",
        "terminated",
    ] {
        assert_eq!(steps[k].as_array().unwrap().len(), 1000, "{k}");
    }
    assert_eq!(steps["qpos"][0].as_array().unwrap().len(), 9);
    // Target, not a measured value: the first step matches MuJoCo to the file's 6 significant
    // digits (measured 5e-7 with MuJoCo's contacts on Rapier).
    let r = common::json(src);
    let e =
        (steps["qpos"][0][1].as_f64().unwrap() - r["steps"]["qpos"][0][1].as_f64().unwrap()).abs();
    assert!(e < 1e-5, "first-step torso z error {e}");
}

#[test]
fn rollout_accepts_an_init_and_actions_only_file() {
    let dir = common::scratch_dir("rollout-init");
    let input = dir.join("in.json");
    let output = dir.join("out.json");
    let mut q = vec![0.0; 15];
    q[2] = 0.75;
    q[3] = 1.0;
    let doc = serde_json::json!({"init": {"qpos": q, "qvel": vec![0.0; 14]}, "actions": vec![vec![0.1; 8]; 5]});
    std::fs::write(&input, doc.to_string()).unwrap();
    let status = bin()
        .args(["rollout", "--task", "ant-2x4", "--actions"])
        .arg(&input)
        .arg("--out")
        .arg(&output)
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(
        common::json(output)["steps"]["reward"]
            .as_array()
            .unwrap()
            .len(),
        5
    );
}

#[test]
fn bad_input_files_fail_cleanly() {
    let input = common::scratch_dir("bad-input").join("bad.json");
    std::fs::write(
        &input,
        r#"{"init": {"qpos": [0.0], "qvel": []}, "actions": [[0.0]]}"#,
    )
    .unwrap();
    let out = bin()
        .args([
            "rollout",
            "--task",
            "swimmer-2x1",
            "--out",
            "/dev/null",
            "--actions",
        ])
        .arg(&input)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("init.qpos has 1 entries, expected 5") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn train_eval_and_plot_work_from_the_command_line() {
    let dir = common::scratch_dir("cli-train");
    let cfg = dir.join("cfg.json");
    std::fs::write(&cfg, r#"{"n_envs": 2, "rollout_steps": 50, "epochs": 1}"#).unwrap();
    let run = dir.join("run");
    let (c, r) = (cfg.to_str().unwrap(), run.to_str().unwrap());
    let v = run_json(&[
        "train",
        "--task",
        "swimmer-2x1",
        "--steps",
        "100",
        "--config",
        c,
        "--out",
        r,
        "--lagrangian",
        "--json",
    ]);
    assert_eq!(v["env_steps"], 100);
    assert_eq!(v["iterations"], 1);
    for f in [
        "run.json",
        "metrics.jsonl",
        "checkpoint.safetensors",
        "policy.safetensors",
        "transitions.safetensors",
        "learning_curves.svg",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    // Resume raises the budget by one iteration.
    let v = run_json(&["train", "--resume", r, "--steps", "200", "--json"]);
    assert_eq!(v["iterations"], 2);

    let e = run_json(&[
        "eval",
        "--task",
        "swimmer-2x1",
        "--policy",
        r,
        "--episodes",
        "2",
        "--json",
    ]);
    assert_eq!(e["task"], "swimmer-2x1");
    let eps = e["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 2);
    for k in ["return", "cost", "length"] {
        assert!(eps[0][k].is_number(), "episode field {k}");
    }
    for k in ["mean_return", "mean_cost", "std_return", "std_cost"] {
        assert!(e[k].is_number(), "{k}");
    }
    let out = bin().args(["plot", r]).output().unwrap();
    assert!(out.status.success());
    // What is drawn is what the CSV holds: as many plotted points (line vertices and lone dots
    // in the return and cost colours, inside the plotting area: the legend's samples sit right
    // of x = 710) as finite episode returns and costs, and the Lagrangian cost limit's dashes.
    let svg = std::fs::read_to_string(run.join("learning_curves.svg")).unwrap();
    let csv = std::fs::read_to_string(run.join("learning_curves.csv")).unwrap();
    let finite_values: usize = csv
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            [c[1], c[2]]
                .iter()
                .filter(|v| v.parse::<f64>().is_ok_and(f64::is_finite))
                .count()
        })
        .sum();
    let rows = csv.lines().count() - 1;
    let data_colour = |tag: &str| tag.contains("#1F77B4") || tag.contains("#D62728");
    let x_of = |tag: &str, key: &str| -> f64 {
        let v = tag.split(key).nth(1).unwrap_or("1e9");
        v.split([',', '"']).next().unwrap().parse().unwrap_or(1e9)
    };
    let tags = |name: &str| -> Vec<String> {
        svg.split(name)
            .skip(1)
            .map(|t| t.split("/>").next().unwrap().to_string())
            .collect()
    };
    let vertices: usize = tags("<polyline")
        .iter()
        .filter(|t| data_colour(t) && x_of(t, "points=\"") < 710.0)
        .map(|t| {
            t.split("points=\"")
                .nth(1)
                .unwrap()
                .split_whitespace()
                .count()
        })
        .sum();
    let dots = tags("<circle")
        .iter()
        .filter(|t| data_colour(t) && x_of(t, "cx=\"") < 710.0)
        .count();
    assert_eq!(rows, 2);
    assert_eq!(vertices + dots, finite_values, "{svg}");
    assert!(
        tags("<polyline").iter().any(|t| t.contains("#555555")),
        "the cost limit is drawn: {svg}"
    );

    // Steps cut short by the filter's wall-clock budget are counted and named on stderr: they
    // make an evaluation depend on the machine's load.
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/policies/halfcheetah-2x3-shielded");
    let out = bin()
        .args([
            "eval",
            "--task",
            "halfcheetah-2x3",
            "--policy",
            shipped.to_str().unwrap(),
            "--mpc",
            "filter",
            "--time-budget-ms",
            "1e-9",
            "--episodes",
            "1",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let e: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cut = e["mpc"]["fallback_time_budget"].as_u64().unwrap();
    assert!(cut > 0, "{e}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "{cut} filter step(s) ran past the 0.000000001 ms time budget"
        )),
        "{stderr}"
    );

    // A policy of another task is refused with a message.
    let out = bin()
        .args(["eval", "--task", "ant-2x4", "--policy", r])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("swimmer-2x1"));
}

#[test]
fn the_lagrangian_flags_pick_one_multiplier() {
    // --lagrangian on a configuration that asks for the PID multiplier is refused by name, and
    // the two flags together are refused by clap.
    let dir = common::scratch_dir("lag-flags");
    let cfg = dir.join("pid.json");
    std::fs::write(&cfg, r#"{"lagrangian": {"pid": {}}}"#).unwrap();
    let refused = |args: &[&std::ffi::OsStr], needle: &str| {
        let out = bin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(needle), "{err}");
    };
    let run = dir.join("run");
    let with_pid_config: Vec<&std::ffi::OsStr> = [
        "train",
        "--task",
        "swimmer-2x1",
        "--steps",
        "10",
        "--lagrangian",
        "--config",
    ]
    .iter()
    .map(std::ffi::OsStr::new)
    .chain([cfg.as_os_str(), "--out".as_ref(), run.as_os_str()])
    .collect();
    refused(&with_pid_config, "--pid-lagrangian");
    let both: Vec<&std::ffi::OsStr> = [
        "train",
        "--task",
        "swimmer-2x1",
        "--lagrangian",
        "--pid-lagrangian",
    ]
    .iter()
    .map(std::ffi::OsStr::new)
    .collect();
    refused(&both, "cannot be used with");
}
