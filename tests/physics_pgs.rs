//! MuJoCo's PGS solver (`physics::constraint::pgs`) against MuJoCo 3.17 itself, problem by
//! problem: the Humanoid's constraint rows at 24 states of a rollout that falls and lies on the
//! floor (4 to 28 rows: joint limits, frictionless self-contacts, pyramidal floor contacts),
//! written by `tools/refgen/gen_pgs.py` with MuJoCo's own mass matrix, Jacobian, regulariser,
//! reference and warm-start accelerations. The solver gets exactly those inputs and must return
//! MuJoCo's row forces and constrained acceleration (to 1e-12 of their largest entry: the
//! stopping test and every clamp decide on sums taken in MuJoCo's order, so the path is MuJoCo's),
//! after as many sweeps as MuJoCo ran.

mod common;

use deepsafempc::physics::constraint::SolverSettings;
use deepsafempc::physics::constraint::newton::SolveStatus;
use deepsafempc::physics::constraint::pgs::{DualRows, PgsSolver};
use deepsafempc::physics::constraint::tree_ldl::{DofTree, TreeLdl};
use serde_json::Value;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn matrix(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().flat_map(floats).collect()
}

/// One problem's rows: Jacobian, R, D = 1/R, aref.
struct Given {
    jac: Vec<f64>,
    r: Vec<f64>,
    d: Vec<f64>,
    aref: Vec<f64>,
}

impl Given {
    fn of(p: &Value, nv: usize) -> Self {
        let r = floats(&p["r"]);
        let given = Self {
            jac: matrix(&p["jac"]),
            d: r.iter().map(|r| 1.0 / r).collect(),
            aref: floats(&p["aref"]),
            r,
        };
        assert_eq!(given.jac.len(), given.r.len() * nv);
        given
    }

    fn rows(&self) -> DualRows<'_> {
        DualRows {
            jac: &self.jac,
            r: &self.r,
            d: &self.d,
            aref: &self.aref,
        }
    }
}

#[test]
fn pgs_reproduces_mujoco_3_17_on_the_humanoid() {
    let data = common::json(common::refdata().join("mujoco_3_17/pgs_humanoid.json"));
    let header = &data["header"];
    let parent: Vec<Option<usize>> = header["dof_parent"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_u64().map(|p| p as usize))
        .collect();
    let nv = parent.len();
    let tree = DofTree::new(&parent).unwrap();
    let settings = SolverSettings {
        iterations: header["solver"]["iterations"].as_u64().unwrap() as usize,
        tolerance: header["solver"]["tolerance"].as_f64().unwrap(),
        ..Default::default()
    };
    let problems = data["problems"].as_array().unwrap();
    assert!(problems.len() >= 20);
    let (mut worst_force, mut worst_qacc) = (0.0f64, 0.0f64);
    let mut solver = PgsSolver::default();
    for (k, p) in problems.iter().enumerate() {
        let mass = matrix(&p["mass"]);
        let mut ldl = TreeLdl::default();
        assert!(ldl.factor(&tree, &mass));
        let given = Given::of(p, nv);
        let (a_s, warm) = (floats(&p["qacc_smooth"]), floats(&p["qacc_warmstart"]));
        let mut qacc = vec![0.0; nv];
        let status = solver.solve(
            &mass,
            &ldl,
            &tree,
            &a_s,
            given.rows(),
            Some(&warm),
            &settings,
            &mut qacc,
        );
        let theirs = &p["mujoco"];
        let iterations = theirs["iterations"].as_u64().unwrap() as usize;
        let ran = match status {
            SolveStatus::Converged(it) => it,
            SolveStatus::IterationLimit => settings.iterations,
            s => panic!("problem {k}: {s:?}"),
        };
        let force = floats(&theirs["force"]);
        let scale = force.iter().fold(1.0f64, |m, f| m.max(f.abs()));
        let df = solver
            .force()
            .iter()
            .zip(&force)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            / scale;
        let mq = floats(&theirs["qacc"]);
        let qscale = mq.iter().fold(1.0f64, |m, a| m.max(a.abs()));
        let dq = qacc
            .iter()
            .zip(&mq)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            / qscale;
        assert!(
            df < 1e-12 && dq < 1e-12 && ran == iterations,
            "problem {k} ({} rows, {ran} vs {iterations} sweeps): force {df:.1e}, qacc {dq:.1e}",
            force.len()
        );
        (worst_force, worst_qacc) = (worst_force.max(df), worst_qacc.max(dq));
    }
    eprintln!(
        "{} problems: relative force {worst_force:.1e}, qacc {worst_qacc:.1e}, each at MuJoCo's sweep count",
        problems.len()
    );
}

/// Without constraint rows the acceleration is the unconstrained one; a cold start (warm start
/// off) begins from zero forces and still meets the rows.
#[test]
fn pgs_without_rows_and_from_a_cold_start() {
    let tree = DofTree::chain(2);
    let mass = [2.0, 0.5, 0.5, 1.0];
    let mut ldl = TreeLdl::default();
    assert!(ldl.factor(&tree, &mass));
    let a_s = [-9.81, 1.0];
    let mut solver = PgsSolver::default();
    let mut qacc = [0.0; 2];
    let none = Given {
        jac: vec![],
        r: vec![],
        d: vec![],
        aref: vec![],
    };
    let settings = SolverSettings {
        iterations: 50,
        tolerance: 1e-12,
        warmstart: false,
        ..Default::default()
    };
    assert_eq!(
        solver.solve(
            &mass,
            &ldl,
            &tree,
            &a_s,
            none.rows(),
            None,
            &settings,
            &mut qacc
        ),
        SolveStatus::Unconstrained
    );
    assert_eq!(qacc, a_s);
    // One stiff row holding dof 0 at zero acceleration: J = [1, 0], aref = 0, tiny R.
    let mut row = Given {
        jac: vec![1.0, 0.0],
        r: vec![1e-9],
        d: vec![1e9],
        aref: vec![0.0],
    };
    let mut cold = |rows: DualRows, qacc: &mut [f64; 2]| {
        let status = solver.solve(&mass, &ldl, &tree, &a_s, rows, None, &settings, qacc);
        (status, solver.force()[0])
    };
    let (status, force) = cold(row.rows(), &mut qacc);
    assert!(matches!(status, SolveStatus::Converged(_)), "{status:?}");
    assert!(qacc[0].abs() < 1e-6, "{qacc:?}");
    assert!(force > 0.0);
    // The row only pushes: a pull away from it (J = [−1, 0]) leaves the motion free.
    row.jac = vec![-1.0, 0.0];
    let (_, force) = cold(row.rows(), &mut qacc);
    assert_eq!(force, 0.0);
    assert!((qacc[0] - a_s[0]).abs() < 1e-12);
}
