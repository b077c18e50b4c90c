//! Hopper-v4 under MaMuJoCo 1.2.2's 3x1 partition.

use super::{node, one_node_each, planar_root_globals};
use crate::env::spec::{
    Category, CostVelocity, Health, QvelNoise, TaskId, TaskSpec, VelocityPoint,
};

const JOINTS: [&str; 3] = ["thigh_joint", "leg_joint", "foot_joint"];

/// One joint per agent (threshold 0.9613 m/s on |vx|).
pub fn three_by_one() -> TaskSpec {
    TaskSpec {
        id: TaskId::Hopper3x1,
        scenario: "Hopper",
        agent_conf: "3x1",
        asset: "hopper",
        agents: one_node_each(&JOINTS),
        nodes: JOINTS.into_iter().map(|n| node(n, n)).collect(),
        edges: vec![
            vec!["foot_joint", "leg_joint"],
            vec!["leg_joint", "thigh_joint"],
        ],
        globals: planar_root_globals(),
        local_categories: vec![Category::Qpos, Category::Qvel],
        state_qpos_from: 1,
        state_bodies: false,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 1e-3,
        healthy_reward: 1.0,
        // Hopper-v4: 0.7 < z, |pitch| < 0.2 and every other coordinate and velocity inside
        // ±100, all strict.
        health: Some(Health {
            z: (1, [0.7, f64::INFINITY]),
            angle: Some((2, [-0.2, 0.2])),
            state_band: Some([-100.0, 100.0]),
            open: true,
        }),
        // MaMuJoCo clips every velocity it shows the Hopper's agents, and Hopper-v4 its own
        // observation's.
        obs_qvel_clip: Some(10.0),
        state_qvel_clip: Some(10.0),
        cost_velocity: CostVelocity::AbsX,
        velocity_threshold: 0.9613,
        reset_noise_scale: 5e-3,
        qvel_noise: QvelNoise::Uniform,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::RootSlides(0, None),
    }
}
