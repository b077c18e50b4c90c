//! `RobotModel`: one robot as plain data, loaded from a URDF and its sidecar.
//!
//! This is the single source of truth every backend builds its world from. Nothing here knows
//! about Rapier or MuJoCo types. Generalized coordinates follow MuJoCo: the root's DoFs first
//! (planar: its slides and hinge in the sidecar's order; free: x y z then quaternion w x y z),
//! then one coordinate per hinge in URDF joint order.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use super::math::{Pose, Quat, Vec3, norm, quat_from_rpy};
use super::sidecar::{
    ContactSpec, DofType, FloorSpec, RapierTuning, RootType, SIDECAR_FORMAT, Sidecar, SimOptions,
};
use crate::error::{Error, Result};

/// The world-to-root joint.
#[derive(Debug, Clone, PartialEq)]
pub enum RootKind {
    /// Motion in the plane perpendicular to `normal` (two slides and a hinge about `normal`).
    Planar {
        /// Unit plane normal: the URDF planar joint's axis, normalised.
        normal: Vec3,
    },
    /// A 6-DoF free joint (qpos: position, quaternion w-first; qvel: world linear, local angular).
    Free,
}

/// One DoF of a planar root (a MuJoCo slide or hinge joint).
#[derive(Debug, Clone)]
pub struct RootDof {
    /// MuJoCo joint name, from the sidecar.
    pub name: String,
    /// `true` for a slide, `false` for the hinge.
    pub is_slide: bool,
    /// Axis in the root joint frame, from the sidecar.
    pub axis: Vec3,
    /// Reflected inertia added to the mass matrix (kg for a slide, kg·m² for the hinge).
    pub armature: f64,
    /// Viscous damping (N·s/m for a slide, N·m·s/rad for the hinge).
    pub damping: f64,
    /// Spring stiffness (N/m for a slide, N·m/rad for the hinge).
    pub stiffness: f64,
}

/// The joint between the world and the root link.
#[derive(Debug, Clone)]
pub struct Root {
    /// URDF name of the root joint.
    pub joint_name: String,
    /// Planar or free.
    pub kind: RootKind,
    /// Pose of the root joint frame in the world (the root link's frame at qpos = 0).
    pub origin: Pose,
    /// Planar roots only: the three DoFs in qpos order.
    pub dofs: Vec<RootDof>,
}

/// Collision shape of a geom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Capsule along the geom's local z axis.
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Half the length of the cylindrical part, caps excluded (m; MuJoCo's second size).
        half_length: f64,
    },
    /// Sphere about the geom's origin.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
}

impl Shape {
    /// Radius of the smallest sphere about the geom's origin that holds it (MuJoCo's
    /// `geom_rbound`).
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            Shape::Sphere { radius } => radius,
        }
    }
}

/// One collision geom of a link (a named URDF collision element).
#[derive(Debug, Clone)]
pub struct Geom {
    /// URDF collision name (the key of its sidecar `geoms` entry).
    pub name: String,
    /// Capsule or sphere.
    pub shape: Shape,
    /// Pose in the link frame.
    pub pose: Pose,
    /// MuJoCo contact parameters, from the sidecar.
    pub contact: ContactSpec,
}

/// One rigid body: a URDF link, a MuJoCo body.
#[derive(Debug, Clone)]
pub struct Link {
    /// URDF link name.
    pub name: String,
    /// Parent link index; `None` for the root link (attached to the world by the root joint).
    pub parent: Option<usize>,
    /// Pose of this link's frame in the parent link's frame at zero joint angle.
    pub origin: Pose,
    /// Index into `RobotModel::joints` of the hinge that moves this link, `None` if it is fixed
    /// to its parent (or is the root link).
    pub joint: Option<usize>,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Vec3,
    /// Principal moments of inertia about the COM.
    pub principal_inertia: Vec3,
    /// Orientation of the principal axes in the link frame.
    pub inertia_frame: Quat,
    /// Collision geoms attached to this link.
    pub geoms: Vec<Geom>,
    /// The MuJoCo body this link stands for: itself, or, for a joint frame of a body with
    /// several hinges (massless and bare; sidecar `joint_frames`), the link that is the body.
    pub body: usize,
}

/// A hinge joint (URDF revolute or continuous) between a link and its parent.
#[derive(Debug, Clone)]
pub struct Hinge {
    /// URDF joint name.
    pub name: String,
    /// The link this joint moves.
    pub link: usize,
    /// Unit axis in the link frame.
    pub axis: Vec3,
    /// Joint range (rad) of a revolute joint; `None` for a continuous one.
    pub limit: Option<[f64; 2]>,
    /// Joint damping (N·m·s/rad), from the URDF's `dynamics damping`.
    pub damping: f64,
    /// Reflected rotor inertia (kg·m²), from the sidecar.
    pub armature: f64,
    /// Spring stiffness (N·m/rad), from the sidecar.
    pub stiffness: f64,
    /// Spring rest angle (rad), from the sidecar.
    pub springref: f64,
    /// Dry friction torque (N·m, MuJoCo's `frictionloss`), from the URDF's `dynamics friction`.
    pub frictionloss: f64,
    /// MuJoCo limit softness (timeconst, dampratio).
    pub solref_limit: [f64; 2],
    /// MuJoCo limit impedance (dmin, dmax, width, midpoint, power).
    pub solimp_limit: [f64; 5],
    /// Index of this joint's coordinate in qpos.
    pub qpos_index: usize,
    /// Index of this joint's dof in qvel.
    pub qvel_index: usize,
}

/// A MuJoCo `motor` on one hinge: torque = gear · clamp(ctrl, ctrlrange).
#[derive(Debug, Clone)]
pub struct Actuator {
    /// Actuator name, from the sidecar.
    pub name: String,
    /// Index into `RobotModel::joints`.
    pub joint: usize,
    /// Torque per unit control (N·m).
    pub gear: f64,
    /// Control clamp range, `None` if the actuator is not control-limited.
    pub ctrlrange: Option<[f64; 2]>,
}

/// A robot ready to be instantiated by a physics backend.
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// Robot name, from the URDF.
    pub name: String,
    /// Path of the URDF file.
    pub urdf_path: PathBuf,
    /// Path of the sidecar file (named in asset errors).
    pub sidecar_path: PathBuf,
    /// MuJoCo options and frame skip, from the sidecar.
    pub options: SimOptions,
    /// The root joint.
    pub root: Root,
    /// Links in URDF order; index 0 is the root link.
    pub links: Vec<Link>,
    /// Hinge joints in qpos order.
    pub joints: Vec<Hinge>,
    /// Actuators in ctrl order.
    pub actuators: Vec<Actuator>,
    /// The ground plane, from the sidecar.
    pub floor: FloorSpec,
    /// Initial generalized coordinates (length nq).
    pub qpos0: Vec<f64>,
    /// Rapier backend tuning, from the sidecar.
    pub rapier: RapierTuning,
}

impl RobotModel {
    /// Number of generalized coordinates (length of qpos).
    pub fn nq(&self) -> usize {
        self.root_nq() + self.joints.len()
    }
    /// Number of degrees of freedom (length of qvel).
    pub fn nv(&self) -> usize {
        self.root_nv() + self.joints.len()
    }
    /// Number of actuators (length of ctrl).
    pub fn nu(&self) -> usize {
        self.actuators.len()
    }
    /// Coordinates of the root joint: 3 planar, 7 free.
    pub fn root_nq(&self) -> usize {
        match self.root.kind {
            RootKind::Planar { .. } => 3,
            RootKind::Free => 7,
        }
    }
    /// DoFs of the root joint: 3 planar, 6 free.
    pub fn root_nv(&self) -> usize {
        match self.root.kind {
            RootKind::Planar { .. } => 3,
            RootKind::Free => 6,
        }
    }
    /// Control duration of one environment step.
    pub fn control_dt(&self) -> f64 {
        self.options.timestep * self.options.frame_skip as f64
    }
    /// Sum of the link masses (kg).
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }
    /// The MuJoCo bodies: the links that are not joint frames, in body order.
    pub fn bodies(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.links.len()).filter(|&l| self.links[l].body == l)
    }

    /// The MuJoCo parent body of link `l`'s body (a link index); `None` for the root body.
    pub fn body_parent(&self, l: usize) -> Option<usize> {
        let body = self.links[l].body;
        let mut cur = self.links[body].parent;
        while let Some(p) = cur {
            if self.links[p].body != body {
                return Some(self.links[p].body);
            }
            cur = self.links[p].parent;
        }
        None
    }

    /// Index into `links` of the link named `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }
    /// Index into `joints` of the hinge named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Loads `<dir>/<stem>.sim.json` and the URDF it names.
    pub fn load_sidecar(sidecar_path: impl AsRef<Path>) -> Result<Self> {
        let sidecar_path = sidecar_path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&sidecar_path).map_err(|source| Error::Io {
            path: sidecar_path.clone(),
            source,
        })?;
        let sidecar: Sidecar = serde_json::from_str(&text).map_err(|e| Error::Sidecar {
            path: sidecar_path.clone(),
            message: e.to_string(),
        })?;
        let urdf_path = sidecar_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&sidecar.urdf);
        let urdf_text = std::fs::read_to_string(&urdf_path).map_err(|source| Error::Io {
            path: urdf_path.clone(),
            source,
        })?;
        Self::from_parts(&urdf_text, urdf_path, sidecar, sidecar_path)
    }

    /// Builds a model from URDF text and a parsed sidecar; the paths are used in error messages.
    pub fn from_parts(
        urdf_text: &str,
        urdf_path: PathBuf,
        sidecar: Sidecar,
        sidecar_path: PathBuf,
    ) -> Result<Self> {
        let robot = urdf_rs::read_from_string(urdf_text).map_err(|e| Error::Urdf {
            path: urdf_path.clone(),
            message: e.to_string(),
        })?;
        Builder {
            urdf: &urdf_path,
            side: &sidecar_path,
        }
        .build(robot, sidecar)
    }
}

struct Builder<'a> {
    urdf: &'a Path,
    side: &'a Path,
}

fn pose_of(p: &urdf_rs::Pose) -> Pose {
    Pose {
        pos: p.xyz.0,
        quat: quat_from_rpy(p.rpy.0),
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Builder<'_> {
    fn urdf_err(&self, element: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Asset {
            path: self.urdf.to_path_buf(),
            element: element.into(),
            message: message.into(),
        }
    }
    fn side_err(&self, element: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Asset {
            path: self.side.to_path_buf(),
            element: element.into(),
            message: message.into(),
        }
    }

    fn build(&self, robot: urdf_rs::Robot, side: Sidecar) -> Result<RobotModel> {
        if side.format != SIDECAR_FORMAT {
            return Err(self.side_err(
                "format",
                format!("expected \"{SIDECAR_FORMAT}\", found \"{}\"", side.format),
            ));
        }
        self.check_options(&side.option)?;
        side.check_numbers()
            .map_err(|f| self.side_err(f.element, f.message))?;

        let (root_joint, world) = self.root_joint(&robot, &side)?;

        let (link_defs, index) = self.link_order(&robot, &world, &side)?;
        let root = self.root(root_joint, &side)?;
        let mut links: Vec<Link> = Vec::with_capacity(link_defs.len());
        for l in &link_defs {
            links.push(self.link(l, &side)?);
        }
        let mut joints: Vec<Hinge> = Vec::new();
        let mut has_parent = vec![false; links.len()];
        has_parent[0] = true;
        let mut qpos = if root.kind == RootKind::Free { 7 } else { 3 };
        let mut qvel = if root.kind == RootKind::Free { 6 } else { 3 };
        for j in &robot.joints {
            if j.name == root_joint.name {
                continue;
            }
            let el = format!("joint '{}'", j.name);
            let parent = *index.get(j.parent.link.as_str()).ok_or_else(|| {
                self.urdf_err(&el, format!("unknown parent link '{}'", j.parent.link))
            })?;
            let child = *index.get(j.child.link.as_str()).ok_or_else(|| {
                self.urdf_err(&el, format!("unknown child link '{}'", j.child.link))
            })?;
            if has_parent[child] {
                return Err(self.urdf_err(&el, format!("link '{}' has two parents", j.child.link)));
            }
            if parent >= child {
                return Err(self.urdf_err(
                    &el,
                    "links must be listed parents first (MuJoCo body order)",
                ));
            }
            has_parent[child] = true;
            links[child].parent = Some(parent);
            let mut origin = pose_of(&j.origin);
            origin.quat = self.exact_rotation(
                &side.rotations.links,
                "rotations.links",
                &j.child.link,
                origin.quat,
            )?;
            links[child].origin = origin;
            if !finite(&j.origin.xyz.0) || !finite(&j.origin.rpy.0) {
                return Err(self.urdf_err(&el, "non-finite origin"));
            }
            if let Some(hinge) = self.hinge(j, &el, &side, child, qpos, qvel)? {
                links[child].joint = Some(joints.len());
                joints.push(hinge);
                qpos += 1;
                qvel += 1;
            }
        }
        if let Some(orphan) = has_parent.iter().position(|p| !p) {
            return Err(self.urdf_err(
                format!("link '{}'", links[orphan].name),
                "link is not connected to the tree",
            ));
        }
        self.joint_frames(&side, &index, &mut links)?;
        self.check_sidecar_names(&side, &links, &joints)?;
        let actuators = self.actuators(&side, &joints)?;

        let nq = qpos;
        if side.qpos0.len() != nq || !finite(&side.qpos0) {
            return Err(self.side_err(
                "qpos0",
                format!("expected {nq} finite values, found {}", side.qpos0.len()),
            ));
        }
        if side.rapier.substeps == 0 {
            return Err(self.side_err("rapier.substeps", "must be at least 1"));
        }
        let name = robot.name.clone();
        Ok(RobotModel {
            name,
            urdf_path: self.urdf.to_path_buf(),
            sidecar_path: self.side.to_path_buf(),
            options: side.option,
            root,
            links,
            joints,
            actuators,
            floor: side.floor,
            qpos0: side.qpos0,
            rapier: side.rapier,
        })
    }

    /// The root joint the sidecar names, and the world link it hangs from (which carries
    /// nothing and is nobody's child).
    fn root_joint<'r>(
        &self,
        robot: &'r urdf_rs::Robot,
        side: &Sidecar,
    ) -> Result<(&'r urdf_rs::Joint, String)> {
        let root_joint = robot
            .joints
            .iter()
            .find(|j| j.name == side.root.joint)
            .ok_or_else(|| {
                self.urdf_err(
                    format!("joint '{}'", side.root.joint),
                    "root joint named by the sidecar is missing",
                )
            })?;
        if root_joint.child.link != side.root.link {
            return Err(self.side_err(
                "root.link",
                format!(
                    "root joint '{}' moves link '{}', not '{}'",
                    root_joint.name, root_joint.child.link, side.root.link
                ),
            ));
        }
        let world = root_joint.parent.link.clone();
        if robot.joints.iter().any(|j| j.child.link == world) {
            return Err(self.urdf_err(
                format!("link '{world}'"),
                "the root joint's parent must be the world link",
            ));
        }
        Ok((root_joint, world))
    }

    /// The links in URDF order, world excluded, with their indices; names are unique and the
    /// root link comes first.
    fn link_order<'r>(
        &self,
        robot: &'r urdf_rs::Robot,
        world: &str,
        side: &Sidecar,
    ) -> Result<(Vec<&'r urdf_rs::Link>, HashMap<&'r str, usize>)> {
        let mut index: HashMap<&str, usize> = HashMap::new();
        let link_defs: Vec<&urdf_rs::Link> =
            robot.links.iter().filter(|l| l.name != world).collect();
        for (i, l) in link_defs.iter().enumerate() {
            if index.insert(l.name.as_str(), i).is_some() {
                return Err(self.urdf_err(format!("link '{}'", l.name), "duplicate link name"));
            }
        }
        if link_defs.first().map(|l| l.name.as_str()) != Some(side.root.link.as_str()) {
            return Err(self.urdf_err(
                format!("link '{}'", side.root.link),
                "the root link must be the first link after the world",
            ));
        }
        Ok((link_defs, index))
    }

    /// The hinge a non-root URDF joint makes (`None` for a fixed joint), at the given qpos and
    /// qvel indices; its child link is `child`.
    fn hinge(
        &self,
        j: &urdf_rs::Joint,
        el: &str,
        side: &Sidecar,
        child: usize,
        qpos: usize,
        qvel: usize,
    ) -> Result<Option<Hinge>> {
        match &j.joint_type {
            urdf_rs::JointType::Fixed => Ok(None),
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                let axis = j.axis.xyz.0;
                let n = norm(axis);
                if !(n.is_finite() && n > 1e-9) {
                    return Err(self.urdf_err(el, "axis must be a non-zero finite vector"));
                }
                let extra = side.joints.get(&j.name).ok_or_else(|| {
                    self.side_err(
                        format!("joints.{}", j.name),
                        "missing parameters for this hinge",
                    )
                })?;
                let limit = if j.joint_type == urdf_rs::JointType::Revolute {
                    if !(j.limit.lower.is_finite()
                        && j.limit.upper.is_finite()
                        && j.limit.lower <= j.limit.upper)
                    {
                        return Err(self.urdf_err(
                            el,
                            "revolute joint needs finite limits with lower <= upper",
                        ));
                    }
                    Some([j.limit.lower, j.limit.upper])
                } else {
                    None
                };
                let (damping, frictionloss) = j
                    .dynamics
                    .as_ref()
                    .map(|d| (d.damping, d.friction))
                    .unwrap_or((0.0, 0.0));
                if damping < 0.0 || extra.armature < 0.0 || extra.stiffness < 0.0 {
                    return Err(self.side_err(
                        format!("joints.{}", j.name),
                        "damping, armature and stiffness must be >= 0",
                    ));
                }
                Ok(Some(Hinge {
                    name: j.name.clone(),
                    link: child,
                    axis: [axis[0] / n, axis[1] / n, axis[2] / n],
                    limit,
                    damping,
                    armature: extra.armature,
                    stiffness: extra.stiffness,
                    springref: extra.springref,
                    frictionloss,
                    solref_limit: extra.solref_limit,
                    solimp_limit: extra.solimp_limit,
                    qpos_index: qpos,
                    qvel_index: qvel,
                }))
            }
            other => Err(self.urdf_err(
                el,
                format!("joint type {other:?} is only supported for the root joint"),
            )),
        }
    }

    /// Sets every link's MuJoCo body: its own index, or for a joint frame the body the sidecar
    /// names, which must be reached from the frame through a chain of frames of the same body,
    /// each frame massless, bare and moved by a hinge of its own.
    fn joint_frames(
        &self,
        side: &Sidecar,
        index: &HashMap<&str, usize>,
        links: &mut [Link],
    ) -> Result<()> {
        for (l, link) in links.iter_mut().enumerate() {
            link.body = l;
        }
        for (frame, body) in &side.joint_frames {
            let el = format!("joint_frames.{frame}");
            let (Some(&f), Some(&b)) = (index.get(frame.as_str()), index.get(body.as_str())) else {
                return Err(self.side_err(el, format!("unknown link '{frame}' or '{body}'")));
            };
            if side.joint_frames.contains_key(body) {
                return Err(self.side_err(el, format!("'{body}' is itself a joint frame")));
            }
            let fl = &links[f];
            if fl.mass != 0.0 || fl.principal_inertia != [0.0; 3] || !fl.geoms.is_empty() {
                return Err(self.side_err(el, "a joint frame carries no mass, inertia or geoms"));
            }
            if fl.joint.is_none() {
                return Err(self.side_err(el, "a joint frame moves on a hinge of its own"));
            }
            // Down from the frame, one child at a time through frames of `body`, to `body`.
            let mut cur = f;
            loop {
                let children: Vec<usize> = (0..links.len())
                    .filter(|&c| links[c].parent == Some(cur))
                    .collect();
                let [next] = children[..] else {
                    return Err(self.side_err(&el, "a joint frame has exactly one child link"));
                };
                // MuJoCo composes a body's joints in one frame: what follows the first frame
                // sits where it does, unrotated.
                if links[next].origin != Pose::IDENTITY {
                    return Err(self.side_err(
                        &el,
                        format!(
                            "link '{}' must sit at its joint frame's origin, unrotated",
                            links[next].name
                        ),
                    ));
                }
                if next == b {
                    break;
                }
                if side.joint_frames.get(links[next].name.as_str()) != Some(body) {
                    return Err(self.side_err(&el, format!("does not lead to '{body}'")));
                }
                cur = next;
            }
            links[f].body = b;
        }
        Ok(())
    }

    /// Every hinge and geom the sidecar parametrises exists in the URDF.
    fn check_sidecar_names(&self, side: &Sidecar, links: &[Link], joints: &[Hinge]) -> Result<()> {
        for name in side.joints.keys() {
            if !joints.iter().any(|j| &j.name == name) {
                return Err(
                    self.side_err(format!("joints.{name}"), "no such hinge joint in the URDF")
                );
            }
        }
        for name in side.geoms.keys() {
            if !links
                .iter()
                .any(|l| l.geoms.iter().any(|g| &g.name == name))
            {
                return Err(self.side_err(
                    format!("geoms.{name}"),
                    "no such collision element in the URDF",
                ));
            }
        }
        Ok(())
    }

    /// The sidecar's actuators on the model's hinges, with gear and control range checked.
    fn actuators(&self, side: &Sidecar, joints: &[Hinge]) -> Result<Vec<Actuator>> {
        let mut actuators = Vec::with_capacity(side.actuators.len());
        for (i, a) in side.actuators.iter().enumerate() {
            let el = format!("actuators[{i}] ('{}')", a.name);
            let joint = joints
                .iter()
                .position(|j| j.name == a.joint)
                .ok_or_else(|| self.side_err(&el, format!("unknown joint '{}'", a.joint)))?;
            if !a.gear.is_finite()
                || (a.ctrllimited
                    && a.ctrlrange[0].partial_cmp(&a.ctrlrange[1])
                        == Some(std::cmp::Ordering::Greater))
            {
                return Err(self.side_err(&el, "gear must be finite and ctrlrange ordered"));
            }
            actuators.push(Actuator {
                name: a.name.clone(),
                joint,
                gear: a.gear,
                ctrlrange: a.ctrllimited.then_some(a.ctrlrange),
            });
        }
        Ok(actuators)
    }

    fn check_options(&self, o: &SimOptions) -> Result<()> {
        if !(o.timestep.is_finite() && o.timestep > 0.0) {
            return Err(self.side_err("option.timestep", "must be positive"));
        }
        if o.frame_skip == 0 {
            return Err(self.side_err("option.frame_skip", "must be at least 1"));
        }
        if !finite(&o.gravity) || o.density < 0.0 || o.viscosity < 0.0 {
            return Err(self.side_err(
                "option",
                "gravity must be finite, density and viscosity >= 0",
            ));
        }
        Ok(())
    }

    fn root(&self, j: &urdf_rs::Joint, side: &Sidecar) -> Result<Root> {
        let el = format!("joint '{}'", j.name);
        let mut origin = pose_of(&j.origin);
        origin.quat = self.exact_rotation(
            &side.rotations.links,
            "rotations.links",
            &j.child.link,
            origin.quat,
        )?;
        match (j.joint_type.clone(), side.root.kind) {
            (urdf_rs::JointType::Floating, RootType::Floating) => {
                if side.root.dofs.len() != 1 || side.root.dofs[0].kind != DofType::Free {
                    return Err(self.side_err(
                        "root.dofs",
                        "a floating root has exactly one dof entry of type 'free'",
                    ));
                }
                Ok(Root {
                    joint_name: j.name.clone(),
                    kind: RootKind::Free,
                    origin,
                    dofs: vec![],
                })
            }
            (urdf_rs::JointType::Planar, RootType::Planar) => {
                let normal = j.axis.xyz.0;
                let n = norm(normal);
                if n.is_nan() || n <= 1e-9 {
                    return Err(
                        self.urdf_err(&el, "planar joint needs a non-zero axis (the plane normal)")
                    );
                }
                let normal = [normal[0] / n, normal[1] / n, normal[2] / n];
                if side.root.dofs.len() != 3 {
                    return Err(self.side_err(
                        "root.dofs",
                        "a planar root has three dofs (two slides, one hinge)",
                    ));
                }
                let mut dofs = Vec::new();
                for (i, d) in side.root.dofs.iter().enumerate() {
                    let del = format!("root.dofs[{i}] ('{}')", d.name);
                    let axis = d.axis.ok_or_else(|| self.side_err(&del, "missing axis"))?;
                    let is_slide = match d.kind {
                        DofType::Slide => true,
                        DofType::Hinge => false,
                        DofType::Free => {
                            return Err(self.side_err(
                                &del,
                                "a planar root's dofs are slide or hinge, not free",
                            ));
                        }
                    };
                    let along_normal =
                        super::math::dot(axis, normal).abs() / norm(axis).max(1e-300);
                    if is_slide && along_normal > 1e-9 {
                        return Err(self.side_err(&del, "a planar slide must lie in the plane"));
                    }
                    if !is_slide && (along_normal - 1.0).abs() > 1e-9 {
                        return Err(
                            self.side_err(&del, "the planar hinge must be about the plane normal")
                        );
                    }
                    dofs.push(RootDof {
                        name: d.name.clone(),
                        is_slide,
                        axis,
                        armature: d.armature,
                        damping: d.damping,
                        stiffness: d.stiffness,
                    });
                }
                if dofs.iter().filter(|d| d.is_slide).count() != 2 {
                    return Err(
                        self.side_err("root.dofs", "a planar root has two slides and one hinge")
                    );
                }
                Ok(Root {
                    joint_name: j.name.clone(),
                    kind: RootKind::Planar { normal },
                    origin,
                    dofs,
                })
            }
            (t, k) => Err(self.urdf_err(
                &el,
                format!("root joint type {t:?} does not match sidecar root type {k:?}"),
            )),
        }
    }

    /// The sidecar's exact quaternion for `name` if it has one (checked against the URDF's
    /// roll-pitch-yaw), else the URDF's.
    fn exact_rotation(
        &self,
        table: &BTreeMap<String, [f64; 4]>,
        section: &str,
        name: &str,
        urdf: Quat,
    ) -> Result<Quat> {
        let Some(q) = table.get(name) else {
            return Ok(urdf);
        };
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        let dot: f64 = q.iter().zip(urdf.iter()).map(|(a, b)| a * b).sum::<f64>() / n;
        if !(n.is_finite() && (n - 1.0).abs() < 1e-9 && (dot.abs() - 1.0).abs() < 1e-9) {
            return Err(self.side_err(
                format!("{section}.{name}"),
                "must be a unit quaternion equal to the URDF's rotation (to 1e-9)",
            ));
        }
        Ok(*q)
    }

    fn link(&self, l: &urdf_rs::Link, side: &Sidecar) -> Result<Link> {
        let contacts = &side.geoms;
        let el = format!("link '{}'", l.name);
        let i = &l.inertial;
        if i.inertia.ixy != 0.0 || i.inertia.ixz != 0.0 || i.inertia.iyz != 0.0 {
            return Err(self.urdf_err(&el, "inertia must be given in its principal frame (ixy = ixz = iyz = 0; rotate the inertial origin instead)"));
        }
        let principal = [i.inertia.ixx, i.inertia.iyy, i.inertia.izz];
        if !(i.mass.value.is_finite() && i.mass.value >= 0.0 && finite(&principal))
            || principal.iter().any(|x| *x < 0.0)
        {
            return Err(self.urdf_err(&el, "mass and inertia must be finite and non-negative"));
        }
        let frame = pose_of(&i.origin);
        let mut geoms = Vec::new();
        for (k, c) in l.collision.iter().enumerate() {
            let name = c.name.clone().ok_or_else(|| {
                self.urdf_err(
                    format!("{el} collision[{k}]"),
                    "collision elements need a name",
                )
            })?;
            let gel = format!("{el} collision '{name}'");
            let shape = match c.geometry {
                urdf_rs::Geometry::Capsule { radius, length } if radius > 0.0 && length >= 0.0 => {
                    Shape::Capsule {
                        radius,
                        half_length: 0.5 * length,
                    }
                }
                urdf_rs::Geometry::Sphere { radius } if radius > 0.0 => Shape::Sphere { radius },
                ref g => {
                    return Err(self.urdf_err(
                        &gel,
                        format!("unsupported or degenerate geometry {g:?} (capsule or sphere)"),
                    ));
                }
            };
            let contact = contacts.get(&name).cloned().ok_or_else(|| {
                self.side_err(
                    format!("geoms.{name}"),
                    "missing contact parameters for this collision",
                )
            })?;
            let mut pose = pose_of(&c.origin);
            pose.quat =
                self.exact_rotation(&side.rotations.geoms, "rotations.geoms", &name, pose.quat)?;
            geoms.push(Geom {
                name,
                shape,
                pose,
                contact,
            });
        }
        Ok(Link {
            name: l.name.clone(),
            parent: None,
            origin: Pose::IDENTITY,
            joint: None,
            mass: i.mass.value,
            com: frame.pos,
            principal_inertia: principal,
            body: 0,
            inertia_frame: self.exact_rotation(
                &side.rotations.inertials,
                "rotations.inertials",
                &l.name,
                frame.quat,
            )?,
            geoms,
        })
    }
}
