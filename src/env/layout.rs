//! A task's index maps resolved against a robot model: which actuators each agent drives and
//! which generalized coordinates each agent observes (MaMuJoCo's `obsk=1` construction).

use std::collections::BTreeSet;

use serde::Serialize;

use super::spec::TaskSpec;
use crate::error::{Error, Result};
use crate::physics::RobotModel;

/// One observed scalar: a generalized position or velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Coord {
    /// `qpos[i]`.
    Qpos(usize),
    /// `qvel[i]`.
    Qvel(usize),
}

impl Coord {
    /// `q<n>` / `v<n>`, the notation of the reference data's `obs_index_map`.
    pub fn tag(&self) -> String {
        match self {
            Coord::Qpos(i) => format!("q{i}"),
            Coord::Qvel(i) => format!("v{i}"),
        }
    }
    /// The scalar this coordinate names, taken from the given state.
    pub fn read(&self, qpos: &[f64], qvel: &[f64]) -> f64 {
        match *self {
            Coord::Qpos(i) => qpos[i],
            Coord::Qvel(i) => qvel[i],
        }
    }
    /// [`Self::read`], with a velocity clipped to `±clip` where there is one.
    pub fn read_clipped(&self, qpos: &[f64], qvel: &[f64], clip: Option<f64>) -> f64 {
        match (*self, clip) {
            (Coord::Qvel(i), Some(c)) => qvel[i].clamp(-c, c),
            _ => self.read(qpos, qvel),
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

        // k = 0: the agent's own nodes; k = 1: nodes sharing a hyperedge, not yet seen.
        let mut local_obs = Vec::new();
        for a in &spec.agents {
            let own: BTreeSet<&str> = a.nodes.iter().copied().collect();
            let mut neighbours: BTreeSet<&str> = BTreeSet::new();
            for e in &spec.edges {
                if e.iter().any(|n| own.contains(n)) {
                    neighbours.extend(e.iter().copied().filter(|n| !own.contains(n)));
                }
            }
            let mut obs = Vec::new();
            // BTreeSet iterates in byte order, as Python's sorted() orders the labels.
            for label in &own {
                let ni = node_index(label).expect("agent nodes were checked");
                let j = &model.joints[node_joint[ni]];
                obs.push(Coord::Qpos(j.qpos_index));
                match &spec.nodes[ni].qvel_override {
                    Some(list) => obs.extend(list.iter().map(|&i| Coord::Qvel(i))),
                    None => obs.push(Coord::Qvel(j.qvel_index)),
                }
            }
            for label in &neighbours {
                let ni = node_index(label)
                    .ok_or_else(|| bad(format!("edge names unknown node '{label}'")))?;
                obs.push(Coord::Qpos(model.joints[node_joint[ni]].qpos_index));
            }
            for g in &spec.globals {
                obs.extend(g.qpos.iter().map(|&i| Coord::Qpos(i)));
            }
            for g in &spec.globals {
                obs.extend(g.qvel.iter().map(|&i| Coord::Qvel(i)));
            }
            local_obs.push(obs);
        }
        let state: Vec<Coord> = (spec.state_qpos_from..model.nq())
            .map(Coord::Qpos)
            .chain((0..model.nv()).map(Coord::Qvel))
            .collect();
        for c in local_obs.iter().flatten().chain(state.iter()) {
            let ok = match *c {
                Coord::Qpos(i) => i < model.nq(),
                Coord::Qvel(i) => i < model.nv(),
            };
            if !ok {
                return Err(bad(format!("observation index {} out of range", c.tag())));
            }
        }
        // The coordinates the termination test and the velocity read (an asset from disk may
        // have fewer than the task's robot).
        let read = spec
            .health
            .iter()
            .flat_map(|h| std::iter::once(h.z.0).chain(h.angle.map(|(i, _)| i)));
        let velocity = spec
            .velocity_qpos
            .iter()
            .flat_map(|&(x, y)| std::iter::once(x).chain(y));
        if let Some(i) = read.chain(velocity).find(|&i| i >= model.nq()) {
            return Err(bad(format!(
                "qpos index {i} out of range (nq {})",
                model.nq()
            )));
        }
        let velocity_link = model
            .link_index(spec.velocity_link)
            .ok_or_else(|| bad(format!("no link '{}'", spec.velocity_link)))?;
        Ok(Self {
            agent_actuators,
            local_obs,
            state,
            velocity_link,
        })
    }
}
