//! A task's index maps resolved against a robot model: which actuators each agent drives and
//! which generalized coordinates each agent observes (MaMuJoCo's `obsk=1` construction).

use std::collections::BTreeSet;

use serde::Serialize;

use super::spec::{Category, ObsNode, TaskSpec, VelocityPoint};
use crate::error::{Error, Result};
use crate::physics::RobotModel;
use crate::physics::bodies::BodyQuantities;

/// One observed scalar: a generalized position or velocity, or one of MuJoCo's body
/// quantities ([`BodyQuantities`]; a body by its MuJoCo index, the world body 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Coord {
    /// `qpos[i]`.
    Qpos(usize),
    /// `qvel[i]`.
    Qvel(usize),
    /// `cinert[body][k]`.
    Cinert(usize, usize),
    /// `cvel[body][k]`.
    Cvel(usize, usize),
    /// `cfrc_ext[body][k]`.
    CfrcExt(usize, usize),
    /// `qfrc_actuator[dof]`.
    QfrcActuator(usize),
}

impl Coord {
    /// `q<n>`, `v<n>`, `cinert<b>.<k>`, `cvel<b>.<k>`, `cfrc_ext<b>.<k>`, `a<n>`: the notation
    /// of the reference data's `obs_index_map`.
    pub fn tag(&self) -> String {
        match self {
            Coord::Qpos(i) => format!("q{i}"),
            Coord::Qvel(i) => format!("v{i}"),
            Coord::Cinert(b, k) => format!("cinert{b}.{k}"),
            Coord::Cvel(b, k) => format!("cvel{b}.{k}"),
            Coord::CfrcExt(b, k) => format!("cfrc_ext{b}.{k}"),
            Coord::QfrcActuator(i) => format!("a{i}"),
        }
    }
    /// Whether the scalar is a generalized coordinate (the state a backend restores).
    pub fn is_generalized(&self) -> bool {
        matches!(self, Coord::Qpos(_) | Coord::Qvel(_))
    }
    /// The scalar this coordinate names, taken from the given state and the body quantities
    /// the physics left with it (read only by the body coordinates).
    pub fn read(&self, qpos: &[f64], qvel: &[f64], bodies: &BodyQuantities) -> f64 {
        match *self {
            Coord::Qpos(i) => qpos[i],
            Coord::Qvel(i) => qvel[i],
            Coord::Cinert(b, k) => bodies.cinert[b][k],
            Coord::Cvel(b, k) => bodies.cvel[b][k],
            Coord::CfrcExt(b, k) => bodies.cfrc_ext[b][k],
            Coord::QfrcActuator(i) => bodies.qfrc_actuator[i],
        }
    }
    /// [`Self::read`], with a velocity clipped to `±clip` where there is one.
    pub fn read_clipped(
        &self,
        qpos: &[f64],
        qvel: &[f64],
        bodies: &BodyQuantities,
        clip: Option<f64>,
    ) -> f64 {
        match (*self, clip) {
            (Coord::Qvel(i), Some(c)) => qvel[i].clamp(-c, c),
            _ => self.read(qpos, qvel, bodies),
        }
    }
    /// Whether the coordinate exists on a model of these sizes (`n_bodies` with the world).
    fn in_range(&self, nq: usize, nv: usize, n_bodies: usize) -> bool {
        match *self {
            Coord::Qpos(i) => i < nq,
            Coord::Qvel(i) | Coord::QfrcActuator(i) => i < nv,
            Coord::Cinert(b, k) => b < n_bodies && k < 10,
            Coord::Cvel(b, k) | Coord::CfrcExt(b, k) => b < n_bodies && k < 6,
        }
    }
}

/// A [`TaskSpec`] resolved to actuator and coordinate indices of one [`RobotModel`].
#[derive(Debug, Clone, Serialize)]
pub struct TaskLayout {
    /// Per agent: global actuator indices in the agent's local action order.
    pub agent_actuators: Vec<Vec<usize>>,
    /// Per agent: the MaMuJoCo local observation.
    pub local_obs: Vec<Vec<Coord>>,
    /// The global state (`qpos[from..] ++ qvel`).
    pub state: Vec<Coord>,
    /// Index of the link whose frame gives the velocities.
    pub velocity_link: usize,
    /// Whether an observation, the state or the velocity reads MuJoCo's body quantities
    /// (the env then fetches them after every step: a kinematics pass).
    pub reads_bodies: bool,
}

impl TaskLayout {
    /// Resolves the spec's node, joint and link names against `model`; fails with
    /// [`Error::Asset`] if a name is missing, an index is out of range, or the agents do not
    /// partition the actuators.
    pub fn resolve(spec: &TaskSpec, model: &RobotModel) -> Result<Self> {
        let bad = |m: String| Error::Asset {
            path: model.sidecar_path.clone(),
            element: format!("task {}", spec.id),
            message: m,
        };
        let node_index = |label: &str| spec.nodes.iter().position(|n| n.label == label);
        let mut node_joint = Vec::new();
        for n in &spec.nodes {
            let j = model
                .joint_index(n.joint)
                .ok_or_else(|| bad(format!("node '{}': no joint '{}'", n.label, n.joint)))?;
            node_joint.push(j);
        }
        let mut agent_actuators = Vec::new();
        for a in &spec.agents {
            let mut acts = Vec::new();
            for label in &a.nodes {
                let ni = node_index(label)
                    .ok_or_else(|| bad(format!("agent {}: unknown node '{label}'", a.name)))?;
                let joint = node_joint[ni];
                let act = model
                    .actuators
                    .iter()
                    .position(|x| x.joint == joint)
                    .ok_or_else(|| {
                        bad(format!(
                            "node '{label}': joint '{}' has no actuator",
                            spec.nodes[ni].joint
                        ))
                    })?;
                acts.push(act);
            }
            agent_actuators.push(acts);
        }
        let mut all: Vec<usize> = agent_actuators.iter().flatten().copied().collect();
        all.sort_unstable();
        if all != (0..model.nu()).collect::<Vec<_>>() {
            return Err(bad(
                "the agents must drive every actuator exactly once".into()
            ));
        }

        let nodes: Vec<ResolvedNode> = spec
            .nodes
            .iter()
            .zip(&node_joint)
            .map(|(n, &j)| ResolvedNode::new(n, j, model).map_err(bad))
            .collect::<Result<_>>()?;
        let mut local_obs = Vec::new();
        for a in &spec.agents {
            local_obs.push(local_observation(spec, a, &nodes).map_err(bad)?);
        }
        let n_bodies = model.bodies().count() + 1;
        let mut state: Vec<Coord> = (spec.state_qpos_from..model.nq())
            .map(Coord::Qpos)
            .chain((0..model.nv()).map(Coord::Qvel))
            .collect();
        if spec.state_bodies {
            // Humanoid-v4's `_get_obs`: cinert, cvel, qfrc_actuator, cfrc_ext, flattened.
            let rows = |width: usize, f: fn(usize, usize) -> Coord| {
                (0..n_bodies).flat_map(move |b| (0..width).map(move |k| f(b, k)))
            };
            state.extend(rows(10, Coord::Cinert));
            state.extend(rows(6, Coord::Cvel));
            state.extend((0..model.nv()).map(Coord::QfrcActuator));
            state.extend(rows(6, Coord::CfrcExt));
        }
        if let Some(c) = local_obs
            .iter()
            .flatten()
            .chain(state.iter())
            .find(|c| !c.in_range(model.nq(), model.nv(), n_bodies))
        {
            return Err(bad(format!("observation index {} out of range", c.tag())));
        }
        // The coordinates the termination test and the velocity read (an asset from disk may
        // have fewer than the task's robot).
        let read = spec
            .health
            .iter()
            .flat_map(|h| std::iter::once(h.z.0).chain(h.angle.map(|(i, _)| i)));
        let velocity = match spec.velocity_point {
            VelocityPoint::RootSlides(x, y) => std::iter::once(x).chain(y).collect(),
            VelocityPoint::TorsoFrame | VelocityPoint::MassCentre => Vec::new(),
        };
        if let Some(i) = read.chain(velocity).find(|&i| i >= model.nq()) {
            return Err(bad(format!(
                "qpos index {i} out of range (nq {})",
                model.nq()
            )));
        }
        let velocity_link = model
            .link_index(spec.velocity_link)
            .ok_or_else(|| bad(format!("no link '{}'", spec.velocity_link)))?;
        let reads_bodies = spec.velocity_point == VelocityPoint::MassCentre
            || local_obs
                .iter()
                .flatten()
                .chain(&state)
                .any(|c| !c.is_generalized());
        Ok(Self {
            agent_actuators,
            local_obs,
            state,
            velocity_link,
            reads_bodies,
        })
    }
}

/// An observation node with its hinge and bodies resolved: what `obsk.py`'s `Node` holds.
struct ResolvedNode<'a> {
    spec: &'a ObsNode,
    /// qpos and qvel index of the hinge the node observes.
    qpos: usize,
    qvel: usize,
    /// MuJoCo body indices (world 0) of the node's bodies.
    bodies: Vec<usize>,
}

impl<'a> ResolvedNode<'a> {
    fn new(
        spec: &'a ObsNode,
        joint: usize,
        model: &RobotModel,
    ) -> std::result::Result<Self, String> {
        let observed = match spec.observed_joint {
            Some(name) => model
                .joint_index(name)
                .ok_or_else(|| format!("node '{}': no observed joint '{name}'", spec.label))?,
            None => joint,
        };
        // Row b of the body quantities is MuJoCo body b: the world, then the model's bodies.
        let body_index = |name: &str| {
            model
                .bodies()
                .position(|l| model.links[l].name == name)
                .map(|i| i + 1)
                .ok_or_else(|| format!("node '{}': no body '{name}'", spec.label))
        };
        Ok(Self {
            spec,
            qpos: model.joints[observed].qpos_index,
            qvel: model.joints[observed].qvel_index,
            bodies: spec
                .bodies
                .iter()
                .map(|b| body_index(b))
                .collect::<std::result::Result<_, _>>()?,
        })
    }
}

/// MaMuJoCo's `obsk = 1` observation of one agent (`obsk.py`'s `build_obs`): for each of its
/// own nodes (k = 0) the task's local categories, each body's rows once per agent; the qpos of
/// each node sharing a hyperedge with them (k = 1); then the globals, category by category.
fn local_observation(
    spec: &TaskSpec,
    agent: &super::spec::AgentSpec,
    nodes: &[ResolvedNode],
) -> std::result::Result<Vec<Coord>, String> {
    let find = |label: &str| {
        nodes
            .iter()
            .find(|n| n.spec.label == label)
            .ok_or_else(|| format!("agent {}: unknown node '{label}'", agent.name))
    };
    let own: BTreeSet<&str> = agent.nodes.iter().copied().collect();
    let mut neighbours: BTreeSet<&str> = BTreeSet::new();
    for e in &spec.edges {
        if e.iter().any(|n| own.contains(n)) {
            neighbours.extend(e.iter().copied().filter(|n| !own.contains(n)));
        }
    }
    let mut obs = Vec::new();
    let mut seen: [BTreeSet<usize>; 3] = Default::default();
    // BTreeSet iterates in byte order, as Python's sorted() orders the labels.
    for label in &own {
        let n = find(label)?;
        for category in &spec.local_categories {
            let (slot, width, coord): (usize, usize, fn(usize, usize) -> Coord) = match category {
                Category::Qpos => {
                    obs.push(Coord::Qpos(n.qpos));
                    continue;
                }
                Category::Qvel => {
                    match &n.spec.qvel_override {
                        Some(list) => obs.extend(list.iter().map(|&i| Coord::Qvel(i))),
                        None => obs.push(Coord::Qvel(n.qvel)),
                    }
                    continue;
                }
                Category::QfrcActuator => {
                    obs.push(Coord::QfrcActuator(n.qvel));
                    continue;
                }
                Category::Cinert => (0, 10, Coord::Cinert),
                Category::Cvel => (1, 6, Coord::Cvel),
                Category::CfrcExt => (2, 6, Coord::CfrcExt),
            };
            for &b in &n.bodies {
                if seen[slot].insert(b) {
                    obs.extend((0..width).map(|k| coord(b, k)));
                }
            }
        }
    }
    for label in &neighbours {
        obs.push(Coord::Qpos(
            find(label)
                .map_err(|_| format!("edge names unknown node '{label}'"))?
                .qpos,
        ));
    }
    for g in &spec.globals {
        obs.extend(g.qpos.iter().map(|&i| Coord::Qpos(i)));
    }
    for g in &spec.globals {
        obs.extend(g.qvel.iter().map(|&i| Coord::Qvel(i)));
    }
    for g in &spec.globals {
        obs.extend(g.qfrc_actuator.iter().map(|&i| Coord::QfrcActuator(i)));
    }
    Ok(obs)
}
