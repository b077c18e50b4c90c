//! Constraint rows at one state: joint limits, then contacts (a frictionless contact's normal
//! row, or the four edges of a pyramidal friction cone), each with its
//! Jacobian row, regulariser `R` (and `D = 1/R`) and reference acceleration (spec §3–4;
//! MuJoCo's `mj_makeConstraint`, `mj_makeImpedance`, `mj_referenceConstraint`).

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

use super::collision::{
    PlaneContact, capsule_capsule, plane_capsule, plane_sphere, sphere_capsule, sphere_sphere,
};
use super::impedance::{MIN_VAL, SolParams};
use super::{ConstraintModel, ContactKinematics, PairGeom, PairParams, dense};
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
    /// Index into [`Rows::contacts`] and its row.
    Contact {
        /// Index into [`Rows::contacts`].
        contact: usize,
        /// Pyramid edge 0..4: `Jn + μ Jt1`, `Jn − μ Jt1`, `Jn + μ Jt2`, `Jn − μ Jt2`; 0, the
        /// normal, for a frictionless contact.
        edge: usize,
    },
}

/// What a contact is between.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactSource {
    /// A robot geom and the floor: index into `ConstraintModel::geoms`.
    Floor(usize),
    /// Two robot geoms: index into `ConstraintModel::pairs`.
    Pair(usize),
}

/// One detected contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The geoms it is between.
    pub source: ContactSource,
    /// Distance, point and contact frame (the normal points away from the floor, or from the
    /// pair's first geom to its second).
    pub geometry: PlaneContact,
    /// Sliding friction of the pair.
    pub mu: f64,
    /// 1: frictionless, one row; 3: a pyramidal cone, four rows.
    pub condim: usize,
    /// Has constraint rows (`dist < margin`); contacts in `[margin, margin + gap]` are kept but
    /// excluded, as MuJoCo does.
    pub active: bool,
    /// First of its rows (meaningful only when active).
    pub first_row: usize,
}

/// The parameters of a contact's rows, from the pair it came from.
#[derive(Debug, Clone, Copy)]
pub struct ContactParams<'a> {
    /// The links the contact pushes apart (`None`: the floor); the normal points toward the
    /// second.
    pub links: [Option<usize>; 2],
    /// The pair's mixed parameters.
    pub pair: &'a PairParams,
}

impl ConstraintModel {
    /// The row parameters of a contact from `source`.
    pub fn contact_params(&self, source: ContactSource) -> ContactParams<'_> {
        match source {
            ContactSource::Floor(g) => {
                let g = &self.geoms[g];
                ContactParams {
                    links: [None, Some(g.link)],
                    pair: &g.pair,
                }
            }
            ContactSource::Pair(p) => {
                let p = &self.pairs[p];
                ContactParams {
                    links: [Some(p.geoms[0].link), Some(p.geoms[1].link)],
                    pair: &p.pair,
                }
            }
        }
    }
}

/// A robot geom's world position and axis (its frame's z) at the current state, computed once
/// per contact build for the floor and every pair it is in.
type Placement = (Vec3, Vec3);

fn pair_contacts(
    [first, second]: &[PairGeom; 2],
    reach: f64,
    placed: &[Placement],
) -> [Option<PlaneContact>; 2] {
    let ((p1, z1), (p2, z2)) = (placed[first.index], placed[second.index]);
    // MuJoCo's bounding-sphere test: geoms whose enclosing spheres stay `reach` apart cannot
    // meet, so the narrow phase is skipped (it would find nothing either).
    let d = crate::physics::math::sub(p2, p1);
    let bound = first.shape.bounding_radius() + second.shape.bounding_radius() + reach;
    if crate::physics::math::dot(d, d) > bound * bound {
        return [None, None];
    }
    match (first.shape, second.shape) {
        (Shape::Sphere { radius: r1 }, Shape::Sphere { radius: r2 }) => {
            [sphere_sphere((p1, r1, z1), (p2, r2, z2), reach), None]
        }
        (
            Shape::Sphere { radius: r1 },
            Shape::Capsule {
                radius: r2,
                half_length: h2,
            },
        ) => [sphere_capsule((p1, r1, z1), (p2, z2, r2, h2), reach), None],
        (
            Shape::Capsule {
                radius: r1,
                half_length: h1,
            },
            Shape::Capsule {
                radius: r2,
                half_length: h2,
            },
        ) => capsule_capsule((p1, z1, r1, h1), (p2, z2, r2, h2), reach),
        // Pairs are built sphere first, as MuJoCo's narrow phase takes them; the other order
        // is the same test with the normal turned around.
        (
            Shape::Capsule {
                radius: r1,
                half_length: h1,
            },
            Shape::Sphere { radius: r2 },
        ) => [
            sphere_capsule((p2, r2, z2), (p1, z1, r1, h1), reach).map(|mut c| {
                c.frame = super::collision::contact_frame(
                    crate::physics::math::scale(c.frame[0], -1.0),
                    None,
                );
                c
            }),
            None,
        ],
    }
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
    dif_jac: Vec<f64>,
    frame_jac: Vec<f64>,
    placed: Vec<Placement>,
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
        self.dif_jac.resize(3 * nv, 0.0);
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
        // Each geom is placed once per build, for the floor and the pairs alike.
        let mut placed = std::mem::take(&mut self.placed);
        placed.clear();
        placed.extend(model.robot_geoms.iter().map(|(link, pose)| {
            let pose = kin.link_pose(*link).compose(pose);
            (pose.pos, quat_z_axis(pose.quat))
        }));
        for (gi, g) in model.geoms.iter().enumerate() {
            let (pos, axis) = placed[g.index];
            let reach = g.pair.margin + g.pair.gap;
            let (p, n) = (model.floor_pos, model.floor_normal);
            let found: [Option<PlaneContact>; 2] = match g.shape {
                Shape::Sphere { radius } => [plane_sphere(p, n, pos, radius, reach, None), None],
                Shape::Capsule {
                    radius,
                    half_length,
                } => plane_capsule(p, n, pos, axis, radius, half_length, reach),
            };
            // By reference: moving the array into an iterator copied it whole, for every pair.
            for &geometry in found.iter().flatten() {
                self.add_contact(model, kin, ContactSource::Floor(gi), geometry);
            }
        }
        for (pi, pair) in model.pairs.iter().enumerate() {
            let reach = pair.pair.margin + pair.pair.gap;
            let found = pair_contacts(&pair.geoms, reach, &placed);
            // By reference: moving the array into an iterator copied it whole, for every pair.
            for &geometry in found.iter().flatten() {
                self.add_contact(model, kin, ContactSource::Pair(pi), geometry);
            }
        }
        self.placed = placed;
        // Reference accelerations from the pre-step velocity.
        for i in 0..self.len() {
            let vel = dense::dot(&self.jac[i * nv..(i + 1) * nv], qvel);
            let params = match self.kind[i] {
                RowKind::Limit { limit, .. } => model.limits[limit].params,
                RowKind::Contact { contact, .. } => {
                    model
                        .contact_params(self.contacts[contact].source)
                        .pair
                        .params
                }
            };
            let (k, b) = params.stiffness_damping();
            self.aref[i] = -b * vel - k * self.impedance[i] * (self.pos[i] - self.margin[i]);
            self.d[i] = 1.0 / self.r[i];
        }
    }

    /// Records a detected contact, with its rows when it is active (`dist < margin`).
    fn add_contact(
        &mut self,
        model: &ConstraintModel,
        kin: &dyn ContactKinematics,
        source: ContactSource,
        geometry: PlaneContact,
    ) {
        let pair = model.contact_params(source).pair;
        let active = geometry.dist < pair.margin;
        self.contacts.push(Contact {
            source,
            geometry,
            mu: pair.mu,
            condim: pair.condim,
            active,
            first_row: self.len(),
        });
        if active {
            self.push_contact(model, kin, self.contacts.len() - 1);
        }
    }

    /// The rows of one contact: the normal `Jn` of a frictionless one, with
    /// `R = (1 − d)/d · tran`; or the four pyramid edges `Jn ± μ Jt1`, `Jn ± μ Jt2`, with
    /// MuJoCo's pyramidal regulariser `R = 2μ²/impratio · (1 − d)/d · tran·(1 + μ²)` on all four.
    /// `Jc = F · (J₂ − J₁)` over the two links' point Jacobians at the contact point.
    fn push_contact(&mut self, model: &ConstraintModel, kin: &dyn ContactKinematics, c: usize) {
        let nv = model.nv;
        let contact = self.contacts[c];
        let cp = model.contact_params(contact.source);
        let pair = cp.pair;
        let mut pj = std::mem::take(&mut self.point_jac);
        let mut dif = std::mem::take(&mut self.dif_jac);
        dif.iter_mut().for_each(|x| *x = 0.0);
        for (link, sign) in cp.links.iter().zip([-1.0, 1.0]) {
            if let Some(l) = *link {
                kin.point_jacobian(l, contact.geometry.pos, &mut pj);
                dif.iter_mut().zip(&pj).for_each(|(d, p)| *d += sign * p);
            }
        }
        self.point_jac = pj;
        let frame: [Vec3; 3] = contact.geometry.frame;
        // Jc = F · Jp: rows normal, t1, t2.
        let mut jc = std::mem::take(&mut self.frame_jac);
        for (r, axis) in frame.iter().enumerate() {
            for k in 0..nv {
                jc[r * nv + k] =
                    axis[0] * dif[k] + axis[1] * dif[nv + k] + axis[2] * dif[2 * nv + k];
            }
        }
        self.dif_jac = dif;
        let first = self.len();
        if contact.condim == 1 {
            self.jac.extend_from_slice(&jc[..nv]);
            self.push(
                RowKind::Contact {
                    contact: c,
                    edge: 0,
                },
                contact.geometry.dist,
                pair.margin,
                &pair.params,
                pair.tran_invweight,
            );
            self.frame_jac = jc;
            return;
        }
        let mu = contact.mu;
        for edge in 0..4 {
            let (t, s) = (1 + edge / 2, if edge % 2 == 0 { 1.0 } else { -1.0 });
            let start = self.jac.len();
            self.jac.resize(start + nv, 0.0);
            for k in 0..nv {
                self.jac[start + k] = jc[k] + s * mu * jc[t * nv + k];
            }
            let diag = pair.tran_invweight * (1.0 + mu * mu);
            self.push(
                RowKind::Contact { contact: c, edge },
                contact.geometry.dist,
                pair.margin,
                &pair.params,
                diag,
            );
        }
        self.frame_jac = jc;
        let r_py = (2.0 * mu * mu / model.impratio.max(MIN_VAL) * self.r[first]).max(MIN_VAL);
        self.r[first..first + 4].iter_mut().for_each(|r| *r = r_py);
    }

    /// Normal force and tangential forces (t1, t2) of an active contact from its row forces.
    pub fn contact_force(&self, contact: &Contact, edge_force: &[f64]) -> [f64; 3] {
        if contact.condim == 1 {
            return [edge_force[contact.first_row], 0.0, 0.0];
        }
        let f = &edge_force[contact.first_row..contact.first_row + 4];
        [
            f.iter().sum(),
            contact.mu * (f[0] - f[1]),
            contact.mu * (f[2] - f[3]),
        ]
    }
}
