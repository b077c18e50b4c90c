//! Small dense linear algebra on row-major `n × n` slices, allocation-free.
//!
//! The constraint solver works on matrices of at most a few dozen rows (nv ≤ 14 here), where a
//! plain Cholesky on a flat slice beats any general-purpose library call.

// Dense index arithmetic over rows and dofs reads clearest as index loops.
#![allow(clippy::needless_range_loop)]

/// `y = A x` for row-major `A` (`rows × x.len()`).
pub fn mat_vec(a: &[f64], x: &[f64], y: &mut [f64]) {
    let n = x.len();
    for (yi, row) in y.iter_mut().zip(a.chunks_exact(n)) {
        *yi = dot(row, x);
    }
}

/// `y = Aᵀ x` for row-major `A` (`x.len() × y.len()`).
pub fn mat_t_vec(a: &[f64], x: &[f64], y: &mut [f64]) {
    let n = y.len();
    y.iter_mut().for_each(|v| *v = 0.0);
    for (xi, row) in x.iter().zip(a.chunks_exact(n)) {
        if *xi != 0.0 {
            for (yj, aij) in y.iter_mut().zip(row) {
                *yj += xi * aij;
            }
        }
    }
}

/// Inner product `aᵀ b` (over the shorter length).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Inner product in MuJoCo's order (`mju_dot`): four running sums over blocks of four, added
/// as `(s0 + s2) + (s1 + s3)`, then the remaining one to three products. The dual solver's
/// iterates depend on this rounding where a sum decides a branch (a clamp, a rejected update,
/// the stopping test), so the products it takes from MuJoCo are summed as MuJoCo sums them.
pub fn dot_mujoco(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let blocks = n / 4 * 4;
    let mut s = [0.0f64; 4];
    for (x, y) in a[..blocks].chunks_exact(4).zip(b[..blocks].chunks_exact(4)) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    let mut res = (s[0] + s[2]) + (s[1] + s[3]);
    let (x, y) = (&a[blocks..], &b[blocks..]);
    res += match x.len() {
        3 => x[0] * y[0] + x[1] * y[1] + x[2] * y[2],
        2 => x[0] * y[0] + x[1] * y[1],
        1 => x[0] * y[0],
        _ => 0.0,
    };
    res
}

/// Euclidean norm `‖a‖₂`.
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// In-place Cholesky `A = L Lᵀ` of a symmetric positive definite row-major `n × n` matrix; the
/// lower triangle is overwritten with `L`. Returns `false` if a pivot is not positive.
///
/// Row slices instead of index arithmetic: the same operations in the same order as the
/// textbook triple loop (so the same bits), without a bounds check per multiply-add; this is
/// the inner loop of every physics substep (the mass matrix and each Newton Hessian).
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    for j in 0..n {
        let (upto_j, below) = a.split_at_mut((j + 1) * n);
        let row_j = &mut upto_j[j * n..];
        let mut d = row_j[j];
        for &l in &row_j[..j] {
            d -= l * l;
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        row_j[j] = d;
        let l_j = &row_j[..j];
        for row_i in below.chunks_exact_mut(n) {
            let (l_i, rest) = row_i.split_at_mut(j);
            let mut s = rest[0];
            for (x, y) in l_i.iter().zip(l_j) {
                s -= x * y;
            }
            rest[0] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place, `l` from [`cholesky`].
pub fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    if n == 0 {
        return;
    }
    let (l, x) = (&l[..n * n], &mut x[..n]);
    for (i, row) in l.chunks_exact(n).enumerate() {
        let (solved, rest) = x.split_at_mut(i);
        let mut s = rest[0];
        for (a, b) in row[..i].iter().zip(solved.iter()) {
            s -= a * b;
        }
        rest[0] = s / row[i];
    }
    for i in (0..n).rev() {
        let (head, solved) = x.split_at_mut(i + 1);
        let mut s = head[i];
        // Column i of L below the diagonal: l[k n + i] for k > i.
        let column = l.get((i + 1) * n + i..).unwrap_or(&[]);
        for (a, b) in column.iter().step_by(n).zip(solved.iter()) {
            s -= a * b;
        }
        head[i] = s / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_spd_system() {
        let a = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let mut l = a;
        assert!(cholesky(&mut l, 3));
        let b = [1.0, -2.0, 0.5];
        let mut x = b;
        cholesky_solve(&l, 3, &mut x);
        let mut ax = [0.0; 3];
        mat_vec(&a, &x, &mut ax);
        for (p, q) in ax.iter().zip(&b) {
            assert!((p - q).abs() < 1e-14);
        }
        let mut not_pd = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky(&mut not_pd, 2));
    }
}
