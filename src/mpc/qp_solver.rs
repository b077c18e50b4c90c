//! The Clarabel solver behind the condensed QPs, kept from QP to QP (see [`QpWorkspace`]), and
//! the triplet lists the QPs are assembled in.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::qp::{QpFailure, QpSolverSettings};

/// A sparse matrix as `(row, column, value)` entries in assembly order.
#[derive(Default)]
pub(super) struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    /// Room for `n` entries (the QP's known count, or the last QP's), so that a list allocates
    /// each buffer once instead of growing it a number of times that grows with the horizon.
    pub(super) fn with_capacity(n: usize) -> Self {
        Self {
            rows: Vec::with_capacity(n),
            cols: Vec::with_capacity(n),
            vals: Vec::with_capacity(n),
        }
    }
    pub(super) fn len(&self) -> usize {
        self.vals.len()
    }
    pub(super) fn push(&mut self, r: usize, c: usize, v: f64) {
        self.rows.push(r);
        self.cols.push(c);
        self.vals.push(v);
    }
    fn to_csc(&self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(
            m,
            n,
            self.rows.clone(),
            self.cols.clone(),
            self.vals.clone(),
        )
    }
}

/// Where each CSC entry comes from in a triplet list of one pattern: the order
/// `CscMatrix::new_from_triplets` sorts them into (by column, then row, stably), for a pattern
/// without repeated entries (which it would sum).
struct Gather {
    rows: Vec<usize>,
    cols: Vec<usize>,
    order: Vec<usize>,
}

impl Gather {
    /// The gather for `t`'s pattern, if `csc` (built from `t`) is `t`'s values in that order.
    fn of(t: &Triplets, csc: &CscMatrix<f64>) -> Option<Self> {
        let mut order: Vec<usize> = (0..t.len()).collect();
        order.sort_by(|&x, &y| t.cols[x].cmp(&t.cols[y]).then(t.rows[x].cmp(&t.rows[y])));
        let key = |i: usize| (t.cols[i], t.rows[i]);
        let repeated = order.windows(2).any(|w| key(w[0]) == key(w[1]));
        let same = csc.nzval.len() == order.len()
            && order
                .iter()
                .zip(&csc.nzval)
                .all(|(&i, v)| t.vals[i].to_bits() == v.to_bits());
        (!repeated && same).then(|| Self {
            rows: t.rows.clone(),
            cols: t.cols.clone(),
            order,
        })
    }
    fn matches(&self, t: &Triplets) -> bool {
        self.rows == t.rows && self.cols == t.cols
    }
    /// `t`'s values in CSC order, into `out`.
    fn values(&self, t: &Triplets, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.order.iter().map(|&i| t.vals[i]));
    }
}

pub(super) type RawSolution = (Vec<f64>, f64, u32, SolverStatus);

/// One Clarabel solver kept across QPs of the same shape: a new QP whose sparsity pattern, cones
/// and solver settings match the last one overwrites its data through Clarabel's data-update API
/// (no setup, no symbolic factorisation, no allocation inside Clarabel); any other QP builds a
/// new solver. A reused solver keeps the equilibration (row and column scaling) computed on the
/// QP it was built for, so its answers agree with a fresh solver's to the solver's tolerance, not
/// bit for bit: [`QpWorkspace::clear`] at each episode start keeps an episode's actions a function
/// of that episode alone (and of the seed), whatever was solved before.
#[derive(Default)]
pub struct QpWorkspace {
    cached: Option<Cached>,
    /// Solves that reused the solver, and solves that built one.
    pub reused: u64,
    /// Solves that built a new solver (the first, or after a change of shape or a `clear`).
    pub built: u64,
}

struct Cached {
    key: Shape,
    solver: DefaultSolver<f64>,
    /// The triplet patterns of the QP the solver was built for, when a QP of the same patterns
    /// can skip building its CSC matrices (`None`: build and compare them).
    gathers: Option<(Gather, Gather)>,
    /// The gathered `P` and `A` values handed to the data update.
    p_values: Vec<f64>,
    a_values: Vec<f64>,
}

/// What a solver can be reused for: dimensions, sparsity, cones, settings.
#[derive(PartialEq)]
struct Shape {
    p: (Vec<usize>, Vec<usize>),
    a: (Vec<usize>, Vec<usize>),
    /// `A`'s rows and columns.
    dims: (usize, usize),
    cones: Vec<(u8, usize)>,
    solver: (u64, u32, bool),
}

impl Shape {
    fn of(
        p: &CscMatrix<f64>,
        a: &CscMatrix<f64>,
        cones: &[SupportedConeT<f64>],
        s: QpSolverSettings,
    ) -> Self {
        Shape {
            p: (p.colptr.clone(), p.rowval.clone()),
            a: (a.colptr.clone(), a.rowval.clone()),
            dims: (a.m, a.n),
            cones: cones.iter().map(cone_key).collect(),
            solver: Self::settings_key(s),
        }
    }
    fn settings_key(s: QpSolverSettings) -> (u64, u32, bool) {
        (
            s.tolerance.to_bits(),
            s.max_iterations,
            s.iterative_refinement,
        )
    }
    fn matches(
        &self,
        p: &CscMatrix<f64>,
        a: &CscMatrix<f64>,
        cones: &[SupportedConeT<f64>],
        s: QpSolverSettings,
    ) -> bool {
        self.same_problem((a.m, a.n), cones, s)
            && self.p.0 == p.colptr
            && self.p.1 == p.rowval
            && self.a.0 == a.colptr
            && self.a.1 == a.rowval
    }
    /// Dimensions, cones and solver settings as this shape's (the sparsity aside).
    fn same_problem(
        &self,
        dims: (usize, usize),
        cones: &[SupportedConeT<f64>],
        s: QpSolverSettings,
    ) -> bool {
        self.dims == dims
            && self.solver == Self::settings_key(s)
            && self.cones.len() == cones.len()
            && self.cones.iter().zip(cones).all(|(k, c)| *k == cone_key(c))
    }
}

/// The cones this module builds (non-negative orthants and second-order cones) by kind and size.
fn cone_key(c: &SupportedConeT<f64>) -> (u8, usize) {
    match c {
        SupportedConeT::NonnegativeConeT(n) => (0, *n),
        SupportedConeT::SecondOrderConeT(n) => (1, *n),
        SupportedConeT::ZeroConeT(n) => (2, *n),
        // Never built here; a kind of its own, so a change of cones is still a new solver.
        _ => (255, 0),
    }
}

impl Clone for QpWorkspace {
    /// A clone starts empty: the cache is an optimisation and never changes an answer.
    fn clone(&self) -> Self {
        QpWorkspace::default()
    }
}

impl std::fmt::Debug for QpWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpWorkspace")
            .field("cached", &self.cached.is_some())
            .field("reused", &self.reused)
            .field("built", &self.built)
            .finish()
    }
}

impl QpWorkspace {
    /// Drops the cached solver: the next QP is solved as by a fresh workspace.
    pub fn clear(&mut self) {
        self.cached = None;
    }

    /// The cached QP's constraint entries and rows: the capacity the next QP's `A` and `b`
    /// reserve (see [`Triplets::with_capacity`]); zero with no solver cached.
    pub(super) fn sizes(&self) -> (usize, usize) {
        self.cached.as_ref().map_or((0, 0), |c| {
            let entries = c.gathers.as_ref().map_or(0, |(_, a)| a.rows.len());
            (entries, c.key.dims.0)
        })
    }

    /// Solves `min ½xᵀPx + qᵀx` s.t. `b − Ax ∈ cones`, `P` upper-triangular `n × n` and `A`
    /// `m × n` (`dims = (m, n)`), reusing the cached solver when the QP's shape allows.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn solve(
        &mut self,
        p: Triplets,
        q: Vec<f64>,
        a: Triplets,
        dims: (usize, usize),
        b: Vec<f64>,
        cones: &[SupportedConeT<f64>],
        settings: QpSolverSettings,
    ) -> Result<RawSolution, QpFailure> {
        // Same dimensions and triplet patterns as the cached QP's: the values go straight into
        // CSC order.
        let gathered = self.cached.as_mut().filter(|c| {
            c.key.same_problem(dims, cones, settings)
                && c.gathers
                    .as_ref()
                    .is_some_and(|(gp, ga)| gp.matches(&p) && ga.matches(&a))
        });
        if let Some(c) = gathered {
            let (gp, ga) = c.gathers.as_ref().expect("checked above");
            gp.values(&p, &mut c.p_values);
            ga.values(&a, &mut c.a_values);
            c.solver
                .update_data(&c.p_values, &q, &c.a_values, &b)
                .map_err(|e| QpFailure(format!("data update: {e}")))?;
            self.reused += 1;
        } else {
            self.update_or_build(p, q, a, dims, b, cones, settings)?;
        }
        let s = &mut self.cached.as_mut().expect("set above").solver;
        s.solve();
        let sol = &s.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved
                if sol.x.iter().all(|x| x.is_finite()) =>
            {
                Ok((sol.x.clone(), sol.obj_val, sol.iterations, sol.status))
            }
            other => Err(QpFailure(format!("{other:?}"))),
        }
    }

    /// The path without a gather: builds the CSC matrices, then updates the cached solver if
    /// their sparsity matches, or builds a new one (and records the gathers for the next QP).
    #[allow(clippy::too_many_arguments)]
    fn update_or_build(
        &mut self,
        p: Triplets,
        q: Vec<f64>,
        a: Triplets,
        (m, n): (usize, usize),
        b: Vec<f64>,
        cones: &[SupportedConeT<f64>],
        settings: QpSolverSettings,
    ) -> Result<(), QpFailure> {
        let (p_csc, a_csc) = (p.to_csc(n, n), a.to_csc(m, n));
        let reusable = self
            .cached
            .as_ref()
            .is_some_and(|c| c.key.matches(&p_csc, &a_csc, cones, settings));
        if reusable {
            let c = self.cached.as_mut().expect("checked above");
            c.solver
                .update_data(&p_csc.nzval, &q, &a_csc.nzval, &b)
                .map_err(|e| QpFailure(format!("data update: {e}")))?;
            self.reused += 1;
        } else {
            let solver = new_solver(&p_csc, &q, &a_csc, &b, cones, settings)?;
            let gathers = Gather::of(&p, &p_csc).zip(Gather::of(&a, &a_csc));
            self.cached = Some(Cached {
                key: Shape::of(&p_csc, &a_csc, cones, settings),
                solver,
                gathers,
                p_values: Vec::with_capacity(p_csc.nzval.len()),
                a_values: Vec::with_capacity(a_csc.nzval.len()),
            });
            self.built += 1;
        }
        Ok(())
    }
}

fn new_solver(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    solver: QpSolverSettings,
) -> Result<DefaultSolver<f64>, QpFailure> {
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(solver.max_iterations)
        .tol_gap_abs(solver.tolerance)
        .tol_gap_rel(solver.tolerance)
        .tol_feas(solver.tolerance)
        .max_threads(1)
        // What the data-update API needs.
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(solver.iterative_refinement)
        .build()
        .map_err(|e| QpFailure(format!("settings: {e:?}")))?;
    DefaultSolver::new(p, q, a, b, cones, settings).map_err(|e| QpFailure(format!("setup: {e:?}")))
}
