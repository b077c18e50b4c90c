//! Plane contacts of spheres and capsules, as MuJoCo 3.17 generates them (spec §2.3–2.5;
//! `mjc_PlaneSphere`, `mjc_PlaneCapsule`, `mju_makeFrame`).

use crate::physics::math::{Vec3, add, cross, dot, norm, scale, sub};

/// One plane contact before the active-row test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneContact {
    /// Signed distance (negative: penetration).
    pub dist: f64,
    /// Midway between the sphere's lowest point and the plane.
    pub pos: Vec3,
    /// Rows: normal (pointing away from the plane), first and second tangent.
    pub frame: [Vec3; 3],
}

/// Sphere of centre `c`, radius `r` against the plane through `p` with unit normal `n`; `None`
/// beyond `margin_gap` (the pair's margin + gap).
pub fn plane_sphere(
    p: Vec3,
    n: Vec3,
    c: Vec3,
    r: f64,
    margin_gap: f64,
    hint: Option<Vec3>,
) -> Option<PlaneContact> {
    let cdist = dot(sub(c, p), n);
    if cdist > margin_gap + r {
        return None;
    }
    let dist = cdist - r;
    Some(PlaneContact {
        dist,
        pos: sub(c, scale(n, r + 0.5 * dist)),
        frame: contact_frame(n, hint),
    })
}

/// Capsule (centre `c`, unit axis `a`, radius `r`, half-length `half`) against the plane: the
/// two end-cap spheres, `+axis` end first, each with the axis as tangent hint. 0–2 contacts.
pub fn plane_capsule(
    p: Vec3,
    n: Vec3,
    c: Vec3,
    a: Vec3,
    r: f64,
    half: f64,
    margin_gap: f64,
) -> [Option<PlaneContact>; 2] {
    [
        plane_sphere(p, n, add(c, scale(a, half)), r, margin_gap, Some(a)),
        plane_sphere(p, n, sub(c, scale(a, half)), r, margin_gap, Some(a)),
    ]
}

fn normalized_or_x(v: Vec3) -> Vec3 {
    let l = norm(v);
    if l < 1e-15 {
        [1.0, 0.0, 0.0]
    } else {
        scale(v, 1.0 / l)
    }
}

/// MuJoCo's contact frame from a normal and an optional tangent hint: the hint projected on the
/// tangent plane (world y, or z when the normal is near y, without one); `t2 = n × t1`.
pub fn contact_frame(normal: Vec3, hint: Option<Vec3>) -> [Vec3; 3] {
    let n = normalized_or_x(normal);
    let t = match hint {
        Some(h) if dot(h, h) >= 0.25 => h,
        _ => {
            if -0.5 < n[1] && n[1] < 0.5 {
                [0.0, 1.0, 0.0]
            } else {
                [0.0, 0.0, 1.0]
            }
        }
    };
    let t1 = normalized_or_x(sub(t, scale(n, dot(n, t))));
    [n, t1, cross(n, t1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_contact_matches_the_spec() {
        let up = [0.0, 0.0, 1.0];
        let c = plane_sphere([0.0; 3], up, [0.3, 0.1, 0.05], 0.1, 0.0, None).unwrap();
        assert!((c.dist + 0.05).abs() < 1e-15);
        assert!((c.pos[2] - (-0.025)).abs() < 1e-15);
        assert_eq!(c.frame, [up, [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]);
        assert!(plane_sphere([0.0; 3], up, [0.0, 0.0, 0.2], 0.1, 0.05, None).is_none());
        // Within margin + gap it is detected, with a positive distance.
        let c = plane_sphere([0.0; 3], up, [0.0, 0.0, 0.12], 0.1, 0.03, None).unwrap();
        assert!((c.dist - 0.02).abs() < 1e-15);
    }

    #[test]
    fn capsule_frame_follows_its_axis() {
        // vectors_3.17.0.txt, HalfCheetah ffoot: axis toward −x gives t1 = (−1, 0, 0).
        let up = [0.0, 0.0, 1.0];
        let a = [-0.8, 0.0, -0.6];
        let [first, second] = plane_capsule([0.0; 3], up, [0.0, 0.0, 0.05], a, 0.046, 0.1, 0.1);
        let (first, second) = (first.unwrap(), second.unwrap());
        assert_eq!(first.frame[1], [-1.0, 0.0, 0.0]);
        assert_eq!(first.frame[2], [0.0, -1.0, 0.0]);
        assert!(first.dist < second.dist, "the +axis end points down here");
    }
}
