//! MuJoCo 3.17's constraint model for these robots, independent of any engine: contacts of
//! spheres and capsules with the floor and with each other (frictionless, or with pyramidal
//! friction cones), joint limits, soft-constraint
//! impedance, reference acceleration and regulariser, and the convex problem over the
//! accelerations that MuJoCo's Newton solver minimises (`docs/src/mujoco-contacts-spec.md`, "the spec" below).
//!
//! An engine supplies the smooth quantities (mass matrix, bias force, link poses, point
//! Jacobians) through [`ContactKinematics`]; this module turns them into constraint rows
//! ([`rows::Rows`]) and solves for the constrained acceleration ([`newton::NewtonSolver`]).

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

pub mod collision;
pub mod dense;
pub mod impedance;
pub mod newton;
pub mod pgs;
pub mod rows;
pub mod tree_ldl;

use super::math::{Pose, Vec3, quat_z_axis};
use super::model::{RobotModel, RootKind, Shape};
use super::sidecar::{ConstraintSolver, ContactSpec};
use crate::error::{Error, Result};
use impedance::SolParams;

/// What the constraint model needs from an engine at the current configuration.
pub trait ContactKinematics {
    /// World pose of a model link's frame.
    fn link_pose(&self, link: usize) -> Pose;
    /// Translational Jacobian (3 × nv, row-major, MuJoCo's velocity basis) of the world point
    /// `p` moving rigidly with `link`.
    fn point_jacobian(&self, link: usize, p: Vec3, out: &mut [f64]);
}

/// Figures of the last solve, for cross-checks against MuJoCo.
#[derive(Debug, Clone, Default)]
pub struct ContactReport {
    /// Detected contacts (MuJoCo's `ncon`, excluded ones included).
    pub contacts: usize,
    /// Contacts with constraint rows.
    pub active_contacts: usize,
    /// Most negative contact distance (0 if none).
    pub min_dist: f64,
    /// Sum of the normal forces of the active contacts (N).
    pub normal_force: f64,
    /// Sum of the |tangential| (friction) forces of the active contacts (N).
    pub friction_force: f64,
    /// Constraint rows of the solve (MuJoCo's `nefc`).
    pub rows: usize,
    /// How the Newton solve ended, with its iteration count; `None` where not reported
    /// (MuJoCo's own solve).
    pub status: Option<newton::SolveStatus>,
}

/// What MuJoCo mixes for a pair of geoms that may touch (spec §2.2).
#[derive(Debug, Clone)]
pub struct PairParams {
    /// Pair margin (m): the sum of the two geoms' (MuJoCo ≥ 3.5).
    pub margin: f64,
    /// Pair gap (m): the sum of the two geoms'.
    pub gap: f64,
    /// Sliding friction of the pair (element-wise max of the two geoms', ≥ 1e-5).
    pub mu: f64,
    /// Contact dimension of the pair (the max of the two geoms'): 1 frictionless, 3 with
    /// sliding friction.
    pub condim: usize,
    /// Mixed and sanitised solref/solimp of the pair.
    pub params: SolParams,
    /// `body_invweight0` (translational) of the pair's two bodies summed (the floor's is 0),
    /// set at qpos0.
    pub tran_invweight: f64,
}

impl PairParams {
    /// MuJoCo's parameters of the pair, or `None` when its bitmask test fails (either side's
    /// contype must meet the other's conaffinity).
    fn mix(
        model: &RobotModel,
        (name_a, a): (&str, &ContactSpec),
        (name_b, b): (&str, &ContactSpec),
    ) -> Result<Option<Self>> {
        if (a.contype & b.conaffinity) == 0 && (b.contype & a.conaffinity) == 0 {
            return Ok(None);
        }
        let condim = match a.condim.max(b.condim) {
            d @ (1 | 3) => d as usize,
            _ => {
                return Err(unsupported(
                    model,
                    &format!("geoms '{name_a}' and '{name_b}'"),
                    "MuJoCo contacts on Rapier support condim 1 and 3 only",
                ));
            }
        };
        // solmix is 1 on every geom of these models (the sidecar does not carry it).
        let (solref, solimp) = mix_params((1.0, a.solref, a.solimp), (1.0, b.solref, b.solimp));
        Ok(Some(Self {
            margin: a.margin + b.margin,
            gap: a.gap + b.gap,
            mu: a.friction[0].max(b.friction[0]).max(1e-5),
            condim,
            params: SolParams::sanitized(solref, solimp, model.options.timestep),
            tran_invweight: 0.0,
        }))
    }
}

/// A robot geom that can touch the floor, with the pair parameters MuJoCo mixes for it.
#[derive(Debug, Clone)]
pub struct ContactGeom {
    /// Index of the model link the geom belongs to.
    pub link: usize,
    /// Index of the geom among the robot's geoms, as [`PairGeom::index`] counts them.
    pub index: usize,
    /// URDF collision name.
    pub name: String,
    /// Capsule or sphere.
    pub shape: Shape,
    /// Pose in the link frame.
    pub pose: Pose,
    /// The pair's parameters (the floor's invweight is 0: `tran_invweight` is the geom's link's).
    pub pair: PairParams,
}

/// One geom of a [`GeomPair`].
#[derive(Debug, Clone)]
pub struct PairGeom {
    /// Index of the geom among the robot's geoms (link after link, each link's in order): the
    /// key of the per-state placements a contact search computes once per geom.
    pub index: usize,
    /// Index of the model link the geom belongs to.
    pub link: usize,
    /// URDF collision name.
    pub name: String,
    /// Capsule or sphere.
    pub shape: Shape,
    /// Pose in the link frame.
    pub pose: Pose,
}

/// Two robot geoms that MuJoCo's filters let collide (spec §2.1), with their mixed parameters.
#[derive(Debug, Clone)]
pub struct GeomPair {
    /// In the order MuJoCo's narrow phase takes them (a sphere before a capsule); the contact
    /// normal points from the first to the second.
    pub geoms: [PairGeom; 2],
    /// The pair's parameters.
    pub pair: PairParams,
}

/// A limited hinge.
#[derive(Debug, Clone)]
pub struct LimitSpec {
    /// Index into `RobotModel::joints`.
    pub joint: usize,
    /// The hinge's index in qpos.
    pub qpos: usize,
    /// The hinge's index in qvel (its dof).
    pub dof: usize,
    /// Lower and upper joint limit (rad).
    pub range: [f64; 2],
    /// Sanitised limit solref/solimp.
    pub params: SolParams,
    /// `dof_invweight0` of the hinge, set at qpos0.
    pub invweight: f64,
}

/// The constraint solver a model asks for (`<option solver>`), with its reusable buffers.
#[derive(Debug, Clone)]
pub enum Solver {
    /// MuJoCo's primal Newton solver (the models' default).
    Newton(newton::NewtonSolver),
    /// MuJoCo's projected Gauss–Seidel (the Humanoid's `solver="PGS"`).
    Pgs(pgs::PgsSolver),
}

impl Solver {
    /// The solver of `kind`; `None` for one these robots' constraint model does not implement
    /// (MuJoCo's conjugate gradient).
    pub fn of(kind: ConstraintSolver) -> Option<Self> {
        match kind {
            ConstraintSolver::Newton => Some(Self::Newton(Default::default())),
            ConstraintSolver::Pgs => Some(Self::Pgs(Default::default())),
            ConstraintSolver::Cg => None,
        }
    }

    /// Solves for `qacc` (see [`newton::NewtonSolver::solve`] and [`pgs::PgsSolver::solve`]).
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        m: &[f64],
        m_ldl: &tree_ldl::TreeLdl,
        tree: &tree_ldl::DofTree,
        a_s: &[f64],
        f_s: &[f64],
        rows: &rows::Rows,
        warm: Option<&[f64]>,
        settings: &SolverSettings,
        qacc: &mut [f64],
    ) -> newton::SolveStatus {
        match self {
            Self::Newton(s) => s.solve(m, m_ldl, tree, a_s, f_s, rows, warm, settings, qacc),
            Self::Pgs(s) => s.solve(m, m_ldl, tree, a_s, rows.into(), warm, settings, qacc),
        }
    }

    /// Row forces of the last solve.
    pub fn force(&self) -> &[f64] {
        match self {
            Self::Newton(s) => s.force(),
            Self::Pgs(s) => s.force(),
        }
    }
}

/// Settings of MuJoCo's Newton solver (the models' `<option>` values by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// Maximum Newton iterations per solve (MuJoCo's `iterations`).
    pub iterations: usize,
    /// Termination tolerance on the scaled improvement, gradient and Newton decrement
    /// (MuJoCo's `tolerance`).
    pub tolerance: f64,
    /// Maximum line-search evaluations per Newton step (MuJoCo's `ls_iterations`).
    pub ls_iterations: usize,
    /// Line-search tolerance, relative to `tolerance` (MuJoCo's `ls_tolerance`).
    pub ls_tolerance: f64,
    /// Start each solve from the previous step's acceleration when it is cheaper than the
    /// unconstrained one, as MuJoCo does. Off, every step starts from the unconstrained
    /// acceleration, so the next state is a function of (qpos, qvel, ctrl) alone.
    pub warmstart: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            iterations: 100,
            tolerance: 1e-8,
            ls_iterations: 50,
            ls_tolerance: 0.01,
            warmstart: true,
        }
    }
}

/// The constraint model of one robot.
#[derive(Debug, Clone)]
pub struct ConstraintModel {
    /// Number of dofs (length of qvel).
    pub nv: usize,
    /// Ratio of frictional to normal constraint impedance (MuJoCo's `impratio`).
    pub impratio: f64,
    /// A point on the floor plane (world frame).
    pub floor_pos: Vec3,
    /// Unit normal of the floor plane (the floor frame's z axis).
    pub floor_normal: Vec3,
    /// Geoms that can touch the floor.
    pub geoms: Vec<ContactGeom>,
    /// Pairs of robot geoms that can touch each other, in MuJoCo's contact order (by body
    /// pair, then geom).
    pub pairs: Vec<GeomPair>,
    /// Every robot geom's link and pose in the link frame, link after link (what
    /// [`PairGeom::index`] and [`ContactGeom::index`] count).
    pub robot_geoms: Vec<(usize, Pose)>,
    /// Limited hinges.
    pub limits: Vec<LimitSpec>,
    /// Per dof: `dof_invweight0`.
    pub dof_invweight: Vec<f64>,
    /// Per model link: `body_invweight0` translational part.
    pub link_tran_invweight: Vec<f64>,
    /// The root is a free joint (its dof inverse weights are averaged per triple).
    pub free_root: bool,
}

fn unsupported(model: &RobotModel, element: &str, message: &str) -> Error {
    Error::Asset {
        path: model.sidecar_path.clone(),
        element: element.into(),
        message: message.into(),
    }
}

/// MuJoCo's weld body of every link, by MuJoCo body: the nearest ancestor-or-self body that
/// moves on a joint of its own (the root body moves on the root joint; a body of several hinges
/// moves on its joint frames' hinges too, and its frames belong to it).
fn weld_links(model: &RobotModel) -> Vec<usize> {
    let mut weld: Vec<usize> = (0..model.links.len()).collect();
    for b in model.bodies() {
        if model.links[b].joint.is_none()
            && let Some(parent) = model.body_parent(b)
        {
            weld[b] = weld[parent];
        }
    }
    for (l, link) in model.links.iter().enumerate() {
        weld[l] = weld[link.body];
    }
    weld
}

/// The robot's self-collision pairs after MuJoCo's filters (spec §2.1): the bitmask, different
/// weld bodies, and not a weld body against its parent's (the root's parent is the world, which
/// is exempt). Ordered as MuJoCo orders its contacts: by body pair, then by geom.
fn geom_pairs(model: &RobotModel) -> Result<Vec<GeomPair>> {
    let weld = weld_links(model);
    let weld_parent = |l: usize| model.body_parent(weld[l]).map(|p| weld[p]);
    let first_geom: Vec<usize> = model
        .links
        .iter()
        .scan(0, |n, link| {
            let first = *n;
            *n += link.geoms.len();
            Some(first)
        })
        .collect();
    let mut pairs = Vec::new();
    for (l1, link1) in model.links.iter().enumerate() {
        for (l2, link2) in model.links.iter().enumerate().skip(l1 + 1) {
            let (w1, w2) = (weld[l1], weld[l2]);
            if w1 == w2 || weld_parent(l1) == Some(w2) || weld_parent(l2) == Some(w1) {
                continue;
            }
            for (k1, g1) in link1.geoms.iter().enumerate() {
                for (k2, g2) in link2.geoms.iter().enumerate() {
                    let a = (g1.name.as_str(), &g1.contact);
                    let b = (g2.name.as_str(), &g2.contact);
                    let Some(pair) = PairParams::mix(model, a, b)? else {
                        continue;
                    };
                    let side = |link: usize, k: usize, g: &crate::physics::model::Geom| PairGeom {
                        index: first_geom[link] + k,
                        link,
                        name: g.name.clone(),
                        shape: g.shape,
                        pose: g.pose,
                    };
                    let mut geoms = [side(l1, k1, g1), side(l2, k2, g2)];
                    // The narrow phase takes the lower geom type first (sphere < capsule).
                    if matches!(geoms[0].shape, Shape::Capsule { .. })
                        && matches!(geoms[1].shape, Shape::Sphere { .. })
                    {
                        geoms.swap(0, 1);
                    }
                    pairs.push(GeomPair { geoms, pair });
                }
            }
        }
    }
    Ok(pairs)
}

/// MuJoCo's contact parameter mixing for two geoms of equal priority (spec §2.2).
fn mix_params(
    (solmix1, solref1, solimp1): (f64, [f64; 2], [f64; 5]),
    (solmix2, solref2, solimp2): (f64, [f64; 2], [f64; 5]),
) -> ([f64; 2], [f64; 5]) {
    let mix = match (solmix1 < 1e-15, solmix2 < 1e-15) {
        (true, true) => 0.5,
        (true, false) => 0.0,
        (false, true) => 1.0,
        (false, false) => solmix1 / (solmix1 + solmix2),
    };
    let solref = if solref1[0] > 0.0 && solref2[0] > 0.0 {
        [0, 1].map(|k| mix * solref1[k] + (1.0 - mix) * solref2[k])
    } else {
        [0, 1].map(|k| solref1[k].min(solref2[k]))
    };
    let solimp = [0, 1, 2, 3, 4].map(|k| mix * solimp1[k] + (1.0 - mix) * solimp2[k]);
    (solref, solimp)
}

impl ConstraintModel {
    /// Compiles the contact pairs and limits of `model`. Inverse weights are zero until
    /// [`Self::set_inverse_weights`] is called at qpos0.
    pub fn new(model: &RobotModel) -> Result<Self> {
        let dt = model.options.timestep;
        let floor = &model.floor;
        if model.options.cone != crate::physics::sidecar::Cone::Pyramidal {
            return Err(unsupported(
                model,
                "options.cone",
                "MuJoCo contacts on Rapier support the pyramidal cone only",
            ));
        }
        if Solver::of(model.options.solver).is_none() {
            return Err(unsupported(
                model,
                "options.solver",
                "MuJoCo contacts on Rapier implement MuJoCo's Newton and PGS solvers only",
            ));
        }
        let mut geoms = Vec::new();
        let floor_contact = floor.contact();
        // Robot geoms link after link, numbered as `PairGeom::index` numbers them.
        let robot_geoms = model
            .links
            .iter()
            .enumerate()
            .flat_map(|(l, link)| link.geoms.iter().map(move |g| (l, g)));
        for (index, (l, g)) in robot_geoms.enumerate() {
            let side = (g.name.as_str(), &g.contact);
            let floor_side = (floor.name.as_str(), &floor_contact);
            let Some(pair) = PairParams::mix(model, side, floor_side)? else {
                continue;
            };
            geoms.push(ContactGeom {
                link: l,
                index,
                name: g.name.clone(),
                shape: g.shape,
                pose: g.pose,
                pair,
            });
        }
        let pairs = geom_pairs(model)?;
        let limits = model
            .joints
            .iter()
            .enumerate()
            .filter_map(|(h, j)| {
                j.limit.map(|range| LimitSpec {
                    joint: h,
                    qpos: j.qpos_index,
                    dof: j.qvel_index,
                    range,
                    params: SolParams::sanitized(j.solref_limit, j.solimp_limit, dt),
                    invweight: 0.0,
                })
            })
            .collect();
        Ok(Self {
            nv: model.nv(),
            impratio: model.options.impratio,
            floor_pos: floor.pos,
            floor_normal: quat_z_axis(floor.quat),
            geoms,
            pairs,
            robot_geoms: model
                .links
                .iter()
                .enumerate()
                .flat_map(|(l, link)| link.geoms.iter().map(move |g| (l, g.pose)))
                .collect(),
            limits,
            dof_invweight: vec![0.0; model.nv()],
            link_tran_invweight: vec![0.0; model.links.len()],
            free_root: model.root.kind == RootKind::Free,
        })
    }

    /// MuJoCo's compile-time inverse weights from the mass matrix `m0` (nv × nv, armature
    /// included) and every link's COM Jacobian (6 × nv: translation rows, then rotation) at
    /// qpos0 (spec §4.4).
    pub fn set_inverse_weights(&mut self, m0: &[f64], link_com_jacobians: &[Vec<f64>]) -> bool {
        let nv = self.nv;
        let mut l = m0.to_vec();
        if !dense::cholesky(&mut l, nv) {
            return false;
        }
        // diag(M⁻¹), with a free root's translational and rotational triples averaged.
        let mut diag = vec![0.0; nv];
        let mut col = vec![0.0; nv];
        for k in 0..nv {
            col.iter_mut().for_each(|c| *c = 0.0);
            col[k] = 1.0;
            dense::cholesky_solve(&l, nv, &mut col);
            diag[k] = col[k];
        }
        if self.free_root {
            for block in [0..3, 3..6] {
                let mean = diag[block.clone()].iter().sum::<f64>() / 3.0;
                diag[block].iter_mut().for_each(|d| *d = mean);
            }
        }
        self.dof_invweight = diag;
        self.link_tran_invweight = link_com_jacobians
            .iter()
            .map(|jac| {
                // trace(Jt M⁻¹ Jtᵀ)/3 over the three translation rows.
                let mut sum = 0.0;
                for r in 0..3 {
                    col.copy_from_slice(&jac[r * nv..(r + 1) * nv]);
                    dense::cholesky_solve(&l, nv, &mut col);
                    sum += dense::dot(&jac[r * nv..(r + 1) * nv], &col);
                }
                sum / 3.0
            })
            .collect();
        for g in &mut self.geoms {
            g.pair.tran_invweight = self.link_tran_invweight[g.link];
        }
        for p in &mut self.pairs {
            p.pair.tran_invweight = p
                .geoms
                .iter()
                .map(|g| self.link_tran_invweight[g.link])
                .sum();
        }
        for lim in &mut self.limits {
            lim.invweight = self.dof_invweight[lim.dof];
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_mixing() {
        let a = (1.0, [0.02, 1.0], [0.9, 0.95, 0.001, 0.5, 2.0]);
        let b = (3.0, [0.04, 0.5], [0.5, 0.9, 0.01, 0.3, 3.0]);
        let (solref, solimp) = mix_params(a, b);
        assert!((solref[0] - (0.25 * 0.02 + 0.75 * 0.04)).abs() < 1e-15);
        assert!((solimp[4] - (0.25 * 2.0 + 0.75 * 3.0)).abs() < 1e-15);
        // one direct-format solref: the element-wise min.
        let (solref, _) = mix_params((1.0, [-100.0, -10.0], a.2), a);
        assert_eq!(solref, [-100.0, -10.0]);
        let (solref, _) = mix_params((0.0, [0.02, 1.0], a.2), (1.0, [0.04, 2.0], a.2));
        assert_eq!(solref, [0.04, 2.0]);
    }
}
