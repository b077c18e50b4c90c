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

#[test]
fn rgb_frame_draws_the_robot_the_ground_and_refuses_bad_sizes() {
    use deepsafempc::viz::render::{PALETTE, rgb_frame};
    let mut env = common::env(TaskId::HalfCheetah2x3);
    let q = env.model().qpos0.clone();
    env.reset_to(&q, &[0.0; 9]).unwrap();
    let (w, h) = (480, 240);
    let img = rgb_frame(&env, (w, h)).unwrap();
    assert_eq!(img.len(), w * h * 3);
    let pixel = |img: &[u8], row: usize, col: usize| -> [u8; 3] {
        let i = (row * w + col) * 3;
        [img[i], img[i + 1], img[i + 2]]
    };
    // Side view, 1.5 m tall window from -0.3 m: 160 px per metre. The torso (z = 0.7) is on
    // row 240 - 1.0 · 160 = 80 at the camera's centre column; the ground (z = 0) on row 192.
    assert_eq!(pixel(&img, 80, w / 2), PALETTE[1], "torso");
    assert_eq!(pixel(&img, 192, 2), PALETTE[2], "ground line");
    assert_eq!(pixel(&img, 0, 0), PALETTE[0], "background");
    // The image follows the state: a few steps of torque change it.
    for _ in 0..10 {
        env.step_global(&[1.0, -1.0, 1.0, -1.0, 1.0, -1.0]).unwrap();
    }
    assert_ne!(rgb_frame(&env, (w, h)).unwrap(), img);
    for bad in [(0, 10), (10, 0), (5000, 10)] {
        assert!(rgb_frame(&env, bad).is_err(), "{bad:?}");
    }
    // The Swimmer is drawn from above, centred on it.
    let swimmer = common::env(TaskId::Swimmer2x1);
    let top = rgb_frame(&swimmer, (200, 100)).unwrap();
    assert!(top.chunks(3).filter(|p| *p == PALETTE[1]).count() > 100);
}
