//! MuJoCo's projected Gauss–Seidel solver (`solPGS` with Nesterov momentum, MuJoCo 3.17's
//! default), the solver of models that ask for `<option solver="PGS">` (the Humanoid).
//!
//! PGS works on the dual: the row forces `f ≥ 0` minimising `½ fᵀ AR f + fᵀ b`, with
//! `AR = J M⁻¹ Jᵀ + diag(R)` and `b = J a_s − aref`; the acceleration is then
//! `a = a_s + M⁻¹ Jᵀ f`. At the models' iteration caps it does not converge to the optimum a
//! Newton solve finds: its answer is the end of a path (the sweep order, the momentum, the
//! rejected updates), so this follows the path step for step — the same warm start, the same
//! PCG32-shuffled sweeps, the same sums in MuJoCo's order where a sum decides a branch
//! (`docs/src/mujoco-contacts-spec.md` §6a; `tools/refgen/gen_pgs.py` renders it in numpy,
//! checks the rendering against MuJoCo 3.17 and writes the reference problems
//! `tests/physics_pgs.rs` solves).
//!
//! Every row of these robots is a one-dimensional inequality (joint limits, frictionless
//! contacts, the edges of pyramidal friction cones), and a robot is one constraint island whose
//! rows keep MuJoCo's order; that is the case implemented.

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

use super::SolverSettings;
use super::dense::{dot, dot_mujoco, mat_t_vec};
use super::newton::SolveStatus;
use super::rows::Rows;
use super::tree_ldl::{DofTree, TreeLdl};

/// What PGS reads of the rows: `n` one-dimensional inequality rows with their Jacobian
/// (row-major `n × nv`), regulariser `R`, `D = 1/R` and reference acceleration.
#[derive(Debug, Clone, Copy)]
pub struct DualRows<'a> {
    /// Row-major `n × nv`.
    pub jac: &'a [f64],
    /// Per row: `R`.
    pub r: &'a [f64],
    /// Per row: `D = 1/R`.
    pub d: &'a [f64],
    /// Per row: the reference acceleration.
    pub aref: &'a [f64],
}

impl DualRows<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.r.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
}

impl<'a> From<&'a Rows> for DualRows<'a> {
    fn from(rows: &'a Rows) -> Self {
        Self {
            jac: &rows.jac,
            r: &rows.r,
            d: &rows.d,
            aref: &rows.aref,
        }
    }
}

/// MuJoCo's PCG32 generator (`pcg32_next`), seeded as every `solPGS` call seeds it.
struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    fn seeded() -> Self {
        let mut rng = Self { state: 0, inc: 1 };
        rng.next_u32();
        rng
    }

    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(self.inc | 1);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Fisher–Yates from the last entry down (`shuffle_int`).
    fn shuffle(&mut self, order: &mut [usize]) {
        for i in (1..order.len()).rev() {
            let j = (self.next_u32() % (i as u32 + 1)) as usize;
            order.swap(i, j);
        }
    }
}

/// Reusable buffers; solves allocate nothing once sized.
#[derive(Debug, Clone, Default)]
pub struct PgsSolver {
    /// `Y = J M^{-1/2}`, row-major `n × nv`.
    y: Vec<f64>,
    /// `AR`, row-major `n × n`.
    ar: Vec<f64>,
    ar_inv: Vec<f64>,
    b: Vec<f64>,
    force: Vec<f64>,
    prev: Vec<f64>,
    momentum: Vec<f64>,
    order: Vec<usize>,
    tmp: Vec<f64>,
}

impl PgsSolver {
    /// Solves for `qacc` (and the row forces, left in [`Self::force`]). `m` is the mass matrix
    /// (its trace scales the stopping test), `m_ldl` its factor over the dof tree `tree`,
    /// `a_s` the unconstrained acceleration and `warm` MuJoCo's `qacc_warmstart`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        m: &[f64],
        m_ldl: &TreeLdl,
        tree: &DofTree,
        a_s: &[f64],
        rows: DualRows,
        warm: Option<&[f64]>,
        settings: &SolverSettings,
        qacc: &mut [f64],
    ) -> SolveStatus {
        let (nv, n) = (a_s.len(), rows.len());
        qacc.copy_from_slice(a_s);
        self.force.clear();
        self.force.resize(n, 0.0);
        if n == 0 {
            return SolveStatus::Unconstrained;
        }
        self.assemble(m_ldl, tree, a_s, rows);
        if let Some(w) = warm.filter(|_| settings.warmstart) {
            self.warm_start(rows, w);
        }
        let island_inertia: f64 = (0..nv).map(|k| m[k * nv + k]).sum();
        let status = self.iterate(1.0 / island_inertia, settings);
        // qacc = a_s + M⁻¹ Jᵀ f (MuJoCo's `mj_dualFinish`).
        self.tmp.resize(nv, 0.0);
        mat_t_vec(rows.jac, &self.force, &mut self.tmp);
        m_ldl.solve(tree, &mut self.tmp);
        for k in 0..nv {
            qacc[k] = self.tmp[k] + a_s[k];
        }
        status
    }

    /// Row forces of the last solve.
    pub fn force(&self) -> &[f64] {
        &self.force
    }

    /// `Y`, `AR = Y Yᵀ + diag(R)` (`mj_makeY`, `mj_makeAR`: each entry summed over the dofs in
    /// order) and `b = J a_s − aref`.
    fn assemble(&mut self, m_ldl: &TreeLdl, tree: &DofTree, a_s: &[f64], rows: DualRows) {
        let (nv, n) = (a_s.len(), rows.len());
        self.y.clear();
        self.y.extend_from_slice(rows.jac);
        for row in self.y.chunks_exact_mut(nv.max(1)) {
            m_ldl.solve_half(tree, row);
        }
        self.ar.resize(n * n, 0.0);
        for i in 0..n {
            for k in 0..=i {
                let v = dot(&self.y[i * nv..(i + 1) * nv], &self.y[k * nv..(k + 1) * nv]);
                self.ar[i * n + k] = v;
                self.ar[k * n + i] = v;
            }
            self.ar[i * n + i] += rows.r[i];
        }
        self.ar_inv.clear();
        self.ar_inv.extend((0..n).map(|i| 1.0 / self.ar[i * n + i]));
        self.b.clear();
        self.b.extend(
            (0..n).map(|i| dot_mujoco(&rows.jac[i * nv..(i + 1) * nv], a_s) - rows.aref[i]),
        );
    }

    /// The forces of `warm` (`f_i = −D_i (J_i a_w − aref_i)` where negative), kept unless their
    /// dual cost is positive (MuJoCo's `warmstart` for PGS).
    fn warm_start(&mut self, rows: DualRows, warm: &[f64]) {
        let (nv, n) = (warm.len(), rows.len());
        for i in 0..n {
            let jar = dot_mujoco(&rows.jac[i * nv..(i + 1) * nv], warm) - rows.aref[i];
            self.force[i] = if jar < 0.0 { -rows.d[i] * jar } else { 0.0 };
        }
        self.tmp.clear();
        self.tmp
            .extend((0..n).map(|i| dot_mujoco(&self.ar[i * n..(i + 1) * n], &self.force)));
        let cost = dot_mujoco(&self.force, &self.b) + 0.5 * dot_mujoco(&self.force, &self.tmp);
        if cost > 0.0 {
            self.force.iter_mut().for_each(|f| *f = 0.0);
        }
    }

    /// The sweeps, from `self.force`; `scale` turns a sweep's cost decrease into the quantity
    /// compared with the tolerance.
    fn iterate(&mut self, scale: f64, settings: &SolverSettings) -> SolveStatus {
        let n = self.b.len();
        let (force, prev, momentum) = (&mut self.force, &mut self.prev, &mut self.momentum);
        prev.clone_from(force);
        self.order.clear();
        self.order.extend(0..n);
        let mut rng = Pcg32::seeded();
        // Nesterov's counter, reset by the adaptive restart.
        let mut k = 0usize;
        for it in 0..settings.iterations {
            let beta = if it > 0 {
                (k as f64 - 1.0) / (k as f64 + 2.0)
            } else {
                0.0
            };
            if beta > 0.0 {
                for i in 0..n {
                    let saved = force[i];
                    force[i] += beta * (force[i] - prev[i]);
                    prev[i] = saved;
                }
                for f in force.iter_mut() {
                    if *f < 0.0 {
                        *f = 0.0;
                    }
                }
            } else {
                prev.clone_from(force);
            }
            momentum.clone_from(force);
            let mut improvement = 0.0;
            rng.shuffle(&mut self.order);
            for &i in &self.order {
                let res = self.b[i] + dot_mujoco(&self.ar[i * n..(i + 1) * n], force);
                let old = force[i];
                force[i] -= res * self.ar_inv[i];
                if force[i] < 0.0 {
                    force[i] = 0.0;
                }
                // The update's change of the dual cost; a rise is undone (`costChange`).
                let a = 1.0 / self.ar_inv[i];
                let delta = force[i] - old;
                let mut change = 0.5 * delta * delta * a + delta * res;
                if change > 1e-10 {
                    force[i] = old;
                    change = 0.0;
                }
                improvement -= change;
            }
            improvement *= scale;
            // Restart the momentum when the sweep's correction opposes the extrapolation.
            let restart = it > 0 && {
                let mut s = 0.0;
                for i in 0..n {
                    s += (force[i] - momentum[i]) * (momentum[i] - prev[i]);
                }
                s < 0.0
            };
            k = if restart { 0 } else { k + 1 };
            if improvement < settings.tolerance {
                return SolveStatus::Converged(it + 1);
            }
        }
        SolveStatus::IterationLimit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shuffle_is_a_permutation() {
        let mut rng = Pcg32::seeded();
        let mut order: Vec<usize> = (0..17).collect();
        rng.shuffle(&mut order);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..17).collect::<Vec<_>>());
        assert_ne!(order, sorted);
    }
}
