//! Minimal engine-independent rigid-body math on plain arrays.
//!
//! The model layer stores poses as `[f64; 3]` positions and MuJoCo-convention quaternions
//! `[w, x, y, z]`, so that it does not depend on any physics engine's math types.

/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A unit quaternion, scalar first (MuJoCo's convention).
pub type Quat = [f64; 4];

/// The identity rotation.
pub const QUAT_IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// A rigid transform: rotation then translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Origin of the frame in the parent frame.
    pub pos: Vec3,
    /// Orientation of the frame in the parent frame (unit, `[w, x, y, z]`).
    pub quat: Quat,
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        pos: [0.0; 3],
        quat: QUAT_IDENTITY,
    };

    /// `self * other`: `other` expressed in `self`'s parent frame.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            pos: add(self.pos, quat_rotate(self.quat, other.pos)),
            quat: quat_mul(self.quat, other.quat),
        }
    }

    /// Maps a point from this frame to the parent frame.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        add(self.pos, quat_rotate(self.quat, p))
    }
}

/// `a + b`.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s · a`.
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a · b`.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a × b`.
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean length `‖a‖`.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// Hamilton product `a b` (the rotation `b`, then `a`).
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Conjugate `q*`: the inverse rotation of a unit quaternion.
pub fn quat_conj(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `q / ‖q‖` (NaN for a zero quaternion).
pub fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Rotates `v` by the unit quaternion `q` (`q v q*`), as MuJoCo's `mju_rotVecQuat` evaluates
/// it: `t = w v + u × v`, then `v + 2 u × t` (15 products instead of two quaternion products'
/// 32; the same rotation for a unit `q`).
pub fn quat_rotate(q: Quat, v: Vec3) -> Vec3 {
    let [w, x, y, z] = q;
    let t = [
        w * v[0] + y * v[2] - z * v[1],
        w * v[1] + z * v[0] - x * v[2],
        w * v[2] + x * v[1] - y * v[0],
    ];
    [
        v[0] + 2.0 * (y * t[2] - z * t[1]),
        v[1] + 2.0 * (z * t[0] - x * t[2]),
        v[2] + 2.0 * (x * t[1] - y * t[0]),
    ]
}

/// URDF roll-pitch-yaw (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)) to a quaternion.
pub fn quat_from_rpy(rpy: Vec3) -> Quat {
    let (sr, cr) = (rpy[0] * 0.5).sin_cos();
    let (sp, cp) = (rpy[1] * 0.5).sin_cos();
    let (sy, cy) = (rpy[2] * 0.5).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Rotation of `angle` about the unit vector `axis`.
pub fn quat_from_axis_angle(axis: Vec3, angle: f64) -> Quat {
    let (s, c) = (angle * 0.5).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}

/// The third column of the rotation matrix: where the local z axis points.
pub fn quat_z_axis(q: Quat) -> Vec3 {
    quat_rotate(q, [0.0, 0.0, 1.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trip_matches_rotation() {
        let q = quat_from_rpy([0.3, -0.4, 1.2]);
        let manual = quat_mul(
            quat_from_axis_angle([0.0, 0.0, 1.0], 1.2),
            quat_mul(
                quat_from_axis_angle([0.0, 1.0, 0.0], -0.4),
                quat_from_axis_angle([1.0, 0.0, 0.0], 0.3),
            ),
        );
        for i in 0..4 {
            assert!((q[i] - manual[i]).abs() < 1e-15);
        }
        let v = quat_rotate(q, [1.0, 2.0, 3.0]);
        assert!((norm(v) - 14f64.sqrt()).abs() < 1e-14);
    }
}
