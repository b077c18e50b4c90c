//! Bad assets, bad actions and diverging simulations give typed errors or flags, never panics.

mod common;

use std::path::{Path, PathBuf};

use deepsafempc::Error;
use deepsafempc::env::{AssetSource, EnvConfig, MultiAgentEnv, StepEnd, TaskId};
use deepsafempc::physics::RobotModel;

/// A scratch copy of the shipped assets with one file edited.
fn broken_assets(file: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let dir = common::scratch_dir(&format!("assets-{}", file.replace('.', "-")));
    for entry in std::fs::read_dir(common::assets_dir()).unwrap() {
        let p = entry.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
    let path = dir.join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, edit(text)).unwrap();
    dir
}

fn load_err(dir: &Path, stem: &str) -> String {
    match RobotModel::load_sidecar(dir.join(format!("{stem}.sim.json"))) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_assets_load_from_disk_and_match_the_embedded_copies() {
    for task in TaskId::ALL {
        let mut cfg = EnvConfig::new(task);
        cfg.assets = AssetSource::Dir(common::assets_dir());
        let disk = MultiAgentEnv::new(&cfg).unwrap();
        let emb = common::env(task);
        assert_eq!(disk.model().qpos0, emb.model().qpos0);
        assert_eq!(disk.model().total_mass(), emb.model().total_mass());
    }
}

#[test]
fn malformed_urdf_names_the_file() {
    let dir = broken_assets("half_cheetah.urdf", |t| t.replace("</robot>", ""));
    let e = load_err(&dir, "half_cheetah");
    assert!(
        e.contains("half_cheetah.urdf") && e.contains("malformed URDF"),
        "{e}"
    );
}

#[test]
fn inconsistent_assets_name_file_and_element() {
    type Edit = Box<dyn Fn(String) -> String>;
    let cases: Vec<(&str, &str, Edit, &str)> = vec![
        (
            "ant",
            "ant.sim.json",
            Box::new(|t: String| t.replacen("\"joint\": \"hip_4\"", "\"joint\": \"hip_9\"", 1)),
            "actuators[0]",
        ),
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| t.replacen("\"bthigh\": {", "\"bthighX\": {", 1)),
            "joints.bthigh",
        ),
        (
            "swimmer",
            "swimmer.sim.json",
            Box::new(|t: String| {
                t.replacen("\"format\": \"deepsafempc.sim/1\"", "\"format\": \"v0\"", 1)
            }),
            "format",
        ),
        (
            "swimmer",
            "swimmer.urdf",
            Box::new(|t: String| t.replacen("<mass value=\"35", "<mass value=\"-35", 1)),
            "link 'torso'",
        ),
        (
            "half_cheetah",
            "half_cheetah.urdf",
            Box::new(|t: String| {
                t.replacen("capsule radius=\"0.046\"", "capsule radius=\"0.0\"", 1)
            }),
            "collision 'torso'",
        ),
        (
            "ant",
            "ant.sim.json",
            Box::new(|t: String| t.replacen("\"qpos0\": [", "\"qpos0\": [0.0,", 1)),
            "qpos0",
        ),
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| t.replacen("\"timestep\"", "\"time_step\"", 1)),
            "malformed sidecar",
        ),
        // Range checks and typed enums of the sidecar.
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| {
                t.replacen("\"solref\": [\n   0.02,", "\"solref\": [\n   -0.02,", 1)
            }),
            "floor.solref",
        ),
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| {
                t.replacen(
                    "\"solimp_limit\": [\n    0.0,\n    0.8",
                    "\"solimp_limit\": [\n    0.0,\n    1.8",
                    1,
                )
            }),
            "limit.solimp[1] (dmax)",
        ),
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| t.replacen("\"cone\": \"pyramidal\"", "\"cone\": \"round\"", 1)),
            "unknown variant `round`",
        ),
        (
            // The floor's normal is its quaternion's z axis: a non-unit one is refused.
            "ant",
            "ant.sim.json",
            Box::new(|t: String| t.replacen("\"quat\": [\n   1.0,", "\"quat\": [\n   2.0,", 1)),
            "floor.quat",
        ),
        (
            "half_cheetah",
            "half_cheetah.sim.json",
            Box::new(|t: String| t.replacen("\"type\": \"slide\"", "\"type\": \"prismatic\"", 1)),
            "unknown variant `prismatic`",
        ),
        // A joint frame must be a massless, bare link on its own hinge leading to its body.
        (
            "humanoid",
            "humanoid.sim.json",
            Box::new(|t: String| {
                t.replacen(
                    "\"lwaist__abdomen_z\": \"lwaist\"",
                    "\"lwaist__abdomen_z\": \"pelvis\"",
                    1,
                )
            }),
            "joint_frames.lwaist__abdomen_z",
        ),
        (
            "humanoid",
            "humanoid.sim.json",
            Box::new(|t: String| {
                t.replacen(
                    "\"lwaist__abdomen_z\": \"lwaist\"",
                    "\"lwaist\": \"pelvis\"",
                    1,
                )
            }),
            "joint_frames.lwaist",
        ),
        (
            "humanoid",
            "humanoid.sim.json",
            Box::new(|t: String| {
                t.replacen(
                    "\"lwaist__abdomen_z\": \"lwaist\"",
                    "\"no_such_link\": \"lwaist\"",
                    1,
                )
            }),
            "unknown link 'no_such_link'",
        ),
    ];
    for (stem, file, edit, element) in cases {
        let dir = broken_assets(file, edit);
        let e = load_err(&dir, stem);
        assert!(
            e.contains(file) || e.contains(&format!("{stem}.sim.json")),
            "{file}: {e}"
        );
        assert!(e.contains(element), "{file}: expected '{element}' in: {e}");
    }
}

#[test]
fn bad_actions_are_typed_errors() {
    let mut env = common::env(TaskId::HalfCheetah2x3);
    env.reset(Some(0));
    match env.step(&[vec![0.0; 3]]) {
        Err(Error::ActionLength {
            got: 1,
            expected: 2,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    match env.step(&[vec![0.0; 3], vec![0.0; 2]]) {
        Err(Error::ActionLength {
            got: 2,
            expected: 3,
            who,
        }) => assert_eq!(who, "agent_1"),
        other => panic!("{other:?}"),
    }
    match env.step(&[vec![0.0, f64::NAN, 0.0], vec![0.0; 3]]) {
        Err(Error::NonFiniteAction { index: 1, who, .. }) => assert_eq!(who, "agent_0"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        env.step_global(&[0.0; 5]),
        Err(Error::ActionLength { .. })
    ));
    assert!(matches!(
        env.step_global(&[0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0]),
        Err(Error::NonFiniteAction { .. })
    ));
    // The env is still usable after rejected actions.
    assert!(env.step(&[vec![0.0; 3], vec![0.0; 3]]).is_ok());
}

#[test]
fn bad_states_are_typed_errors() {
    let mut env = common::env(TaskId::Ant2x4);
    let q = env.model().qpos0.clone();
    assert!(matches!(
        env.reset_to(&q[..14], &[0.0; 14]),
        Err(Error::InvalidState(_))
    ));
    let mut nan = q.clone();
    nan[0] = f64::NAN;
    assert!(matches!(
        env.reset_to(&nan, &[0.0; 14]),
        Err(Error::InvalidState(_))
    ));
    let mut zero_quat = q.clone();
    zero_quat[3] = 0.0;
    assert!(matches!(
        env.reset_to(&zero_quat, &[0.0; 14]),
        Err(Error::InvalidState(_))
    ));
}

#[test]
fn an_exploding_simulation_ends_the_episode_with_a_flag() {
    let mut env = common::env(TaskId::HalfCheetah2x3);
    let q = env.model().qpos0.clone();
    let mut v = vec![0.0; 9];
    v[3] = 1e9; // a thigh spinning at 1e9 rad/s
    env.reset_to(&q, &v).unwrap();
    let s = env.step(&[vec![0.0; 3], vec![0.0; 3]]).unwrap();
    assert_eq!(s.end, StepEnd::Diverged);
    assert!(s.end.is_truncated() && !s.end.is_terminated());
    assert!(
        s.obs
            .iter()
            .flatten()
            .chain(s.state.iter())
            .all(|x| x.is_finite())
    );
    assert!(matches!(
        env.step(&[vec![0.0; 3], vec![0.0; 3]]),
        Err(Error::EpisodeOver)
    ));
}

#[test]
fn unknown_tasks_are_rejected() {
    assert!(matches!(
        "walker-2x3".parse::<TaskId>(),
        Err(Error::UnknownTask(_))
    ));
}

#[test]
fn a_planar_root_with_its_hinge_before_a_slide_is_refused_by_the_rapier_backend() {
    // rootx and rooty's roles swapped: Rapier's joint would translate along unrotated axes where
    // MuJoCo's joint loop rotates them, so the Rapier backend refuses the model, naming the dof
    // (the model itself is valid MuJoCo, and loads).
    let dir = broken_assets("half_cheetah.sim.json", |t| {
        let x =
            "\"name\": \"rootx\",\n    \"type\": \"slide\",\n    \"axis\": [\n     1.0,\n     0.0,";
        let y =
            "\"name\": \"rooty\",\n    \"type\": \"hinge\",\n    \"axis\": [\n     0.0,\n     1.0,";
        assert!(
            t.contains(x) && t.contains(y),
            "the sidecar's layout changed"
        );
        t.replacen(
            x,
            "\"name\": \"rootx\",\n    \"type\": \"hinge\",\n    \"axis\": [\n     0.0,\n     1.0,",
            1,
        )
        .replacen(
            y,
            "\"name\": \"rooty\",\n    \"type\": \"slide\",\n    \"axis\": [\n     1.0,\n     0.0,",
            1,
        )
    });
    let model =
        std::sync::Arc::new(RobotModel::load_sidecar(dir.join("half_cheetah.sim.json")).unwrap());
    let e = deepsafempc::physics::RapierBackend::new(
        model,
        &deepsafempc::physics::RapierSettings::default(),
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(
        e.contains("root.dofs[1]") && e.contains("before its hinge"),
        "{e}"
    );
}

#[test]
fn a_planar_slide_along_the_planes_normal_is_an_error_not_a_panic() {
    let dir = broken_assets("half_cheetah.sim.json", |t| {
        let x =
            "\"name\": \"rootx\",\n    \"type\": \"slide\",\n    \"axis\": [\n     1.0,\n     0.0,";
        assert!(t.contains(x), "the sidecar's layout changed");
        t.replacen(
            x,
            "\"name\": \"rootx\",\n    \"type\": \"slide\",\n    \"axis\": [\n     0.0,\n     1.0,",
            1,
        )
    });
    // Refused when the model loads, or else when the Rapier backend is built from it.
    let e = match RobotModel::load_sidecar(dir.join("half_cheetah.sim.json")) {
        Err(e) => e.to_string(),
        Ok(model) => deepsafempc::physics::RapierBackend::new(
            std::sync::Arc::new(model),
            &deepsafempc::physics::RapierSettings::default(),
        )
        .err()
        .expect("refused")
        .to_string(),
    };
    assert!(e.contains("rootx"), "{e}");
}
