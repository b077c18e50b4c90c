//! Ant-v4 (no contact forces in the observation) under MaMuJoCo 1.2.2's 2x4 and 4x2 partitions.

use super::node;
use crate::env::spec::{
    AgentSpec, Category, CostVelocity, GlobalNode, Health, QvelNoise, TaskId, TaskSpec,
    VelocityPoint,
};

/// Two legs (hip + ankle) per agent (threshold 2.522 m/s on the planar speed).
pub fn two_by_four() -> TaskSpec {
    TaskSpec {
        id: TaskId::Ant2x4,
        scenario: "Ant",
        agent_conf: "2x4",
        asset: "ant",
        agents: vec![
            AgentSpec {
                name: "agent_0",
                nodes: vec!["hip1", "ankle1", "hip2", "ankle2"],
            },
            AgentSpec {
                name: "agent_1",
                nodes: vec!["hip3", "ankle3", "hip4", "ankle4"],
            },
        ],
        nodes: vec![
            node("hip1", "hip_1"),
            node("ankle1", "ankle_1"),
            node("hip2", "hip_2"),
            node("ankle2", "ankle_2"),
            node("hip3", "hip_3"),
            node("ankle3", "ankle_3"),
            node("hip4", "hip_4"),
            node("ankle4", "ankle_4"),
        ],
        edges: vec![
            vec!["ankle4", "hip4"],
            vec!["ankle1", "hip1"],
            vec!["ankle2", "hip2"],
            vec!["ankle3", "hip3"],
            vec!["hip4", "hip1", "hip2", "hip3"],
        ],
        globals: vec![GlobalNode {
            label: "torso",
            qpos: (2..7).collect(),
            qvel: (0..6).collect(),
            qfrc_actuator: vec![],
        }],
        local_categories: vec![Category::Qpos, Category::Qvel],
        state_qpos_from: 2,
        state_bodies: false,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 0.5,
        healthy_reward: 1.0,
        // Ant-v4: healthy while finite (the env's divergence check) and 0.2 ≤ z ≤ 1.
        health: Some(Health {
            z: (2, [0.2, 1.0]),
            angle: None,
            state_band: None,
            open: false,
        }),
        obs_qvel_clip: None,
        state_qvel_clip: None,
        cost_velocity: CostVelocity::PlanarSpeed,
        velocity_threshold: 2.522,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Normal,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::TorsoFrame,
    }
}

/// One leg (hip + ankle) per agent, four agents (threshold 2.418 m/s).
pub fn four_by_two() -> TaskSpec {
    let leg = |name, hip, ankle| AgentSpec {
        name,
        nodes: vec![hip, ankle],
    };
    TaskSpec {
        id: TaskId::Ant4x2,
        agent_conf: "4x2",
        agents: vec![
            leg("agent_0", "hip1", "ankle1"),
            leg("agent_1", "hip2", "ankle2"),
            leg("agent_2", "hip3", "ankle3"),
            leg("agent_3", "hip4", "ankle4"),
        ],
        velocity_threshold: 2.418,
        ..two_by_four()
    }
}
