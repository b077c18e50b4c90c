//! A symmetry of the dynamics the predictor can learn from for free: a yaw rotation.
//!
//! A robot whose root moves in the horizontal plane (two horizontal slides and a hinge about the
//! vertical), under vertical gravity and with nothing else in its state tied to the world's axes,
//! has the same dynamics at every heading: rotating a transition about the vertical by φ (the
//! heading θ + φ, the root's world velocity and the step's displacement turned by φ, everything
//! else as it was) gives another transition of the same physics. The Swimmer is such a robot
//! (its fluid forces act in each body's frame, with no wind). Its trained gaits settle at a
//! heading of their own, and a predictor fitted on one run's buffer meets another run's rows at
//! headings it never saw; rotated copies of the training rows cover every heading. (What that
//! buys on the Swimmer's tuning runs, measured by `tools/predictor_yaw_study.py`: little, so
//! `PredictorConfig::yaw_copies` is off by default.)
//!
//! The rotated row needs the step's y velocity as well as its x velocity (the cost's), which
//! buffers record from this build on ([`Transition::y_velocity`]).

use super::transitions::Transition;
use crate::env::spec::CostVelocity;
use crate::env::{Coord, MultiAgentEnv};
use crate::physics::model::RootKind;

/// Where a yaw rotation acts in a task's global state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawSymmetry {
    /// The state entry of the root hinge's angle (the heading).
    pub heading: usize,
    /// The state entries of the root's world x and y velocities (the slides' qvel).
    pub velocity: [usize; 2],
    cost: CostVelocity,
    threshold: f64,
}

/// `|a − b| ≤ 1e-12` entry by entry.
fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12)
}

impl YawSymmetry {
    /// The task's yaw symmetry, or `None` when its dynamics or its state are not invariant
    /// under one (a vertical planar root, HalfCheetah's, Hopper's and Walker2d's, feels gravity
    /// in its plane; a free root's orientation is not one angle; body quantities are in world
    /// axes). Decided from the model, conservatively: the root's plane, its hinge (about +z,
    /// no spring) and slides (alike, no springs), gravity, and the state's entries. The floor
    /// is horizontal in every task, so its contacts keep the symmetry.
    pub fn of(env: &MultiAgentEnv) -> Option<Self> {
        let model = env.model();
        let root = &model.root;
        let RootKind::Planar { normal } = root.kind else {
            return None;
        };
        let upright = same(&root.origin.quat, &[1.0, 0.0, 0.0, 0.0]);
        let vertical = same(&normal, &[0.0, 0.0, 1.0]) || same(&normal, &[0.0, 0.0, -1.0]);
        let g = model.options.gravity;
        if !(upright && vertical && g[0] == 0.0 && g[1] == 0.0) {
            return None;
        }
        let dof = |axis: [f64; 3], slide: bool| {
            root.dofs
                .iter()
                .position(|d| d.is_slide == slide && same(&d.axis, &axis))
        };
        let (x, y) = (dof([1.0, 0.0, 0.0], true)?, dof([0.0, 1.0, 0.0], true)?);
        // `rotate` turns by +φ about +z: the heading's hinge must turn that way, and no spring
        // may tie the heading to the world.
        let hinge = root.dofs.iter().position(|d| !d.is_slide)?;
        if !same(&root.dofs[hinge].axis, &[0.0, 0.0, 1.0]) || root.dofs[hinge].stiffness != 0.0 {
            return None;
        }
        let (dx, dy) = (&root.dofs[x], &root.dofs[y]);
        // The slides must resist motion alike in every direction of the plane.
        let alike = dx.damping == dy.damping && dx.armature == dy.armature;
        if !alike || dx.stiffness != 0.0 || dy.stiffness != 0.0 {
            return None;
        }
        let state = &env.layout().state;
        let at = |c: Coord| state.iter().position(|s| *s == c);
        let tied_to_axes = state.iter().any(|c| match c {
            Coord::Qpos(q) => *q == x || *q == y,
            Coord::Qvel(_) => false,
            _ => true,
        });
        let cost = env.spec().cost_velocity;
        if tied_to_axes || !matches!(cost, CostVelocity::SignedX | CostVelocity::PlanarSpeed) {
            return None;
        }
        Some(Self {
            heading: at(Coord::Qpos(hinge))?,
            velocity: [at(Coord::Qvel(x))?, at(Coord::Qvel(y))?],
            cost,
            threshold: env.spec().velocity_threshold,
        })
    }

    /// `t` turned by `phi` radians about the vertical; `None` when `t` lacks its y velocity
    /// (a row of an earlier build's file). Its cost velocity, components and cost are those of
    /// the turned displacement.
    pub fn rotate(&self, t: &Transition, phi: f64) -> Option<Transition> {
        let vy = t.y_velocity?;
        let vx = t.velocity_components[0];
        let (s, c) = phi.sin_cos();
        let turn = |v: &[f64]| {
            let mut out = v.to_vec();
            out[self.heading] += phi;
            let [i, j] = self.velocity;
            out[i] = c * v[i] - s * v[j];
            out[j] = s * v[i] + c * v[j];
            out
        };
        let (rx, ry) = (c * vx - s * vy, s * vx + c * vy);
        let (velocity, velocity_components) = match self.cost {
            CostVelocity::SignedX => (rx, vec![rx]),
            // The Ant's planar speed would not change; no yaw-symmetric robot has it today.
            _ => (rx.hypot(ry), vec![rx, ry]),
        };
        Some(Transition {
            state: turn(&t.state),
            action: t.action.clone(),
            next_state: turn(&t.next_state),
            velocity,
            velocity_components,
            cost: if velocity > self.threshold { 1.0 } else { 0.0 },
            terminated: t.terminated,
            y_velocity: Some(ry),
        })
    }
}
