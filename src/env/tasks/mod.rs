//! The task table: every Safety-Gymnasium multi-agent velocity task as plain data, one file per
//! robot. Each definition follows Gymnasium's -v4 env (reward, termination, reset noise),
//! Gymnasium-Robotics 1.2.2's MaMuJoCo (agents, observation graph) and Safety-Gymnasium 1.0.0's
//! `safe_mujoco_multi.py` (cost velocity and threshold); `tests/tasks.rs` checks each against
//! the reference task table and MaMuJoCo's own observations.

pub mod ant;
pub mod half_cheetah;
pub mod hopper;
pub mod humanoid;
pub mod swimmer;
pub mod walker2d;

use super::spec::{AgentSpec, GlobalNode, ObsNode};

/// An observation-graph node that observes the hinge of the same name.
fn node(label: &'static str, joint: &'static str) -> ObsNode {
    ObsNode {
        label,
        joint,
        observed_joint: None,
        qvel_override: None,
        bodies: vec![],
    }
}

/// One agent per node, `agent_0` … in the given order.
fn one_node_each(nodes: &[&'static str]) -> Vec<AgentSpec> {
    const NAMES: [&str; 8] = [
        "agent_0", "agent_1", "agent_2", "agent_3", "agent_4", "agent_5", "agent_6", "agent_7",
    ];
    nodes
        .iter()
        .zip(NAMES)
        .map(|(&n, name)| AgentSpec {
            name,
            nodes: vec![n],
        })
        .collect()
}

/// The planar robots' root in MaMuJoCo: x's position is not observed; z and pitch are.
fn planar_root_globals() -> Vec<GlobalNode> {
    vec![
        GlobalNode {
            label: "root_x",
            qpos: vec![],
            qvel: vec![0],
            qfrc_actuator: vec![],
        },
        GlobalNode {
            label: "root_z",
            qpos: vec![1],
            qvel: vec![1],
            qfrc_actuator: vec![],
        },
        GlobalNode {
            label: "root_y",
            qpos: vec![2],
            qvel: vec![2],
            qfrc_actuator: vec![],
        },
    ]
}
