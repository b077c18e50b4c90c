//! MuJoCo's tree-sparse `LᵀDL` factorisation of the mass matrix (`mj_factorI`, `mj_solveLD`).
//!
//! In a kinematic tree `M[i][j]` is non-zero only when dof `j` is an ancestor of dof `i` (or
//! the reverse): a dof's row couples it to the chain from its own body up to the root and to
//! nothing in other branches. Eliminating from the leaves up (`i` from `nv − 1` down to 0)
//! keeps that pattern exactly, so the factor has no fill-in and the work is `Σ depth²` instead
//! of the dense `nv³ / 6` (the Ant: 14 dofs, four 2-dof legs on a 6-dof root, about half).
//! `M = Lᵀ D L` with `L` unit lower triangular; the storage is the dense row-major `nv × nv`
//! lower triangle, read only at ancestor positions.

/// The dofs as a tree (each dof's parent before it), kept as what the factorisation reads.
#[derive(Debug, Clone, Default)]
pub struct DofTree {
    /// Per dof, its proper ancestors nearest first (the sparsity pattern of its row).
    ancestors: Vec<Vec<usize>>,
    /// Start of each dof's row in the compressed storage of [`TreeLdl`], and its total size.
    start: Vec<usize>,
    size: usize,
}

impl DofTree {
    /// The tree of `parent[i]` (each `< i`); `None` if a parent does not precede its child.
    pub fn new(parent: &[Option<usize>]) -> Option<Self> {
        if parent
            .iter()
            .enumerate()
            .any(|(i, p)| p.is_some_and(|p| p >= i))
        {
            return None;
        }
        let ancestors = (0..parent.len())
            .map(|i| {
                let mut chain = Vec::new();
                let mut cur = parent[i];
                while let Some(p) = cur {
                    chain.push(p);
                    cur = parent[p];
                }
                chain
            })
            .collect::<Vec<Vec<usize>>>();
        let mut start = Vec::with_capacity(parent.len());
        let mut size = 0;
        for chain in &ancestors {
            start.push(size);
            size += 1 + chain.len();
        }
        Some(Self {
            ancestors,
            start,
            size,
        })
    }

    /// A chain: every dof the parent of the next (the dense pattern).
    pub fn chain(nv: usize) -> Self {
        Self::new(&(0..nv).map(|i| i.checked_sub(1)).collect::<Vec<_>>())
            .expect("a chain is ordered")
    }

    /// Number of dofs.
    pub fn len(&self) -> usize {
        self.ancestors.len()
    }

    /// `true` for a model without dofs.
    pub fn is_empty(&self) -> bool {
        self.ancestors.is_empty()
    }

    /// Proper ancestors of dof `i`, nearest first.
    pub fn ancestors(&self, i: usize) -> &[usize] {
        &self.ancestors[i]
    }

    /// `true` when every non-zero of the lower triangle of row-major `a` lies on the tree's
    /// pattern (so that [`TreeLdl::factor`] is exact for the symmetric matrix it stands for).
    pub fn holds_pattern_lower(&self, a: &[f64]) -> bool {
        let n = self.len();
        (0..n).all(|i| (0..i).all(|j| a[i * n + j] == 0.0 || self.ancestors[i].contains(&j)))
    }
}

/// The factor `M = Lᵀ D L` over a [`DofTree`], with `D⁻¹` kept for the solves.
/// Sized on the first factorisation; later ones allocate nothing.
///
/// Stored as MuJoCo stores `qLD`: row `k` is contiguous, `[D_k, L(k, a_0), L(k, a_1), …]`
/// over its ancestors `a_0, a_1, …` nearest first. Since the ancestors of an ancestor `a_t` of
/// `k` are `k`'s own past `a_t`, every update of the elimination reads and writes two
/// contiguous runs.
#[derive(Debug, Clone, Default)]
pub struct TreeLdl {
    rows: Vec<f64>,
    diag_inv: Vec<f64>,
}

impl TreeLdl {
    /// Factors the symmetric `a` (row-major `nv × nv`, lower triangle read at the tree's
    /// pattern). Returns `false` if a pivot is not positive (not positive definite, or NaN).
    pub fn factor(&mut self, tree: &DofTree, a: &[f64]) -> bool {
        let n = tree.len();
        self.rows.resize(tree.size, 0.0);
        for k in 0..n {
            let row = &mut self.rows[tree.start[k]..=tree.start[k] + tree.ancestors[k].len()];
            row[0] = a[k * n + k];
            for (x, &j) in row[1..].iter_mut().zip(&tree.ancestors[k]) {
                *x = a[k * n + j];
            }
        }
        for k in (0..n).rev() {
            let ancestors = &tree.ancestors[k];
            let (head, tail) = self.rows.split_at_mut(tree.start[k]);
            let row_k = &mut tail[..=ancestors.len()];
            let dk = row_k[0];
            if dk.is_nan() || dk <= 0.0 {
                return false;
            }
            // One division per row: the multipliers are `M(k, i) · (1 / D_k)`.
            let inv_dk = 1.0 / dk;
            for (t, &i) in ancestors.iter().enumerate() {
                let tmp = row_k[1 + t] * inv_dk;
                // M(i, ·) −= M(k, ·) · tmp over i and its ancestors, which are k's past
                // position t: row i against the rest of row k from position 1 + t.
                let (src, row_i) = (&row_k[1 + t..], &mut head[tree.start[i]..]);
                for (x, y) in row_i[..src.len()].iter_mut().zip(src) {
                    *x -= y * tmp;
                }
                row_k[1 + t] = tmp;
            }
        }
        self.diag_inv.clear();
        self.diag_inv
            .extend(tree.start.iter().map(|&s| 1.0 / self.rows[s]));
        true
    }

    /// `x ← D^{-1/2} L⁻ᵀ x` in place (MuJoCo's `mj_solveM2`): half of the solve, so that
    /// `Y = J M^{-1/2}` row by row gives `J M⁻¹ Jᵀ = Y Yᵀ`.
    pub fn solve_half(&self, tree: &DofTree, x: &mut [f64]) {
        let n = tree.len();
        for i in (0..n).rev() {
            let xi = x[i];
            if xi != 0.0 {
                let row = &self.rows[tree.start[i] + 1..=tree.start[i] + tree.ancestors[i].len()];
                for (&j, l) in tree.ancestors(i).iter().zip(row) {
                    x[j] -= l * xi;
                }
            }
        }
        for (xi, &s) in x.iter_mut().zip(&tree.start) {
            *xi *= 1.0 / self.rows[s].sqrt();
        }
    }

    /// Solves `Lᵀ D L x = b` in place.
    pub fn solve(&self, tree: &DofTree, x: &mut [f64]) {
        let n = tree.len();
        let row =
            |i: usize| &self.rows[tree.start[i] + 1..=tree.start[i] + tree.ancestors[i].len()];
        // x ← L⁻ᵀ x, leaves first.
        for i in (0..n).rev() {
            let xi = x[i];
            if xi != 0.0 {
                for (&j, l) in tree.ancestors(i).iter().zip(row(i)) {
                    x[j] -= l * xi;
                }
            }
        }
        for (xi, d) in x.iter_mut().zip(&self.diag_inv) {
            *xi *= d;
        }
        // x ← L⁻¹ x, root first.
        for i in 0..n {
            let mut s = x[i];
            for (&j, l) in tree.ancestors(i).iter().zip(row(i)) {
                s -= l * x[j];
            }
            x[i] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The mass matrix pattern of a root with two dofs carrying two one-dof branches.
    fn branched() -> (DofTree, Vec<f64>) {
        let tree = DofTree::new(&[None, Some(0), Some(1), Some(1), Some(3)]).unwrap();
        // A = Bᵀ B + I restricted to the pattern is not SPD in general; build SPD on the
        // pattern as Lᵀ D L from a chosen L instead.
        let n = 5;
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            l[i * n + i] = 1.0;
            for (k, &j) in tree.ancestors(i).iter().enumerate() {
                l[i * n + j] = 0.3 - 0.1 * k as f64 + 0.05 * i as f64;
            }
        }
        let d = [2.0, 1.5, 0.7, 1.1, 0.4];
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| l[k * n + i] * d[k] * l[k * n + j]).sum();
            }
        }
        (tree, a)
    }

    #[test]
    fn lt_d_l_keeps_the_tree_pattern_and_solves() {
        let (tree, a) = branched();
        assert!(tree.holds_pattern_lower(&a));
        let mut f = TreeLdl::default();
        assert!(f.factor(&tree, &a));
        let b = [1.0, -2.0, 0.5, 3.0, -1.0];
        let mut x = b;
        f.solve(&tree, &mut x);
        for i in 0..5 {
            let ax: f64 = (0..5).map(|j| a[i * 5 + j] * x[j]).sum();
            assert!((ax - b[i]).abs() < 1e-12, "row {i}: {ax} vs {}", b[i]);
        }
    }

    #[test]
    fn a_chain_is_the_dense_factorisation() {
        let (_, a) = branched();
        let chain = DofTree::chain(5);
        let mut f = TreeLdl::default();
        assert!(f.factor(&chain, &a));
        let mut x = [0.2, 0.1, -0.4, 1.0, 0.0];
        let b = x;
        f.solve(&chain, &mut x);
        let mut l = a.clone();
        assert!(super::super::dense::cholesky(&mut l, 5));
        let mut y = b;
        super::super::dense::cholesky_solve(&l, 5, &mut y);
        for i in 0..5 {
            assert!((x[i] - y[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn off_pattern_entries_and_bad_pivots_are_reported() {
        let (tree, mut a) = branched();
        a[4 * 5 + 2] = 0.1;
        a[2 * 5 + 4] = 0.1;
        assert!(!tree.holds_pattern_lower(&a));
        let (tree, mut a) = branched();
        a[0] = -1.0;
        assert!(!TreeLdl::default().factor(&tree, &a));
        a[0] = f64::NAN;
        assert!(!TreeLdl::default().factor(&tree, &a));
        assert!(DofTree::new(&[Some(1), None]).is_none());
    }
}
