//! The paper's transition buffer D (Algorithm 1, line 8): what the dynamics predictor learns from.
//!
//! File format (`transitions.safetensors`, metadata `format = deepsafempc.transitions/2`):
//!
//! | tensor | dtype | shape | meaning |
//! |---|---|---|---|
//! | `state` | F64 | n × S | raw global state (the -v4 single-agent observation) before the step |
//! | `action` | F64 | n × A | joint action as applied: clamped to the actuators' `ctrlrange` as the physics clamps it, agent 0's actions, then agent 1's, each in the agent's local order |
//! | `next_state` | F64 | n × S | the state the step reached (the final state when the episode ended there) |
//! | `velocity` | F64 | n | the velocity the cost thresholds after the step (`info.cost_velocity`) |
//! | `velocity_components` | F64 | n × V | its signed components: vx (HalfCheetah, Swimmer) or vx, vy (Ant) |
//! | `cost` | F64 | n | the step's cost (0 or 1) |
//! | `terminated` | F64 | n | 1 when `next_state` is terminal (Ant fell), else 0 |
//! | `y_velocity` | F64 | n | the torso's finite-difference y velocity over the step (`info.y_velocity`; 0 where the root has no y slide); files of earlier builds lack it |
//!
//! Metadata also holds `task`, `state_dim`, `action_dim`, `threshold` and `backend`. Rows are in
//! the order they were recorded, oldest first; once `capacity` is reached the oldest are dropped.
//!
//! Files recorded by earlier builds (see the changelog) hold the action as proposed where the
//! filter passed it: the policy's Gaussian sample, often outside the box. A predictor fitted on
//! them must learn the clamp as well, and fits the dynamics less well.
//!
//! Format 1 (before the predictor) lacked `velocity_components`; HalfCheetah's `|vx|` cannot give
//! the sign back, so such files are refused with a message saying how to re-record them.

use std::collections::VecDeque;
use std::path::Path;

use super::tensorfile::{TensorFile, TensorFileWriter, checkpoint_error};
use crate::env::TaskId;
use crate::error::Result;

/// The `format` metadata of a transitions file (format 1 is refused on load).
pub const TRANSITIONS_FORMAT: &str = "deepsafempc.transitions/2";
const TRANSITIONS_FORMAT_V1: &str = "deepsafempc.transitions/1";

/// One recorded step.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Raw global state before the step, `S` entries.
    pub state: Vec<f64>,
    /// Joint action as applied (clamped to the `ctrlrange`, see
    /// [`crate::env::MultiAgentEnv::applied_action`]), agent after agent, `A` entries.
    pub action: Vec<f64>,
    /// The state the step reached (the final state when the episode ended there).
    pub next_state: Vec<f64>,
    /// The velocity the cost thresholds after the step (`info.cost_velocity`).
    pub velocity: f64,
    /// The signed components of the step's velocity the cost reads (see the format table).
    pub velocity_components: Vec<f64>,
    /// The step's cost (0 or 1).
    pub cost: f64,
    /// Whether `next_state` is terminal (the Ant fell); truncation is not termination.
    pub terminated: bool,
    /// The torso's y velocity over the step (`info.y_velocity`), which a yaw rotation of the
    /// row needs ([`super::symmetry::YawSymmetry`]); `None` in files of earlier builds.
    pub y_velocity: Option<f64>,
}

impl Transition {
    /// The transition of an env step taken with `action` (joint, agent order) from `state`.
    pub fn from_step(
        state: &[f64],
        action: Vec<f64>,
        step: &crate::env::Step,
        cost_kind: crate::env::spec::CostVelocity,
    ) -> Self {
        Self {
            state: state.to_vec(),
            action,
            next_state: step.state.clone(),
            velocity: step.info.cost_velocity,
            velocity_components: cost_kind
                .signed_components(step.info.x_velocity, step.info.y_velocity),
            cost: step.cost,
            terminated: step.end.is_terminated(),
            y_velocity: Some(step.info.y_velocity),
        }
    }
}

/// A bounded FIFO of transitions.
#[derive(Debug, Clone)]
pub struct TransitionBuffer {
    /// The task the rows were recorded on.
    pub task: TaskId,
    /// `S`: length of each row's `state` and `next_state`.
    pub state_dim: usize,
    /// `A`: length of each row's joint `action`.
    pub action_dim: usize,
    /// Signed velocity components per row (the task's `cost_velocity.components()`).
    pub velocity_dim: usize,
    /// Most rows kept: a push beyond it drops the oldest; 0 keeps nothing.
    pub capacity: usize,
    rows: VecDeque<Transition>,
}

impl TransitionBuffer {
    /// An empty buffer; `velocity_dim` follows from the task.
    pub fn new(task: TaskId, state_dim: usize, action_dim: usize, capacity: usize) -> Self {
        Self {
            task,
            state_dim,
            action_dim,
            velocity_dim: task.spec().cost_velocity.components(),
            capacity,
            rows: VecDeque::with_capacity(capacity.min(1 << 20)),
        }
    }

    /// Rows held.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether no row is held.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// The rows, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Transition> {
        self.rows.iter()
    }

    /// Clamps every row's action to what `env`'s physics applies
    /// ([`crate::env::MultiAgentEnv::applied_action`]); files recorded by earlier builds hold
    /// the proposed action where the filter passed it. Returns how many rows changed; a buffer
    /// whose action length is not `env`'s joint action's is an error naming both.
    pub fn clamp_to_applied(&mut self, env: &crate::env::MultiAgentEnv) -> Result<usize> {
        let expected: usize = env.action_dims().iter().sum();
        if self.action_dim != expected {
            return Err(crate::error::Error::ActionLength {
                who: format!("the transitions' joint action ({})", self.task),
                got: self.action_dim,
                expected,
            });
        }
        let mut changed = 0;
        for row in &mut self.rows {
            let applied = env.applied_action(&row.action);
            if applied != row.action {
                row.action = applied;
                changed += 1;
            }
        }
        Ok(changed)
    }

    /// Gives each row lacking it its y velocity (files of earlier builds). Where the row holds
    /// it already (the Ant's and the Humanoid's planar-speed components) or the root has no y
    /// slide (HalfCheetah, Hopper, Walker2d: 0), it is read off; otherwise (the Swimmer) the row
    /// is replayed on `env`: set its state, step its action. Replay needs a task whose global
    /// state is the whole generalized state but the root's position (translations leave a step
    /// alike). Returns the replays' largest deviation from what the rows recorded (next state
    /// and x velocity; 0 without replays), which says whether the rows came from this physics.
    pub fn backfill_y_velocity(&mut self, env: &mut crate::env::MultiAgentEnv) -> Result<f64> {
        use crate::env::VelocityPoint;
        use crate::env::spec::CostVelocity;
        let spec = env.spec().clone();
        if spec.id != self.task {
            return Err(crate::error::Error::Config(format!(
                "rows of {} cannot be replayed on {}",
                self.task, spec.id
            )));
        }
        let read_off = |t: &Transition| match (spec.cost_velocity, spec.velocity_point) {
            (CostVelocity::PlanarSpeed, _) => Some(t.velocity_components[1]),
            (_, VelocityPoint::RootSlides(_, None)) => Some(0.0),
            _ => None,
        };
        let replayable = spec.state_qvel_clip.is_none() && !spec.state_bodies;
        let mut worst = 0.0f64;
        for row in self.rows.iter_mut().filter(|r| r.y_velocity.is_none()) {
            if let Some(y) = read_off(row) {
                row.y_velocity = Some(y);
                continue;
            }
            if !replayable {
                return Err(crate::error::Error::Config(format!(
                    "{}: its global state does not determine a step, so a row cannot be replayed",
                    self.task
                )));
            }
            env.reset(Some(0));
            let (qpos, qvel) = env.generalized_from_state(&row.state)?;
            env.set_state(&qpos, &qvel)?;
            // The row's action is the joint action, agent after agent, as the env takes it.
            let step = env.step(&env.split_joint_action(&row.action)?)?;
            let deviation = step
                .state
                .iter()
                .zip(&row.next_state)
                .map(|(a, b)| (a - b).abs())
                .fold(
                    (step.info.x_velocity - row.velocity_components[0]).abs(),
                    f64::max,
                );
            worst = worst.max(deviation);
            row.y_velocity = Some(step.info.y_velocity);
        }
        Ok(worst)
    }

    /// Appends a row, dropping the oldest ones at capacity (nothing is kept at capacity 0).
    pub fn push(&mut self, t: Transition) {
        debug_assert_eq!(t.state.len(), self.state_dim);
        debug_assert_eq!(t.action.len(), self.action_dim);
        debug_assert_eq!(t.velocity_components.len(), self.velocity_dim);
        if self.capacity == 0 {
            return;
        }
        while self.rows.len() >= self.capacity {
            self.rows.pop_front();
        }
        self.rows.push_back(t);
    }

    /// Writes the buffer in the format of the module docs, atomically; `backend` names the
    /// physics engine the rows came from (metadata only).
    pub fn save(&self, path: &Path, backend: &str) -> Result<()> {
        let n = self.rows.len();
        let (s, a) = (self.state_dim, self.action_dim);
        let mut w = TensorFileWriter::default();
        let cat = |f: &dyn Fn(&Transition) -> &[f64]| -> Vec<f64> {
            self.rows
                .iter()
                .flat_map(|t| f(t).iter().copied())
                .collect()
        };
        w.f64("state", &[n, s], cat(&|t| &t.state));
        w.f64("action", &[n, a], cat(&|t| &t.action));
        w.f64("next_state", &[n, s], cat(&|t| &t.next_state));
        let col =
            |f: &dyn Fn(&Transition) -> f64| -> Vec<f64> { self.rows.iter().map(f).collect() };
        w.f64("velocity", &[n], col(&|t| t.velocity));
        w.f64(
            "velocity_components",
            &[n, self.velocity_dim],
            cat(&|t| &t.velocity_components),
        );
        w.f64("cost", &[n], col(&|t| t.cost));
        w.f64("terminated", &[n], col(&|t| t.terminated as u8 as f64));
        // Only where every row has it: a buffer resumed from an earlier build's file holds
        // rows without it, and a column cannot have holes.
        if let Some(y) = self
            .rows
            .iter()
            .map(|t| t.y_velocity)
            .collect::<Option<Vec<f64>>>()
        {
            w.f64("y_velocity", &[n], y);
        }
        w.meta("format", TRANSITIONS_FORMAT);
        w.meta("task", self.task.name());
        w.meta("state_dim", s.to_string());
        w.meta("action_dim", a.to_string());
        w.meta("capacity", self.capacity.to_string());
        w.meta("threshold", self.task.spec().velocity_threshold.to_string());
        w.meta("backend", backend);
        w.write_atomic(path)
    }

    /// Reads a transitions file; its capacity is the recorded one, at least its row count.
    pub fn load(path: &Path) -> Result<Self> {
        let f = TensorFile::read(path)?;
        match f.meta("format")? {
            TRANSITIONS_FORMAT => {}
            TRANSITIONS_FORMAT_V1 => {
                return Err(checkpoint_error(
                    path,
                    "transitions format 1 has no signed velocity components, which the predictor \
                     learns; re-record it (`eval --transitions F` or a new training run)",
                ));
            }
            _ => return Err(checkpoint_error(path, "not a deepsafempc transitions file")),
        }
        let task: TaskId = f.meta("task")?.parse()?;
        let parse = |k: &str| -> Result<usize> {
            f.meta(k)?
                .parse()
                .map_err(|_| checkpoint_error(path, format!("metadata '{k}' is not a number")))
        };
        let (s, a, cap) = (
            parse("state_dim")?,
            parse("action_dim")?,
            parse("capacity")?,
        );
        let n = f.shape("velocity")?.first().copied().unwrap_or(0);
        let size = |w: usize| {
            n.checked_mul(w)
                .ok_or_else(|| checkpoint_error(path, "array sizes overflow"))
        };
        let state = f.f64("state", size(s)?)?;
        let action = f.f64("action", size(a)?)?;
        let next = f.f64("next_state", size(s)?)?;
        let vel = f.f64("velocity", n)?;
        let cost = f.f64("cost", n)?;
        let term = f.f64("terminated", n)?;
        let mut buf = Self::new(task, s, a, cap.max(n));
        let v = buf.velocity_dim;
        let comps = f.f64("velocity_components", size(v)?)?;
        let y_velocity = if f.names()?.iter().any(|name| name == "y_velocity") {
            Some(f.f64("y_velocity", n)?)
        } else {
            None
        };
        for i in 0..n {
            buf.push(Transition {
                state: state[i * s..(i + 1) * s].to_vec(),
                action: action[i * a..(i + 1) * a].to_vec(),
                next_state: next[i * s..(i + 1) * s].to_vec(),
                velocity: vel[i],
                velocity_components: comps[i * v..(i + 1) * v].to_vec(),
                cost: cost[i],
                terminated: term[i] != 0.0,
                y_velocity: y_velocity.as_ref().map(|y| y[i]),
            });
        }
        Ok(buf)
    }
}
