//! Each panic and silent loss found in review, now a typed error (or a reported drop).

mod common;

use std::path::PathBuf;
use std::process::Command;

use deepsafempc::Error;
use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv, TaskId};
use deepsafempc::learn::run::RunDescription;
use deepsafempc::physics::{PhysicsBackend, RapierBackend, RapierSettings};
use deepsafempc::validate::fidelity::replay_file;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deepsafempc"))
}

fn scratch(name: &str) -> PathBuf {
    common::scratch_dir(&format!("hard-{name}"))
}

/// The command fails with a message containing every `needle`, and does not panic.
fn fails_with(args: &[&str], needles: &[&str]) {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: expected '{n}' in: {err}");
    }
}

#[test]
fn cli_numbers_at_and_beyond_their_bounds_are_refused_by_name() {
    for (cmd, flag) in [
        ("bench", "--envs"),
        ("bench", "--steps"),
        ("bench", "--repeat"),
        ("bench-train", "--iterations"),
        ("bench-mpc", "--horizons"),
        ("eval", "--episodes"),
        ("eval", "--horizon"),
        ("run", "--episodes"),
        ("render", "--steps"),
        ("soak", "--steps"),
        ("train", "--steps"),
        ("train", "--n-envs"),
        ("train", "--substeps"),
        ("train", "--pgs-iterations"),
    ] {
        for bad in ["0", "-1", "abc", "1.5", ""] {
            fails_with(&[cmd, &format!("{flag}={bad}")], &[flag]);
        }
    }
    for (cmd, flag) in [
        ("eval", "--margin"),
        ("eval", "--time-budget-ms"),
        ("bench", "--allowed-linear-error"),
        ("bench", "--max-corrective-velocity"),
        ("soak", "--perturb"),
    ] {
        for bad in ["nan", "inf", "-1", "1e999", "x"] {
            fails_with(&[cmd, &format!("{flag}={bad}")], &[flag]);
        }
    }
    fails_with(
        &["bench", "--contact-softness", "60", "nan"],
        &["--contact-softness"],
    );
    fails_with(&["eval", "--margin=1"], &["--margin", "[0, 1)"]);
    for bad in ["nan", "-1", "inf"] {
        fails_with(
            &["train", "--lagrangian", &format!("--cost-limit={bad}")],
            &["--cost-limit"],
        );
    }
}

#[test]
fn non_finite_or_negative_physics_and_env_settings_name_the_field() {
    type Edit = Box<dyn Fn(&mut RapierSettings)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|s| s.allowed_linear_error = Some(f64::NAN)),
            "rapier.allowed_linear_error",
        ),
        (
            Box::new(|s| s.max_corrective_velocity = Some(-1.0)),
            "rapier.max_corrective_velocity",
        ),
        (
            Box::new(|s| s.contact_softness = Some((f64::INFINITY, 1.0))),
            "rapier.contact_softness.hz",
        ),
        (Box::new(|s| s.substeps = Some(0)), "rapier.substeps"),
        (
            Box::new(|s| s.pgs_iterations = Some(0)),
            "rapier.pgs_iterations",
        ),
    ];
    for (edit, field) in cases {
        let mut s = RapierSettings::default();
        edit(&mut s);
        let mut cfg = EnvConfig::new(TaskId::HalfCheetah2x3);
        cfg.backend = BackendKind::Rapier(s);
        match MultiAgentEnv::new(&cfg) {
            Err(Error::Setting { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{field}: wrong error {e}"),
            Ok(_) => panic!("{field}: accepted"),
        }
    }
    for bad in [f64::NAN, -0.1, f64::INFINITY] {
        let mut cfg = EnvConfig::new(TaskId::Swimmer2x1);
        cfg.reset_noise_scale = Some(bad);
        let e = MultiAgentEnv::new(&cfg).err().expect("refused").to_string();
        assert!(e.contains("env.reset_noise_scale"), "{e}");
    }
    let mut cfg = EnvConfig::new(TaskId::Swimmer2x1);
    cfg.max_episode_steps = Some(0);
    assert!(matches!(
        MultiAgentEnv::new(&cfg),
        Err(Error::Setting { .. })
    ));
}

#[test]
fn a_short_control_vector_is_refused_by_the_backend_not_padded() {
    for task in TaskId::ALL {
        let model = deepsafempc::env::AssetSource::Embedded
            .load(task.spec().asset)
            .unwrap();
        let nu = model.nu();
        let mut b = RapierBackend::new(model, &RapierSettings::default()).unwrap();
        for len in [0, nu - 1, nu + 1] {
            assert!(matches!(
                b.step(&vec![0.1; len]),
                Err(Error::ActionLength { got, expected, .. }) if got == len && expected == nu
            ));
        }
        assert!(matches!(
            b.step(&vec![f64::NAN; nu]),
            Err(Error::NonFiniteAction { .. })
        ));
        assert!(b.step(&vec![0.1; nu]).is_ok());
    }
}

#[test]
fn reference_files_with_short_rows_are_errors_naming_the_row() {
    let dir = scratch("refdata");
    let src = common::json(common::refdata().join("mujoco_3_17/swimmer_sine.json"));
    for (edit, needle) in [
        ("qpos", "steps.qpos[3] has 2 entries, expected 5"),
        ("action", "actions[3] has 1 entries, expected 2"),
    ] {
        let mut v = src.clone();
        if edit == "qpos" {
            v["steps"]["qpos"][3] = serde_json::json!([0.0, 0.0]);
        } else {
            v["actions"][3] = serde_json::json!([0.0]);
        }
        let path = dir.join(format!("{edit}.json"));
        std::fs::write(&path, v.to_string()).unwrap();
        let mut env = common::env(TaskId::Swimmer2x1);
        match replay_file(&mut env, &path, 20) {
            Err(e @ Error::Reference { .. }) => assert!(e.to_string().contains(needle), "{e}"),
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("accepted a short row"),
        }
    }
    // `fidelity --refdata` on such a folder fails with the same message, without a panic.
    let fid = scratch("fidelity");
    std::fs::create_dir_all(fid.join("mujoco_3_17")).unwrap();
    let mut v = src.clone();
    v["steps"]["qpos"][3] = serde_json::json!([0.0, 0.0]);
    for kind in ["zero", "sine", "random"] {
        std::fs::write(
            fid.join(format!("mujoco_3_17/swimmer_{kind}.json")),
            v.to_string(),
        )
        .unwrap();
    }
    fails_with(
        &[
            "fidelity",
            "--task",
            "swimmer-2x1",
            "--refdata",
            fid.to_str().unwrap(),
        ],
        &["steps.qpos[3] has 2 entries"],
    );
}

#[test]
fn a_run_json_with_an_unknown_backend_is_an_error_not_rapier() {
    let run = serde_json::json!({
        "task": "swimmer-2x1", "seed": 0, "total_steps": 100, "backend": "bullet",
        "config": deepsafempc::learn::MappoConfig::default(),
    });
    let run: RunDescription = serde_json::from_value(run).unwrap();
    let e = run.env_config().unwrap_err().to_string();
    assert!(e.contains("run.backend") && e.contains("bullet"), "{e}");
}

#[test]
fn the_demo_reports_a_shipped_policy_that_does_not_load() {
    let dir = scratch("policies");
    for task in TaskId::ALL {
        std::fs::create_dir_all(dir.join(task.name())).unwrap();
        std::fs::write(
            dir.join(task.name()).join("policy.safetensors"),
            b"not a tensor file",
        )
        .unwrap();
    }
    let out = bin()
        .arg("demo")
        .env("DEEPSAFEMPC_POLICIES", &dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(
        err.contains("does not load") && err.contains("halfcheetah-2x3"),
        "{err}"
    );
}

#[test]
fn task_indices_beyond_the_model_are_an_asset_error_not_a_panic() {
    use deepsafempc::env::TaskLayout;
    let env = common::env(TaskId::Walker2d2x3);
    let mut spec = env.spec().clone();
    spec.health.as_mut().unwrap().angle = Some((40, [-1.0, 1.0]));
    let err = TaskLayout::resolve(&spec, env.model()).unwrap_err();
    assert!(
        matches!(err, Error::Asset { .. }) && err.to_string().contains("qpos index 40"),
        "{err}"
    );
    let mut spec = env.spec().clone();
    spec.velocity_point = deepsafempc::env::VelocityPoint::RootSlides(0, Some(9));
    let err = TaskLayout::resolve(&spec, env.model()).unwrap_err();
    assert!(err.to_string().contains("qpos index 9"), "{err}");
    // Walker2d's own spec resolves.
    assert!(TaskLayout::resolve(env.spec(), env.model()).is_ok());
}

/// Rapier's own contacts cannot model robot-robot contacts: a self-colliding robot is refused.
#[test]
fn rapier_contacts_refuse_the_self_colliding_hopper() {
    use deepsafempc::physics::rapier::Contacts;
    let model = deepsafempc::env::AssetSource::Embedded
        .load("hopper")
        .unwrap();
    let settings = RapierSettings::default().with_contacts(Contacts::Rapier);
    let err = RapierBackend::new(model, &settings).err().expect("refused");
    assert!(err.to_string().contains("--contacts mujoco"), "{err}");
}
