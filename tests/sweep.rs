//! Sweeps: planning, the local runner, idempotence, kill and resume, emitted scripts, report.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deepsafempc"))
}

fn scratch(name: &str) -> PathBuf {
    tempfile::Builder::new()
        .prefix(&format!("dsm-sweep-{name}-"))
        .tempdir()
        .unwrap()
        .keep()
}

fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

const SPEC: &str = r#"{
  "name": "t",
  "grids": [{
    "tasks": ["swimmer-2x1", "halfcheetah-2x3"], "seeds": [3, 4], "steps": [400],
    "methods": [{"kind": "mappo"}, {"kind": "mappo-lagrangian", "cost_limits": [25]}],
    "config": {"n_envs": 2, "rollout_steps": 100, "epochs": 1, "minibatches": 2, "transitions_cap": 0},
    "eval": {"episodes": 1, "seed": 10000}
  }, {
    "tasks": ["swimmer-2x1"], "seeds": [5], "steps": [400], "methods": [{"kind": "mappo"}],
    "config": {"n_envs": 2, "rollout_steps": 100, "epochs": 1, "minibatches": 2, "transitions_cap": 0},
    "eval": {"episodes": 1, "seed": 10000, "mpc": [{"mode": "filter", "horizons": [2]}]},
    "predictor": {"perturbed_episodes": 1, "rounds": 0, "filter_episodes": 1, "seed": 7, "config": {"epochs": 3}}
  }]
}"#;

fn spec(dir: &Path) -> PathBuf {
    let p = dir.join("spec.json");
    std::fs::write(&p, SPEC).unwrap();
    p
}

#[test]
fn two_local_runs_agree_and_a_second_submission_does_nothing() {
    let dir = scratch("local");
    let s = spec(&dir);
    let plan: serde_json::Value = serde_json::from_str(&ok(bin()
        .args(["sweep", "plan", "--json"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("a"))))
    .unwrap();
    let jobs = plan.as_array().unwrap();
    assert_eq!(jobs.len(), 9);
    assert!(jobs.iter().all(|j| j["state"] == "pending"));
    ok(bin()
        .args(["sweep", "run", "--jobs", "2"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("a")));
    ok(bin()
        .args(["sweep", "run", "--jobs", "1"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("b")));
    let same = ok(bin()
        .args(["sweep", "compare"])
        .arg(dir.join("a"))
        .arg(dir.join("b")));
    assert!(same.contains("identical"), "{same}");
    // Re-submitting is safe: nothing is redone, nothing changes.
    let before = std::fs::read_to_string(
        dir.join("a/jobs")
            .join(jobs[0]["folder"].as_str().unwrap())
            .join("result.json"),
    )
    .unwrap();
    let t = std::time::Instant::now();
    ok(bin()
        .args(["sweep", "run"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("a")));
    assert!(t.elapsed().as_secs_f64() < 5.0);
    let after = std::fs::read_to_string(
        dir.join("a/jobs")
            .join(jobs[0]["folder"].as_str().unwrap())
            .join("result.json"),
    )
    .unwrap();
    assert_eq!(before, after);
    // The MPC job fitted a predictor and evaluated with the filter.
    let mpc = jobs
        .iter()
        .find(|j| j["job"]["evals"].as_array().unwrap().len() == 2)
        .unwrap();
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            dir.join("a/jobs")
                .join(mpc["folder"].as_str().unwrap())
                .join("result.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(r["evals"][1]["mode"], "filter");
    assert!(
        dir.join("a/jobs")
            .join(mpc["folder"].as_str().unwrap())
            .join("predictor/predictor.safetensors")
            .is_file()
    );
    // A changed result is caught by compare.
    let f = dir
        .join("b/jobs")
        .join(jobs[1]["folder"].as_str().unwrap())
        .join("result.json");
    let text = std::fs::read_to_string(&f)
        .unwrap()
        .replacen("\"seed\": 3", "\"seed\": 30", 1);
    std::fs::write(&f, text).unwrap();
    let out = bin()
        .args(["sweep", "compare"])
        .arg(dir.join("a"))
        .arg(dir.join("b"))
        .output()
        .unwrap();
    assert!(!out.status.success());

    // The report: a row per task and method with intervals, curves, the comparison table.
    ok(bin()
        .arg("report")
        .arg(dir.join("a"))
        .arg("--out")
        .arg(dir.join("report")));
    let md = std::fs::read_to_string(dir.join("report/report.md")).unwrap();
    // Swimmer MAPPO: seeds 3, 4 of the first grid and 5 of the second (same training).
    let cfg =
        r#"`{"epochs":1,"minibatches":2,"n_envs":2,"rollout_steps":100,"transitions_cap":0}`"#;
    for row in [
        format!("| swimmer-2x1 | mappo | rapier | 4e2 | {cfg} | 3 |"),
        format!("| swimmer-2x1 | mappo + filter-h2 | rapier | 4e2 | {cfg} | 1 |"),
        "| halfcheetah-2x3 | mappo-lag25 |".into(),
        "P(return A > B)".into(),
    ] {
        assert!(md.contains(&row), "{row}: {md}");
    }
    // No episode finishes within these 400-step runs: the curves exist and are empty (the
    // band drawing is tested on synthetic curves in the crate).
    let svg = std::fs::read_to_string(dir.join("report/curves_swimmer-2x1.svg")).unwrap();
    // No band and no coloured line inside the plotting area (axes and ticks are black; the
    // legend's samples sit right of x = 710).
    assert!(!svg.contains("<polygon"), "no band to draw: {svg}");
    let drawn = svg
        .split("<polyline")
        .skip(1)
        .filter(|p| !p.contains("stroke=\"#000000\""))
        .filter(|p| {
            let pts = p.split("points=\"").nth(1).unwrap_or("");
            pts.split(',')
                .next()
                .unwrap_or("1e9")
                .parse::<f64>()
                .unwrap_or(1e9)
                < 710.0
        })
        .count();
    assert_eq!(drawn, 0, "nothing to draw: {svg}");
}

#[test]
fn a_killed_job_resumes_to_the_uninterrupted_result() {
    let dir = scratch("kill");
    let s = dir.join("spec.json");
    std::fs::write(
        &s,
        r#"{"name": "k", "grids": [{"tasks": ["halfcheetah-2x3"], "seeds": [1], "steps": [6000],
            "methods": [{"kind": "mappo"}],
            "config": {"n_envs": 2, "rollout_steps": 500, "epochs": 2, "minibatches": 2, "checkpoint_every": 1, "transitions_cap": 0},
            "eval": {"episodes": 1}}]}"#,
    )
    .unwrap();
    ok(bin()
        .args(["sweep", "job"])
        .arg(&s)
        .arg("0")
        .arg("--out")
        .arg(dir.join("whole")));
    let mut child = bin()
        .args(["sweep", "job"])
        .arg(&s)
        .arg("0")
        .arg("--out")
        .arg(dir.join("killed"))
        .spawn()
        .unwrap();
    let jobs = dir.join("killed/jobs");
    let t = std::time::Instant::now();
    loop {
        let cp = std::fs::read_dir(&jobs)
            .ok()
            .and_then(|mut d| d.next())
            .map(|e| e.unwrap().path().join("train/checkpoint.safetensors"));
        if cp.is_some_and(|p| p.is_file()) || t.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    ok(bin()
        .args(["sweep", "job"])
        .arg(&s)
        .arg("0")
        .arg("--out")
        .arg(dir.join("killed")));
    let same = ok(bin()
        .args(["sweep", "compare"])
        .arg(dir.join("whole"))
        .arg(dir.join("killed")));
    assert!(same.contains("identical"), "{same}");
}

#[test]
fn emitted_scripts_run_sweep_job_for_every_index_and_bad_specs_are_refused() {
    let dir = scratch("emit");
    let s = spec(&dir);
    ok(bin()
        .args(["sweep", "emit", "--slurm", "--throttle", "3"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("o")));
    let sb = std::fs::read_to_string(dir.join("o/sweep.sbatch")).unwrap();
    assert!(
        sb.contains("#SBATCH --array=0-8%3")
            && sb.contains("sweep job")
            && sb.contains("--requeue"),
        "{sb}"
    );
    ok(bin()
        .args(["sweep", "emit", "--k8s"])
        .arg(&s)
        .arg("--out")
        .arg(dir.join("o")));
    let k = std::fs::read_to_string(dir.join("o/sweep-job.yaml")).unwrap();
    assert!(
        k.contains("completions: 9") && k.contains("JOB_COMPLETION_INDEX"),
        "{k}"
    );
    assert!(dir.join("o/Dockerfile").is_file());
    let bad = dir.join("bad.json");
    std::fs::write(&bad, SPEC.replacen("\"seeds\": [3, 4]", "\"seeds\": []", 1)).unwrap();
    let out = bin().args(["sweep", "plan"]).arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("grids[0].seeds is empty")
            && !err.contains("panicked"),
        "{err}"
    );
    let out = bin()
        .args(["sweep", "job"])
        .arg(&s)
        .arg("99")
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("out of range"));
}

/// A `mappo-shielded` job trains through the shield (its filter recorded in the run), evaluates
/// with the run's own online predictor, and its report row carries the training cost.
#[test]
fn a_shielded_job_trains_through_the_filter_and_uses_its_online_predictor() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("spec.json");
    std::fs::write(
        &s,
        r#"{
  "name": "shielded",
  "grids": [{
    "tasks": ["swimmer-2x1"], "seeds": [6], "steps": [400],
    "methods": [{"kind": "mappo-shielded", "correction_penalty": 0.5, "filter": {"horizon": 2}}],
    "config": {"n_envs": 2, "rollout_steps": 100, "epochs": 1, "minibatches": 2,
               "snapshot_every": 1,
               "shield": {"refit_every": 1, "predictor": {"epochs": 2}}},
    "eval": {"episodes": 1, "seed": 10000, "snapshots": true,
             "mpc": [{"mode": "filter", "horizons": [1]}]}
  }]
}"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    ok(bin().args(["sweep", "run"]).arg(&s).arg("--out").arg(&out));
    let job = std::fs::read_dir(out.join("jobs"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let name = job.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("swimmer-2x1-mappo-shielded-b0.5-horizon=2-s6-"),
        "{name}"
    );
    let run = deepsafempc::learn::run::read_run(&job.join("train")).unwrap();
    let filter = run.filter.expect("the training filter is recorded");
    assert_eq!(filter["settings"]["horizon"], 2);
    assert_eq!(run.config.shield.unwrap().correction_penalty, 0.5);
    // The evaluation planned with the run's own predictor: no predictor was fitted.
    assert!(job.join("train/predictor.safetensors").is_file());
    assert!(!job.join("predictor").exists());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(job.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["evals"][1]["mode"], "filter");
    // Each snapshot is evaluated alone and under the job's filter with its own predictor; the
    // last snapshot is the trained policy, so its filtered evaluation is the job's.
    let snaps = r["snapshot_evals"].as_array().unwrap();
    assert_eq!(snaps.len(), 2);
    for s in snaps {
        assert_eq!(s["filtered"].as_array().unwrap().len(), 1, "{s}");
    }
    assert_eq!(snaps[1]["filtered"][0], r["evals"][1]);
    // A result from before the filtered snapshots: `sweep run` adds them and keeps the rest.
    let mut old = r.clone();
    for s in old["snapshot_evals"].as_array_mut().unwrap() {
        s.as_object_mut().unwrap().remove("filtered");
    }
    std::fs::write(job.join("result.json"), old.to_string()).unwrap();
    let checkpoint = std::fs::read(job.join("train/checkpoint.safetensors")).unwrap();
    ok(bin().args(["sweep", "run"]).arg(&s).arg("--out").arg(&out));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(job.join("result.json")).unwrap()).unwrap();
    assert_eq!(
        again, r,
        "the same result, the filtered snapshots added back"
    );
    assert_eq!(
        std::fs::read(job.join("train/checkpoint.safetensors")).unwrap(),
        checkpoint,
        "the training did not run again"
    );
    ok(bin()
        .arg("report")
        .arg(&out)
        .arg("--out")
        .arg(dir.path().join("report")));
    let md = std::fs::read_to_string(dir.path().join("report/report.md")).unwrap();
    assert!(md.contains("training cost (run mean)"), "{md}");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("report/report.json")).unwrap(),
    )
    .unwrap();
    let labels: Vec<&str> = report["eval_curves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels.len(), 2, "{labels:?}");
    assert!(labels[1].ends_with(" + filter-h1"), "{labels:?}");
    assert!(
        md.contains("| swimmer-2x1 | mappo-shielded-b0.5-horizon=2 + filter-h1 |"),
        "{md}"
    );
}

/// Every spec shipped under `examples/sweeps` parses and plans, and each shielded job's training
/// filter overrides make valid MPC settings: an edit that breaks one fails here, not hours into a
/// sweep.
#[test]
fn every_shipped_spec_plans() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/sweeps");
    let mut specs = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let spec = deepsafempc::sweep::SweepSpec::from_json(&text)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let jobs = spec.plan().unwrap();
        assert!(!jobs.is_empty(), "{}", path.display());
        for job in &jobs {
            deepsafempc::sweep::execute::training_filter(&job.method)
                .unwrap_or_else(|e| panic!("{}: {}: {e}", path.display(), job.folder()));
            deepsafempc::sweep::execute::mappo_config(job)
                .unwrap_or_else(|e| panic!("{}: {}: {e}", path.display(), job.folder()));
        }
        specs += 1;
    }
    assert!(specs >= 5, "only {specs} specs in {}", dir.display());
}

#[test]
fn a_grids_shield_overrides_reach_the_shielded_training() {
    // The Swimmer's second tuning round sets the refit interval and the credited action through
    // its grids' `config`; the method still sets β, and the other refit settings keep
    // ShieldConfig's defaults.
    use deepsafempc::learn::{CreditedAction, ShieldConfig};
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/sweeps/protocol-tuning-round2.json");
    let spec =
        deepsafempc::sweep::SweepSpec::from_json(&std::fs::read_to_string(path).unwrap()).unwrap();
    let jobs = spec.plan().unwrap();
    assert_eq!(jobs.len(), 12);
    let mut applied = 0;
    for job in &jobs {
        let shield = deepsafempc::sweep::execute::mappo_config(job)
            .unwrap()
            .shield
            .unwrap();
        let deepsafempc::sweep::Method::MappoShielded {
            correction_penalty, ..
        } = job.method
        else {
            panic!("{}", job.folder());
        };
        assert_eq!(shield.refit_every, 2);
        assert_eq!(shield.correction_penalty, correction_penalty);
        assert_eq!(shield.predictor, ShieldConfig::default().predictor);
        applied += usize::from(shield.credited_action == CreditedAction::Applied);
    }
    assert_eq!(applied, 6);
}

#[test]
fn a_finished_job_whose_evaluations_change_keeps_its_training_and_evaluates_its_snapshots() {
    let dir = scratch("evals");
    let write = |name: &str, eval: &str| {
        let p = dir.join(name);
        std::fs::write(
            &p,
            format!(
                r#"{{"name": "e", "grids": [{{"tasks": ["swimmer-2x1"], "seeds": [2], "steps": [600],
                "methods": [{{"kind": "mappo"}}],
                "config": {{"n_envs": 2, "rollout_steps": 100, "epochs": 1, "minibatches": 2,
                            "transitions_cap": 0, "snapshot_every": 1}},
                "eval": {eval}}}]}}"#
            ),
        )
        .unwrap();
        p
    };
    let first = write("first.json", r#"{"episodes": 1, "seed": 10000}"#);
    let second = write(
        "second.json",
        r#"{"episodes": 1, "seed": 10000, "snapshots": true}"#,
    );
    let out = dir.join("out");
    ok(bin()
        .args(["sweep", "run"])
        .arg(&first)
        .arg("--out")
        .arg(&out));
    let plan = |spec: &Path| -> serde_json::Value {
        serde_json::from_str(&ok(bin()
            .args(["sweep", "plan", "--json"])
            .arg(spec)
            .arg("--out")
            .arg(&out)))
        .unwrap()
    };
    let (a, b) = (plan(&first), plan(&second));
    assert_eq!(
        a[0]["folder"], b[0]["folder"],
        "evaluations do not name the folder"
    );
    assert_eq!(a[0]["state"], "done");
    assert_eq!(b[0]["state"], "evaluations changed");
    let job = out.join("jobs").join(b[0]["folder"].as_str().unwrap());
    let read = |name: &str| std::fs::read(job.join(name)).unwrap();
    let (checkpoint, result_a) = (read("train/checkpoint.safetensors"), read("result.json"));
    ok(bin()
        .args(["sweep", "run"])
        .arg(&second)
        .arg("--out")
        .arg(&out));
    assert_eq!(
        read("train/checkpoint.safetensors"),
        checkpoint,
        "the training ran again"
    );
    let (ra, rb): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&result_a).unwrap(),
        serde_json::from_slice(&read("result.json")).unwrap(),
    );
    assert_eq!(ra["evals"], rb["evals"], "the evaluation it had is kept");
    // One snapshot per iteration (3 × 200 env steps); the last is the final policy.
    let snaps = rb["snapshot_evals"].as_array().unwrap();
    let steps: Vec<u64> = snaps
        .iter()
        .map(|s| s["env_steps"].as_u64().unwrap())
        .collect();
    assert_eq!(steps, vec![200, 400, 600]);
    assert_eq!(
        snaps[2]["eval"], rb["evals"][0],
        "the last snapshot is the trained policy"
    );
    assert_eq!(plan(&second)[0]["state"], "done");
}
