//! Task definitions: the Safety-Gymnasium multi-agent velocity tasks on the Gymnasium -v4 envs
//! (Safety-Gymnasium's `safe_mujoco_multi.py` over Gymnasium-Robotics' MaMuJoCo 1.2.2), each defined once as plain data.
//!
//! Agents, observation graphs and actuators refer to joints by name and to generalized
//! coordinates by MuJoCo index; both are resolved against the robot model when an environment
//! is built, so a task works on any physics backend.

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use super::tasks;
use crate::error::Error;

/// The Safety-Gymnasium multi-agent velocity tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
pub enum TaskId {
    /// HalfCheetah, back leg vs front leg (3 joints each).
    HalfCheetah2x3,
    /// Swimmer, one rotor each.
    Swimmer2x1,
    /// Ant, two legs (hip + ankle) each.
    Ant2x4,
    /// Ant, one leg (hip + ankle) each.
    Ant4x2,
    /// HalfCheetah, one joint each.
    HalfCheetah6x1,
    /// Hopper, one joint each (thigh, leg, foot).
    Hopper3x1,
    /// Walker2d, right leg vs left leg (3 joints each).
    Walker2d2x3,
    /// Humanoid, upper body (abdomen, arms: 9 joints) vs lower body (legs: 8), Safety-Gymnasium's
    /// `9|8`.
    Humanoid9And8,
}

impl TaskId {
    /// Every task, in CLI order: the paper's three, then the rest of the suite.
    pub const ALL: [TaskId; 8] = [
        TaskId::HalfCheetah2x3,
        TaskId::Swimmer2x1,
        TaskId::Ant2x4,
        TaskId::Ant4x2,
        TaskId::HalfCheetah6x1,
        TaskId::Hopper3x1,
        TaskId::Walker2d2x3,
        TaskId::Humanoid9And8,
    ];

    /// The three tasks of the DeepSafeMPC paper (the shipped policies and the protocol).
    pub const DEEPSAFEMPC: [TaskId; 3] =
        [TaskId::HalfCheetah2x3, TaskId::Swimmer2x1, TaskId::Ant2x4];

    /// CLI name, e.g. `halfcheetah-2x3`. The Humanoid's `9|8` is written `9-8`: a `|` has no
    /// place in a folder or file name (the parser takes either).
    pub fn name(self) -> &'static str {
        match self {
            TaskId::HalfCheetah2x3 => "halfcheetah-2x3",
            TaskId::Swimmer2x1 => "swimmer-2x1",
            TaskId::Ant2x4 => "ant-2x4",
            TaskId::Ant4x2 => "ant-4x2",
            TaskId::HalfCheetah6x1 => "halfcheetah-6x1",
            TaskId::Hopper3x1 => "hopper-3x1",
            TaskId::Walker2d2x3 => "walker2d-2x3",
            TaskId::Humanoid9And8 => "humanoid-9-8",
        }
    }

    /// The robot the task partitions.
    pub fn robot(self) -> Robot {
        match self {
            TaskId::HalfCheetah2x3 | TaskId::HalfCheetah6x1 => Robot::HalfCheetah,
            TaskId::Swimmer2x1 => Robot::Swimmer,
            TaskId::Ant2x4 | TaskId::Ant4x2 => Robot::Ant,
            TaskId::Hopper3x1 => Robot::Hopper,
            TaskId::Walker2d2x3 => Robot::Walker2d,
            TaskId::Humanoid9And8 => Robot::Humanoid,
        }
    }

    /// File stem of the robot's reference trajectories (`refdata/.../<stem>_sine.json`); tasks
    /// on the same robot share them.
    pub fn refdata_stem(self) -> &'static str {
        match self.robot() {
            Robot::HalfCheetah => "halfcheetah",
            Robot::Swimmer => "swimmer",
            Robot::Ant => "ant",
            Robot::Hopper => "hopper",
            Robot::Walker2d => "walker2d",
            Robot::Humanoid => "humanoid",
        }
    }

    /// The task's key in the reference task table (`safety_gymnasium_v4/tasks.json`) and the
    /// stem of its MaMuJoCo observation samples (`<key>_obs.json`).
    pub fn table_key(self) -> &'static str {
        match self {
            TaskId::Ant4x2 => "ant_4x2",
            TaskId::HalfCheetah6x1 => "halfcheetah_6x1",
            other => other.refdata_stem(),
        }
    }

    /// One task per robot, in [`Self::ALL`]'s order: the partition the robot's reference
    /// trajectories were made for. Tasks on one robot share the physics, so the physics checks
    /// and benchmarks run these.
    pub fn one_per_robot() -> Vec<TaskId> {
        Self::ALL
            .into_iter()
            .filter(|t| t.table_key() == t.refdata_stem())
            .collect()
    }

    /// The task's full definition.
    pub fn spec(self) -> TaskSpec {
        match self {
            TaskId::HalfCheetah2x3 => tasks::half_cheetah::two_by_three(),
            TaskId::HalfCheetah6x1 => tasks::half_cheetah::six_by_one(),
            TaskId::Swimmer2x1 => tasks::swimmer::two_by_one(),
            TaskId::Ant2x4 => tasks::ant::two_by_four(),
            TaskId::Ant4x2 => tasks::ant::four_by_two(),
            TaskId::Hopper3x1 => tasks::hopper::three_by_one(),
            TaskId::Walker2d2x3 => tasks::walker2d::two_by_three(),
            TaskId::Humanoid9And8 => tasks::humanoid::upper_and_lower_body(),
        }
    }
}

/// The Gymnasium -v4 robots the tasks partition among their agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Robot {
    /// HalfCheetah-v4: planar, 6 hinges.
    HalfCheetah,
    /// Swimmer-v4: planar in the horizontal plane, 2 rotors, viscous fluid.
    Swimmer,
    /// Ant-v4: free root, 8 hinges.
    Ant,
    /// Hopper-v4: planar, 3 hinges.
    Hopper,
    /// Walker2d-v4: planar, 6 hinges.
    Walker2d,
    /// Humanoid-v4: free root, 17 hinges, self-contacts, RK4 and PGS.
    Humanoid,
}

impl fmt::Display for TaskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A task's CLI name (`hopper-3x1`), case and `_`/space/`|` insensitive (`humanoid-9|8`), or a
/// robot's name alone (`ant`), which means the partition its reference trajectories were made for (the paper's,
/// where the robot is one of the paper's three).
impl FromStr for TaskId {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let key = s.to_ascii_lowercase().replace(['_', ' ', '|'], "-");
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
    /// `sqrt(vx² + 0²) = |vx|` (HalfCheetah, Hopper, Walker2d: their info has no `y_velocity`).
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
    /// `U(-scale, scale)` (Swimmer-v4, Hopper-v4, Walker2d-v4).
    Uniform,
}

/// What MaMuJoCo observes of a node or the robot (`obsk.py`'s categories, in its order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Category {
    /// The node's hinge angle, `qpos`.
    Qpos,
    /// The node's hinge velocity, `qvel`.
    Qvel,
    /// Each of the node's bodies' `cinert` row (10 entries), once per agent.
    Cinert,
    /// Each of the node's bodies' `cvel` row (6 entries), once per agent.
    Cvel,
    /// The actuator force on the node's dof, `qfrc_actuator`.
    QfrcActuator,
    /// Each of the node's bodies' `cfrc_ext` row (6 entries), once per agent.
    CfrcExt,
}

/// A node of MaMuJoCo's observation graph (Gymnasium-Robotics 1.2.2 `obsk.py`).
#[derive(Debug, Clone, Serialize)]
pub struct ObsNode {
    /// MaMuJoCo's name for the node (matches an agent's `nodes` and the `edges`).
    pub label: &'static str,
    /// The hinge this node drives and, unless `observed_joint` says otherwise, observes.
    pub joint: &'static str,
    /// The hinge whose qpos, qvel and actuator force the node observes, where MaMuJoCo's
    /// index table points at another than the one it drives (the Humanoid's `abdomen_y` and
    /// `abdomen_z` read each other's: `obsk.py` numbers them in actuator order, the model's
    /// dofs run z, y, x).
    pub observed_joint: Option<&'static str>,
    /// Replaces the node's "qvel" category by these qvel indices (Swimmer's quirk).
    pub qvel_override: Option<Vec<usize>>,
    /// MuJoCo bodies (by name) whose `cinert`, `cvel` and `cfrc_ext` the node observes.
    pub bodies: Vec<&'static str>,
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
    /// `qfrc_actuator` indices every agent observes (the Humanoid's root dofs).
    pub qfrc_actuator: Vec<usize>,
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
    /// What an agent observes of each of its own nodes (MaMuJoCo's `k_categories[0]`; its
    /// neighbours' it observes the qpos of): qpos and qvel, and the body quantities for the
    /// Humanoid.
    pub local_categories: Vec<Category>,
    /// The single-agent -v4 observation (= MaMuJoCo `state()`) is `qpos[state_qpos_from..] ++ qvel`,
    /// then, where set, every body's `cinert`, `cvel`, the `qfrc_actuator` and every body's
    /// `cfrc_ext` (Humanoid-v4; the world body's rows, zeros, included).
    pub state_qpos_from: usize,
    /// Whether the state continues with the body quantities (see `state_qpos_from`).
    pub state_bodies: bool,
    /// Reward per unit forward velocity (1; the Humanoid 1.25).
    pub forward_reward_weight: f64,
    /// Weight of the `|action|²` control cost (HalfCheetah 0.1, Swimmer 1e-4, Ant 0.5,
    /// Hopper and Walker2d 1e-3, Humanoid 0.1).
    pub ctrl_cost_weight: f64,
    /// Paid every step (`healthy_reward · [healthy or terminate_when_unhealthy]` = 1 on the
    /// Ant, the Hopper and Walker2d, 5 on the Humanoid).
    pub healthy_reward: f64,
    /// Gymnasium's `is_healthy`; leaving it terminates the episode. `None`: never terminates.
    pub health: Option<Health>,
    /// Clip of every qvel entry of the MaMuJoCo local observations (Hopper: 10).
    pub obs_qvel_clip: Option<f64>,
    /// Clip of the qvel part of the -v4 observation, i.e. the global state (Hopper, Walker2d: 10).
    pub state_qvel_clip: Option<f64>,
    /// Which velocity the cost threshold applies to.
    pub cost_velocity: CostVelocity,
    /// Safety-Gymnasium `TASK_VELCITY_THRESHOLD[scenario][agent_conf]`; cost = 1 if v > threshold.
    pub velocity_threshold: f64,
    /// Half-width of the reset noise on qpos (and scale of qvel's): 0.1, Hopper and Walker2d 5e-3,
    /// Humanoid 1e-2.
    pub reset_noise_scale: f64,
    /// The distribution of the qvel reset noise.
    pub qvel_noise: QvelNoise,
    /// Time limit in control steps (1000).
    pub max_episode_steps: usize,
    /// The torso: the link whose frame is the robot's (its pose for the flip check, its
    /// origin where the velocity is [`VelocityPoint::TorsoFrame`]'s).
    pub velocity_link: &'static str,
    /// The point whose finite difference over the control step is the velocity.
    pub velocity_point: VelocityPoint,
}

/// The point whose finite difference is a task's velocity (Gymnasium -v4's `x_velocity`,
/// `y_velocity`), each read as `mj_step` leaves it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum VelocityPoint {
    /// The root slides' qpos: x, and y if given (HalfCheetah-v4, Swimmer-v4, Hopper-v4,
    /// Walker2d-v4).
    RootSlides(usize, Option<usize>),
    /// The torso frame's origin, `data.xpos`, which MuJoCo leaves one substep stale (Ant-v4).
    TorsoFrame,
    /// The mass centre `Σ m·xipos / Σ m`, `xipos` as stale as `xpos` (Humanoid-v4).
    MassCentre,
}

impl TaskSpec {
    /// Number of agents (2 to 6).
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }
    /// Each agent's action size: the joints (each with its actuator) it drives.
    pub fn action_dims(&self) -> Vec<usize> {
        self.agents.iter().map(|a| a.nodes.len()).collect()
    }
}

/// Gymnasium -v4's `is_healthy` of a task that terminates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Health {
    /// The height coordinate (a qpos index) and its band.
    pub z: (usize, [f64; 2]),
    /// The torso pitch (a qpos index) and its band (Hopper-v4, Walker2d-v4).
    pub angle: Option<(usize, [f64; 2])>,
    /// Hopper-v4: every entry of `concat(qpos, qvel)[2..]` inside this band.
    pub state_band: Option<[f64; 2]>,
    /// The bands are open, `lo < x < hi` (Hopper-v4, Walker2d-v4), or closed, `lo ≤ x ≤ hi`
    /// (Ant-v4).
    pub open: bool,
}

impl Health {
    /// Whether `(qpos, qvel)` is healthy.
    pub fn is_healthy(&self, qpos: &[f64], qvel: &[f64]) -> bool {
        let inside = |x: f64, [lo, hi]: [f64; 2]| {
            if self.open {
                lo < x && x < hi
            } else {
                lo <= x && x <= hi
            }
        };
        let (z, band) = self.z;
        inside(qpos[z], band)
            && self.angle.is_none_or(|(i, band)| inside(qpos[i], band))
            && self
                .state_band
                .is_none_or(|band| qpos.iter().chain(qvel).skip(2).all(|&x| inside(x, band)))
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
