//! HalfCheetah-v4 under MaMuJoCo 1.2.2's two partitions: 2x3 (back leg, front leg) and 6x1.

use super::node;
use crate::env::spec::{
    AgentSpec, Category, CostVelocity, QvelNoise, TaskId, TaskSpec, VelocityPoint,
};

const JOINTS: [&str; 6] = ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"];

/// Back leg against front leg, three joints each (Safety-Gymnasium threshold 3.227 m/s).
pub fn two_by_three() -> TaskSpec {
    TaskSpec {
        id: TaskId::HalfCheetah2x3,
        scenario: "HalfCheetah",
        agent_conf: "2x3",
        asset: "half_cheetah",
        agents: vec![
            AgentSpec {
                name: "agent_0",
                nodes: vec!["bthigh", "bshin", "bfoot"],
            },
            AgentSpec {
                name: "agent_1",
                nodes: vec!["fthigh", "fshin", "ffoot"],
            },
        ],
        nodes: JOINTS.into_iter().map(|n| node(n, n)).collect(),
        edges: vec![
            vec!["bfoot", "bshin"],
            vec!["bshin", "bthigh"],
            vec!["bthigh", "fthigh"],
            vec!["fthigh", "fshin"],
            vec!["fshin", "ffoot"],
        ],
        globals: super::planar_root_globals(),
        local_categories: vec![Category::Qpos, Category::Qvel],
        state_qpos_from: 1,
        state_bodies: false,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 0.1,
        healthy_reward: 0.0,
        health: None,
        obs_qvel_clip: None,
        state_qvel_clip: None,
        cost_velocity: CostVelocity::AbsX,
        velocity_threshold: 3.227,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Normal,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::RootSlides(0, None),
    }
}

/// One joint per agent, six agents (threshold 2.932 m/s).
pub fn six_by_one() -> TaskSpec {
    TaskSpec {
        id: TaskId::HalfCheetah6x1,
        agent_conf: "6x1",
        agents: super::one_node_each(&JOINTS),
        velocity_threshold: 2.932,
        ..two_by_three()
    }
}
