//! MuJoCo's inertia-box fluid model (`mj_inertiaBoxFluidModel` in `engine_passive.c`).
//!
//! Each body is replaced by the box with the same mass and principal inertia; it feels a
//! viscous (Stokes) force and torque and a quadratic drag, computed from its COM velocity in the
//! principal-inertia frame, with zero wind. The Swimmer swims only because of these forces.

use super::math::Vec3;

/// Fluid parameters of one body, precomputed from its mass and principal inertia.
#[derive(Debug, Clone, Copy)]
pub struct InertiaBox {
    /// Full side lengths of the equivalent box along the principal axes.
    pub size: Vec3,
}

impl InertiaBox {
    /// `None` for massless bodies (MuJoCo skips them too).
    pub fn new(mass: f64, principal_inertia: Vec3) -> Option<Self> {
        if mass < 1e-15 {
            return None;
        }
        let [i0, i1, i2] = principal_inertia;
        let side = |a: f64, b: f64, c: f64| ((a + b - c).max(1e-15) / mass * 6.0).sqrt();
        Some(Self {
            size: [side(i1, i2, i0), side(i0, i2, i1), side(i0, i1, i2)],
        })
    }

    /// Force and torque on the body, in the principal frame, for a COM linear velocity `v` and
    /// angular velocity `w` given in that frame.
    pub fn wrench(&self, v: Vec3, w: Vec3, density: f64, viscosity: f64) -> (Vec3, Vec3) {
        let b = self.size;
        let mut force = [0.0; 3];
        let mut torque = [0.0; 3];
        if viscosity > 0.0 {
            let d = (b[0] + b[1] + b[2]) / 3.0;
            for i in 0..3 {
                torque[i] -= std::f64::consts::PI * d * d * d * viscosity * w[i];
                force[i] -= 3.0 * std::f64::consts::PI * d * viscosity * v[i];
            }
        }
        if density > 0.0 {
            for i in 0..3 {
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                force[i] -= 0.5 * density * b[j] * b[k] * v[i].abs() * v[i];
                torque[i] -=
                    density * b[i] * (b[j].powi(4) + b[k].powi(4)) * w[i].abs() * w[i] / 64.0;
            }
        }
        (force, torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swimmer_box_size_matches_mujoco() {
        // envs.md §5.2: mass 35.604717, inertia (3.917566, 3.917566, 0.173835) -> b = (0.171155, 0.171155, 1.136248).
        let b = InertiaBox::new(35.604717, [0.173835, 3.917566, 3.917566]).unwrap();
        assert!((b.size[0] - 1.136248).abs() < 1e-5, "{:?}", b.size);
        assert!((b.size[1] - 0.171155).abs() < 1e-5);
    }

    #[test]
    fn drag_opposes_motion() {
        let b = InertiaBox::new(1.0, [0.1, 0.1, 0.1]).unwrap();
        let (f, t) = b.wrench([1.0, -2.0, 0.5], [0.3, 0.0, -1.0], 4000.0, 0.1);
        assert!(f[0] < 0.0 && f[1] > 0.0 && f[2] < 0.0);
        assert!(t[0] < 0.0 && t[1] == 0.0 && t[2] > 0.0);
    }
}
