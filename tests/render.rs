//! Gait pictures: the projected capsules follow the robot, and both file formats are written.

mod common;

use deepsafempc::env::TaskId;
use deepsafempc::viz::render::{View, snapshot, write_gif, write_svg};

#[test]
fn capsules_project_where_the_robot_is() {
    let mut env = common::env(TaskId::HalfCheetah2x3);
    let q = env.model().qpos0.clone();
    env.reset_to(&q, &[0.0; 9]).unwrap();
    let s = snapshot(&env, View::Side);
    assert_eq!(s.len(), 8, "8 capsules (torso, head, 6 leg segments)");
    // The torso capsule spans x in [-0.5, 0.5] at height 0.7.
    let t = s[0];
    assert!((t.a[0].abs() - 0.5).abs() < 1e-9 && (t.b[0].abs() - 0.5).abs() < 1e-9);
    assert!((t.a[1] - 0.7).abs() < 1e-9 && (t.radius - 0.046).abs() < 1e-12);
}

#[test]
fn writes_svg_and_gif() {
    let mut env = common::env(TaskId::Ant2x4);
    env.reset(Some(0));
    let mut frames = vec![snapshot(&env, View::Side)];
    for _ in 0..5 {
        env.step_global(&[0.5; 8]).unwrap();
        frames.push(snapshot(&env, View::Side));
    }
    let dir = common::scratch_dir("render");
    let svg = dir.join("ant.svg");
    let gif = dir.join("ant.gif");
    write_svg(&svg, &frames, 0.05, View::Side, "ant").unwrap();
    write_gif(&gif, &frames, 0.05, View::Side).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.matches("<animate").count() == frames.len());
    assert_eq!(&std::fs::read(&gif).unwrap()[..6], b"GIF89a");
}
