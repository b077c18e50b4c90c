//! Constraint rows at one state: joint limits, then pyramidal contact edges, each with its
//! Jacobian row, regulariser `R` (and `D = 1/R`) and reference acceleration (spec §3–4;
//! MuJoCo's `mj_makeConstraint`, `mj_makeImpedance`, `mj_referenceConstraint`).

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

use super::collision::{PlaneContact, plane_capsule, plane_sphere};
use super::impedance::{MIN_VAL, SolParams};
use super::{ConstraintModel, ContactKinematics, dense};
use crate::physics::math::{Vec3, quat_z_axis};
use crate::physics::model::Shape;

/// What a row constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Index into `ConstraintModel::limits`; `upper` for the upper end of the range.
    Limit {
        /// Index into `ConstraintModel::limits`.
        limit: usize,
        /// `true` for the upper end of the range, `false` for the lower.
        upper: bool,
    },
    /// Index into [`Rows::contacts`] and pyramid edge 0..4.
    Contact {
        /// Index into [`Rows::contacts`].
        contact: usize,
        /// Pyramid edge 0..4: `Jn + μ Jt1`, `Jn − μ Jt1`, `Jn + μ Jt2`, `Jn − μ Jt2`.
        edge: usize,
    },
}

/// One detected floor contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Index into `ConstraintModel::geoms`.
    pub geom: usize,
    /// Distance, point and contact frame against the floor.
    pub geometry: PlaneContact,
    /// Sliding friction of the pair.
    pub mu: f64,
    /// Has constraint rows (`dist < margin`); contacts in `[margin, margin + gap]` are kept but
    /// excluded, as MuJoCo does.
    pub active: bool,
    /// First row of its four pyramid edges (meaningful only when active).
    pub first_row: usize,
}

/// The rows at one state, with buffers reused across steps.
#[derive(Debug, Clone, Default)]
pub struct Rows {
    /// Number of dofs (columns of `jac`).
    pub nv: usize,
    /// Per row: what it constrains.
    pub kind: Vec<RowKind>,
    /// Row-major `len × nv`.
    pub jac: Vec<f64>,
    /// Per row: signed constraint distance, negative when violated (contact: m, from the
    /// floor; limit: rad, from the limit into the range).
    pub pos: Vec<f64>,
    /// Per row: margin (the pair margin for contacts, 0 for limits).
    pub margin: Vec<f64>,
    /// Per row: impedance `d(pos − margin)`.
    pub impedance: Vec<f64>,
    /// Per row: regulariser `R`.
    pub r: Vec<f64>,
    /// Per row: `D = 1/R`.
    pub d: Vec<f64>,
    /// Per row: reference acceleration, from the pre-step velocity.
    pub aref: Vec<f64>,
    /// Every detected floor contact, active or not.
    pub contacts: Vec<Contact>,
    point_jac: Vec<f64>,
    frame_jac: Vec<f64>,
}

impl Rows {
    /// Number of constraint rows.
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    /// No constraint rows.
    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    fn clear(&mut self, nv: usize) {
        self.nv = nv;
        self.kind.clear();
        self.jac.clear();
        self.pos.clear();
        self.margin.clear();
        self.impedance.clear();
        self.r.clear();
        self.d.clear();
        self.aref.clear();
        self.contacts.clear();
        self.point_jac.resize(3 * nv, 0.0);
        self.frame_jac.resize(3 * nv, 0.0);
    }

    /// Appends one row with its impedance and reference acceleration.
    fn push(&mut self, kind: RowKind, pos: f64, margin: f64, params: &SolParams, diag: f64) {
        let d = params.impedance(pos - margin);
        self.kind.push(kind);
        self.pos.push(pos);
        self.margin.push(margin);
        self.impedance.push(d);
        self.r.push(((1.0 - d) / d * diag).max(MIN_VAL));
        self.aref.push(0.0);
        self.d.push(0.0);
    }

    /// Builds every row at `(qpos, qvel)`; `kin` must already hold that configuration.
    pub fn build(
        &mut self,
        model: &ConstraintModel,
        kin: &dyn ContactKinematics,
        qpos: &[f64],
        qvel: &[f64],
    ) {
        let nv = model.nv;
        self.clear(nv);
        for (i, lim) in model.limits.iter().enumerate() {
            let q = qpos[lim.qpos];
            for (upper, dist, sign) in [
                (false, q - lim.range[0], 1.0),
                (true, lim.range[1] - q, -1.0),
            ] {
                if dist < 0.0 {
                    let start = self.jac.len();
                    self.jac.resize(start + nv, 0.0);
                    self.jac[start + lim.dof] = sign;
                    self.push(
                        RowKind::Limit { limit: i, upper },
                        dist,
                        0.0,
                        &lim.params,
                        lim.invweight,
                    );
                }
            }
        }
        for (gi, g) in model.geoms.iter().enumerate() {
            let pose = kin.link_pose(g.link).compose(&g.pose);
            let (p, n, reach) = (model.floor_pos, model.floor_normal, g.margin + g.gap);
            let found: [Option<PlaneContact>; 2] = match g.shape {
                Shape::Sphere { radius } => {
                    [plane_sphere(p, n, pose.pos, radius, reach, None), None]
                }
                Shape::Capsule {
                    radius,
                    half_length,
                } => plane_capsule(
                    p,
                    n,
                    pose.pos,
                    quat_z_axis(pose.quat),
                    radius,
                    half_length,
                    reach,
                ),
            };
            for geometry in found.into_iter().flatten() {
                let active = geometry.dist < g.margin;
                self.contacts.push(Contact {
                    geom: gi,
                    geometry,
                    mu: g.mu,
                    active,
                    first_row: self.len(),
                });
                if active {
                    self.push_contact(model, kin, self.contacts.len() - 1);
                }
            }
        }
        // Reference accelerations from the pre-step velocity.
        for i in 0..self.len() {
            let vel = dense::dot(&self.jac[i * nv..(i + 1) * nv], qvel);
            let params = match self.kind[i] {
                RowKind::Limit { limit, .. } => model.limits[limit].params,
                RowKind::Contact { contact, .. } => model.geoms[self.contacts[contact].geom].params,
            };
            let (k, b) = params.stiffness_damping();
            self.aref[i] = -b * vel - k * self.impedance[i] * (self.pos[i] - self.margin[i]);
            self.d[i] = 1.0 / self.r[i];
        }
    }

    /// The four pyramid edges `Jn ± μ Jt1`, `Jn ± μ Jt2` of one contact, with MuJoCo's
    /// pyramidal regulariser `R = 2μ²/impratio · (1 − d)/d · tran·(1 + μ²)` on all four.
    fn push_contact(&mut self, model: &ConstraintModel, kin: &dyn ContactKinematics, c: usize) {
        let nv = model.nv;
        let contact = self.contacts[c];
        let g = &model.geoms[contact.geom];
        let mut pj = std::mem::take(&mut self.point_jac);
        kin.point_jacobian(g.link, contact.geometry.pos, &mut pj);
        let frame: [Vec3; 3] = contact.geometry.frame;
        // Jc = F · Jp: rows normal, t1, t2.
        let mut jc = std::mem::take(&mut self.frame_jac);
        for (r, axis) in frame.iter().enumerate() {
            for k in 0..nv {
                jc[r * nv + k] = axis[0] * pj[k] + axis[1] * pj[nv + k] + axis[2] * pj[2 * nv + k];
            }
        }
        self.point_jac = pj;
        let mu = g.mu;
        let first = self.len();
        for edge in 0..4 {
            let (t, s) = (1 + edge / 2, if edge % 2 == 0 { 1.0 } else { -1.0 });
            let start = self.jac.len();
            self.jac.resize(start + nv, 0.0);
            for k in 0..nv {
                self.jac[start + k] = jc[k] + s * mu * jc[t * nv + k];
            }
            let diag = g.tran_invweight * (1.0 + mu * mu);
            self.push(
                RowKind::Contact { contact: c, edge },
                contact.geometry.dist,
                g.margin,
                &g.params,
                diag,
            );
        }
        self.frame_jac = jc;
        let r_py = (2.0 * mu * mu / model.impratio.max(MIN_VAL) * self.r[first]).max(MIN_VAL);
        self.r[first..first + 4].iter_mut().for_each(|r| *r = r_py);
    }

    /// Normal force and tangential forces (t1, t2) of an active contact from the edge forces.
    pub fn contact_force(&self, contact: &Contact, edge_force: &[f64]) -> [f64; 3] {
        let f = &edge_force[contact.first_row..contact.first_row + 4];
        [
            f.iter().sum(),
            contact.mu * (f[0] - f[1]),
            contact.mu * (f[2] - f[3]),
        ]
    }
}
