//! Contacts of spheres and capsules with the floor plane and with each other, as MuJoCo 3.17
//! generates them (spec §2.3–2.7; `mjc_PlaneSphere`, `mjc_PlaneCapsule`, `mjraw_SphereSphere`,
//! `mjraw_SphereCapsule`, `mjraw_CapsuleCapsule`, `mju_makeFrame`).

use crate::physics::math::{Vec3, add, cross, dot, norm, scale, sub};

/// One contact before the active-row test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneContact {
    /// Signed distance (negative: penetration).
    pub dist: f64,
    /// Midway between the two surfaces along the normal.
    pub pos: Vec3,
    /// Rows: normal (pointing away from the plane, or from the first geom to the second), first
    /// and second tangent.
    pub frame: [Vec3; 3],
}

/// MuJoCo's `mjMINVAL`.
const MIN_VAL: f64 = 1e-15;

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

/// Sphere (centre `c1`, radius `r1`, z axis `z1`) against sphere (`c2`, `r2`, `z2`), as
/// `mjraw_SphereSphere`: the normal points from the first centre to the second; when the centres
/// coincide it is `z1 × z2` (or x when those are parallel). `None` beyond `margin_gap`.
pub fn sphere_sphere(
    (c1, r1, z1): (Vec3, f64, Vec3),
    (c2, r2, z2): (Vec3, f64, Vec3),
    margin_gap: f64,
) -> Option<PlaneContact> {
    let dif = sub(c1, c2);
    let cdist_sqr = dot(dif, dif);
    let min_dist = margin_gap + r1 + r2;
    if cdist_sqr > min_dist * min_dist {
        return None;
    }
    let dist = cdist_sqr.sqrt() - r1 - r2;
    let between = sub(c2, c1);
    let normal = if norm(between) < MIN_VAL {
        normalized_or_x(cross(z1, z2))
    } else {
        normalized_or_x(between)
    };
    Some(PlaneContact {
        dist,
        pos: add(c1, scale(normal, r1 + dist / 2.0)),
        frame: contact_frame(normal, None),
    })
}

/// Sphere (`c1`, `r1`, z axis `z1`) against a capsule (centre `c2`, unit axis `a2`, radius
/// `r2`, half-length `half2`), as `mjraw_SphereCapsule`: the sphere against the nearest point
/// of the capsule's segment.
pub fn sphere_capsule(
    sphere: (Vec3, f64, Vec3),
    (c2, a2, r2, half2): (Vec3, Vec3, f64, f64),
    margin_gap: f64,
) -> Option<PlaneContact> {
    let x = dot(a2, sub(sphere.0, c2)).clamp(-half2, half2);
    sphere_sphere(sphere, (add(c2, scale(a2, x)), r2, a2), margin_gap)
}

/// Capsule against capsule (each: centre, unit axis, radius, half-length), as
/// `mjraw_CapsuleCapsule`: the spheres at the nearest points of the two segments; near-parallel
/// axes test the segments' ends against each other and keep the first two contacts found.
pub fn capsule_capsule(
    (c1, a1, r1, half1): (Vec3, Vec3, f64, f64),
    (c2, a2, r2, half2): (Vec3, Vec3, f64, f64),
    margin_gap: f64,
) -> [Option<PlaneContact>; 2] {
    let (axis1, axis2) = (scale(a1, half1), scale(a2, half2));
    let dif = sub(c1, c2);
    let ma = dot(axis1, axis1);
    let mb = -dot(axis1, axis2);
    let mc = dot(axis2, axis2);
    let u = -dot(axis1, dif);
    let v = dot(axis2, dif);
    let det = ma * mc - mb * mb;
    let test = |x1: f64, x2: f64| {
        sphere_sphere(
            (add(c1, scale(axis1, x1)), r1, a1),
            (add(c2, scale(axis2, x2)), r2, a2),
            margin_gap,
        )
    };
    if det.abs() >= MIN_VAL {
        let (mut x1, mut x2) = ((mc * u - mb * v) / det, (ma * v - mb * u) / det);
        if x1 > 1.0 {
            x1 = 1.0;
            x2 = (v - mb) / mc;
        } else if x1 < -1.0 {
            x1 = -1.0;
            x2 = (v + mb) / mc;
        }
        if x2 > 1.0 {
            x2 = 1.0;
            x1 = ((u - mb) / ma).clamp(-1.0, 1.0);
        } else if x2 < -1.0 {
            x2 = -1.0;
            x1 = ((u + mb) / ma).clamp(-1.0, 1.0);
        }
        return [test(x1, x2), None];
    }
    // Parallel: each end of the first against the second, then each end of the second.
    let ends = [
        (1.0, ((v - mb) / mc).clamp(-1.0, 1.0)),
        (-1.0, ((v + mb) / mc).clamp(-1.0, 1.0)),
        (((u - mb) / ma).clamp(-1.0, 1.0), 1.0),
        (((u + mb) / ma).clamp(-1.0, 1.0), -1.0),
    ];
    let mut found = [None, None];
    let mut n = 0;
    for (x1, x2) in ends {
        if n == 2 {
            break;
        }
        if let Some(c) = test(x1, x2) {
            found[n] = Some(c);
            n += 1;
        }
    }
    found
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
    fn spheres_touch_along_the_line_of_centres() {
        let z = [0.0, 0.0, 1.0];
        let c = sphere_sphere(([0.0; 3], 0.1, z), ([0.15, 0.0, 0.0], 0.1, z), 0.0).unwrap();
        assert!((c.dist + 0.05).abs() < 1e-15);
        assert_eq!(c.frame[0], [1.0, 0.0, 0.0]);
        assert!((c.pos[0] - 0.075).abs() < 1e-15);
        assert!(sphere_sphere(([0.0; 3], 0.1, z), ([0.25, 0.0, 0.0], 0.1, z), 0.04).is_none());
        // Coincident centres: the normal is z1 × z2.
        let c = sphere_sphere(([0.0; 3], 0.1, z), ([0.0; 3], 0.1, [1.0, 0.0, 0.0]), 0.0).unwrap();
        assert_eq!(c.frame[0], [0.0, 1.0, 0.0]);
    }

    #[test]
    fn crossing_capsules_meet_at_their_nearest_points() {
        // Axes x at height 0 and y at height 0.15: nearest points (0, 0, 0) and (0, 0, 0.15).
        let first = ([0.0; 3], [1.0, 0.0, 0.0], 0.1, 0.5);
        let second = ([0.0, 0.0, 0.15], [0.0, 1.0, 0.0], 0.1, 0.5);
        let [c, none] = capsule_capsule(first, second, 0.0);
        let c = c.unwrap();
        assert!(none.is_none());
        assert!((c.dist + 0.05).abs() < 1e-15);
        assert_eq!(c.frame[0], [0.0, 0.0, 1.0]);
        // Beyond the end of the second segment the nearest point is clipped to its end.
        let far = ([0.0, 0.9, 0.15], [0.0, 1.0, 0.0], 0.1, 0.5);
        let [c, _] = capsule_capsule(first, far, 0.0);
        assert!(c.is_none(), "0.4 m apart along y");
        // Parallel capsules side by side: two contacts, one per end.
        let beside = ([0.0, 0.15, 0.0], [1.0, 0.0, 0.0], 0.1, 0.5);
        let [a, b] = capsule_capsule(first, beside, 0.0);
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!((a.pos[0] - 0.5).abs() < 1e-12 && (b.pos[0] + 0.5).abs() < 1e-12);
        assert!((a.dist + 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_sphere_meets_the_nearest_point_of_a_capsule_segment() {
        let capsule = ([0.0; 3], [0.0, 0.0, 1.0], 0.05, 0.2);
        let c = sphere_capsule(([0.1, 0.0, 0.1], 0.06, [0.0, 0.0, 1.0]), capsule, 0.0).unwrap();
        // The segment's nearest point is (0, 0, 0.1); the normal points from the sphere to it.
        assert_eq!(c.frame[0], [-1.0, 0.0, 0.0]);
        assert!((c.dist + 0.01).abs() < 1e-15);
        let c = sphere_capsule(([0.0, 0.0, 0.3], 0.06, [0.0, 0.0, 1.0]), capsule, 0.0).unwrap();
        assert_eq!(
            c.frame[0],
            [0.0, 0.0, -1.0],
            "past the end: against the end cap"
        );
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
