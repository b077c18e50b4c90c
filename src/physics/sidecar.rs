//! The sidecar file (`<robot>.sim.json`) beside each URDF: everything a MuJoCo model says that
//! URDF cannot. Its format is documented in `assets/urdf/README.md`; this module only mirrors
//! it with serde. Unknown fields are rejected, so a typo in an asset is an error, not a silent
//! default.

use serde::{Deserialize, Serialize};

/// Format tag every sidecar must carry.
pub const SIDECAR_FORMAT: &str = "deepsafempc.sim/1";

/// A parsed sidecar file (`<robot>.sim.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    /// Format tag; must equal [`SIDECAR_FORMAT`].
    pub format: String,
    /// Provenance: the tool that wrote the file (free text).
    #[serde(default)]
    pub generated_by: Option<String>,
    /// Provenance: the model it was generated from (free text).
    #[serde(default)]
    pub source: Option<String>,
    /// URDF file name, relative to the sidecar.
    pub urdf: String,
    /// MuJoCo `<option>` values and the frame skip.
    pub option: SimOptions,
    /// Initial generalized coordinates (MuJoCo's `qpos0`).
    pub qpos0: Vec<f64>,
    /// The root joint and its degrees of freedom.
    pub root: RootSpec,
    /// Per hinge joint parameters, keyed by URDF joint name.
    pub joints: std::collections::BTreeMap<String, JointExtra>,
    /// MuJoCo motors, in actuator (ctrl) order.
    pub actuators: Vec<ActuatorSpec>,
    /// The ground plane.
    pub floor: FloorSpec,
    /// Contact parameters per URDF collision name.
    pub geoms: std::collections::BTreeMap<String, ContactSpec>,
    /// Links that are joint frames of a MuJoCo body with several hinges (the Humanoid's waist,
    /// hips, shoulders): link name → the link that is the body. Such a link is massless and
    /// bare; MuJoCo's contact filters and body quantities count it as part of that body.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub joint_frames: std::collections::BTreeMap<String, String>,
    /// Exact unit quaternions (w, x, y, z) of the frames the URDF gives as roll-pitch-yaw.
    #[serde(default)]
    pub rotations: Rotations,
    /// Rapier-specific tuning of this robot (not model data).
    #[serde(default)]
    pub rapier: RapierTuning,
}

/// Full-precision rotations. URDF's roll-pitch-yaw loses the last bit of a quaternion; where a
/// quaternion is given here it must agree with the URDF's rotation (to 1e-9) and replaces it.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rotations {
    /// Link frame in its parent (the joint origin), by link name.
    #[serde(default)]
    pub links: std::collections::BTreeMap<String, [f64; 4]>,
    /// Principal inertia frame in the link frame, by link name.
    #[serde(default)]
    pub inertials: std::collections::BTreeMap<String, [f64; 4]>,
    /// Collision frame in the link frame, by collision name.
    #[serde(default)]
    pub geoms: std::collections::BTreeMap<String, [f64; 4]>,
}

/// MuJoCo `<option>` plus the environment's frame skip.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimOptions {
    /// Physics timestep in seconds.
    pub timestep: f64,
    /// Physics steps per control (environment) step.
    pub frame_skip: usize,
    /// MuJoCo's integrator (the reference's; the Rapier backend has its own in `rapier`).
    pub integrator: Integrator,
    /// Gravitational acceleration (m/s², world frame).
    pub gravity: [f64; 3],
    /// Fluid density (kg/m³) for the inertia-box fluid model; 0 disables it.
    pub density: f64,
    /// Fluid viscosity; 0 disables the viscous terms.
    pub viscosity: f64,
    /// MuJoCo's friction cone.
    pub cone: Cone,
    /// MuJoCo's constraint solver.
    pub solver: ConstraintSolver,
    /// Maximum constraint-solver iterations (≥ 1).
    pub iterations: usize,
    /// Constraint-solver termination tolerance, in [0, 1].
    pub tolerance: f64,
    /// Ratio of frictional to normal constraint impedance (> 0).
    pub impratio: f64,
}

/// MuJoCo's integrator (`option/@integrator`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Semi-implicit Euler, with joint damping integrated implicitly.
    Euler,
    /// Classic 4-stage Runge-Kutta.
    Rk4,
}

/// MuJoCo's friction cone (`option/@cone`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cone {
    /// Pyramidal cone (the only one MuJoCo contacts on Rapier support).
    Pyramidal,
    /// Elliptic cone.
    Elliptic,
}

/// MuJoCo's constraint solver (`option/@solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConstraintSolver {
    /// Newton's method (MuJoCo's default; the Rapier backend's MuJoCo contacts implement it).
    Newton,
    /// Conjugate gradient (not implemented by the Rapier backend).
    Cg,
    /// Projected Gauss-Seidel (the Humanoid's; implemented as MuJoCo 3.17's).
    Pgs,
}

impl ConstraintSolver {
    /// The spelling MJCF uses.
    pub fn mjcf_name(self) -> &'static str {
        match self {
            ConstraintSolver::Newton => "Newton",
            ConstraintSolver::Cg => "CG",
            ConstraintSolver::Pgs => "PGS",
        }
    }
}

impl Cone {
    /// The spelling MJCF uses.
    pub fn mjcf_name(self) -> &'static str {
        match self {
            Cone::Pyramidal => "pyramidal",
            Cone::Elliptic => "elliptic",
        }
    }
}

/// The URDF root joint's type as the sidecar states it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RootType {
    /// A URDF `planar` joint: two slides and a hinge about the plane normal.
    Planar,
    /// A URDF `floating` joint: a MuJoCo free joint.
    Floating,
}

/// The MuJoCo joint type of one root degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DofType {
    /// A MuJoCo slide (translation along `axis`).
    Slide,
    /// A MuJoCo hinge (rotation about `axis`).
    Hinge,
    /// A MuJoCo free joint (all six DoFs).
    Free,
}

/// The joint between the world and the root link, and how its degrees of freedom map to qpos.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RootSpec {
    /// URDF joint name of the root joint.
    pub joint: String,
    /// URDF link name of the root link.
    pub link: String,
    /// `planar` or `floating`, as in the URDF.
    #[serde(rename = "type")]
    pub kind: RootType,
    /// MuJoCo joints that make up the root, in qpos order.
    pub dofs: Vec<RootDof>,
}

/// One MuJoCo joint of the root.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RootDof {
    /// MuJoCo joint name.
    pub name: String,
    /// `slide`, `hinge` or `free`.
    #[serde(rename = "type")]
    pub kind: DofType,
    /// Joint axis in the root joint frame; required for slides and hinges.
    #[serde(default)]
    pub axis: Option<[f64; 3]>,
    /// Reflected inertia added to the mass matrix (kg for a slide, kg·m² for a hinge).
    pub armature: f64,
    /// Viscous damping (N·s/m for a slide, N·m·s/rad for a hinge).
    pub damping: f64,
    /// Spring stiffness (N/m for a slide, N·m/rad for a hinge).
    pub stiffness: f64,
    /// Spring rest position (range-checked; not carried into the model).
    pub springref: f64,
    /// Dry friction (range-checked; not carried into the model).
    pub frictionloss: f64,
}

/// Hinge parameters URDF has no element for.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointExtra {
    /// Reflected rotor inertia added to the joint-space mass matrix (kg·m²).
    pub armature: f64,
    /// Joint spring stiffness (N·m/rad), force −stiffness·(q − springref).
    pub stiffness: f64,
    /// Spring rest angle (rad).
    pub springref: f64,
    /// MuJoCo limit softness (time constant, damping ratio).
    pub solref_limit: [f64; 2],
    /// MuJoCo limit impedance (dmin, dmax, width, midpoint, power).
    pub solimp_limit: [f64; 5],
    /// MuJoCo's joint `margin` (rad, ≥ 0); range-checked only, no backend uses it.
    pub margin: f64,
}

/// A MuJoCo `motor` actuator: torque = gear · clamp(ctrl, ctrlrange).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSpec {
    /// Actuator name.
    pub name: String,
    /// URDF name of the hinge it drives.
    pub joint: String,
    /// Torque per unit control (N·m).
    pub gear: f64,
    /// Whether `ctrlrange` clamps the control.
    pub ctrllimited: bool,
    /// Control range [low, high]; applies only when `ctrllimited`.
    pub ctrlrange: [f64; 2],
}

/// Contact parameters of one geom, as MuJoCo holds them.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Sliding, torsional, rolling friction.
    pub friction: [f64; 3],
    /// Collision type bitmask (MuJoCo's `contype`).
    pub contype: u32,
    /// Collision affinity bitmask: two geoms collide if either's `contype` shares a bit with
    /// the other's `conaffinity`.
    pub conaffinity: u32,
    /// Contact dimensionality (3: normal force and sliding friction).
    pub condim: u32,
    /// Contact softness: (timeconst, dampratio) > 0, or (−stiffness, −damping) ≤ 0.
    pub solref: [f64; 2],
    /// Contact impedance (dmin, dmax, width, midpoint, power).
    pub solimp: [f64; 5],
    /// MuJoCo's contact `margin` (m, ≥ 0); a pair's is the sum of its two geoms'.
    pub margin: f64,
    /// MuJoCo's contact `gap` (m, ≥ 0); a pair's is the sum of its two geoms'.
    pub gap: f64,
}

/// The ground plane.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorSpec {
    /// Geom name of the plane.
    pub name: String,
    /// A point on the plane (m, world frame).
    pub pos: [f64; 3],
    /// Orientation (w, x, y, z); the plane normal is its z axis.
    pub quat: [f64; 4],
    /// MuJoCo plane `size` (x and y half-extents, grid spacing); written to MJCF only.
    pub size: [f64; 3],
    /// Sliding, torsional, rolling friction.
    pub friction: [f64; 3],
    /// Collision type bitmask (MuJoCo's `contype`).
    pub contype: u32,
    /// Collision affinity bitmask: two geoms collide if either's `contype` shares a bit with
    /// the other's `conaffinity`.
    pub conaffinity: u32,
    /// Contact dimensionality (3: normal force and sliding friction).
    pub condim: u32,
    /// Contact softness: (timeconst, dampratio) > 0, or (−stiffness, −damping) ≤ 0.
    pub solref: [f64; 2],
    /// Contact impedance (dmin, dmax, width, midpoint, power).
    pub solimp: [f64; 5],
    /// MuJoCo's contact `margin` (m, ≥ 0); a pair's is the sum of its two geoms'.
    pub margin: f64,
    /// MuJoCo's contact `gap` (m, ≥ 0); a pair's is the sum of its two geoms'.
    pub gap: f64,
}

impl FloorSpec {
    /// The plane's contact parameters, as a robot geom's are held.
    pub fn contact(&self) -> ContactSpec {
        ContactSpec {
            friction: self.friction,
            contype: self.contype,
            conaffinity: self.conaffinity,
            condim: self.condim,
            solref: self.solref,
            solimp: self.solimp,
            margin: self.margin,
            gap: self.gap,
        }
    }
}

/// How the Rapier backend discretises this robot. Defaults are the measured best trade-off
/// per robot (see the book's Fidelity chapter); they can be overridden per world.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierTuning {
    /// Rapier steps per MuJoCo timestep (each of `timestep / substeps` seconds); Euler only.
    #[serde(default = "one")]
    pub substeps: usize,
    /// How the Rapier backend integrates time.
    #[serde(default)]
    pub integrator: RapierIntegrator,
    /// Joint limits under the Euler integrator (RK4 always uses soft limits).
    #[serde(default)]
    pub limits: RapierLimits,
}

/// How the Rapier backend enforces joint limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RapierLimits {
    /// Rapier's rigid velocity-level limit constraints.
    #[default]
    Hard,
    /// MuJoCo's soft limit (solref/solimp) as an explicit joint force.
    Soft,
}

/// Time integration of the Rapier backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RapierIntegrator {
    /// Rapier's own semi-implicit Euler step, `substeps` times per MuJoCo timestep.
    #[default]
    Euler,
    /// MuJoCo's classic 4-stage Runge-Kutta on the generalized coordinates, one step per
    /// MuJoCo timestep, with Rapier's multibody dynamics evaluating the accelerations and
    /// MuJoCo-style soft joint limits. Contact-free planar robots only (the Swimmer).
    Rk4,
}

fn one() -> usize {
    1
}

impl Default for RapierTuning {
    fn default() -> Self {
        Self {
            substeps: 1,
            integrator: RapierIntegrator::Euler,
            limits: RapierLimits::Hard,
        }
    }
}

/// A number in a sidecar outside its range: the element (a dotted path) and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct SidecarFault {
    /// Dotted path of the element, e.g. `joints.<name>.armature`.
    pub element: String,
    /// What is wrong with it.
    pub message: String,
}

fn fault(element: impl Into<String>, message: impl Into<String>) -> SidecarFault {
    SidecarFault {
        element: element.into(),
        message: message.into(),
    }
}

/// `value` finite and within `[min, max]`, else a fault naming `element` and the value.
fn in_range(element: &str, value: f64, min: f64, max: f64) -> Result<(), SidecarFault> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(fault(
            element,
            format!("{value} is outside [{min}, {max}] or not finite"),
        ))
    }
}

/// MuJoCo's solref (time constant and damping ratio, both > 0; or stiffness and damping,
/// both ≤ 0) and solimp (dmin, dmax, midpoint in [0, 1]; width ≥ 0; power ≥ 1). MuJoCo would
/// silently replace mixed-sign solref with its default and clamp solimp; an asset that relies
/// on that is a mistake, so it is refused.
pub fn check_solref_solimp(
    element: &str,
    solref: [f64; 2],
    solimp: [f64; 5],
) -> Result<(), SidecarFault> {
    if solref.iter().any(|x| !x.is_finite()) {
        return Err(fault(
            format!("{element}.solref"),
            format!("{solref:?} is not finite"),
        ));
    }
    if (solref[0] > 0.0) != (solref[1] > 0.0) {
        return Err(fault(
            format!("{element}.solref"),
            format!(
                "{solref:?} mixes signs: give (timeconst, dampratio) > 0 or (-stiffness, -damping) <= 0"
            ),
        ));
    }
    for (k, name) in [(0, "dmin"), (1, "dmax"), (3, "midpoint")] {
        in_range(
            &format!("{element}.solimp[{k}] ({name})"),
            solimp[k],
            0.0,
            1.0,
        )?;
    }
    in_range(
        &format!("{element}.solimp[2] (width)"),
        solimp[2],
        0.0,
        f64::MAX,
    )?;
    in_range(
        &format!("{element}.solimp[4] (power)"),
        solimp[4],
        1.0,
        f64::MAX,
    )?;
    Ok(())
}

fn check_contact(
    element: &str,
    friction: [f64; 3],
    solref: [f64; 2],
    solimp: [f64; 5],
    margin: f64,
    gap: f64,
) -> Result<(), SidecarFault> {
    for (k, f) in friction.iter().enumerate() {
        in_range(&format!("{element}.friction[{k}]"), *f, 0.0, f64::MAX)?;
    }
    check_solref_solimp(element, solref, solimp)?;
    in_range(&format!("{element}.margin"), margin, 0.0, f64::MAX)?;
    in_range(&format!("{element}.gap"), gap, 0.0, f64::MAX)?;
    Ok(())
}

impl Sidecar {
    /// Range checks of every number the model takes from the sidecar (the option block is
    /// checked where the model is built). Names the first element out of range.
    pub fn check_numbers(&self) -> Result<(), SidecarFault> {
        let big = f64::MAX;
        let o = &self.option;
        if o.iterations == 0 {
            return Err(fault("option.iterations", "must be at least 1"));
        }
        in_range("option.tolerance", o.tolerance, 0.0, 1.0)?;
        in_range("option.impratio", o.impratio, 1e-12, big)?;
        if let Some(i) = self.qpos0.iter().position(|x| !x.is_finite()) {
            return Err(fault(format!("qpos0[{i}]"), "not finite"));
        }
        for (i, d) in self.root.dofs.iter().enumerate() {
            let el = format!("root.dofs[{i}]");
            in_range(&format!("{el}.armature"), d.armature, 0.0, big)?;
            in_range(&format!("{el}.damping"), d.damping, 0.0, big)?;
            in_range(&format!("{el}.stiffness"), d.stiffness, 0.0, big)?;
            in_range(&format!("{el}.springref"), d.springref, -big, big)?;
            in_range(&format!("{el}.frictionloss"), d.frictionloss, 0.0, big)?;
            if d.axis
                .is_some_and(|axis| axis.iter().any(|x| !x.is_finite()))
            {
                return Err(fault(format!("{el}.axis"), "not finite"));
            }
        }
        for (name, j) in &self.joints {
            let el = format!("joints.{name}");
            in_range(&format!("{el}.armature"), j.armature, 0.0, big)?;
            in_range(&format!("{el}.stiffness"), j.stiffness, 0.0, big)?;
            in_range(&format!("{el}.springref"), j.springref, -big, big)?;
            in_range(&format!("{el}.margin"), j.margin, 0.0, big)?;
            check_solref_solimp(&format!("{el}.limit"), j.solref_limit, j.solimp_limit)?;
        }
        for (i, a) in self.actuators.iter().enumerate() {
            let el = format!("actuators[{i}] ('{}')", a.name);
            in_range(&format!("{el}.gear"), a.gear, -big, big)?;
            let [lo, hi] = a.ctrlrange;
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(fault(
                    format!("{el}.ctrlrange"),
                    format!("[{lo}, {hi}] must be finite with low <= high"),
                ));
            }
        }
        let f = &self.floor;
        check_contact("floor", f.friction, f.solref, f.solimp, f.margin, f.gap)?;
        if f.pos
            .iter()
            .chain(&f.quat)
            .chain(&f.size)
            .any(|x| !x.is_finite())
        {
            return Err(fault("floor", "pos, quat and size must be finite"));
        }
        // The floor's normal is the quaternion's z axis, rotated as a unit quaternion rotates.
        let norm = f.quat.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-9 {
            return Err(fault(
                "floor.quat",
                format!("must be a unit quaternion (w, x, y, z); its norm is {norm}"),
            ));
        }
        for (name, g) in &self.geoms {
            check_contact(
                &format!("geoms.{name}"),
                g.friction,
                g.solref,
                g.solimp,
                g.margin,
                g.gap,
            )?;
        }
        if self.rapier.substeps == 0 {
            return Err(fault("rapier.substeps", "must be at least 1"));
        }
        Ok(())
    }
}
