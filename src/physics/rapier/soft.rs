//! MuJoCo's soft-constraint dynamics on Rapier's multibody (`--contacts mujoco`).
//!
//! Rapier supplies the robot: its multibody's bodies, joint frames and axes, read once into a
//! [`KinematicTree`] that is evaluated as MuJoCo evaluates its own (one pass per dynamics
//! evaluation, poses and dof axes in MuJoCo's velocity basis). From those this module
//! assembles MuJoCo's smooth quantities (each body's COM Jacobian, the composite-rigid-body
//! mass matrix with its tree-sparse `LᵀDL` factor, the bias force by a recursive pass over the
//! bodies, springs, dampers and fluid forces), hands contacts and limits to
//! [`crate::physics::constraint`], and integrates as MuJoCo does: semi-implicit Euler with
//! implicit joint damping, or RK4 with every stage re-detecting contacts and re-solving.
//! Rapier's own solver and step are not used; its augmented mass carries `dt·damping` and its
//! Coriolis term is semi-implicit and private.
//!
//! The state is kept as MuJoCo's `(qpos, qvel)` and written into the multibody only for
//! kinematics, so nothing but `(qpos, qvel, ctrl)` and the solver warm start carries over.

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

use rapier3d_f64::prelude::*;

use super::tree::{KinematicTree, TreePose, mat3_from_quat, mat3_vec};
use super::{RapierBackend, from_rot, from_vec};
use crate::error::{Error, Result};
use crate::physics::bodies::BodyQuantities;
use crate::physics::constraint::Solver;
use crate::physics::constraint::dense::mat_t_vec;
use crate::physics::constraint::newton::SolveStatus;
use crate::physics::constraint::rows::Rows;
use crate::physics::constraint::tree_ldl::TreeLdl;
use crate::physics::constraint::{
    ConstraintModel, ContactKinematics, ContactReport, SolverSettings,
};
use crate::physics::math::{self as m, Pose as MPose, Vec3};
use crate::physics::model::{RobotModel, RootKind};
use crate::physics::sidecar::Integrator;

/// A Rapier body's constant mass data and its place in the tree.
#[derive(Debug, Clone)]
struct BodyInfo {
    /// Parent body index, `None` for the root body.
    parent: Option<usize>,
    mass: f64,
    local_com: Vec3,
    /// Inertia about the COM in the body frame.
    local_inertia: [[f64; 3]; 3],
    /// MuJoCo dofs that move this body (the root's and its ancestors' hinges), ascending: the
    /// only non-zero columns of its Jacobian.
    dofs: Vec<usize>,
}

/// A body's kinematics at the current state, in world coordinates.
#[derive(Debug, Clone, Default)]
struct BodyKin {
    quat: m::Quat,
    rot: [[f64; 3]; 3],
    /// Inertia about the COM in world axes.
    inertia: [[f64; 3]; 3],
    pos: Vec3,
    com: Vec3,
    /// COM Jacobian columns of the dofs that move the body (`BodyInfo::dofs`, in that order),
    /// each `(v, ω)` in MuJoCo's basis; every other column is zero. Compact, so that the passes
    /// over a body's dofs read consecutive memory (a dense 6 × nv block per body was a tenth of
    /// the Humanoid's step in cache traffic alone).
    cols: Vec<[f64; 6]>,
    omega: Vec3,
    vcom: Vec3,
    /// Velocity-product accelerations (J̇ v): angular and COM-linear.
    alpha: Vec3,
    acom: Vec3,
}

pub(super) struct SoftEngine {
    cm: ConstraintModel,
    solver: Solver,
    settings: SolverSettings,
    integrator: Integrator,
    gravity: Vec3,
    density: f64,
    viscosity: f64,
    nv: usize,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    ctrl_force: Vec<f64>,
    warm: Vec<f64>,
    info: Vec<BodyInfo>,
    tree: KinematicTree,
    pose: TreePose,
    kin: Vec<BodyKin>,
    /// Model link → (body, link frame in body frame).
    link_body: Vec<(usize, MPose)>,
    armature: Vec<f64>,
    damping: Vec<f64>,
    /// (dof, qpos index, stiffness, springref) per spring.
    springs: Vec<(usize, usize, f64, f64)>,
    fluid: Vec<(usize, Vec3, m::Quat, crate::physics::fluid::InertiaBox)>,
    kin_valid: bool,
    // Per-evaluation buffers.
    mass: Vec<f64>,
    /// `LᵀDL` of `mass` (after a forward pass), or of `M + h·D` (inside an Euler step).
    mass_ldl: TreeLdl,
    /// `M + h·D` for the Euler step's implicit damping.
    mass_damped: Vec<f64>,
    /// Per dof, its motion `S = (v, ω)` at the CRB reference point (the mass matrix's inputs).
    crb_motion: Vec<[f64; 6]>,
    /// Composite inertias (mass, first moment, rotational inertia about the reference point).
    composite: Vec<(f64, Vec3, [[f64; 3]; 3])>,
    f_smooth: Vec<f64>,
    a_smooth: Vec<f64>,
    qacc: Vec<f64>,
    tmp: Vec<f64>,
    rows: Rows,
    rk: Rk4Buffers,
    pub(super) report: ContactReport,
}

/// RK4 stage states and accelerations, reused across steps.
#[derive(Debug, Clone, Default)]
struct Rk4Buffers {
    q0: Vec<f64>,
    v0: Vec<f64>,
    q: Vec<f64>,
    v: [Vec<f64>; 4],
    acc: [Vec<f64>; 4],
    vbar: Vec<f64>,
}

fn asset_error(model: &RobotModel, message: &str) -> Error {
    Error::Asset {
        path: model.sidecar_path.clone(),
        element: "links".into(),
        message: message.into(),
    }
}

/// Mass, COM and inertia about the COM (body frame) of body `b`: the sum of its links'.
fn body_mass_properties(
    model: &RobotModel,
    link_body: &[(usize, Pose)],
    b: usize,
) -> (f64, Vec3, [[f64; 3]; 3]) {
    let links: Vec<(usize, MPose)> = link_body
        .iter()
        .enumerate()
        .filter(|(_, (body, _))| *body == b)
        .map(|(l, (_, p))| {
            (
                l,
                MPose {
                    pos: from_vec(p.translation),
                    quat: from_rot(p.rotation),
                },
            )
        })
        .collect();
    let mass: f64 = links.iter().map(|(l, _)| model.links[*l].mass).sum();
    let mut com = [0.0; 3];
    for (l, pose) in &links {
        let link = &model.links[*l];
        com = m::add(
            com,
            m::scale(pose.transform_point(link.com), link.mass / mass.max(1e-300)),
        );
    }
    if links.len() == 1 {
        com = model.links[links[0].0].com;
    }
    let mut inertia = [[0.0; 3]; 3];
    for (l, pose) in &links {
        let link = &model.links[*l];
        let frame = mat3_from_quat(m::quat_mul(pose.quat, link.inertia_frame));
        let p = link.principal_inertia;
        let diag = [[p[0], 0.0, 0.0], [0.0, p[1], 0.0], [0.0, 0.0, p[2]]];
        let rotated = rotate_inertia(&frame, &diag);
        let d = m::sub(pose.transform_point(link.com), com);
        let dd = m::dot(d, d);
        for i in 0..3 {
            for j in 0..3 {
                let parallel = link.mass * (if i == j { dd } else { 0.0 } - d[i] * d[j]);
                inertia[i][j] += rotated[i][j] + parallel;
            }
        }
    }
    (mass, com, inertia)
}

/// `R A Rᵀ` of a symmetric `A` (the upper triangle computed, the lower mirrored).
fn rotate_inertia(r: &[[f64; 3]; 3], a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut ra = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            ra[i][j] = (0..3).map(|k| r[i][k] * a[k][j]).sum();
        }
    }
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in i..3 {
            out[i][j] = (0..3).map(|k| ra[i][k] * r[j][k]).sum();
            out[j][i] = out[i][j];
        }
    }
    out
}

impl SoftEngine {
    pub(super) fn new(backend: &mut RapierBackend, warmstart: bool) -> Result<Self> {
        let model_arc = backend.model.clone();
        let model = &*model_arc;
        let nv = model.nv();
        let cm = ConstraintModel::new(model)?;
        let mut info = Vec::with_capacity(backend.bodies.len());
        for b in 0..backend.bodies.len() {
            let first_link = backend
                .link_body
                .iter()
                .position(|&(body, _)| body == b)
                .expect("every body holds a link");
            let parent = model.links[first_link]
                .parent
                .map(|p| backend.link_body[p].0);
            if parent.is_some_and(|p| p >= b) {
                return Err(asset_error(model, "links are not listed parents first"));
            }
            // Mass data summed exactly from the model's links: Rapier's own sum re-diagonalises
            // the inertia numerically, which costs ~1e-11 relative accuracy in M.
            let (mass, local_com, local_inertia) =
                body_mass_properties(model, &backend.link_body, b);
            info.push(BodyInfo {
                parent,
                mass,
                local_com,
                local_inertia,
                dofs: Vec::new(),
            });
        }
        let parents: Vec<Option<usize>> = info.iter().map(|i| i.parent).collect();
        let tree = KinematicTree::new(backend, &parents)?;
        for b in 0..info.len() {
            let mut dofs: Vec<usize> = (0..model.root_nv()).collect();
            let mut cur = Some(b);
            while let Some(c) = cur {
                for j in &model.joints {
                    if backend.link_body[j.link].0 == c {
                        dofs.push(j.qvel_index);
                    }
                }
                cur = info[c].parent;
            }
            dofs.sort_unstable();
            dofs.dedup();
            info[b].dofs = dofs;
        }
        let mut armature = vec![0.0; nv];
        let mut damping = vec![0.0; nv];
        let mut springs = Vec::new();
        if let RootKind::Planar { .. } = model.root.kind {
            for (k, d) in model.root.dofs.iter().enumerate() {
                armature[k] = d.armature;
                damping[k] = d.damping;
                if d.stiffness != 0.0 {
                    springs.push((k, k, d.stiffness, 0.0));
                }
            }
        }
        for j in &model.joints {
            armature[j.qvel_index] = j.armature;
            damping[j.qvel_index] = j.damping;
            if j.stiffness != 0.0 {
                springs.push((j.qvel_index, j.qpos_index, j.stiffness, j.springref));
            }
        }
        let fluid = if model.options.density > 0.0 || model.options.viscosity > 0.0 {
            model
                .links
                .iter()
                .enumerate()
                .filter_map(|(l, link)| {
                    crate::physics::fluid::InertiaBox::new(link.mass, link.principal_inertia)
                        .map(|ib| (l, link.com, link.inertia_frame, ib))
                })
                .collect()
        } else {
            Vec::new()
        };
        let link_body = backend
            .link_body
            .iter()
            .map(|(b, p)| {
                (
                    *b,
                    MPose {
                        pos: from_vec(p.translation),
                        quat: from_rot(p.rotation),
                    },
                )
            })
            .collect();
        let mut engine = Self {
            cm,
            solver: Solver::of(model.options.solver).ok_or_else(|| {
                asset_error(
                    model,
                    "MuJoCo contacts on Rapier implement MuJoCo's Newton and PGS solvers only",
                )
            })?,
            settings: SolverSettings {
                warmstart,
                ..SolverSettings::default()
            },
            integrator: model.options.integrator,
            gravity: model.options.gravity,
            density: model.options.density,
            viscosity: model.options.viscosity,
            nv,
            qpos: model.qpos0.clone(),
            qvel: vec![0.0; nv],
            ctrl_force: vec![0.0; nv],
            warm: vec![0.0; nv],
            kin: info
                .iter()
                .map(|i| BodyKin {
                    cols: vec![[0.0; 6]; i.dofs.len()],
                    ..Default::default()
                })
                .collect(),
            info,
            tree,
            pose: TreePose::default(),
            link_body,
            armature,
            damping,
            springs,
            fluid,
            kin_valid: false,
            mass: vec![0.0; nv * nv],
            mass_ldl: TreeLdl::default(),
            mass_damped: vec![0.0; nv * nv],
            crb_motion: vec![[0.0; 6]; nv],
            composite: Vec::new(),
            f_smooth: vec![0.0; nv],
            a_smooth: vec![0.0; nv],
            qacc: vec![0.0; nv],
            tmp: vec![0.0; nv],
            rows: Rows::default(),
            rk: Rk4Buffers {
                vbar: vec![0.0; nv],
                ..Default::default()
            },
            report: ContactReport::default(),
        };
        // Compile-time inverse weights at qpos0 (MuJoCo's `mj_setConst`).
        let q0 = model.qpos0.clone();
        engine.kinematics(&q0, &vec![0.0; nv]);
        engine.mass_matrix();
        let jacs: Vec<Vec<f64>> = (0..model.links.len())
            .map(|l| {
                let com = engine.link_pose(l).transform_point(model.links[l].com);
                engine.point_jacobian6(l, com)
            })
            .collect();
        if !engine.cm.set_inverse_weights(&engine.mass, &jacs) {
            return Err(asset_error(
                model,
                "mass matrix at qpos0 is not positive definite (a link without mass or inertia?)",
            ));
        }
        Ok(engine)
    }

    pub(super) fn state(&self) -> (&[f64], &[f64]) {
        (&self.qpos, &self.qvel)
    }

    /// Sets the state; the warm start returns to MuJoCo's reset value (zero).
    pub(super) fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.qpos.copy_from_slice(qpos);
        if self.cm.free_root {
            let q = m::quat_normalize([qpos[3], qpos[4], qpos[5], qpos[6]]);
            self.qpos[3..7].copy_from_slice(&q);
        }
        self.qvel.copy_from_slice(qvel);
        self.warm.iter_mut().for_each(|w| *w = 0.0);
        // No contact forces until a step solves for them (Gymnasium's reset leaves cfrc_ext
        // at mj_resetData's zeros).
        self.rows.contacts.clear();
        self.kin_valid = false;
    }

    /// Poisons the velocity so that the environment sees a diverged step.
    pub(super) fn mark_diverged(&mut self) {
        self.qvel.iter_mut().for_each(|v| *v = f64::NAN);
    }

    /// World pose of a model link at the last kinematics evaluation.
    fn link_pose_at(&self, link: usize) -> MPose {
        let (b, in_body) = self.link_body[link];
        let k = &self.kin[b];
        let body = MPose {
            pos: k.pos,
            quat: k.quat,
        };
        body.compose(&in_body)
    }

    /// 6 × nv Jacobian of a world point moving with `link` (linear rows, then angular).
    fn point_jacobian6(&self, link: usize, p: Vec3) -> Vec<f64> {
        let nv = self.nv;
        let mut out = vec![0.0; 6 * nv];
        self.point_jacobian(link, p, &mut out[..3 * nv]);
        let b = self.link_body[link].0;
        for (&d, col) in self.info[b].dofs.iter().zip(&self.kin[b].cols) {
            for i in 0..3 {
                out[(3 + i) * nv + d] = col[3 + i];
            }
        }
        out
    }

    /// Evaluates the tree at `qpos`: every body's pose, COM, world inertia and COM Jacobian
    /// (its non-zero columns, MuJoCo basis); then the body velocities and velocity-product
    /// accelerations at `qvel`. Everything downstream in the same evaluation reads these.
    fn kinematics(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.tree.evaluate(qpos, &mut self.pose);
        for (b, info) in self.info.iter().enumerate() {
            let k = &mut self.kin[b];
            k.pos = self.pose.pos[b];
            k.quat = self.pose.quat[b];
            k.rot = self.pose.rot[b];
            k.com = m::add(k.pos, mat3_vec(&k.rot, info.local_com));
            k.inertia = rotate_inertia(&k.rot, &info.local_inertia);
            // Only the dofs that move the body have non-zero columns.
            for (&d, col) in info.dofs.iter().zip(k.cols.iter_mut()) {
                let (v, w) = self.pose.motion[d].at(k.com);
                *col = [v[0], v[1], v[2], w[0], w[1], w[2]];
            }
        }
        self.velocities(qvel);
        self.kin_valid = true;
    }

    /// Body twists from the Jacobians and the recursive velocity-product accelerations
    /// `α_b = α_p + ω_p × ω_b`, `a_b = a_p + α_p × (j − c_p) + ω_p × (ω_p × (j − c_p)) +
    /// α_b × (c_b − j) + ω_b × (ω_b × (c_b − j))` (j: the joint anchor, the body origin;
    /// hinges and a root joint to the fixed world only).
    fn velocities(&mut self, qvel: &[f64]) {
        for b in 0..self.kin.len() {
            let k = &self.kin[b];
            let dofs = &self.info[b].dofs;
            // The six rows in one pass over the columns, each summed in dof order (from
            // `-0.0`, as `Iterator::sum` starts).
            let mut twist = [-0.0f64; 6];
            for (&d, col) in dofs.iter().zip(&k.cols) {
                let q = qvel[d];
                for (t, c) in twist.iter_mut().zip(col) {
                    *t += c * q;
                }
            }
            let vcom = [twist[0], twist[1], twist[2]];
            let omega = [twist[3], twist[4], twist[5]];
            let anchor = k.pos;
            let (alpha_p, acc_p, omega_p, com_p) = match self.info[b].parent {
                Some(p) => {
                    let kp = &self.kin[p];
                    (kp.alpha, kp.acom, kp.omega, kp.com)
                }
                None => ([0.0; 3], [0.0; 3], [0.0; 3], anchor),
            };
            let alpha = m::add(alpha_p, m::cross(omega_p, omega));
            let r_pj = m::sub(anchor, com_p);
            let r_jc = m::sub(self.kin[b].com, anchor);
            let mut acom = m::add(acc_p, m::cross(alpha_p, r_pj));
            acom = m::add(acom, m::cross(omega_p, m::cross(omega_p, r_pj)));
            acom = m::add(acom, m::cross(alpha, r_jc));
            acom = m::add(acom, m::cross(omega, m::cross(omega, r_jc)));
            let k = &mut self.kin[b];
            k.vcom = vcom;
            k.omega = omega;
            k.alpha = alpha;
            k.acom = acom;
        }
    }

    /// MuJoCo's composite-rigid-body mass matrix (`mj_crb`): every body's spatial inertia about
    /// one point `o` (the root body's origin), summed over its subtree, gives
    /// `M[i][j] = S_jᵀ I_c(body of i) S_i` for each dof `j` on dof `i`'s chain (`S`: the
    /// dof's motion at `o`), plus the armature on the diagonal. Entries off the tree are zero.
    fn mass_matrix(&mut self) {
        let nv = self.nv;
        let o = self.kin[0].pos;
        self.composite.clear();
        for (k, info) in self.kin.iter().zip(&self.info) {
            let r = m::sub(k.com, o);
            let rr = m::dot(r, r);
            let mut inertia = k.inertia;
            for a in 0..3 {
                for b in 0..3 {
                    let diag = if a == b { rr } else { 0.0 };
                    inertia[a][b] += info.mass * (diag - r[a] * r[b]);
                }
            }
            self.composite
                .push((info.mass, m::scale(r, info.mass), inertia));
        }
        for b in (1..self.composite.len()).rev() {
            let p = self.info[b].parent.expect("non-root bodies have a parent");
            let (mass, first_moment, inertia) = self.composite[b];
            let c = &mut self.composite[p];
            c.0 += mass;
            c.1 = m::add(c.1, first_moment);
            for a in 0..3 {
                for b in 0..3 {
                    c.2[a][b] += inertia[a][b];
                }
            }
        }
        for d in 0..nv {
            let (v, w) = self.pose.motion[d].at(o);
            self.crb_motion[d] = [v[0], v[1], v[2], w[0], w[1], w[2]];
        }
        self.mass.iter_mut().for_each(|x| *x = 0.0);
        for i in 0..nv {
            let (mass, h, inertia) = &self.composite[self.tree.dof_body[i]];
            let s = self.crb_motion[i];
            let (v, w) = ([s[0], s[1], s[2]], [s[3], s[4], s[5]]);
            // The subtree's momentum moving with S_i: p = m v + ω × h, L_o = J_o ω + h × v.
            let p = m::add(m::scale(v, *mass), m::cross(w, *h));
            let l = m::add(mat3_vec(inertia, w), m::cross(*h, v));
            let f = [p[0], p[1], p[2], l[0], l[1], l[2]];
            let power = |sj: &[f64; 6]| -> f64 { (0..6).map(|x| sj[x] * f[x]).sum() };
            self.mass[i * nv + i] = power(&s) + self.armature[i];
            for &j in self.tree.dofs.ancestors(i) {
                let mij = power(&self.crb_motion[j]);
                self.mass[i * nv + j] = mij;
                self.mass[j * nv + i] = mij;
            }
        }
    }

    /// `f_s = passive − bias + actuator` at the current kinematics.
    fn smooth_force(&mut self, qpos: &[f64], qvel: &[f64]) {
        let nv = self.nv;
        let (gravity, density, viscosity) = (self.gravity, self.density, self.viscosity);
        self.f_smooth.copy_from_slice(&self.ctrl_force);
        for k in 0..nv {
            self.f_smooth[k] -= self.damping[k] * qvel[k];
        }
        for &(dof, qi, stiffness, springref) in &self.springs {
            self.f_smooth[dof] -= stiffness * (qpos[qi] - springref);
        }
        // Bias: Σ J_vᵀ m (a − g) + J_ωᵀ (I α + ω × I ω), subtracted.
        for (k, info) in self.kin.iter().zip(&self.info) {
            let inertia = &k.inertia;
            let force = m::scale(m::sub(k.acom, gravity), info.mass);
            let torque = m::add(
                mat3_vec(inertia, k.alpha),
                m::cross(k.omega, mat3_vec(inertia, k.omega)),
            );
            let wrench = [
                force[0], force[1], force[2], torque[0], torque[1], torque[2],
            ];
            for (&c, col) in info.dofs.iter().zip(&k.cols) {
                let s: f64 = (0..6).map(|r| col[r] * wrench[r]).sum();
                self.f_smooth[c] -= s;
            }
        }
        if !self.fluid.is_empty() {
            let fluid = std::mem::take(&mut self.fluid);
            for (l, com, frame, ib) in &fluid {
                let (b, _) = self.link_body[*l];
                let pose = self.link_pose_at(*l);
                let com_world = pose.transform_point(*com);
                let kb = &self.kin[b];
                let v = m::add(kb.vcom, m::cross(kb.omega, m::sub(com_world, kb.com)));
                let q = m::quat_mul(pose.quat, *frame);
                let qi = m::quat_conj(q);
                let (fl, tl) = ib.wrench(
                    m::quat_rotate(qi, v),
                    m::quat_rotate(qi, kb.omega),
                    density,
                    viscosity,
                );
                let (force, torque) = (m::quat_rotate(q, fl), m::quat_rotate(q, tl));
                // A force at p equals the same force at the body COM plus (p − c) × F.
                let torque = m::add(torque, m::cross(m::sub(com_world, kb.com), force));
                let wrench = [
                    force[0], force[1], force[2], torque[0], torque[1], torque[2],
                ];
                for (&c, col) in self.info[b].dofs.iter().zip(&kb.cols) {
                    self.f_smooth[c] += (0..6).map(|r| col[r] * wrench[r]).sum::<f64>();
                }
            }
            self.fluid = fluid;
        }
    }

    /// Everything of MuJoCo's `mj_forward` up to the constrained acceleration, at `(qpos, qvel)`;
    /// leaves `qacc`, `mass`, `mass_ldl`, `f_smooth` and the row forces.
    fn forward(&mut self, qpos: &[f64], qvel: &[f64]) -> bool {
        if !self.kin_valid {
            self.kinematics(qpos, qvel);
        }
        self.kin_valid = false;
        self.mass_matrix();
        self.smooth_force(qpos, qvel);
        if !self.mass_ldl.factor(&self.tree.dofs, &self.mass) {
            return false;
        }
        self.a_smooth.copy_from_slice(&self.f_smooth);
        self.mass_ldl.solve(&self.tree.dofs, &mut self.a_smooth);
        let mut rows = std::mem::take(&mut self.rows);
        rows.build(&self.cm, &*self, qpos, qvel);
        let (ldl, dofs) = (&self.mass_ldl, &self.tree.dofs);
        let status = self.solver.solve(
            &self.mass,
            ldl,
            dofs,
            &self.a_smooth,
            &self.f_smooth,
            &rows,
            Some(&self.warm),
            &self.settings,
            &mut self.qacc,
        );
        self.rows = rows;
        self.report_solve(status);
        status != SolveStatus::Singular
    }

    fn report_solve(&mut self, status: SolveStatus) {
        let rows = &self.rows;
        let force = self.solver.force();
        let mut r = ContactReport {
            contacts: rows.contacts.len(),
            rows: rows.len(),
            status: Some(status),
            ..Default::default()
        };
        for c in &rows.contacts {
            r.min_dist = r.min_dist.min(c.geometry.dist);
            if c.active {
                r.active_contacts += 1;
                let f = rows.contact_force(c, force);
                r.normal_force += f[0];
                r.friction_force += (f[1] * f[1] + f[2] * f[2]).sqrt();
            }
        }
        self.report = r;
    }

    /// `q ⊕ h v` (MuJoCo's `mj_integratePos`): additive, except a free root's quaternion,
    /// rotated by `h ω` in its own frame.
    fn integrate_pos(&self, q: &mut [f64], v: &[f64], h: f64) {
        let nv = self.nv;
        if self.cm.free_root {
            for i in 0..3 {
                q[i] += h * v[i];
            }
            let w = [v[3], v[4], v[5]];
            let speed = m::norm(w);
            let quat = m::quat_normalize([q[3], q[4], q[5], q[6]]);
            let rotated = if speed < 1e-15 {
                quat
            } else {
                m::quat_mul(
                    quat,
                    m::quat_from_axis_angle(m::scale(w, 1.0 / speed), h * speed),
                )
            };
            q[3..7].copy_from_slice(&m::quat_normalize(rotated));
            for k in 6..nv {
                q[k + 1] += h * v[k];
            }
        } else {
            for k in 0..nv {
                q[k] += h * v[k];
            }
        }
    }

    /// Sets the actuator forces for the next steps.
    pub(super) fn set_controls(&mut self, model: &RobotModel, ctrl: &[f64]) {
        self.ctrl_force.iter_mut().for_each(|f| *f = 0.0);
        for (a, act) in model.actuators.iter().enumerate() {
            let c = ctrl.get(a).copied().unwrap_or(0.0);
            let c = match act.ctrlrange {
                Some([lo, hi]) => c.clamp(lo, hi),
                None => c,
            };
            self.ctrl_force[model.joints[act.joint].qvel_index] += act.gear * c;
        }
    }

    /// One MuJoCo timestep. Returns `false` (state unchanged) when the dynamics failed.
    pub(super) fn timestep(&mut self, h: f64) -> bool {
        match self.integrator {
            Integrator::Euler => self.euler(h),
            Integrator::Rk4 => self.rk4(h),
        }
    }

    fn euler(&mut self, h: f64) -> bool {
        let (q, v) = (
            std::mem::take(&mut self.qpos),
            std::mem::take(&mut self.qvel),
        );
        let ok = self.forward(&q, &v);
        (self.qpos, self.qvel) = (q, v);
        if !ok {
            return false;
        }
        let nv = self.nv;
        let mut a = std::mem::take(&mut self.tmp);
        if self.damping.iter().any(|&d| d > 0.0) {
            // (M + h·D) a = f_s + Jᵀ f: damping implicit in the velocity update only.
            mat_t_vec(&self.rows.jac, self.solver.force(), &mut a);
            for k in 0..nv {
                a[k] += self.f_smooth[k];
            }
            // `mass_ldl` is free again: it becomes the factor of M + h·D (same pattern).
            self.mass_damped.copy_from_slice(&self.mass);
            for k in 0..nv {
                self.mass_damped[k * nv + k] += h * self.damping[k];
            }
            if !self.mass_ldl.factor(&self.tree.dofs, &self.mass_damped) {
                self.tmp = a;
                return false;
            }
            self.mass_ldl.solve(&self.tree.dofs, &mut a);
        } else {
            a.copy_from_slice(&self.qacc);
        }
        for k in 0..nv {
            self.qvel[k] += h * a[k];
        }
        self.tmp = a;
        let mut q = std::mem::take(&mut self.qpos);
        let v = std::mem::take(&mut self.qvel);
        self.integrate_pos(&mut q, &v, h);
        (self.qpos, self.qvel) = (q, v);
        self.warm.copy_from_slice(&self.qacc);
        self.qpos.iter().chain(&self.qvel).all(|x| x.is_finite())
    }

    fn rk4(&mut self, h: f64) -> bool {
        let nv = self.nv;
        let mut st = std::mem::take(&mut self.rk);
        st.q0.clone_from(&self.qpos);
        st.v0.clone_from(&self.qvel);
        for stage in 0..4 {
            st.q.clone_from(&st.q0);
            st.v[stage].clone_from(&st.v0);
            if stage > 0 {
                let frac = if stage == 3 { 1.0 } else { 0.5 };
                self.integrate_pos(&mut st.q, &st.v[stage - 1], frac * h);
                for k in 0..nv {
                    st.v[stage][k] += frac * h * st.acc[stage - 1][k];
                }
                self.kin_valid = false;
            }
            if !self.forward(&st.q, &st.v[stage]) {
                self.rk = st;
                return false;
            }
            st.acc[stage].clone_from(&self.qacc);
        }
        let [v0, v1, v2, v3] = &st.v;
        let [a0, a1, a2, a3] = &st.acc;
        for k in 0..nv {
            st.vbar[k] = (v0[k] + 2.0 * v1[k] + 2.0 * v2[k] + v3[k]) / 6.0;
            self.qvel[k] = st.v0[k] + h * (a0[k] + 2.0 * a1[k] + 2.0 * a2[k] + a3[k]) / 6.0;
        }
        self.qpos.clone_from(&st.q0);
        let mut q = std::mem::take(&mut self.qpos);
        self.integrate_pos(&mut q, &st.vbar, h);
        self.qpos = q;
        self.warm.copy_from_slice(&st.acc[3]);
        self.rk = st;
        self.kin_valid = false;
        self.qpos.iter().chain(&self.qvel).all(|x| x.is_finite())
    }

    /// Brings the body poses up to date with the state (for link poses after a step).
    pub(super) fn refresh(&mut self) {
        if !self.kin_valid {
            let (q, v) = (
                std::mem::take(&mut self.qpos),
                std::mem::take(&mut self.qvel),
            );
            self.kinematics(&q, &v);
            (self.qpos, self.qvel) = (q, v);
        }
    }

    pub(super) fn link_world_pose(&self, link: usize) -> MPose {
        self.link_pose_at(link)
    }

    /// The per-body quantities of the last kinematics evaluation and its contact solve
    /// ([`crate::physics::bodies`]), world first, then `model.bodies()`.
    pub(super) fn body_quantities(&self, model: &RobotModel) -> BodyQuantities {
        let bodies: Vec<usize> = model.bodies().collect();
        let n = bodies.len() + 1;
        let mut out = BodyQuantities {
            xipos: vec![[0.0; 3]; n],
            mass: vec![0.0; n],
            cinert: vec![[0.0; 10]; n],
            cvel: vec![[0.0; 6]; n],
            cfrc_ext: vec![[0.0; 6]; n],
            qfrc_actuator: self.ctrl_force.clone(),
        };
        // Row of each link's MuJoCo body.
        let mut row_of_link = vec![0; model.links.len()];
        let poses: Vec<MPose> = bodies.iter().map(|&l| self.link_pose_at(l)).collect();
        for (r, (&l, pose)) in bodies.iter().zip(&poses).enumerate() {
            let link = &model.links[l];
            out.xipos[r + 1] = pose.transform_point(link.com);
            out.mass[r + 1] = link.mass;
            row_of_link[l] = r + 1;
        }
        for (l, link) in model.links.iter().enumerate() {
            row_of_link[l] = row_of_link[link.body];
        }
        // One tree: every body's root is the robot's root, whose subtree COM is the robot's.
        let total: f64 = out.mass.iter().sum();
        let mut com = [0.0; 3];
        for (x, &mass) in out.xipos.iter().zip(&out.mass) {
            com = m::add(com, m::scale(*x, mass));
        }
        let com = m::scale(com, 1.0 / total.max(1e-300));
        for (r, (&l, pose)) in bodies.iter().zip(&poses).enumerate() {
            let link = &model.links[l];
            let ximat = mat3_from_quat(m::quat_mul(pose.quat, link.inertia_frame));
            let dif = m::sub(out.xipos[r + 1], com);
            out.cinert[r + 1] =
                crate::physics::bodies::inert_com(link.principal_inertia, &ximat, dif, link.mass);
            let k = &self.kin[self.link_body[l].0];
            let v = m::add(k.vcom, m::cross(k.omega, m::sub(com, k.com)));
            out.cvel[r + 1] = [k.omega[0], k.omega[1], k.omega[2], v[0], v[1], v[2]];
        }
        let force = self.solver.force();
        for c in self.rows.contacts.iter().filter(|c| c.active) {
            let local = self.rows.contact_force(c, force);
            let frame = &c.geometry.frame;
            let mut f = [0.0; 3];
            for (row, &x) in frame.iter().zip(&local) {
                f = m::add(f, m::scale(*row, x));
            }
            let wrench = crate::physics::bodies::com_wrench(f, c.geometry.pos, com);
            let links = self.cm.contact_params(c.source).links;
            for (side, sign) in links.iter().zip([-1.0, 1.0]) {
                if let Some(l) = side {
                    let row = &mut out.cfrc_ext[row_of_link[*l]];
                    for (a, w) in row.iter_mut().zip(&wrench) {
                        *a += sign * w;
                    }
                }
            }
        }
        out
    }
}

impl ContactKinematics for SoftEngine {
    fn link_pose(&self, link: usize) -> MPose {
        self.link_pose_at(link)
    }

    fn point_jacobian(&self, link: usize, p: Vec3, out: &mut [f64]) {
        let nv = self.nv;
        let b = self.link_body[link].0;
        let k = &self.kin[b];
        // v_p = v_c + ω × (p − c) = v_c − [p − c]× ω; zero in the columns that do not move
        // the body.
        let r = m::sub(p, k.com);
        out[..3 * nv].iter_mut().for_each(|x| *x = 0.0);
        for (&c, col) in self.info[b].dofs.iter().zip(&k.cols) {
            let wr = m::cross([col[3], col[4], col[5]], r);
            for i in 0..3 {
                out[i * nv + c] = col[i] + wr[i];
            }
        }
    }
}

/// Everything the constraint model computed at one state, for tests and cross-checks.
#[derive(Debug, Clone)]
pub struct ConstraintSnapshot {
    /// The constraint rows at this state.
    pub rows: Rows,
    /// Row forces (MuJoCo's `efc_force`).
    pub force: Vec<f64>,
    /// Constrained acceleration (MuJoCo's `qacc`).
    pub qacc: Vec<f64>,
    /// `Jᵀ f` (MuJoCo's `qfrc_constraint`).
    pub qfrc_constraint: Vec<f64>,
    /// Unconstrained acceleration `M⁻¹ qfrc_smooth` (MuJoCo's `qacc_smooth`).
    pub qacc_smooth: Vec<f64>,
    /// Mass matrix (nv × nv, row-major, armature included).
    pub mass: Vec<f64>,
    /// Passive − bias + actuator force (MuJoCo's `qfrc_smooth`).
    pub qfrc_smooth: Vec<f64>,
    /// Per dof: `dof_invweight0`.
    pub dof_invweight: Vec<f64>,
    /// Per model link: `body_invweight0` translational part.
    pub link_tran_invweight: Vec<f64>,
    /// How the Newton solve ended.
    pub status: SolveStatus,
}

impl SoftEngine {
    /// Runs MuJoCo's forward pass at the current state with `ctrl`, without stepping.
    pub(super) fn snapshot(
        &mut self,
        model: &RobotModel,
        ctrl: &[f64],
    ) -> Option<ConstraintSnapshot> {
        self.set_controls(model, ctrl);
        let (q, v) = (self.qpos.clone(), self.qvel.clone());
        self.kin_valid = false;
        if !self.forward(&q, &v) {
            return None;
        }
        let mut qfrc = vec![0.0; self.nv];
        mat_t_vec(&self.rows.jac, self.solver.force(), &mut qfrc);
        let snap = ConstraintSnapshot {
            rows: self.rows.clone(),
            force: self.solver.force().to_vec(),
            qacc: self.qacc.clone(),
            qfrc_constraint: qfrc,
            qacc_smooth: self.a_smooth.clone(),
            mass: self.mass.clone(),
            qfrc_smooth: self.f_smooth.clone(),
            dof_invweight: self.cm.dof_invweight.clone(),
            link_tran_invweight: self.cm.link_tran_invweight.clone(),
            status: self.report.status.unwrap_or(SolveStatus::Unconstrained),
        };
        self.refresh();
        Some(snap)
    }

    pub(super) fn constraint_model(&self) -> &ConstraintModel {
        &self.cm
    }
}
