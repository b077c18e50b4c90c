//! MuJoCo's RK4 integrator on top of Rapier's multibody dynamics.
//!
//! MuJoCo integrates the Swimmer with classic 4-stage Runge-Kutta at h = 0.01; Rapier's own
//! step is first-order semi-implicit Euler, whose error against MuJoCo halves only when the step
//! halves (rapier-spike.md §5). Here Rapier evaluates the dynamics and this module does the
//! time stepping: the acceleration at a state is read from one Rapier step of `PROBE_DT`
//! (`a = (v⁺ − v)/PROBE_DT`, exact up to O(PROBE_DT)), and the four stages are combined as
//! MuJoCo's `mj_RungeKutta` does.
//!
//! Joint limits cannot go through Rapier's velocity-level limit constraints here (their
//! position-correction bias divided by a tiny step is meaningless), so they are MuJoCo's soft
//! constraints: with unconstrained acceleration `a0`, `A = J M⁻¹ Jᵀ` (M⁻¹ columns probed from
//! Rapier; the dynamics are affine in the joint torques), impedance `d` from `solimp` and
//! MuJoCo's regulariser `R = (1 − d)/d · dof_invweight0`, the limit forces solve
//! `(A + R) f = a_ref − J a0, f ≥ 0` with `a_ref = −b·J v − k·d·r`, `b = 2/(dmax·τ)`,
//! `k = 1/(dmax²·τ²·ζ²)` (MuJoCo's constraint model, solved exactly for these few rows).

use super::RapierBackend;
use crate::physics::model::RobotModel;

/// Step used to read accelerations off Rapier.
const PROBE_DT: f64 = 1e-6;

#[derive(Debug, Clone)]
pub(super) struct SoftLimit {
    hinge: usize,
    qpos: usize,
    qvel: usize,
    range: [f64; 2],
    inv_weight: f64,
    /// (timeconst, dampratio) with MuJoCo's `refsafe` floor of two timesteps.
    solref: [f64; 2],
    solimp: [f64; 5],
}

pub(super) fn soft_limits(model: &RobotModel) -> Vec<SoftLimit> {
    model
        .joints
        .iter()
        .enumerate()
        .filter_map(|(h, j)| {
            j.limit.map(|range| SoftLimit {
                hinge: h,
                qpos: j.qpos_index,
                qvel: j.qvel_index,
                range,
                inv_weight: 1.0,
                solref: [
                    j.solref_limit[0].max(2.0 * model.options.timestep),
                    j.solref_limit[1],
                ],
                solimp: j.solimp_limit,
            })
        })
        .collect()
}

/// MuJoCo's impedance `d(r)` for a violation depth `r ≥ 0` (`mju_impedance` shape).
fn impedance(solimp: &[f64; 5], r: f64) -> f64 {
    let [dmin, dmax, width, mid, power] = *solimp;
    let x = r / width.max(1e-12);
    if x >= 1.0 || width <= 1e-12 {
        return dmax;
    }
    let y = if x <= mid {
        x.powf(power) / mid.powf(power - 1.0)
    } else {
        1.0 - (1.0 - x).powf(power) / (1.0 - mid).powf(power - 1.0)
    };
    (dmin + y * (dmax - dmin)).clamp(1e-4, 0.9999)
}

impl RapierBackend {
    /// Euler with soft limits: MuJoCo's limit force for the current state, applied explicitly
    /// (the reference acceleration through `(A + R)⁻¹`, the unconstrained part neglected).
    pub(super) fn explicit_limit_torques(
        &self,
        angles: &[f64],
        vel: impl Fn(usize) -> f64,
        out: &mut [f64],
    ) {
        for l in &self.soft_limits {
            let q = angles[l.hinge];
            let qd = vel(l.hinge);
            for (dist, jac) in [(q - l.range[0], 1.0), (l.range[1] - q, -1.0)] {
                if dist >= 0.0 {
                    continue;
                }
                let d = impedance(&l.solimp, -dist);
                let [tc, zeta] = l.solref;
                let dmax = l.solimp[1];
                let b = 2.0 / (dmax * tc);
                let k = 1.0 / (dmax * dmax * tc * tc * zeta * zeta);
                let aref = -b * jac * qd - k * d * dist;
                let r = (1.0 - d) / d * l.inv_weight;
                let f = (aref / (l.inv_weight + r)).max(0.0);
                out[l.hinge] += jac * f;
            }
        }
    }

    /// MuJoCo's `dof_invweight0` of every limited hinge: `(M⁻¹)_jj` at the current state
    /// (called at qpos0), probed from Rapier.
    pub(super) fn measure_limit_weights(&mut self) {
        let nq = self.model.nq();
        let nv = self.model.nv();
        let mut q = vec![0.0; nq];
        let mut v = vec![0.0; nv];
        crate::physics::PhysicsBackend::get_state(self, &mut q, &mut v);
        let base = self.hinge_torque.clone();
        self.hinge_torque.iter_mut().for_each(|t| *t = 0.0);
        let a0 = self.unconstrained_acceleration(&q, &v);
        for i in 0..self.soft_limits.len() {
            let (h, qv) = (self.soft_limits[i].hinge, self.soft_limits[i].qvel);
            self.hinge_torque[h] = 1.0;
            let a = self.unconstrained_acceleration(&q, &v);
            self.hinge_torque[h] = 0.0;
            self.soft_limits[i].inv_weight = (a[qv] - a0[qv]).max(1e-12);
        }
        self.hinge_torque = base;
        self.apply_state(&q, &v);
    }

    /// Joint accelerations at `(q, v)` with the current actuator torques.
    fn unconstrained_acceleration(&mut self, q: &[f64], v: &[f64]) -> Vec<f64> {
        self.apply_state(q, v);
        let dt = self.world.integration_parameters.dt;
        self.world.integration_parameters.dt = PROBE_DT;
        self.substep();
        self.world.integration_parameters.dt = dt;
        let mut q1 = vec![0.0; q.len()];
        let mut v1 = vec![0.0; v.len()];
        crate::physics::PhysicsBackend::get_state(self, &mut q1, &mut v1);
        v1.iter().zip(v).map(|(a, b)| (a - b) / PROBE_DT).collect()
    }

    /// Accelerations including the soft joint limits.
    fn acceleration(&mut self, q: &[f64], v: &[f64]) -> Vec<f64> {
        let a0 = self.unconstrained_acceleration(q, v);
        // Violated limits: (limit, jacobian sign, violation depth).
        let mut rows: Vec<(usize, f64, f64)> = Vec::new();
        for (i, l) in self.soft_limits.iter().enumerate() {
            for (dist, jac) in [
                (q[l.qpos] - l.range[0], 1.0),
                (l.range[1] - q[l.qpos], -1.0),
            ] {
                if dist < 0.0 {
                    rows.push((i, jac, dist));
                }
            }
        }
        if rows.is_empty() {
            return a0;
        }
        // Column of M⁻¹ for each row's joint: acceleration is affine in the joint torques.
        let base = self.hinge_torque.clone();
        let mut cols = Vec::with_capacity(rows.len());
        for &(i, _, _) in &rows {
            let h = self.soft_limits[i].hinge;
            self.hinge_torque[h] += 1.0;
            let a = self.unconstrained_acceleration(q, v);
            self.hinge_torque[h] = base[h];
            cols.push(a.iter().zip(&a0).map(|(x, y)| x - y).collect::<Vec<f64>>());
        }
        let n = rows.len();
        let mut aref = vec![0.0; n];
        let mut reg = vec![0.0; n];
        let mut a_con = vec![0.0; n];
        for (r, &(i, jac, dist)) in rows.iter().enumerate() {
            let l = &self.soft_limits[i];
            let d = impedance(&l.solimp, -dist);
            let [tc, zeta] = l.solref;
            let dmax = l.solimp[1];
            let b = 2.0 / (dmax * tc);
            let k = 1.0 / (dmax * dmax * tc * tc * zeta * zeta);
            aref[r] = -b * jac * v[l.qvel] - k * d * dist;
            reg[r] = (1.0 - d) / d * l.inv_weight;
            a_con[r] = jac * a0[l.qvel];
        }
        // A[r][c] = J_r M⁻¹ J_cᵀ; projected Gauss-Seidel on (A + R) f = aref − J a0, f ≥ 0.
        let amat: Vec<Vec<f64>> = rows
            .iter()
            .map(|&(i, jr, _)| {
                rows.iter()
                    .zip(&cols)
                    .map(|(&(_, jc, _), col)| jr * jc * col[self.soft_limits[i].qvel])
                    .collect()
            })
            .collect();
        let mut f = vec![0.0; n];
        for _ in 0..if n == 1 { 1 } else { 50 } {
            for r in 0..n {
                let others: f64 = (0..n).filter(|&c| c != r).map(|c| amat[r][c] * f[c]).sum();
                f[r] = ((aref[r] - a_con[r] - others) / (amat[r][r] + reg[r])).max(0.0);
            }
        }
        let mut a = a0;
        for (r, &(_, jac, _)) in rows.iter().enumerate() {
            for (x, c) in a.iter_mut().zip(&cols[r]) {
                *x += c * jac * f[r];
            }
        }
        a
    }

    /// One MuJoCo RK4 step of length `h` (planar roots: every coordinate is additive).
    pub(super) fn rk4_step(&mut self, h: f64) {
        let (nq, nv) = (self.model.nq(), self.model.nv());
        debug_assert_eq!(nq, nv);
        let mut q0 = vec![0.0; nq];
        let mut v0 = vec![0.0; nv];
        crate::physics::PhysicsBackend::get_state(self, &mut q0, &mut v0);
        let axpy = |x: &[f64], s: f64, y: &[f64]| -> Vec<f64> {
            x.iter().zip(y).map(|(a, b)| a + s * b).collect()
        };
        let a1 = self.acceleration(&q0, &v0);
        let (q2, v2) = (axpy(&q0, h / 2.0, &v0), axpy(&v0, h / 2.0, &a1));
        let a2 = self.acceleration(&q2, &v2);
        let (q3, v3) = (axpy(&q0, h / 2.0, &v2), axpy(&v0, h / 2.0, &a2));
        let a3 = self.acceleration(&q3, &v3);
        let (q4, v4) = (axpy(&q0, h, &v3), axpy(&v0, h, &a3));
        let a4 = self.acceleration(&q4, &v4);
        let q: Vec<f64> = (0..nq)
            .map(|i| q0[i] + h / 6.0 * (v0[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]))
            .collect();
        let v: Vec<f64> = (0..nv)
            .map(|i| v0[i] + h / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]))
            .collect();
        self.apply_state(&q, &v);
    }
}
