//! Swimmer-v4 under MaMuJoCo 1.2.2's 2x1 partition, with Safety-Gymnasium's signed-velocity cost.

use crate::env::spec::{
    AgentSpec, Category, CostVelocity, GlobalNode, ObsNode, QvelNoise, TaskId, TaskSpec,
    VelocityPoint,
};

/// One rotor per agent (threshold 0.04891 m/s on the signed forward velocity).
pub fn two_by_one() -> TaskSpec {
    TaskSpec {
        id: TaskId::Swimmer2x1,
        scenario: "Swimmer",
        agent_conf: "2x1",
        asset: "swimmer",
        agents: vec![
            AgentSpec {
                name: "agent_0",
                nodes: vec!["rot2"],
            },
            AgentSpec {
                name: "agent_1",
                nodes: vec!["rot3"],
            },
        ],
        nodes: vec![
            ObsNode {
                label: "rot2",
                joint: "motor1_rot",
                observed_joint: None,
                qvel_override: Some(vec![0, 3]),
                bodies: vec![],
            },
            ObsNode {
                label: "rot3",
                joint: "motor2_rot",
                observed_joint: None,
                qvel_override: Some(vec![1, 4]),
                bodies: vec![],
            },
        ],
        edges: vec![vec!["rot2", "rot3"]],
        globals: vec![GlobalNode {
            label: "free_body_rot",
            qpos: vec![2],
            qvel: vec![2],
            qfrc_actuator: vec![],
        }],
        local_categories: vec![Category::Qpos, Category::Qvel],
        state_qpos_from: 2,
        state_bodies: false,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 1e-4,
        healthy_reward: 0.0,
        health: None,
        obs_qvel_clip: None,
        state_qvel_clip: None,
        cost_velocity: CostVelocity::SignedX,
        velocity_threshold: 0.04891,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Uniform,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::RootSlides(0, Some(1)),
    }
}
