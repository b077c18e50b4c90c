//! MuJoCo's per-body quantities that Gymnasium's Humanoid-v4 observes: `xipos`, `cinert`,
//! `cvel`, `cfrc_ext`, and `qfrc_actuator`, as `mj_step` leaves them in `mjData`.
//!
//! "As `mj_step` leaves them" matters: MuJoCo computes them in its last forward evaluation of a
//! step, which under RK4 is the fourth stage's (`X + h·k₃`), not at the state the step ends in;
//! Gymnasium's observation and its mass-centre velocity read them there, one stage stale. The
//! com-based quantities are taken about `subtree_com` of the body's root (one tree here: the
//! robot's centre of mass) and `cfrc_ext` is what `mj_rnePostConstraint` (which Gymnasium calls
//! after every `mj_step`) makes of that evaluation's contact forces.

use super::math::{self as m, Vec3};

/// The quantities of every MuJoCo body, world first (MuJoCo's body order: row 0 is the world
/// body, all zeros, then the model's bodies, `RobotModel::bodies`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BodyQuantities {
    /// Centre of mass in world coordinates (`xipos`).
    pub xipos: Vec<Vec3>,
    /// Mass (`body_mass`).
    pub mass: Vec<f64>,
    /// `(I_xx, I_yy, I_zz, I_xy, I_xz, I_yz, m·d_x, m·d_y, m·d_z, m)`: the inertia about the
    /// root's subtree COM in world axes, `d` the COM's offset from it (`cinert`).
    pub cinert: Vec<[f64; 10]>,
    /// `(ω, v)`: angular velocity and the velocity of the root's subtree COM moving with the
    /// body, world axes (`cvel`).
    pub cvel: Vec<[f64; 6]>,
    /// `(torque, force)` of the contacts on the body, torque about the root's subtree COM,
    /// world axes (`cfrc_ext`).
    pub cfrc_ext: Vec<[f64; 6]>,
    /// Actuator force per dof (`qfrc_actuator`).
    pub qfrc_actuator: Vec<f64>,
}

impl BodyQuantities {
    /// Gymnasium's `mass_center`: `Σ m·xipos / Σ m` (the world body weighs nothing).
    pub fn mass_centre(&self) -> Vec3 {
        let total: f64 = self.mass.iter().sum();
        let mut c = [0.0; 3];
        for (m, p) in self.mass.iter().zip(&self.xipos) {
            for k in 0..3 {
                c[k] += m * p[k];
            }
        }
        c.map(|x| x / total)
    }
}

/// MuJoCo's `mju_inertCom`: the `cinert` row of a body of principal moments `inert` whose
/// principal axes are the columns of `mat` (row-major, `ximat`), mass `mass`, COM at `dif` from
/// the reference point.
pub fn inert_com(inert: Vec3, mat: &[[f64; 3]; 3], dif: Vec3, mass: f64) -> [f64; 10] {
    let mat = [
        mat[0][0], mat[0][1], mat[0][2], mat[1][0], mat[1][1], mat[1][2], mat[2][0], mat[2][1],
        mat[2][2],
    ];
    // tmp = diag(inert) · matᵀ
    let tmp = [
        mat[0] * inert[0],
        mat[3] * inert[0],
        mat[6] * inert[0],
        mat[1] * inert[1],
        mat[4] * inert[1],
        mat[7] * inert[1],
        mat[2] * inert[2],
        mat[5] * inert[2],
        mat[8] * inert[2],
    ];
    let mut res = [0.0; 10];
    res[0] = mat[0] * tmp[0] + mat[1] * tmp[3] + mat[2] * tmp[6];
    res[1] = mat[3] * tmp[1] + mat[4] * tmp[4] + mat[5] * tmp[7];
    res[2] = mat[6] * tmp[2] + mat[7] * tmp[5] + mat[8] * tmp[8];
    res[3] = mat[0] * tmp[1] + mat[1] * tmp[4] + mat[2] * tmp[7];
    res[4] = mat[0] * tmp[2] + mat[1] * tmp[5] + mat[2] * tmp[8];
    res[5] = mat[3] * tmp[2] + mat[4] * tmp[5] + mat[5] * tmp[8];
    // The parallel-axis term, −m [d]ₓ².
    res[0] += mass * (dif[1] * dif[1] + dif[2] * dif[2]);
    res[1] += mass * (dif[0] * dif[0] + dif[2] * dif[2]);
    res[2] += mass * (dif[0] * dif[0] + dif[1] * dif[1]);
    res[3] -= mass * dif[0] * dif[1];
    res[4] -= mass * dif[0] * dif[2];
    res[5] -= mass * dif[1] * dif[2];
    res[6] = mass * dif[0];
    res[7] = mass * dif[1];
    res[8] = mass * dif[2];
    res[9] = mass;
    res
}

/// A contact's `(torque, force)` about `com`: the force `f` (world) acting at `pos`.
pub fn com_wrench(f: Vec3, pos: Vec3, com: Vec3) -> [f64; 6] {
    let t = m::cross(m::sub(pos, com), f);
    [t[0], t[1], t[2], f[0], f[1], f[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit-mass point-like body (no own inertia) at offset d: the parallel-axis inertia
    /// `m (|d|² I − d dᵀ)`, first moment `m d`.
    #[test]
    fn inert_com_is_the_parallel_axis_theorem_for_a_point_mass() {
        let eye = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let d = [0.3, -0.2, 0.5];
        let r = inert_com([0.0; 3], &eye, d, 2.0);
        let dd = 0.09 + 0.04 + 0.25;
        let want = [
            2.0 * (dd - 0.09),
            2.0 * (dd - 0.04),
            2.0 * (dd - 0.25),
            -2.0 * (0.3 * -0.2),
            -2.0 * (0.3 * 0.5),
            -2.0 * (-0.2 * 0.5),
            0.6,
            -0.4,
            1.0,
            2.0,
        ];
        for (a, b) in r.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{r:?}");
        }
        // A body at the reference point: its principal moments, rotated.
        let rot_z = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let r = inert_com([1.0, 2.0, 3.0], &rot_z, [0.0; 3], 1.0);
        assert_eq!(&r[..6], &[2.0, 1.0, 3.0, 0.0, 0.0, 0.0]);
    }
}
