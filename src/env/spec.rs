//! Task definitions: the Safety-Gymnasium multi-agent velocity tasks on the Gymnasium -v4 envs
//! (Safety-Gymnasium's `safe_mujoco_multi.py` over Gymnasium-Robotics' MaMuJoCo 1.2.2), each defined once as plain data.
//!
//! Agents, observation graphs and actuators refer to joints by name and to generalized
//! coordinates by MuJoCo index; both are resolved against the robot model when an environment
//! is built, so a task works on any physics backend.

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use crate::error::Error;

/// The three DeepSafeMPC tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
pub enum TaskId {
    /// HalfCheetah, back leg vs front leg (3 joints each).
    HalfCheetah2x3,
    /// Swimmer, one rotor each.
    Swimmer2x1,
    /// Ant, two legs (hip + ankle) each.
    Ant2x4,
}

impl TaskId {
    /// Every task, in CLI order.
    pub const ALL: [TaskId; 3] = [TaskId::HalfCheetah2x3, TaskId::Swimmer2x1, TaskId::Ant2x4];

    /// CLI name, e.g. `halfcheetah-2x3`.
    pub fn name(self) -> &'static str {
        match self {
            TaskId::HalfCheetah2x3 => "halfcheetah-2x3",
            TaskId::Swimmer2x1 => "swimmer-2x1",
            TaskId::Ant2x4 => "ant-2x4",
        }
    }

    /// File stem of the reference data (`refdata/.../<stem>_sine.json`).
    pub fn refdata_stem(self) -> &'static str {
        match self {
            TaskId::HalfCheetah2x3 => "halfcheetah",
            TaskId::Swimmer2x1 => "swimmer",
            TaskId::Ant2x4 => "ant",
        }
    }

    /// The task's full definition.
    pub fn spec(self) -> TaskSpec {
        match self {
            TaskId::HalfCheetah2x3 => half_cheetah_2x3(),
            TaskId::Swimmer2x1 => swimmer_2x1(),
            TaskId::Ant2x4 => ant_2x4(),
        }
    }
}

impl fmt::Display for TaskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TaskId {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let key = s.to_ascii_lowercase().replace(['_', ' '], "-");
        TaskId::ALL
            .into_iter()
            .find(|t| t.name() == key || t.refdata_stem() == key)
            .ok_or_else(|| Error::UnknownTask(s.to_string()))
    }
}

/// Which speed the Safety-Gymnasium cost thresholds (all from a finite difference of the torso
/// frame position over one control step).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum CostVelocity {
    /// `sqrt(vx² + 0²) = |vx|` (HalfCheetah: its info has no `y_velocity`).
    AbsX,
    /// Signed `vx` (Safety-Gymnasium's Swimmer override).
    SignedX,
    /// `sqrt(vx² + vy²)` (Ant).
    PlanarSpeed,
}

impl CostVelocity {
    /// How many signed velocity components the cost reads: vx, or (vx, vy) for the Ant.
    pub fn components(self) -> usize {
        match self {
            CostVelocity::AbsX | CostVelocity::SignedX => 1,
            CostVelocity::PlanarSpeed => 2,
        }
    }
    /// The signed components from a step's (vx, vy), `components()` long.
    pub fn signed_components(self, vx: f64, vy: f64) -> Vec<f64> {
        match self {
            CostVelocity::AbsX | CostVelocity::SignedX => vec![vx],
            CostVelocity::PlanarSpeed => vec![vx, vy],
        }
    }
    /// The velocity the threshold applies to, from the signed components.
    pub fn from_components(self, v: &[f64]) -> f64 {
        match self {
            CostVelocity::AbsX => v[0].abs(),
            CostVelocity::SignedX => v[0],
            CostVelocity::PlanarSpeed => v[0].hypot(v[1]),
        }
    }
}

/// How Gymnasium's `reset_model` perturbs qvel (qpos always gets `U(-scale, scale)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum QvelNoise {
    /// `scale · N(0, 1)` (HalfCheetah-v4, Ant-v4).
    Normal,
    /// `U(-scale, scale)` (Swimmer-v4).
    Uniform,
}

/// A node of MaMuJoCo's observation graph (Gymnasium-Robotics 1.2.2 `obsk.py`).
#[derive(Debug, Clone, Serialize)]
pub struct ObsNode {
    /// MaMuJoCo's name for the node (matches an agent's `nodes` and the `edges`).
    pub label: &'static str,
    /// The hinge this node observes (its qpos and, unless overridden, its qvel).
    pub joint: &'static str,
    /// Replaces the node's "qvel" category by these qvel indices (Swimmer's quirk).
    pub qvel_override: Option<Vec<usize>>,
}

/// A global node: observed by every agent.
#[derive(Debug, Clone, Serialize)]
pub struct GlobalNode {
    /// MaMuJoCo's name for the global node.
    pub label: &'static str,
    /// qpos indices every agent observes.
    pub qpos: Vec<usize>,
    /// qvel indices every agent observes.
    pub qvel: Vec<usize>,
}

/// One agent: the joints (observation-graph nodes) whose actuators it drives.
#[derive(Debug, Clone, Serialize)]
pub struct AgentSpec {
    /// Agent name as in MaMuJoCo, e.g. `agent_0`.
    pub name: &'static str,
    /// Observation-graph node labels, in the agent's local action order.
    pub nodes: Vec<&'static str>,
}

/// One task, as plain data: its agent partition, observation graph, reward and cost constants.
#[derive(Debug, Clone, Serialize)]
pub struct TaskSpec {
    /// Which task this is.
    pub id: TaskId,
    /// Safety-Gymnasium scenario and partition, e.g. ("HalfCheetah", "2x3").
    pub scenario: &'static str,
    /// The partition, e.g. `2x3`: agents × joints each.
    pub agent_conf: &'static str,
    /// Asset stem under `assets/urdf/`.
    pub asset: &'static str,
    /// The agents, in MaMuJoCo order.
    pub agents: Vec<AgentSpec>,
    /// The observation graph's joint nodes.
    pub nodes: Vec<ObsNode>,
    /// Hyperedges between node labels.
    pub edges: Vec<Vec<&'static str>>,
    /// Nodes every agent observes (the root's coordinates).
    pub globals: Vec<GlobalNode>,
    /// The single-agent -v4 observation (= MaMuJoCo `state()`) is `qpos[state_qpos_from..] ++ qvel`.
    pub state_qpos_from: usize,
    /// Reward per unit forward velocity (1 in every task).
    pub forward_reward_weight: f64,
    /// Weight of the `|action|²` control cost (0.1 / 1e-4 / 0.5).
    pub ctrl_cost_weight: f64,
    /// Paid every step (Ant-v4: `healthy_reward · [healthy or terminate_when_unhealthy]` = 1).
    pub healthy_reward: f64,
    /// Ant-v4 termination: not (state finite and `lo <= qpos[index] <= hi`).
    pub healthy_z: Option<(usize, [f64; 2])>,
    /// Which velocity the cost threshold applies to.
    pub cost_velocity: CostVelocity,
    /// Safety-Gymnasium `TASK_VELCITY_THRESHOLD[scenario][agent_conf]`; cost = 1 if v > threshold.
    pub velocity_threshold: f64,
    /// Half-width of the reset noise on qpos (and scale of qvel's); 0.1 in every task.
    pub reset_noise_scale: f64,
    /// The distribution of the qvel reset noise.
    pub qvel_noise: QvelNoise,
    /// Time limit in control steps (1000).
    pub max_episode_steps: usize,
    /// Link whose frame origin gives the velocities (the torso).
    pub velocity_link: &'static str,
    /// HalfCheetah-v4 and Swimmer-v4 difference the root slides' qpos (x, and y if given) instead;
    /// Ant-v4 differences `data.xpos` of the torso, which MuJoCo leaves one substep stale.
    pub velocity_qpos: Option<(usize, Option<usize>)>,
}

impl TaskSpec {
    /// Number of agents (2 in every task).
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }
}

fn node(label: &'static str, joint: &'static str) -> ObsNode {
    ObsNode {
        label,
        joint,
        qvel_override: None,
    }
}

fn half_cheetah_2x3() -> TaskSpec {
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
        nodes: ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"]
            .into_iter()
            .map(|n| node(n, n))
            .collect(),
        edges: vec![
            vec!["bfoot", "bshin"],
            vec!["bshin", "bthigh"],
            vec!["bthigh", "fthigh"],
            vec!["fthigh", "fshin"],
            vec!["fshin", "ffoot"],
        ],
        globals: vec![
            // root_x's position is suppressed: the x coordinate is not observed.
            GlobalNode {
                label: "root_x",
                qpos: vec![],
                qvel: vec![0],
            },
            GlobalNode {
                label: "root_z",
                qpos: vec![1],
                qvel: vec![1],
            },
            GlobalNode {
                label: "root_y",
                qpos: vec![2],
                qvel: vec![2],
            },
        ],
        state_qpos_from: 1,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 0.1,
        healthy_reward: 0.0,
        healthy_z: None,
        cost_velocity: CostVelocity::AbsX,
        velocity_threshold: 3.227,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Normal,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_qpos: Some((0, None)),
    }
}

fn swimmer_2x1() -> TaskSpec {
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
                qvel_override: Some(vec![0, 3]),
            },
            ObsNode {
                label: "rot3",
                joint: "motor2_rot",
                qvel_override: Some(vec![1, 4]),
            },
        ],
        edges: vec![vec!["rot2", "rot3"]],
        globals: vec![GlobalNode {
            label: "free_body_rot",
            qpos: vec![2],
            qvel: vec![2],
        }],
        state_qpos_from: 2,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 1e-4,
        healthy_reward: 0.0,
        healthy_z: None,
        cost_velocity: CostVelocity::SignedX,
        velocity_threshold: 0.04891,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Uniform,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_qpos: Some((0, Some(1))),
    }
}

fn ant_2x4() -> TaskSpec {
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
        }],
        state_qpos_from: 2,
        forward_reward_weight: 1.0,
        ctrl_cost_weight: 0.5,
        healthy_reward: 1.0,
        healthy_z: Some((2, [0.2, 1.0])),
        cost_velocity: CostVelocity::PlanarSpeed,
        velocity_threshold: 2.522,
        reset_noise_scale: 0.1,
        qvel_noise: QvelNoise::Normal,
        max_episode_steps: 1000,
        velocity_link: "torso",
        velocity_qpos: None,
    }
}

/// Serde for a [`TaskId`] as its CLI name (`halfcheetah-2x3`), as run files record it.
pub(crate) mod task_by_name {
    use super::TaskId;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(task: &TaskId, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(task.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<TaskId, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}
