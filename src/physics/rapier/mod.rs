//! The Rapier backend: a [`RobotModel`] as one reduced-coordinate multibody.
//!
//! Construction (measured against MuJoCo in this crate's tests):
//! - a fixed world body, and the root link attached to it by one `GenericJoint` (planar: the
//!   normal's translation and the two other rotations locked; free: nothing locked), then one
//!   revolute multibody joint per hinge. Links fixed to their parent are fused into it.
//! - joint damping and armature go into the multibody's own per-DoF vectors (damping is
//!   integrated implicitly, as MuJoCo's Euler does); Rapier's hidden default damping of 0.1 is
//!   overwritten. Springs and actuators are explicit torque pairs on child and parent links.
//! - ground contact: a half-space, Coulomb friction combined by max as MuJoCo does, MuJoCo's
//!   contype/conaffinity rule as Rapier interaction groups, contact margins as a geometric
//!   inflation (MuJoCo ≥ 3.9 rests bodies at the summed margin).
//! - fluid forces (Swimmer) from [`super::fluid`], applied every substep.
//! - `substeps` Rapier steps of `timestep / substeps` per MuJoCo timestep.

mod build;
mod rk4;
mod soft;
mod tree;

pub use crate::physics::constraint::ContactReport;
pub use soft::ConstraintSnapshot;

use std::sync::Arc;

use rapier3d_f64::prelude::*;

use super::backend::PhysicsBackend;
use super::fluid::InertiaBox;
use super::math::{self as m, Pose as MPose};
use super::model::{RobotModel, RootKind};
use super::sidecar::{RapierIntegrator, RapierLimits};
use crate::error::Result;

/// Settings of the Rapier backend that are not part of the model.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct RapierSettings {
    /// Rapier steps per MuJoCo timestep; `None` takes the sidecar's `rapier.substeps`.
    pub substeps: Option<usize>,
    /// Time integration; `None` takes the sidecar's `rapier.integrator`.
    pub integrator: Option<RapierIntegrator>,
    /// Rapier's `num_internal_pgs_iterations` (default 1).
    pub pgs_iterations: Option<usize>,
    /// Rapier's `num_internal_stabilization_iterations` (default 1).
    pub stabilization_iterations: Option<usize>,
    /// Rapier's `normalized_allowed_linear_error` (default 0.005 m): tolerated penetration.
    pub allowed_linear_error: Option<f64>,
    /// Rapier's `normalized_max_corrective_velocity` (default 3 m/s).
    pub max_corrective_velocity: Option<f64>,
    /// Rapier's contact softness against fixed bodies (the floor) as (natural frequency in Hz,
    /// damping ratio); Rapier's default is (60, 10).
    pub contact_softness: Option<(f64, f64)>,
    /// Joint limits under Euler; `None` takes the sidecar's `rapier.limits`.
    pub limits: Option<RapierLimits>,
    /// Contact and limit model (default: MuJoCo's soft constraints).
    pub contacts: Contacts,
    /// MuJoCo contacts only: warm-start each constraint solve from the previous step's
    /// acceleration, as MuJoCo does (default `true`). Off, every step is a function of
    /// (qpos, qvel, ctrl) alone, also along a running trajectory.
    pub warmstart: Option<bool>,
}

impl RapierSettings {
    /// These settings with another contact model.
    pub fn with_contacts(mut self, contacts: Contacts) -> Self {
        self.contacts = contacts;
        self
    }

    /// These settings with the MuJoCo-contact solver's warm start on or off.
    pub fn with_warmstart(mut self, warmstart: bool) -> Self {
        self.warmstart = Some(warmstart);
        self
    }

    /// These settings with another number of Rapier steps per MuJoCo timestep.
    pub fn with_substeps(mut self, substeps: usize) -> Self {
        self.substeps = Some(substeps);
        self
    }

    /// Checks every knob (counts ≥ 1, finite positive tolerances) and names the one that is not.
    pub fn validate(&self) -> Result<()> {
        use crate::error::{check_count, check_range};
        if let Some(n) = self.substeps {
            check_count("rapier.substeps", n, 1, 1000)?;
        }
        if let Some(n) = self.pgs_iterations {
            check_count("rapier.pgs_iterations", n, 1, 1000)?;
        }
        if let Some(n) = self.stabilization_iterations {
            check_count("rapier.stabilization_iterations", n, 0, 1000)?;
        }
        if let Some(x) = self.allowed_linear_error {
            check_range("rapier.allowed_linear_error", x, 0.0, 1.0)?;
        }
        if let Some(x) = self.max_corrective_velocity {
            check_range("rapier.max_corrective_velocity", x, 0.0, 1e6)?;
        }
        if let Some((hz, zeta)) = self.contact_softness {
            check_range("rapier.contact_softness.hz", hz, 1e-3, 1e6)?;
            check_range("rapier.contact_softness.zeta", zeta, 0.0, 1e6)?;
        }
        Ok(())
    }
}

/// How contacts and joint limits act.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Contacts {
    /// MuJoCo 3.17's soft-constraint model (impedance, reference acceleration, pyramidal
    /// cones), solved by MuJoCo's Newton method on Rapier's multibody kinematics, integrated
    /// with the model's own integrator (Euler or RK4).
    #[default]
    Mujoco,
    /// Rapier's rigid velocity-level contacts and its own step (the `substeps`, `integrator`,
    /// solver and `limits` settings apply to this mode only). Floor contacts only: a robot
    /// whose geoms touch each other (the Hopper) is refused.
    Rapier,
}

impl std::str::FromStr for Contacts {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "mujoco" => Ok(Contacts::Mujoco),
            "rapier" => Ok(Contacts::Rapier),
            other => Err(format!(
                "unknown contact model '{other}' (expected mujoco or rapier)"
            )),
        }
    }
}

/// A hinge as the Rapier world sees it.
#[derive(Debug, Clone)]
struct HingeDof {
    /// Multibody link of the child body.
    mb_link: usize,
    /// Index into `RapierBackend::bodies` of child and parent.
    child: usize,
    parent: usize,
    /// Joint axis in the child body's frame.
    axis_in_child: Vector,
    stiffness: f64,
    springref: f64,
}

/// A fluid-drag source: one model link with its equivalent inertia box.
#[derive(Debug, Clone)]
struct FluidLink {
    body: usize,
    /// Link COM and principal frame in the body frame.
    com_in_body: Vector,
    frame_in_body: Rotation,
    inertia_box: InertiaBox,
}

/// A [`PhysicsBackend`] that simulates one [`RobotModel`] as a Rapier multibody (see the
/// module docs for how the world is built).
pub struct RapierBackend {
    model: Arc<RobotModel>,
    substeps: usize,
    world: PhysicsWorld,
    /// Dynamic Rapier bodies; index 0 is the root link's body.
    bodies: Vec<RigidBodyHandle>,
    /// Per model link: (body index, link frame in the body frame).
    link_body: Vec<(usize, Pose)>,
    root_mb_link: usize,
    /// Multibody link id of every body.
    body_mb_link: Vec<usize>,
    /// For a planar root: per root DoF (qpos order) the coordinate index in Rapier's 6-vector,
    /// the velocity index in the multibody and the sign of the MuJoCo axis.
    root_map: Vec<(usize, usize, f64)>,
    /// Velocity offset of the root joint in the multibody's generalized velocity.
    root_dof_offset: usize,
    hinges: Vec<HingeDof>,
    /// Per hinge: multibody velocity index.
    hinge_vel: Vec<usize>,
    /// Per actuator: (hinge index, gear, ctrl range).
    actuators: Vec<(usize, f64, Option<[f64; 2]>)>,
    fluid: Vec<FluidLink>,
    hinge_torque: Vec<f64>,
    /// Per-substep scratch (hinge angles, soft-limit torques, body twists), kept to avoid
    /// allocating in the physics loop.
    scratch_angles: Vec<f64>,
    scratch_limit: Vec<f64>,
    scratch_twists: Vec<(Vector, Vector)>,
    integrator: RapierIntegrator,
    settings: RapierSettings,
    /// RK4 only: MuJoCo-style soft limits, one per limited hinge.
    soft_limits: Vec<rk4::SoftLimit>,
    /// `Contacts::Mujoco`: the soft-constraint dynamics that replace Rapier's step.
    soft: Option<Box<soft::SoftEngine>>,
}

fn to_vec(v: m::Vec3) -> Vector {
    Vector::new(v[0], v[1], v[2])
}
fn to_rot(q: m::Quat) -> Rotation {
    Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
}
fn to_pose(p: &MPose) -> Pose {
    Pose::from_parts(to_vec(p.pos), to_rot(p.quat))
}
fn from_vec(v: Vector) -> m::Vec3 {
    [v.x, v.y, v.z]
}
fn from_rot(r: Rotation) -> m::Quat {
    [r.w, r.x, r.y, r.z]
}

impl RapierBackend {
    /// Builds the world at the model's `qpos0` with zero velocity.
    pub fn new(model: Arc<RobotModel>, settings: &RapierSettings) -> Result<Self> {
        settings.validate()?;
        if settings.contacts == Contacts::Mujoco {
            // Rapier's world serves kinematics only; its step settings do not apply.
            let mut backend = build::build(model, 1, RapierIntegrator::Euler, settings)?;
            let engine = soft::SoftEngine::new(&mut backend, settings.warmstart.unwrap_or(true))?;
            backend.soft = Some(Box::new(engine));
            return Ok(backend);
        }
        if !crate::physics::constraint::ConstraintModel::new(&model)?
            .pairs
            .is_empty()
        {
            // The multibody's self-contacts are off (Rapier's own rule differs from MuJoCo's
            // filters), so these contacts would be lost without a word.
            return Err(crate::Error::Asset {
                path: model.sidecar_path.clone(),
                element: "geoms".into(),
                message: "the robot's geoms collide with each other, which Rapier's own \
                          contacts do not model: use --contacts mujoco"
                    .into(),
            });
        }
        let substeps = settings.substeps.unwrap_or(model.rapier.substeps);
        crate::error::check_count("rapier.substeps", substeps, 1, 1000)?;
        let integrator = settings.integrator.unwrap_or(model.rapier.integrator);
        let mut backend = build::build(model, substeps, integrator, settings)?;
        let qpos0 = backend.model.qpos0.clone();
        let qvel0 = vec![0.0; backend.model.nv()];
        backend.apply_state(&qpos0, &qvel0);
        if !backend.soft_limits.is_empty() {
            backend.measure_limit_weights();
        }
        Ok(backend)
    }

    /// Rapier steps per MuJoCo timestep in use (1 with MuJoCo contacts: one solve per timestep).
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Time integration in use; with MuJoCo contacts, the model's own (Euler or RK4).
    pub fn integrator(&self) -> RapierIntegrator {
        match (&self.soft, self.model.options.integrator) {
            (Some(_), crate::physics::sidecar::Integrator::Euler) => RapierIntegrator::Euler,
            (Some(_), crate::physics::sidecar::Integrator::Rk4) => RapierIntegrator::Rk4,
            (None, _) => self.integrator,
        }
    }

    /// The contact model in use.
    pub fn contacts(&self) -> Contacts {
        if self.soft.is_some() {
            Contacts::Mujoco
        } else {
            Contacts::Rapier
        }
    }

    /// MuJoCo contacts only: contacts, forces and solver outcome of the last constraint solve.
    pub fn contact_report(&self) -> Option<&ContactReport> {
        self.soft.as_ref().map(|s| &s.report)
    }

    /// MuJoCo contacts only: the constraint rows, forces and accelerations MuJoCo's forward
    /// pass computes at the current state with `ctrl` (nothing is stepped). `None` with Rapier
    /// contacts or when the dynamics fail.
    pub fn constraint_snapshot(&mut self, ctrl: &[f64]) -> Option<ConstraintSnapshot> {
        let mut engine = self.soft.take()?;
        let model = self.model.clone();
        let snap = engine.snapshot(&model, ctrl);
        self.soft = Some(engine);
        snap
    }

    /// MuJoCo contacts only: the compiled constraint model (geoms with their pair parameters,
    /// limits, inverse weights).
    pub fn constraint_model(&self) -> Option<&crate::physics::constraint::ConstraintModel> {
        self.soft.as_ref().map(|s| s.constraint_model())
    }

    /// The multibody holding the robot (all bodies share one, found through the root body).
    fn multibody_index(&self) -> MultibodyIndex {
        self.world
            .multibody_joints
            .rigid_body_link(self.bodies[0])
            .expect("root body is in the multibody")
            .multibody
    }

    fn multibody(&self) -> &Multibody {
        self.world
            .multibody_joints
            .get_multibody(self.multibody_index())
            .expect("multibody exists")
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        let index = self.multibody_index();
        self.world
            .multibody_joints
            .get_multibody_mut(index)
            .expect("multibody exists")
    }

    /// Writes `(qpos, qvel)` into the multibody coordinates (inputs already validated).
    fn apply_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        let model = self.model.clone();
        let root_link = self.root_mb_link;
        let root_map = self.root_map.clone();
        let root_off = self.root_dof_offset;
        let hinge_links: Vec<usize> = self.hinges.iter().map(|h| h.mb_link).collect();
        let hinge_vel = self.hinge_vel.clone();
        let mb = self.multibody_mut();
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0; ndofs];
        let mut vel = vec![0.0; ndofs];
        let root = *mb.link(root_link).expect("root link").joint();
        match model.root.kind {
            RootKind::Planar { .. } => {
                let c = root.coords();
                for (k, &(coord, vidx, sign)) in root_map.iter().enumerate() {
                    disp[vidx] = sign * qpos[k] - c[coord];
                    vel[vidx] = sign * qvel[k];
                }
            }
            RootKind::Free => {
                let c = root.coords();
                for i in 0..3 {
                    disp[root_off + i] = qpos[i] - c[i];
                }
                let target = to_rot(m::quat_normalize([qpos[3], qpos[4], qpos[5], qpos[6]]));
                let delta = target * root.joint_rot().inverse();
                let ang = delta.to_scaled_axis();
                for i in 0..3 {
                    disp[root_off + 3 + i] = ang[i];
                }
                // MuJoCo: linear velocity in the world frame, angular in the body frame.
                let w_world = target * Vector::new(qvel[3], qvel[4], qvel[5]);
                vel[root_off..root_off + 3].copy_from_slice(&qvel[..3]);
                vel[root_off + 3] = w_world.x;
                vel[root_off + 4] = w_world.y;
                vel[root_off + 5] = w_world.z;
            }
        }
        for (h, joint) in model.joints.iter().enumerate() {
            let c = mb
                .link(hinge_links[h])
                .expect("hinge link")
                .joint()
                .coords();
            disp[hinge_vel[h]] = qpos[joint.qpos_index] - c[3];
            vel[hinge_vel[h]] = qvel[joint.qvel_index];
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().copy_from_slice(&vel);
        let mb_index = self.multibody_index();
        let bodies = &mut self.world.bodies;
        let mb = self
            .world
            .multibody_joints
            .get_multibody_mut(mb_index)
            .expect("multibody");
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
        // Rigid-body velocities are only written by the solver; set them from the Jacobians so
        // that contact and drag computations before the first step see the right values.
        let v = mb.generalized_velocity().clone_owned();
        for lid in 0..mb.num_links() {
            let link = mb.link(lid).expect("link");
            let j = mb.body_jacobian(lid);
            let tw = j * &v;
            if let Some(rb) = bodies.get_mut(link.rigid_body_handle()) {
                rb.set_linvel(Vector::new(tw[0], tw[1], tw[2]), false);
                rb.set_angvel(Vector::new(tw[3], tw[4], tw[5]), false);
            }
        }
    }

    /// One Rapier step of `timestep / substeps` with the current hinge torques.
    fn substep(&mut self) {
        for &handle in &self.bodies {
            let rb = &mut self.world.bodies[handle];
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
        let mut angles = std::mem::take(&mut self.scratch_angles);
        let mut limit_torque = std::mem::take(&mut self.scratch_limit);
        {
            let mb = self.multibody();
            angles.clear();
            angles.extend(
                self.hinges
                    .iter()
                    .map(|h| mb.link(h.mb_link).expect("hinge link").joint().coords()[3]),
            );
        }
        limit_torque.clear();
        limit_torque.resize(self.hinges.len(), 0.0);
        if self.integrator == RapierIntegrator::Euler && !self.soft_limits.is_empty() {
            let mb = self.multibody();
            let v = mb.generalized_velocity();
            self.explicit_limit_torques(&angles, |h| v[self.hinge_vel[h]], &mut limit_torque);
        }
        for (h, hinge) in self.hinges.iter().enumerate() {
            let tau = self.hinge_torque[h] - hinge.stiffness * (angles[h] - hinge.springref)
                + limit_torque[h];
            if tau == 0.0 {
                continue;
            }
            let child = &mut self.world.bodies[self.bodies[hinge.child]];
            let axis = child.rotation() * hinge.axis_in_child;
            child.add_torque(axis * tau, false);
            self.world.bodies[self.bodies[hinge.parent]].add_torque(-axis * tau, false);
        }
        self.scratch_angles = angles;
        self.scratch_limit = limit_torque;
        if !self.fluid.is_empty() {
            let (density, viscosity) = (self.model.options.density, self.model.options.viscosity);
            let mut twists = std::mem::take(&mut self.scratch_twists);
            self.body_twists(&mut twists);
            for f in &self.fluid {
                let (lin, w) = twists[f.body];
                let rb = &mut self.world.bodies[self.bodies[f.body]];
                let pose = *rb.position();
                let body_com = rb.center_of_mass();
                let com_world = pose.transform_point(f.com_in_body);
                let frame = pose.rotation * f.frame_in_body;
                let v = lin + w.cross(com_world - body_com);
                let (fl, tl) = f.inertia_box.wrench(
                    from_vec(frame.inverse() * v),
                    from_vec(frame.inverse() * w),
                    density,
                    viscosity,
                );
                let force = frame * to_vec(fl);
                let torque = frame * to_vec(tl) + (com_world - body_com).cross(force);
                rb.add_force(force, false);
                rb.add_torque(torque, false);
            }
            self.scratch_twists = twists;
        }
        self.world.step();
    }

    /// COM linear and angular velocity of every body, from the multibody Jacobians (the rigid
    /// bodies' own velocities are written by the solver and can lag the generalized ones).
    fn body_twists(&self, out: &mut Vec<(Vector, Vector)>) {
        let mb = self.multibody();
        let v = mb.generalized_velocity();
        out.clear();
        out.extend(self.body_mb_link.iter().map(|&lid| {
            let tw = mb.body_jacobian(lid) * v;
            (
                Vector::new(tw[0], tw[1], tw[2]),
                Vector::new(tw[3], tw[4], tw[5]),
            )
        }));
    }
}

impl PhysicsBackend for RapierBackend {
    fn name(&self) -> &'static str {
        "rapier"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        crate::physics::backend::validate_state(&self.model, qpos, qvel)?;
        if let Some(mut engine) = self.soft.take() {
            engine.set_state(qpos, qvel);
            engine.refresh();
            self.soft = Some(engine);
            return Ok(());
        }
        // A fresh world: no contact warm starts or island history survive a state reset.
        let mut fresh = build::build(
            self.model.clone(),
            self.substeps,
            self.integrator,
            &self.settings,
        )?;
        fresh.soft_limits = std::mem::take(&mut self.soft_limits);
        *self = fresh;
        self.apply_state(qpos, qvel);
        Ok(())
    }

    fn get_state(&self, qpos: &mut [f64], qvel: &mut [f64]) {
        if let Some(engine) = &self.soft {
            let (q, v) = engine.state();
            qpos.copy_from_slice(q);
            qvel.copy_from_slice(v);
            return;
        }
        let mb = self.multibody();
        let v = mb.generalized_velocity();
        let root = mb.link(self.root_mb_link).expect("root link").joint();
        match self.model.root.kind {
            RootKind::Planar { .. } => {
                let c = root.coords();
                for (k, &(coord, vidx, sign)) in self.root_map.iter().enumerate() {
                    qpos[k] = sign * c[coord];
                    qvel[k] = sign * v[vidx];
                }
            }
            RootKind::Free => {
                let c = root.coords();
                let rot = root.joint_rot();
                let o = self.root_dof_offset;
                qpos[..3].copy_from_slice(&[c[0], c[1], c[2]]);
                let mut q = from_rot(rot);
                if q[0] < 0.0 {
                    q = [-q[0], -q[1], -q[2], -q[3]];
                }
                qpos[3..7].copy_from_slice(&q);
                let w_local = rot.inverse() * Vector::new(v[o + 3], v[o + 4], v[o + 5]);
                qvel[..3].copy_from_slice(&[v[o], v[o + 1], v[o + 2]]);
                qvel[3..6].copy_from_slice(&[w_local.x, w_local.y, w_local.z]);
            }
        }
        for (h, joint) in self.model.joints.iter().enumerate() {
            qpos[joint.qpos_index] = mb
                .link(self.hinges[h].mb_link)
                .expect("hinge link")
                .joint()
                .coords()[3];
            qvel[joint.qvel_index] = v[self.hinge_vel[h]];
        }
    }

    fn step(&mut self, ctrl: &[f64]) -> Result<()> {
        super::backend::check_ctrl(ctrl, self.model.nu())?;
        if let Some(mut engine) = self.soft.take() {
            engine.set_controls(&self.model, ctrl);
            let h = self.model.options.timestep;
            for _ in 0..self.model.options.frame_skip {
                if !engine.timestep(h) {
                    engine.mark_diverged();
                    break;
                }
            }
            // The link poses stay those of the step's last forward evaluation (under RK4 its
            // fourth stage, under Euler the last substep's start), as `mj_step` leaves
            // `xpos`: the Ant's velocity and the Humanoid's body quantities read them there.
            self.soft = Some(engine);
            return Ok(());
        }
        self.hinge_torque.iter_mut().for_each(|t| *t = 0.0);
        for (a, &(hinge, gear, range)) in self.actuators.iter().enumerate() {
            let c = ctrl[a];
            let c = match range {
                Some([lo, hi]) => c.clamp(lo, hi),
                None => c,
            };
            self.hinge_torque[hinge] += gear * c;
        }
        match self.integrator {
            RapierIntegrator::Euler => {
                for _ in 0..self.model.options.frame_skip * self.substeps {
                    self.substep();
                }
            }
            RapierIntegrator::Rk4 => {
                for _ in 0..self.model.options.frame_skip {
                    self.rk4_step(self.model.options.timestep);
                }
            }
        }
        Ok(())
    }

    fn body_quantities(&self) -> Result<crate::physics::bodies::BodyQuantities> {
        match &self.soft {
            Some(engine) => Ok(engine.body_quantities(&self.model)),
            None => Err(crate::Error::Setting {
                field: "contacts".into(),
                value: "rapier".into(),
                expected:
                    "MuJoCo's contact model (`--contacts mujoco`) for MuJoCo's body quantities"
                        .into(),
            }),
        }
    }

    fn link_pose(&self, link: usize) -> MPose {
        if let Some(engine) = &self.soft {
            return engine.link_world_pose(link);
        }
        let (body, in_body) = self.link_body[link];
        let p = *self.world.bodies[self.bodies[body]].position() * in_body;
        MPose {
            pos: from_vec(p.translation),
            quat: from_rot(p.rotation),
        }
    }
}
