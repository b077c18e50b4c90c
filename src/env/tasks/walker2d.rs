//! Walker2d-v4 under MaMuJoCo 1.2.2's 2x3 partition.

use super::{node, planar_root_globals};
use crate::env::spec::{
    AgentSpec, Category, CostVelocity, GlobalNode, Health, QvelNoise, TaskId, TaskSpec,
    VelocityPoint,
};

/// Right leg against left leg, three joints each (threshold 1.641 m/s on |vx|).
pub fn two_by_three() -> TaskSpec {
    let joints = [
        "thigh_joint",
        "leg_joint",
        "foot_joint",
        "thigh_left_joint",
        "leg_left_joint",
        "foot_left_joint",
    ];
    TaskSpec {
        id: TaskId::Walker2d2x3,
        scenario: "Walker2d",
        agent_conf: "2x3",
        asset: "walker2d",
        // MaMuJoCo lists each leg foot first, so an agent's first action drives its foot.
        agents: vec![
            AgentSpec {
                name: "agent_0",
                nodes: vec!["foot_joint", "leg_joint", "thigh_joint"],
            },
            AgentSpec {
                name: "agent_1",
                nodes: vec!["foot_left_joint", "leg_left_joint", "thigh_left_joint"],
            },
        ],
        nodes: joints.into_iter().map(|n| node(n, n)).collect(),
        edges: vec![
            vec!["foot_joint", "leg_joint"],
            vec!["leg_joint", "thigh_joint"],
            vec!["foot_left_joint", "leg_left_joint"],
            vec!["leg_left_joint", "thigh_left_joint"],
            vec!["thigh_joint", "thigh_left_joint"],
        ],
        // MaMuJoCo 1.2.2 lists root_x twice and root_y not at all (`globals = [root_x, root_x,
        // root_z]`): its agents see x's velocity twice and never the pitch.
        globals: {
            let [x, z, _pitch] =
                <[GlobalNode; 3]>::try_from(planar_root_globals()).expect("three root globals");
            vec![x.clone(), x, z]
        },
        local_categories: vec![Category::Qpos, Category::Qvel],
        state_qpos_from: 1,
        state_bodies: false,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 1e-3,
        healthy_reward: 1.0,
        // Walker2d-v4: 0.8 < z < 2 and |pitch| < 1, strict.
        health: Some(Health {
            z: (1, [0.8, 2.0]),
            angle: Some((2, [-1.0, 1.0])),
            state_band: None,
            open: true,
        }),
        obs_qvel_clip: None,
        state_qvel_clip: Some(10.0),
        cost_velocity: CostVelocity::AbsX,
        velocity_threshold: 1.641,
        reset_noise_scale: 5e-3,
        qvel_noise: QvelNoise::Uniform,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::RootSlides(0, None),
    }
}
