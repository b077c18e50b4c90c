//! MuJoCo's soft-constraint parameters: solref/solimp sanitising, the impedance `d(r)` and the
//! stiffness/damping `K`, `B` of the reference acceleration (spec §4.1–4.3; MuJoCo's
//! `getsolparam`, `getimpedance`, `mj_makeImpedance`).

/// MuJoCo's `mjMINVAL`.
pub const MIN_VAL: f64 = 1e-15;
/// MuJoCo's `mjMINIMP` / `mjMAXIMP`: the impedance is kept inside this interval.
pub const MIN_IMP: f64 = 1e-4;
/// MuJoCo's `mjMAXIMP`, the upper end of the impedance interval.
pub const MAX_IMP: f64 = 0.9999;

/// Solver parameters of one constraint row after MuJoCo's per-step sanitising.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolParams {
    /// (timeconst, dampratio) when both are positive, (−stiffness, −damping) when both are
    /// non-positive ("direct" format).
    pub solref: [f64; 2],
    /// (dmin, dmax, width, midpoint, power).
    pub solimp: [f64; 5],
}

impl SolParams {
    /// MuJoCo's sanitising: mixed solref signs fall back to the default (0.02, 1); a positive
    /// time constant is floored at two timesteps ("refsafe"); impedances are clamped to
    /// [1e-4, 0.9999], the width to ≥ 0 and the power to ≥ 1.
    pub fn sanitized(solref: [f64; 2], solimp: [f64; 5], timestep: f64) -> Self {
        let mut solref = solref;
        if (solref[0] > 0.0) != (solref[1] > 0.0) {
            solref = [0.02, 1.0];
        }
        if solref[0] > 0.0 {
            solref[0] = solref[0].max(2.0 * timestep);
        }
        let mut solimp = solimp;
        for k in [0, 1, 3] {
            solimp[k] = solimp[k].clamp(MIN_IMP, MAX_IMP);
        }
        solimp[2] = solimp[2].max(0.0);
        solimp[4] = solimp[4].max(1.0);
        Self { solref, solimp }
    }

    /// The impedance `d` at violation `r = pos − margin` (only |r| matters).
    pub fn impedance(&self, r: f64) -> f64 {
        let [d0, dmax, width, mid, power] = self.solimp;
        if d0 == dmax || width <= MIN_VAL {
            return 0.5 * (d0 + dmax);
        }
        let x = r.abs() / width;
        if x >= 1.0 {
            return dmax;
        }
        if x == 0.0 {
            return d0;
        }
        let y = if power == 1.0 {
            x
        } else if x <= mid {
            x.powf(power) / mid.powf(power - 1.0)
        } else {
            1.0 - (1.0 - x).powf(power) / (1.0 - mid).powf(power - 1.0)
        };
        d0 + y * (dmax - d0)
    }

    /// Stiffness `K` and damping `B` of the reference acceleration `aref = −B·v − K·d·r`.
    /// Each is chosen by the sign of its own solref entry, as MuJoCo does.
    pub fn stiffness_damping(&self) -> (f64, f64) {
        let dmax = self.solimp[1];
        let [a, b] = self.solref;
        let k = if a > 0.0 {
            1.0 / (dmax * dmax * a * a * b * b).max(MIN_VAL)
        } else {
            -a / (dmax * dmax).max(MIN_VAL)
        };
        let damping = if b > 0.0 {
            2.0 / (dmax * a).max(MIN_VAL)
        } else {
            -b / dmax.max(MIN_VAL)
        };
        (k, damping)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halfcheetah_values_from_the_spec() {
        // solimp (0, 0.8, 0.01, 0.5, 2): d0 clamps to 1e-4; K = 3906.25, B = 125 at solref (0.02, 1).
        let p = SolParams::sanitized([0.02, 1.0], [0.0, 0.8, 0.01, 0.5, 2.0], 0.01);
        assert_eq!(p.solimp[0], 1e-4);
        let (k, b) = p.stiffness_damping();
        assert!((k - 3906.25).abs() < 1e-9 && (b - 125.0).abs() < 1e-12);
        // vectors_3.17.0.txt, HalfCheetah contact 0: dist −0.005100610887785073 → d 0.41598378926110313.
        let d = p.impedance(-0.005100610887785073);
        assert!((d - 0.41598378926110313).abs() < 1e-15, "{d}");
        // Contact 1 (first branch of the sigmoid): d 0.012830399834176049.
        let d = p.impedance(-0.0008920479013586058);
        assert!((d - 0.012830399834176049).abs() < 1e-15, "{d}");
        assert_eq!(p.impedance(-0.05), 0.8);
        assert_eq!(p.impedance(0.0), 1e-4);
    }

    #[test]
    fn ant_values_and_sanitising() {
        let p = SolParams::sanitized([0.02, 1.0], [0.9, 0.95, 0.001, 0.5, 2.0], 0.01);
        let (k, b) = p.stiffness_damping();
        assert!((k - 2770.083102493075).abs() < 1e-9, "{k}");
        assert!((b - 105.26315789473685).abs() < 1e-9, "{b}");
        // refsafe: a time constant below two timesteps is raised to it.
        let p = SolParams::sanitized([0.01, 1.0], [0.9, 0.95, 0.001, 0.5, 2.0], 0.015);
        assert_eq!(p.solref[0], 0.03);
        // mixed signs fall back to the default; direct format keeps its values.
        assert_eq!(
            SolParams::sanitized([-1.0, 1.0], p.solimp, 0.01).solref,
            [0.02, 1.0]
        );
        let d = SolParams::sanitized([-4000.0, -90.0], p.solimp, 0.01);
        let (k, b) = d.stiffness_damping();
        assert!((k - 4000.0 / 0.9025).abs() < 1e-9 && (b - 90.0 / 0.95).abs() < 1e-9);
        // equal dmin and dmax: the mean, whatever the violation.
        let flat = SolParams::sanitized([0.02, 1.0], [0.9, 0.9, 0.01, 0.5, 2.0], 0.01);
        assert_eq!(flat.impedance(-0.5), 0.9);
    }
}
