//! Forward kinematics of the Rapier multibody, evaluated as MuJoCo's `mj_kinematics` does.
//!
//! The tree is read once from the multibody's joints (each hinge's `local_frame1 · Rₓ(θ) ·
//! local_frame2⁻¹`, the root from the model's root joint), so the bodies, frames and axes are
//! Rapier's. What changes is when it is evaluated: the soft-constraint engine needs the body
//! poses and each dof's world axis at every RK4 stage and Newton solve, and Rapier's
//! `forward_kinematics` also builds a dense 6 × ndofs Jacobian per link, which the engine
//! would then convert to MuJoCo's basis. Here one pass over the bodies gives poses and dof
//! motions in MuJoCo's basis directly; Jacobian columns and the composite-rigid-body mass
//! matrix are built from them ([`super::soft`]). `tests/physics_tree.rs` checks the poses
//! against Rapier's own forward kinematics.

use rapier3d_f64::prelude::*;

use super::{RapierBackend, from_rot, from_vec};
use crate::error::{Error, Result};
use crate::physics::constraint::tree_ldl::DofTree;
use crate::physics::math::{self as m, Pose as MPose, Quat, Vec3};
use crate::physics::model::{RobotModel, RootKind};

/// How one dof moves the bodies it carries, at the current configuration (world frame).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct DofMotion {
    /// Unit axis: of rotation for a hinge, of translation for a slide.
    pub(super) axis: Vec3,
    /// A point on a hinge's axis (unused for a slide).
    pub(super) anchor: Vec3,
    pub(super) hinge: bool,
}

impl DofMotion {
    /// `(v, ω)`: the velocity of the world point `p` and the angular velocity, per unit speed.
    pub(super) fn at(&self, p: Vec3) -> (Vec3, Vec3) {
        if self.hinge {
            (m::cross(self.axis, m::sub(p, self.anchor)), self.axis)
        } else {
            (self.axis, [0.0; 3])
        }
    }
}

/// A non-root body and its hinge.
#[derive(Debug, Clone)]
struct TreeBody {
    parent: usize,
    /// This body's frame in the parent's at zero angle (`local_frame1 · local_frame2⁻¹`).
    offset: MPose,
    /// Hinge axis in this body's frame (`local_frame2`'s x axis).
    axis: Vec3,
    qpos_index: usize,
    qvel_index: usize,
}

#[derive(Debug, Clone)]
enum RootMotion {
    /// `qpos[0..3]` position, `qpos[3..7]` orientation; `qvel[3..6]` in the body frame.
    Free,
    /// The root joint frame, then the planar dofs in qpos order (slide?, axis in that frame).
    Planar {
        origin: MPose,
        dofs: Vec<(bool, Vec3)>,
    },
}

/// Body poses (Rapier's body frames) and dof motions at one configuration.
#[derive(Debug, Clone, Default)]
pub(super) struct TreePose {
    pub(super) pos: Vec<Vec3>,
    pub(super) quat: Vec<Quat>,
    /// The rotation matrices of `quat` (MuJoCo's `xmat`).
    pub(super) rot: Vec<Mat3>,
    /// Per dof (qvel order).
    pub(super) motion: Vec<DofMotion>,
}

/// The multibody's kinematic tree.
#[derive(Debug, Clone)]
pub(super) struct KinematicTree {
    root: RootMotion,
    /// Bodies 1.. (body 0 is the root), parents first.
    bodies: Vec<TreeBody>,
    /// Per dof, the body whose joint it is.
    pub(super) dof_body: Vec<usize>,
    /// The dofs as a tree: the root's in a chain, each hinge below its parent body's last dof.
    pub(super) dofs: DofTree,
}

fn tree_error(model: &RobotModel, message: String) -> Error {
    Error::Asset {
        path: model.sidecar_path.clone(),
        element: "links".into(),
        message,
    }
}

impl KinematicTree {
    /// Reads the tree from `backend`'s multibody (bodies in `backend.bodies` order).
    pub(super) fn new(backend: &RapierBackend, body_parent: &[Option<usize>]) -> Result<Self> {
        let model = &*backend.model;
        let mb = backend.multibody();
        let root = match model.root.kind {
            RootKind::Free => RootMotion::Free,
            RootKind::Planar { .. } => RootMotion::Planar {
                origin: model.root.origin,
                dofs: model
                    .root
                    .dofs
                    .iter()
                    .map(|d| (d.is_slide, d.axis))
                    .collect(),
            },
        };
        let mut dof_body = vec![0; model.nv()];
        let mut bodies = Vec::with_capacity(body_parent.len().saturating_sub(1));
        for (b, parent) in body_parent.iter().enumerate().skip(1) {
            let parent =
                parent.ok_or_else(|| tree_error(model, format!("body {b} has no parent")))?;
            let (h, hinge) = model
                .joints
                .iter()
                .enumerate()
                .find(|(_, j)| backend.link_body[j.link].0 == b)
                .ok_or_else(|| tree_error(model, format!("body {b} has no hinge")))?;
            let data = &mb
                .link(backend.hinges[h].mb_link)
                .expect("hinge link")
                .joint()
                .data;
            let (f1, f2) = (data.local_frame1, data.local_frame2);
            if from_vec(f2.translation) != [0.0; 3] {
                return Err(tree_error(
                    model,
                    format!(
                        "joint '{}': the hinge axis must pass through the body origin",
                        hinge.name
                    ),
                ));
            }
            let offset = f1 * f2.inverse();
            dof_body[hinge.qvel_index] = b;
            bodies.push(TreeBody {
                parent,
                offset: MPose {
                    pos: from_vec(offset.translation),
                    quat: from_rot(offset.rotation),
                },
                axis: from_vec(f2.rotation * Vector::X),
                qpos_index: hinge.qpos_index,
                qvel_index: hinge.qvel_index,
            });
        }
        // Dof parents: the previous root dof, or the last dof of the parent body.
        let root_nv = model.root_nv();
        let mut last_dof: Vec<Option<usize>> = vec![None; body_parent.len()];
        last_dof[0] = root_nv.checked_sub(1);
        let mut parent = vec![None; model.nv()];
        for (k, p) in parent.iter_mut().enumerate().take(root_nv) {
            *p = k.checked_sub(1);
        }
        for (i, body) in bodies.iter().enumerate() {
            parent[body.qvel_index] = last_dof[body.parent];
            last_dof[i + 1] = Some(body.qvel_index);
        }
        let dofs = DofTree::new(&parent)
            .ok_or_else(|| tree_error(model, "hinges are not in parent-first qvel order".into()))?;
        Ok(Self {
            root,
            bodies,
            dof_body,
            dofs,
        })
    }

    /// Number of bodies.
    pub(super) fn len(&self) -> usize {
        self.bodies.len() + 1
    }

    /// Poses and dof motions at `qpos` (MuJoCo's layout; a free root's quaternion normalised).
    pub(super) fn evaluate(&self, qpos: &[f64], out: &mut TreePose) {
        let n = self.len();
        out.pos.resize(n, [0.0; 3]);
        out.quat.resize(n, [1.0, 0.0, 0.0, 0.0]);
        out.rot.resize(n, [[0.0; 3]; 3]);
        out.motion.resize(self.dofs.len(), DofMotion::default());
        match &self.root {
            RootMotion::Free => {
                let pos = [qpos[0], qpos[1], qpos[2]];
                let quat = m::quat_normalize([qpos[3], qpos[4], qpos[5], qpos[6]]);
                for k in 0..3 {
                    let mut e = [0.0; 3];
                    e[k] = 1.0;
                    out.motion[k] = DofMotion {
                        axis: e,
                        anchor: pos,
                        hinge: false,
                    };
                }
                let rot = mat3_from_quat(quat);
                // The angular velocity is in the body frame: axis k is column k of R.
                for (k, motion) in out.motion[3..6].iter_mut().enumerate() {
                    *motion = DofMotion {
                        axis: [rot[0][k], rot[1][k], rot[2][k]],
                        anchor: pos,
                        hinge: true,
                    };
                }
                (out.pos[0], out.quat[0], out.rot[0]) = (pos, quat, rot);
            }
            RootMotion::Planar { origin, dofs } => {
                // As MuJoCo's joint loop: a slide moves along its axis in the current frame, a
                // hinge turns the frame about the current origin.
                let (mut pos, mut quat) = (origin.pos, origin.quat);
                for (k, &(slide, axis)) in dofs.iter().enumerate() {
                    let world = m::quat_rotate(quat, axis);
                    out.motion[k] = DofMotion {
                        axis: world,
                        anchor: pos,
                        hinge: !slide,
                    };
                    if slide {
                        pos = m::add(pos, m::scale(world, qpos[k]));
                    } else {
                        quat = m::quat_mul(quat, m::quat_from_axis_angle(axis, qpos[k]));
                    }
                }
                let quat = m::quat_normalize(quat);
                (out.pos[0], out.quat[0], out.rot[0]) = (pos, quat, mat3_from_quat(quat));
            }
        }
        for (i, body) in self.bodies.iter().enumerate() {
            let (pp, pq) = (out.pos[body.parent], out.quat[body.parent]);
            let pos = m::add(pp, mat3_vec(&out.rot[body.parent], body.offset.pos));
            let quat = m::quat_normalize(m::quat_mul(
                m::quat_mul(pq, body.offset.quat),
                m::quat_from_axis_angle(body.axis, qpos[body.qpos_index]),
            ));
            let rot = mat3_from_quat(quat);
            // A rotation about the axis leaves it fixed: its world direction is R_b · axis.
            out.motion[body.qvel_index] = DofMotion {
                axis: mat3_vec(&rot, body.axis),
                anchor: pos,
                hinge: true,
            };
            (out.pos[i + 1], out.quat[i + 1], out.rot[i + 1]) = (pos, quat, rot);
        }
    }
}

/// A 3 × 3 matrix, row-major.
pub(super) type Mat3 = [[f64; 3]; 3];

/// The rotation matrix of a unit quaternion `[w, x, y, z]` (MuJoCo's `mju_quat2Mat`).
pub(super) fn mat3_from_quat(q: Quat) -> Mat3 {
    let [w, x, y, z] = q;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]
}

/// `A v`.
pub(super) fn mat3_vec(a: &Mat3, v: Vec3) -> Vec3 {
    [0, 1, 2].map(|r| a[r][0] * v[0] + a[r][1] * v[1] + a[r][2] * v[2])
}
