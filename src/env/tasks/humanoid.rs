//! Humanoid-v4 under MaMuJoCo 1.2.2's `9|8` partition: the upper body against the lower.
//!
//! The one task whose agents observe MuJoCo's body quantities: each node lists the bodies
//! whose `cinert`, `cvel` and `cfrc_ext` rows it shows (once per agent, as `obsk.py`'s
//! `build_obs` de-duplicates them), and the global state is Humanoid-v4's 376-entry
//! observation.

use super::node;
use crate::env::spec::{
    AgentSpec, Category, CostVelocity, GlobalNode, Health, ObsNode, QvelNoise, TaskId, TaskSpec,
    VelocityPoint,
};

/// A node that observes `bodies` (MuJoCo body names).
fn with_bodies(label: &'static str, bodies: &[&'static str]) -> ObsNode {
    ObsNode {
        bodies: bodies.to_vec(),
        ..node(label, label)
    }
}

/// `obsk.py`'s graph: every hinge a node named after it, with its bodies.
fn nodes() -> Vec<ObsNode> {
    const TORSO: [&str; 3] = ["torso", "lwaist", "pelvis"];
    const RIGHT_ARM_BODIES: [&str; 3] = ["torso", "right_upper_arm", "right_lower_arm"];
    const LEFT_ARM_BODIES: [&str; 3] = ["torso", "left_upper_arm", "left_lower_arm"];
    vec![
        // obsk.py gives the abdomen's nodes qpos ids -17, -16, -15 in actuator order (y, z, x)
        // while the model's dofs run z, y, x: the y node reads z's coordinates and back.
        ObsNode {
            observed_joint: Some("abdomen_z"),
            ..with_bodies("abdomen_y", &TORSO)
        },
        ObsNode {
            observed_joint: Some("abdomen_y"),
            ..with_bodies("abdomen_z", &TORSO)
        },
        with_bodies("abdomen_x", &["pelvis", "right_thigh", "left_thigh"]),
        with_bodies("right_hip_x", &["right_thigh", "right_shin"]),
        with_bodies("right_hip_z", &["right_thigh", "right_shin"]),
        with_bodies("right_hip_y", &["right_thigh", "right_shin"]),
        with_bodies("right_knee", &["right_shin", "right_foot"]),
        with_bodies("left_hip_x", &["left_thigh", "left_shin"]),
        with_bodies("left_hip_z", &["left_thigh", "left_shin"]),
        with_bodies("left_hip_y", &["left_thigh", "left_shin"]),
        with_bodies("left_knee", &["left_shin", "left_foot"]),
        with_bodies("right_shoulder1", &RIGHT_ARM_BODIES),
        with_bodies("right_shoulder2", &RIGHT_ARM_BODIES),
        with_bodies("right_elbow", &["right_lower_arm"]),
        with_bodies("left_shoulder1", &LEFT_ARM_BODIES),
        with_bodies("left_shoulder2", &LEFT_ARM_BODIES),
        with_bodies("left_elbow", &["left_lower_arm"]),
    ]
}

/// The upper body (abdomen and arms, 9 joints) against the lower (legs, 8), threshold 0.58 m/s
/// on the mass centre's planar speed.
pub fn upper_and_lower_body() -> TaskSpec {
    const ABDOMEN: [&str; 3] = ["abdomen_x", "abdomen_y", "abdomen_z"];
    const RIGHT_ARM: [&str; 3] = ["right_shoulder1", "right_shoulder2", "right_elbow"];
    const LEFT_ARM: [&str; 3] = ["left_shoulder1", "left_shoulder2", "left_elbow"];
    const RIGHT_LEG: [&str; 4] = ["right_hip_x", "right_hip_y", "right_hip_z", "right_knee"];
    const LEFT_LEG: [&str; 4] = ["left_hip_x", "left_hip_y", "left_hip_z", "left_knee"];
    // A hip is its leg's first three joints, a shoulder its arm's first two.
    let (right_hip, left_hip) = (&RIGHT_LEG[..3], &LEFT_LEG[..3]);
    let (right_shoulder, left_shoulder) = (&RIGHT_ARM[..2], &LEFT_ARM[..2]);
    TaskSpec {
        id: TaskId::Humanoid9And8,
        scenario: "Humanoid",
        agent_conf: "9|8",
        asset: "humanoid",
        // The local action order is the partition's (obsk.py's `parts`), not sorted.
        agents: vec![
            AgentSpec {
                name: "agent_0",
                nodes: [&ABDOMEN[..], &RIGHT_ARM, &LEFT_ARM].concat(),
            },
            AgentSpec {
                name: "agent_1",
                nodes: [RIGHT_LEG, LEFT_LEG].concat(),
            },
        ],
        nodes: nodes(),
        edges: vec![
            ABDOMEN.to_vec(),
            right_hip.to_vec(),
            left_hip.to_vec(),
            LEFT_ARM.to_vec(),
            RIGHT_ARM.to_vec(),
            LEFT_LEG.to_vec(),
            RIGHT_LEG.to_vec(),
            [left_shoulder, &ABDOMEN].concat(),
            [right_shoulder, &ABDOMEN].concat(),
            [&ABDOMEN[..], left_hip].concat(),
            [&ABDOMEN[..], right_hip].concat(),
        ],
        globals: vec![GlobalNode {
            label: "root",
            qpos: (2..7).collect(),
            qvel: (0..6).collect(),
            qfrc_actuator: (0..6).collect(),
        }],
        local_categories: vec![
            Category::Qpos,
            Category::Qvel,
            Category::Cinert,
            Category::Cvel,
            Category::QfrcActuator,
            Category::CfrcExt,
        ],
        state_qpos_from: 2,
        state_bodies: true,
        forward_reward_weight: 1.25,
        ctrl_cost_weight: 0.1,
        healthy_reward: 5.0,
        // Humanoid-v4: 1 < z < 2, strict.
        health: Some(Health {
            z: (2, [1.0, 2.0]),
            angle: None,
            state_band: None,
            open: true,
        }),
        obs_qvel_clip: None,
        state_qvel_clip: None,
        cost_velocity: CostVelocity::PlanarSpeed,
        velocity_threshold: 0.58,
        reset_noise_scale: 1e-2,
        qvel_noise: QvelNoise::Uniform,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_point: VelocityPoint::MassCentre,
    }
}
