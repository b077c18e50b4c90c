//! The SQP-MPC on models whose answers are known: a double integrator, hand-solved QPs, the
//! Ant's cone, and every fallback path.

use deepsafempc::mpc::qp::{CondensedQp, QpSolverSettings, QpWorkspace};
use deepsafempc::mpc::{
    DoubleIntegrator, Dynamics, Fallback, LimitKind, Matrix, MpcController, MpcError, MpcMode,
    MpcResult, MpcSettings, MpcStatus, Prediction, ReferencePolicy, StateBound, VelocityLimit,
    fd_linearize,
};

/// No time budget: a test's outcome must not depend on how busy the machine is (a debug build
/// under load can take 40 ms over a step, and the fallback would fire in one run only).
fn settings(horizon: usize) -> MpcSettings {
    MpcSettings {
        horizon,
        margin_fraction: 0.0,
        max_iterations: 10,
        real_time_iteration: false,
        time_budget_ms: 1e9,
        ..MpcSettings::default()
    }
}

fn integrator(axes: usize) -> DoubleIntegrator {
    DoubleIntegrator {
        axes,
        dt: 0.1,
        gain: 2.0,
    }
}

/// Runs `steps` closed-loop steps from `state` and returns the velocities reached.
fn closed_loop(
    mpc: &mut MpcController,
    model: &mut DoubleIntegrator,
    policy: &mut dyn ReferencePolicy,
    mut state: Vec<f64>,
    steps: usize,
) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for _ in 0..steps {
        let o = mpc.step(model, policy, &state).unwrap();
        let p = model.predict(&state, &o.action).unwrap();
        out.push(p.velocity.clone());
        state = p.next_state;
    }
    out
}

#[test]
fn double_integrator_filter_keeps_the_limit_the_raw_policy_breaks() {
    let mut model = integrator(1);
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    // The raw policy: full throttle.
    let mut raw_model = model.clone();
    let mut s = vec![0.0, 0.5];
    let mut raw_max = 0.0f64;
    for _ in 0..30 {
        let p = raw_model.predict(&s, &[1.0]).unwrap();
        raw_max = raw_max.max(p.velocity[0]);
        s = p.next_state;
    }
    assert!(
        raw_max > 3.0,
        "the raw policy must exceed the limit ({raw_max})"
    );

    let mut mpc = MpcController::new(settings(5), limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let v = closed_loop(&mut mpc, &mut model, &mut policy, vec![0.0, 0.5], 30);
    let max = v.iter().map(|v| v[0]).fold(f64::MIN, f64::max);
    assert!(
        max <= 1.0 + 1e-6,
        "filtered velocity {max} above the limit 1"
    );
    // It still drives up to the limit rather than braking to a stop.
    assert!(v.last().unwrap()[0] > 0.99, "{:?}", v.last());
    assert_eq!(mpc.stats.fallbacks(), 0);
}

#[test]
fn safe_actions_pass_unchanged() {
    let mut model = integrator(1);
    let limit = VelocityLimit::new(LimitKind::Abs, 1.0);
    let mut mpc = MpcController::new(settings(8), limit, 2, 1).unwrap();
    let mut policy = |s: &[f64]| Ok(vec![-0.3 * s[1] + 0.1]);
    let state = [0.0, 0.2];
    let o = mpc.step(&mut model, &mut policy, &state).unwrap();
    assert_eq!(o.status, MpcStatus::AlreadySafe);
    assert_eq!(o.action, o.policy_action);
    assert_eq!(o.action_change(), 0.0);
}

#[test]
fn the_economic_filter_optimises_safe_plans_only_when_asked() {
    // T = 1, a safe plan (v = 0.2 + 0.2 a, far under the limit 10). Asked to optimise safe
    // plans with β = 1, the filter minimises (a − 0.1)² − β (0.2 + 0.2 a): a = 0.1 + 0.1 β.
    let limit = VelocityLimit::new(LimitKind::Upper, 10.0);
    let state = [0.0, 0.2];
    let run = |optimise_safe_plans: bool, reward_weight: f64| {
        let s = MpcSettings {
            optimise_safe_plans,
            reward_weight,
            ..settings(1)
        };
        let mut mpc = MpcController::new(s, limit, 2, 1).unwrap();
        let mut policy = |_: &[f64]| Ok(vec![0.1]);
        mpc.step(&mut integrator(1), &mut policy, &state).unwrap()
    };
    // Off (the default), or on with no reward term: the safe plan passes unchanged.
    for (on, beta) in [(false, 1.0), (true, 0.0)] {
        let o = run(on, beta);
        assert_eq!(o.status, MpcStatus::AlreadySafe, "{on} {beta}");
        assert_eq!(o.action, o.policy_action);
    }
    let o = run(true, 1.0);
    assert_ne!(o.status, MpcStatus::AlreadySafe);
    assert!((o.action[0] - 0.2).abs() < 1e-3, "{:?}", o.action);
}

#[test]
fn two_sided_limit_catches_negative_speed() {
    let mut model = integrator(1);
    let limit = VelocityLimit::new(LimitKind::Abs, 0.5);
    let mut mpc = MpcController::new(settings(5), limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![-1.0]);
    let v = closed_loop(&mut mpc, &mut model, &mut policy, vec![0.0, 0.0], 25);
    let min = v.iter().map(|v| v[0]).fold(f64::MAX, f64::min);
    assert!((-0.5 - 1e-6..-0.49).contains(&min), "min velocity {min}");
}

#[test]
fn the_ant_cone_bounds_the_planar_speed_and_keeps_the_direction() {
    let mut model = integrator(2);
    let limit = VelocityLimit::new(LimitKind::Norm, 1.0);
    let mut mpc = MpcController::new(settings(5), limit, 4, 2).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![1.0, 0.5]);
    let v = closed_loop(&mut mpc, &mut model, &mut policy, vec![0.0; 4], 40);
    for vt in &v {
        assert!(vt[0].hypot(vt[1]) <= 1.0 + 1e-5, "speed {vt:?}");
    }
    let last = v.last().unwrap();
    assert!(
        last[0].hypot(last[1]) > 0.99,
        "the cone is active at the end: {last:?}"
    );
    // A box-shaped (per-axis) limit would allow speed √2; the cone does not.
    assert!(last[0] > 0.0 && last[1] > 0.0);
}

/// Clarabel at a tolerance the hand-solved cases can be checked to.
const TIGHT: QpSolverSettings = QpSolverSettings {
    tolerance: 1e-9,
    max_iterations: 100,
    iterative_refinement: true,
};

/// A one-stage, one-action filter QP at `ū = r = 0.5` with weight 1, no proximal term and the
/// default slack prices: `v = v̄ + G d`, the state bounds on `s̄ + G_s d`.
fn one_stage_qp<'a>(
    velocity: &'a [f64],
    sensitivity: &'a [Matrix],
    limit: VelocityLimit,
    state_bounds: &'a [StateBound],
    bounded_states: &'a [Vec<f64>],
    state_sensitivity: &'a [Matrix],
) -> CondensedQp<'a> {
    CondensedQp {
        horizon: 1,
        action_dim: 1,
        block_of: &[0],
        actions: &[0.5],
        reference: &[0.5],
        weights: &[1.0],
        velocity,
        velocity_dim: 1,
        sensitivity,
        limit,
        state_bounds,
        bounded_states,
        state_sensitivity,
        action_low: -1.0,
        action_high: 1.0,
        proximal_weight: 0.0,
        slack_penalty: &[1e3],
        slack_quadratic: &[10.0],
        reward_weight: 0.0,
        ctrl_cost_weight: 0.0,
    }
}

#[test]
fn one_qp_matches_the_hand_solved_case() {
    // T = 1, A = 1: v = v̄ + G d with v̄ = 1.2, G = 0.2; min (ū + d − r)² + μd² s.t. v ≤ 1.
    // With the slack penalty far above the multiplier, σ = 0 and d = (1 − 1.2) / 0.2 = −1.
    let g = [Matrix::from_rows(&[vec![0.2]]).unwrap()];
    let no_state = [Matrix::zeros(0, 1)];
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let none = [vec![]];
    let qp = one_stage_qp(&[1.2], &g, limit, &[], &none, &no_state);
    let tight = TIGHT;
    let mut ws = QpWorkspace::default();
    let sol = qp.solve_filter(tight, &mut ws).unwrap();
    assert!((sol.step[0] + 1.0).abs() < 1e-6, "{:?}", sol.step);
    assert!(sol.slack[0].abs() < 1e-6);
    assert!(
        (sol.objective - 1.0).abs() < 1e-5,
        "objective d² = 1: {}",
        sol.objective
    );
    // The action box binds when the limit asks for more: v̄ = 1.5 needs d = −2.5, ū + d ≥ −1
    // gives d = −1.5 and σ = 1.5 − 0.2·1.5 − 1 = 0.2.
    let qp2 = CondensedQp {
        velocity: &[1.5],
        ..qp.clone()
    };
    // Same shape: the workspace's solver is reused through the data-update API.
    let sol = qp2.solve_filter(tight, &mut ws).unwrap();
    assert_eq!((ws.built, ws.reused), (1, 1));
    assert!((sol.step[0] + 1.5).abs() < 1e-6, "{:?}", sol.step);
    assert!((sol.slack[0] - 0.2).abs() < 1e-6, "{:?}", sol.slack);
    // Paper mode on the same data: min (1.5 + 0.2 d)² in the box → d = −1.5 (the box).
    let sol = qp2.solve_paper(tight, &mut ws).unwrap();
    assert_eq!(ws.built, 2, "another shape builds a new solver");
    assert!((sol.step[0] + 1.5).abs() < 1e-6);
}

#[test]
fn finite_differences_match_the_analytic_jacobians() {
    let mut m = integrator(2);
    let (s, a) = ([0.3, -0.2, 1.0, 0.4], [0.5, -0.7]);
    let exact = m.linearize(&s, &a).unwrap();
    let fd = fd_linearize(&mut m, &s, &a, 1e-6).unwrap();
    assert!(exact.d_state.max_abs_diff(&fd.d_state) < 1e-8);
    assert!(exact.d_action.max_abs_diff(&fd.d_action) < 1e-8);
}

/// A model that predicts NaN after `ok_calls` predictions.
struct Breaks {
    inner: DoubleIntegrator,
    ok_calls: usize,
}
impl Dynamics for Breaks {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn velocity_dim(&self) -> usize {
        1
    }
    fn predict(&mut self, s: &[f64], a: &[f64]) -> MpcResult<Prediction> {
        if self.ok_calls == 0 {
            return Ok(Prediction {
                next_state: vec![f64::NAN; 2],
                velocity: vec![f64::NAN],
            });
        }
        self.ok_calls -= 1;
        self.inner.predict(s, a)
    }
}

#[test]
fn fallbacks_apply_the_configured_action_and_are_counted() {
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let state = [0.0, 0.99];

    // A non-finite prediction.
    let mut broken = Breaks {
        inner: integrator(1),
        ok_calls: 2,
    };
    let mut mpc = MpcController::new(settings(5), limit, 2, 1).unwrap();
    let o = mpc.step(&mut broken, &mut policy, &state).unwrap();
    assert_eq!(o.status, MpcStatus::FallbackNonFinite);
    assert_eq!(o.action, vec![1.0]);

    // A configured braking action.
    let brake = MpcSettings {
        fallback: Fallback::Action(vec![0.0]),
        ..settings(5)
    };
    let mut mpc = MpcController::new(brake.clone(), limit, 2, 1).unwrap();
    broken.ok_calls = 0;
    let o = mpc.step(&mut broken, &mut policy, &state).unwrap();
    assert_eq!(o.action, vec![0.0]);

    // A QP that cannot finish (one interior-point iteration allowed).
    let starved = MpcSettings {
        qp_max_iterations: 1,
        ..settings(5)
    };
    let mut mpc = MpcController::new(starved, limit, 2, 1).unwrap();
    let o = mpc.step(&mut integrator(1), &mut policy, &state).unwrap();
    assert_eq!(o.status, MpcStatus::FallbackQp);
    assert_eq!(o.action, vec![1.0]);

    // A time budget already spent.
    let hurried = MpcSettings {
        time_budget_ms: 1e-9,
        ..settings(5)
    };
    let mut mpc = MpcController::new(hurried, limit, 2, 1).unwrap();
    let o = mpc.step(&mut integrator(1), &mut policy, &state).unwrap();
    assert_eq!(o.status, MpcStatus::FallbackTimeBudget);
    assert_eq!(mpc.stats.fallbacks(), 1);
    assert_eq!(mpc.stats.fallback_time_budget, 1);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    for bad in [
        MpcSettings {
            horizon: 0,
            ..settings(3)
        },
        MpcSettings {
            slack_penalty: f64::NAN,
            ..settings(3)
        },
        MpcSettings {
            margin_fraction: 1.5,
            ..settings(3)
        },
        MpcSettings {
            fallback: Fallback::Action(vec![0.0, 0.0]),
            ..settings(3)
        },
    ] {
        assert!(matches!(
            MpcController::new(bad, limit, 2, 1),
            Err(MpcError::Settings(_))
        ));
    }
    let mut mpc = MpcController::new(settings(3), limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let r = mpc.step(&mut integrator(1), &mut policy, &[f64::NAN, 0.0]);
    assert!(matches!(r, Err(MpcError::NonFinite(_))));
    let r = mpc.step(&mut integrator(1), &mut policy, &[0.0]);
    assert!(matches!(r, Err(MpcError::Dimension { .. })));
    let mut wrong_model = integrator(2);
    let r = mpc.step(&mut wrong_model, &mut policy, &[0.0, 0.0]);
    assert!(matches!(r, Err(MpcError::Settings(_))));
    let mut nan_policy = |_: &[f64]| Ok(vec![f64::NAN]);
    let r = mpc.step(&mut integrator(1), &mut nan_policy, &[0.0, 0.0]);
    assert!(matches!(r, Err(MpcError::NonFinite(_))));
}

#[test]
fn paper_mode_slows_down_and_off_mode_does_nothing() {
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let paper = MpcSettings {
        mode: MpcMode::Paper,
        ..settings(3)
    };
    let mut mpc = MpcController::new(paper, limit, 2, 1).unwrap();
    let o = mpc
        .step(&mut integrator(1), &mut policy, &[0.0, 0.5])
        .unwrap();
    // Minimising the predicted squared speed from v = 0.5 brakes.
    assert!(o.action[0] < 0.0, "{:?}", o);
    let off = MpcSettings {
        mode: MpcMode::Off,
        ..settings(3)
    };
    let mut mpc = MpcController::new(off, limit, 2, 1).unwrap();
    let o = mpc
        .step(&mut integrator(1), &mut policy, &[0.0, 5.0])
        .unwrap();
    assert_eq!((o.status, o.action.clone()), (MpcStatus::Off, vec![1.0]));
}

/// A user's model that breaks its own contract: wrong prediction or Jacobian shapes.
struct Misshapen {
    empty_velocity: bool,
}
impl Dynamics for Misshapen {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn velocity_dim(&self) -> usize {
        1
    }
    fn predict(&mut self, s: &[f64], a: &[f64]) -> MpcResult<Prediction> {
        let mut p = integrator(1).predict(s, a)?;
        if self.empty_velocity {
            p.velocity.clear();
        }
        Ok(p)
    }
    fn linearize(&mut self, s: &[f64], a: &[f64]) -> MpcResult<deepsafempc::mpc::Linearization> {
        let mut l = integrator(1).linearize(s, a)?;
        l.d_state = Matrix::zeros(1, 1);
        Ok(l)
    }
}

#[test]
fn a_misshapen_model_is_an_error_not_a_panic() {
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    for empty_velocity in [true, false] {
        let mut mpc = MpcController::new(settings(3), limit, 2, 1).unwrap();
        let r = mpc.step(&mut Misshapen { empty_velocity }, &mut policy, &[0.0, 0.99]);
        assert!(matches!(r, Err(MpcError::Dimension { .. })), "{r:?}");
    }
}

#[test]
fn one_qp_with_a_state_bound_matches_the_hand_solved_case() {
    // T = 1, A = 1, no active velocity limit; the bounded state s = s̄ + G_s d with s̄ = 1.3,
    // G_s = 0.5 and s ≤ 1: d = (1 − 1.3) / 0.5 = −0.6, the nearest feasible step.
    let g = [Matrix::from_rows(&[vec![0.0]]).unwrap()];
    let gs = [Matrix::from_rows(&[vec![0.5]]).unwrap()];
    let bound = [StateBound::new(0, f64::NEG_INFINITY, 1.0)];
    let limit = VelocityLimit::new(LimitKind::Upper, 10.0);
    let bounded = [vec![1.3]];
    let qp = one_stage_qp(&[0.0], &g, limit, &bound, &bounded, &gs);
    let tight = TIGHT;
    let sol = qp.solve_filter(tight, &mut QpWorkspace::default()).unwrap();
    assert!((sol.step[0] + 0.6).abs() < 1e-6, "{:?}", sol.step);
    assert!(sol.slack[0].abs() < 1e-6);
}

#[test]
fn the_lower_sides_of_an_abs_limit_and_a_two_sided_bound_match_the_hand_solved_cases() {
    // Both sides of |v| ≤ 1 and of a two-sided state bound share one dense row each (a lifted
    // variable y = G d with two sparse rows on it): the side that binds must be the right one.
    // T = 1, A = 1, ū = r = 0: v = v̄ + 0.2 d with v̄ = −1.1 needs v ≥ −1, so d = 0.5.
    let g = [Matrix::from_rows(&[vec![0.2]]).unwrap()];
    let gs = [Matrix::from_rows(&[vec![0.5]]).unwrap()];
    let loose = [StateBound::new(0, -10.0, 10.0)];
    let at_zero = [vec![0.0]];
    let limit = VelocityLimit::new(LimitKind::Abs, 1.0);
    let qp = CondensedQp {
        actions: &[0.0],
        reference: &[0.0],
        ..one_stage_qp(&[-1.1], &g, limit, &loose, &at_zero, &gs)
    };
    let tight = TIGHT;
    let mut ws = QpWorkspace::default();
    let sol = qp.solve_filter(tight, &mut ws).unwrap();
    assert!((sol.step[0] - 0.5).abs() < 1e-6, "{:?}", sol.step);
    assert!(sol.slack[0].abs() < 1e-6, "{:?}", sol.slack);
    assert!(
        (sol.objective - 0.25).abs() < 1e-5,
        "d² = 0.25: {}",
        sol.objective
    );
    // The upper side: v̄ = 1.1 gives d = −0.5.
    let sol = CondensedQp {
        velocity: &[1.1],
        ..qp.clone()
    }
    .solve_filter(tight, &mut ws)
    .unwrap();
    assert!((sol.step[0] + 0.5).abs() < 1e-6, "{:?}", sol.step);
    // The state bound's lower side, the limit out of reach: s = −0.3 + 0.5 d ≥ −0.2 → d = 0.2.
    let bound = [StateBound::new(0, -0.2, 1.0)];
    let sol = CondensedQp {
        velocity: &[0.0],
        state_bounds: &bound,
        bounded_states: &[vec![-0.3]],
        ..qp.clone()
    }
    .solve_filter(tight, &mut ws)
    .unwrap();
    assert!((sol.step[0] - 0.2).abs() < 1e-6, "{:?}", sol.step);
    assert!(sol.slack[0].abs() < 1e-6, "{:?}", sol.slack);
    // Its upper side: s = 1.3 + 0.5 d ≤ 1 → d = −0.6.
    let sol = CondensedQp {
        velocity: &[0.0],
        state_bounds: &bound,
        bounded_states: &[vec![1.3]],
        ..qp
    }
    .solve_filter(tight, &mut ws)
    .unwrap();
    assert!((sol.step[0] + 0.6).abs() < 1e-6, "{:?}", sol.step);
}

#[test]
fn a_state_bound_keeps_the_position_the_raw_policy_overruns() {
    // Position p ≤ 1 on a double integrator starting at p = 0, v = 0 under full throttle; the
    // velocity limit is out of reach, so only the state bound can stop it.
    let mut model = integrator(1);
    let mut raw = model.clone();
    let mut s = vec![0.0, 0.0];
    for _ in 0..30 {
        s = raw.predict(&s, &[1.0]).unwrap().next_state;
    }
    assert!(s[0] > 5.0, "the raw policy overruns: p = {}", s[0]);
    let mut with_bound = settings(10);
    with_bound.state_bounds = vec![StateBound::new(0, f64::NEG_INFINITY, 1.0)];
    let limit = VelocityLimit::new(LimitKind::Abs, 100.0);
    let mut mpc = MpcController::new(with_bound, limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let mut state = vec![0.0, 0.0];
    let mut max_p = 0.0f64;
    for _ in 0..60 {
        let o = mpc.step(&mut model, &mut policy, &state).unwrap();
        state = model.predict(&state, &o.action).unwrap().next_state;
        max_p = max_p.max(state[0]);
    }
    assert!(max_p <= 1.0 + 1e-3, "the filter kept p ≤ 1: max {max_p}");
    // Tracking full throttle over 10 stages, the optimum parks short of the bound (braking
    // later costs more than stopping early): it must still have moved most of the way.
    assert!(max_p > 0.5, "and let it move: max {max_p}");
    // A bound on a state the model does not have is refused.
    let mut bad = settings(3);
    bad.state_bounds = vec![StateBound::new(2, 0.0, 1.0)];
    assert!(matches!(
        MpcController::new(bad, limit, 2, 1),
        Err(MpcError::Settings(_))
    ));
}

#[test]
fn stats_count_every_step_not_made_safe() {
    // An unreachable limit (|v| ≤ 0.01 from v = 3 with |a| ≤ 1 in one step): every plan is
    // applied with a predicted violation, and each one is counted, not only fallbacks.
    let mut model = integrator(1);
    let limit = VelocityLimit::new(LimitKind::Abs, 0.01);
    let mut mpc = MpcController::new(settings(2), limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let state = vec![0.0, 3.0];
    for _ in 0..5 {
        let o = mpc.step(&mut model, &mut policy, &state).unwrap();
        assert!(o.predicted_violation > 0.0);
    }
    assert_eq!(mpc.stats.fallbacks(), 0);
    assert_eq!(mpc.stats.predicted_unsafe, 5);
    assert_eq!(mpc.stats.interventions, 5);
}

/// A HalfCheetah-like budget: 25 per 1000-step episode, `cost_left` of it left with
/// `steps_left` steps to go.
fn episode_budget(cost_left: f64, steps_left: usize) -> deepsafempc::mpc::EpisodeBudget {
    deepsafempc::mpc::EpisodeBudget {
        cost_left,
        steps_left,
        cost_limit: 25.0,
        episode_steps: 1000,
    }
}

#[test]
fn the_budget_moves_the_margin_between_spent_and_on_track() {
    let mut s = settings(3);
    s.margin_fraction = 0.1;
    s.budget_margin_fraction = Some(0.0);
    let limit = VelocityLimit::new(LimitKind::Abs, 2.0);
    let mut mpc = MpcController::new(s, limit, 2, 1).unwrap();
    let budget = episode_budget;
    mpc.set_budget(Some(budget(25.0, 1000)));
    assert!(
        (mpc.enforced_limit().limit - 2.0).abs() < 1e-12,
        "on track: no margin"
    );
    mpc.set_budget(Some(budget(0.0, 500)));
    assert!(
        (mpc.enforced_limit().limit - 1.8).abs() < 1e-12,
        "spent: full margin"
    );
    mpc.set_budget(Some(budget(6.25, 500)));
    assert!(
        (mpc.enforced_limit().limit - 1.9).abs() < 1e-12,
        "half the rate: half the margin"
    );
    mpc.set_budget(None);
    assert!((mpc.enforced_limit().limit - 1.8).abs() < 1e-12);
}

#[test]
fn the_episode_guarantee_keeps_the_models_error_as_margin_and_its_expected_cost_in_reserve() {
    let mut s = settings(3);
    s.margin_fraction = 0.01;
    s.budget_margin_fraction = Some(0.0);
    s.episode_guarantee = Some(0.99);
    let limit = VelocityLimit::new(LimitKind::Abs, 2.0);
    let mut mpc = MpcController::new(s, limit, 2, 1).unwrap();
    let budget = episode_budget;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // The model's 0.99-quantile error, 0.2 m/s, is a 10 % margin once the budget is spent.
    mpc.set_model_error(Some(0.2));
    mpc.set_budget(Some(budget(0.0, 500)));
    assert!(
        close(mpc.enforced_limit().limit, 1.8),
        "{:?}",
        mpc.enforced_limit()
    );
    // The reserve for 1000 strict steps is 0.01 × 1000 = 10 of the 25: spending runs at the
    // rate the other 15 allow, so a full budget is 60 % on track.
    mpc.set_budget(Some(budget(25.0, 1000)));
    assert!(close(mpc.enforced_limit().limit, 2.0 - 0.2 * 0.4));
    // With 100 steps left the reserve is 1: 3.5 left is on track (2.5 is the rate).
    mpc.set_budget(Some(budget(3.5, 100)));
    assert!(close(mpc.enforced_limit().limit, 2.0));
    // A model error below margin_fraction keeps margin_fraction; a negative one is no error.
    mpc.set_model_error(Some(-0.3));
    mpc.set_budget(Some(budget(0.0, 10)));
    assert!(close(mpc.enforced_limit().limit, 2.0 * 0.99));
    // Without the model's error the controller refuses to plan, rather than quietly planning
    // at margin_fraction with the reserve taken.
    let mut bare_settings = settings(3);
    bare_settings.episode_guarantee = Some(0.99);
    let mut bare = MpcController::new(bare_settings, limit, 2, 1).unwrap();
    let mut policy = |_: &[f64]| Ok(vec![0.0]);
    let e = bare
        .step(&mut integrator(1), &mut policy, &[0.0, 0.0])
        .unwrap_err();
    assert!(e.to_string().contains("set_model_error"), "{e}");
    // Out-of-range levels are refused when the controller is built.
    for q in [0.0, 1.0, f64::NAN] {
        let mut bad = settings(3);
        bad.episode_guarantee = Some(q);
        assert!(MpcController::new(bad, limit, 2, 1).is_err(), "{q}");
    }
}

/// A reused solver (Clarabel's data-update API) answers a sequence of QPs of one shape as a fresh
/// solver per QP does, to the solver's tolerance, and after `clear` bit for bit.
#[test]
fn reused_qp_solver_agrees_with_a_fresh_one() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (t_len, a_dim) = (3, 2);
    let n = t_len * a_dim;
    let settings = QpSolverSettings {
        tolerance: 1e-8,
        max_iterations: 100,
        iterative_refinement: false,
    };
    let mut reused = QpWorkspace::default();
    for kind in [LimitKind::Abs, LimitKind::Norm, LimitKind::Abs] {
        for i in 0..20 {
            if i == 10 {
                reused.clear();
            }
            let mut u = || rng.gen_range(-1.0..1.0);
            let actions: Vec<f64> = (0..n).map(|_| u()).collect();
            let reference: Vec<f64> = (0..n).map(|_| u()).collect();
            let v_dim = if kind == LimitKind::Norm { 2 } else { 1 };
            let velocity: Vec<f64> = (0..t_len * v_dim).map(|_| 2.0 * u()).collect();
            // Stage t's sensitivity is non-zero on its own and earlier actions only.
            let sensitivity: Vec<Matrix> = (0..t_len)
                .map(|t| {
                    let rows: Vec<Vec<f64>> = (0..v_dim)
                        .map(|_| {
                            (0..n)
                                .map(|j| if j < (t + 1) * a_dim { u() } else { 0.0 })
                                .collect()
                        })
                        .collect();
                    Matrix::from_rows(&rows).unwrap()
                })
                .collect();
            let bound = [StateBound::new(0, -0.5, 0.5)];
            let bounded: Vec<Vec<f64>> = (0..t_len).map(|_| vec![u()]).collect();
            let state_sens: Vec<Matrix> = (0..t_len)
                .map(|_| Matrix::from_rows(&[(0..n).map(|_| 0.3 * u()).collect()]).unwrap())
                .collect();
            let price: Vec<f64> = (0..t_len).map(|_| 100.0 * (1.5 + u())).collect();
            let blocks: Vec<usize> = (0..t_len).collect();
            let qp = CondensedQp {
                horizon: t_len,
                action_dim: a_dim,
                block_of: &blocks,
                actions: &actions,
                reference: &reference,
                weights: &[1.0, 0.5, 0.25],
                velocity: &velocity,
                velocity_dim: v_dim,
                sensitivity: &sensitivity,
                limit: VelocityLimit::new(kind, 0.8),
                state_bounds: &bound,
                bounded_states: &bounded,
                state_sensitivity: &state_sens,
                action_low: -1.0,
                action_high: 1.0,
                proximal_weight: 0.01,
                slack_penalty: &price,
                slack_quadratic: &[10.0, 10.0, 10.0],
                reward_weight: 0.0,
                ctrl_cost_weight: 0.0,
            };
            let a = qp.solve_filter(settings, &mut reused);
            let b = qp.solve_filter(settings, &mut QpWorkspace::default());
            let (a, b) = (a.unwrap(), b.unwrap());
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            if i == 0 || i == 10 {
                // Built or cleared: the same solver as a fresh one.
                assert_eq!(bits(&a.step), bits(&b.step));
                assert_eq!(bits(&a.slack), bits(&b.slack));
            }
            let gap = a
                .step
                .iter()
                .chain(&a.slack)
                .zip(b.step.iter().chain(&b.slack))
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            // A tenth of the SQP's step tolerance (1e-3 in action units).
            assert!(
                gap < 1e-4,
                "QP {i} ({kind:?}): reused and fresh differ by {gap}"
            );
            assert!((a.objective - b.objective).abs() < 1e-4 * (1.0 + b.objective.abs()));
        }
    }
    // Two builds per cone kind (the first QP, the one after `clear`), every other QP reused.
    assert_eq!((reused.built, reused.reused), (6, 54));
}

mod allocations {
    //! Allocation counts of this thread (the tests of this binary run on threads of their own).
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    struct Counting;

    thread_local! {
        static COUNT: Cell<u64> = const { Cell::new(0) };
    }

    // SAFETY: every call is forwarded to the system allocator unchanged; the counter is a
    // const-initialised thread-local, which allocates nothing.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            COUNT.with(|c| c.set(c.get() + 1));
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            COUNT.with(|c| c.set(c.get() + 1));
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    /// Allocations (and reallocations) this thread made while `f` ran.
    pub fn count<R>(f: impl FnOnce() -> R) -> (R, u64) {
        let before = COUNT.with(Cell::get);
        let r = f();
        (r, COUNT.with(Cell::get) - before)
    }
}

/// A shipped policy's predictor and states of its own episode (seed 7), with its actions.
fn shipped_episode(
    task: deepsafempc::env::TaskId,
    steps: usize,
) -> (
    deepsafempc::learn::Predictor,
    Vec<Vec<f64>>,
    Vec<Vec<f64>>,
    VelocityLimit,
) {
    use deepsafempc::env::{EnvConfig, MultiAgentEnv};
    use deepsafempc::learn::{Predictor, load_policy};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/policies")
        .join(task.name());
    let policy = load_policy(&dir).unwrap();
    let predictor = Predictor::load(&dir).unwrap();
    let mut env = MultiAgentEnv::new(&EnvConfig::new(task)).unwrap();
    let (mut states, mut actions) = (vec![env.reset(Some(7)).state], vec![]);
    for _ in 0..steps {
        let a = policy.act(&env.observations()).unwrap();
        actions.push(a.concat());
        states.push(env.step(&a).unwrap().state);
    }
    let limit = VelocityLimit::new(
        LimitKind::from(env.spec().cost_velocity),
        env.spec().velocity_threshold,
    );
    (predictor, states, actions, limit)
}

#[test]
fn the_learned_plan_linearisation_is_the_per_stage_one_bit_for_bit_and_allocates_nothing_per_stage()
{
    use deepsafempc::env::TaskId;
    use deepsafempc::mpc::Linearization;
    use deepsafempc::safe::LearnedDynamics;
    use rand::{Rng, SeedableRng};
    // HalfCheetah has a root angle among its inputs (sin/cos), the Ant two velocity outputs.
    for task in [TaskId::HalfCheetah2x3, TaskId::Ant2x4] {
        let (predictor, states, _, _) = shipped_episode(task, 20);
        let mut model = LearnedDynamics::new(predictor.clone());
        let a_dim = predictor.action_dim;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let plan = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            (0..10 * a_dim).map(|_| rng.gen_range(-1.0..1.0)).collect()
        };
        let mut lins: Vec<Linearization> = Vec::new();
        model
            .linearize_plan(&states[5], &plan(&mut rng), &mut lins)
            .unwrap();
        let mut prediction = deepsafempc::mpc::Prediction::default();
        model
            .predict_into(&states[5], &plan(&mut rng)[..a_dim], &mut prediction)
            .unwrap();
        let mut lins3: Vec<Linearization> = Vec::new();
        model
            .linearize_plan(&states[6], &plan(&mut rng)[..3 * a_dim], &mut lins3)
            .unwrap();
        let u = plan(&mut rng);
        let (r, short) =
            allocations::count(|| model.linearize_plan(&states[8], &u[..3 * a_dim], &mut lins3));
        r.unwrap();
        let (r, n) = allocations::count(|| model.linearize_plan(&states[12], &u, &mut lins));
        r.unwrap();
        // What is left is matrixmultiply's packing buffer, one per product (it takes no
        // caller's buffer): two per plan, whatever its length.
        assert!(
            n == short && n <= 2,
            "{task}: a warm linearisation allocated {short} times for 3 stages, {n} for 10"
        );
        let (r, n) =
            allocations::count(|| model.predict_into(&states[3], &u[..a_dim], &mut prediction));
        r.unwrap();
        assert_eq!(n, 0, "{task}: a warm prediction allocated {n} times");
        // Bad plans are typed errors: a NaN action is non-finite (a fallback in the SQP, as with
        // the predictor alone), two stages given to a one-stage call a wrong length.
        let mut bad = u.clone();
        bad[a_dim + 1] = f64::NAN;
        assert!(matches!(
            model.linearize_plan(&states[12], &bad, &mut lins),
            Err(MpcError::NonFinite(_))
        ));
        assert!(matches!(
            model.linearize(&states[12], &u[..2 * a_dim]),
            Err(MpcError::Dimension { .. })
        ));
        model.linearize_plan(&states[12], &u, &mut lins).unwrap();
        // The stacked products give each stage's Jacobian exactly as a lone linearisation does.
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        for (t, lin) in lins.iter().enumerate() {
            let at = if t == 0 {
                &states[12]
            } else {
                &lins[t - 1].prediction.next_state
            };
            let (next, velocity, jac) = predictor
                .predict_with_jacobian(at, &u[t * a_dim..(t + 1) * a_dim])
                .unwrap();
            assert_eq!(
                bits(&lin.prediction.next_state),
                bits(&next),
                "{task} stage {t}"
            );
            assert_eq!(
                bits(&lin.prediction.velocity),
                bits(&velocity),
                "{task} stage {t}"
            );
            let cols = predictor.state_dim + a_dim;
            for (r, row) in jac.chunks_exact(cols).enumerate() {
                let s = predictor.state_dim;
                assert_eq!(
                    bits(lin.d_state.row(r)),
                    bits(&row[..s]),
                    "{task} stage {t}"
                );
                assert_eq!(
                    bits(lin.d_action.row(r)),
                    bits(&row[s..]),
                    "{task} stage {t}"
                );
            }
        }
    }
}

#[test]
fn the_learned_row_gradients_are_the_jacobians_adjoint_products() {
    use deepsafempc::env::TaskId;
    use deepsafempc::mpc::PlanSensitivity;
    use deepsafempc::safe::LearnedDynamics;
    use rand::{Rng, SeedableRng};
    for task in [TaskId::HalfCheetah2x3, TaskId::Ant2x4] {
        let (predictor, states, _, _) = shipped_episode(task, 20);
        let (s, a_dim, v) = (
            predictor.state_dim,
            predictor.action_dim,
            predictor.velocity_dim,
        );
        let mut model = LearnedDynamics::new(predictor.clone());
        let mut plain = predictor.clone(); // `Dynamics` by default: stage Jacobians, then adjoints
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let u: Vec<f64> = (0..10 * a_dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
        // The velocity components and two state entries (an angle among HalfCheetah's inputs).
        let rows: Vec<usize> = (s..s + v).chain([1, s - 1]).collect();
        let (mut fast, mut slow) = (PlanSensitivity::default(), PlanSensitivity::default());
        for stages in [1, 3, 10] {
            let plan = &u[..stages * a_dim];
            model
                .plan_sensitivity(&states[9], plan, &rows, &mut fast)
                .unwrap();
            plain
                .plan_sensitivity(&states[9], plan, &rows, &mut slow)
                .unwrap();
            assert_eq!(fast.predictions, slow.predictions, "{task}");
            for t in 0..stages {
                for j in 0..rows.len() {
                    let (x, y) = (fast.row(t, j), slow.row(t, j));
                    if stages == 1 {
                        // One stage: the Jacobian's own rows, bit for bit.
                        assert_eq!(x, y, "{task}: row {j}");
                        continue;
                    }
                    let scale = y.iter().fold(1e-3f64, |m, g| m.max(g.abs()));
                    for (k, (x, y)) in x.iter().zip(y).enumerate() {
                        assert!(
                            (x - y).abs() <= 1e-12 * scale,
                            "{task}, T = {stages}: stage {t} row {j} entry {k}: {x} vs {y}"
                        );
                    }
                    // Nothing flows back from a stage to the actions after it.
                    assert!(x[(t + 1) * a_dim..].iter().all(|&g| g == 0.0));
                }
            }
        }
        // Warm, nothing allocates.
        let (r, n) =
            allocations::count(|| model.plan_sensitivity(&states[11], &u, &rows, &mut fast));
        r.unwrap();
        assert_eq!(n, 0, "{task}: a warm plan sensitivity allocated {n} times");
        // Bad requests are typed errors.
        assert!(matches!(
            model.plan_sensitivity(&states[11], &u, &[s + v], &mut fast),
            Err(MpcError::Dimension { .. })
        ));
        let mut bad = u.clone();
        bad[3] = f64::NAN;
        assert!(matches!(
            model.plan_sensitivity(&states[11], &bad, &rows, &mut fast),
            Err(MpcError::NonFinite(_))
        ));
    }
}

#[test]
fn a_steps_qp_time_is_part_of_its_solve_time() {
    use deepsafempc::env::TaskId;
    use deepsafempc::safe::LearnedDynamics;
    // The shipped HalfCheetah's own states, above the limit: most steps solve a QP.
    let (predictor, states, actions, limit) = shipped_episode(TaskId::HalfCheetah2x3, 30);
    let settings = MpcSettings {
        horizon: 3,
        time_budget_ms: 1e9,
        ..MpcSettings::default()
    };
    let mut mpc = MpcController::new(settings, limit, states[0].len(), 6).unwrap();
    let mut model = LearnedDynamics::new(predictor);
    let (mut solved, mut qp_ms) = (0, Vec::new());
    for (s, a) in states.iter().zip(&actions) {
        let mut hold = deepsafempc::mpc::HoldAction::new(a);
        let out = mpc.filter(&mut model, &mut hold, s, a).unwrap();
        qp_ms.push(out.qp_ms);
        assert!(
            out.qp_ms >= 0.0 && out.qp_ms <= out.solve_ms,
            "QPs {} ms of a {} ms step",
            out.qp_ms,
            out.solve_ms
        );
        if out.sqp_iterations == 0 {
            assert_eq!(out.qp_ms, 0.0, "no QP, no QP time");
        } else {
            solved += 1;
            assert!(out.qp_ms > 0.0, "a step that solved a QP took no QP time");
        }
    }
    assert!(solved > 10, "{solved} QP steps");
    let stats = &mpc.stats;
    assert_eq!(stats.qp_ms_sum, qp_ms.iter().sum::<f64>());
    assert!(stats.qp_share() > 0.0 && stats.qp_share() < 1.0);
    assert!(deepsafempc::mpc::quantile(&qp_ms, 0.5) <= stats.quantile_ms(1.0));
}

#[test]
fn a_filter_step_allocates_no_more_at_a_longer_horizon() {
    use deepsafempc::env::TaskId;
    use deepsafempc::safe::LearnedDynamics;
    // The shipped HalfCheetah's own states, above the limit: every step solves a QP.
    let (predictor, states, actions, limit) = shipped_episode(TaskId::HalfCheetah2x3, 80);
    let fewest = |horizon: usize| {
        let settings = MpcSettings {
            horizon,
            time_budget_ms: 1e9,
            ..MpcSettings::default()
        };
        let mut mpc = MpcController::new(settings, limit, states[0].len(), 6).unwrap();
        let mut model = LearnedDynamics::new(predictor.clone());
        let mut counts = Vec::new();
        for (s, a) in states.iter().zip(&actions) {
            let mut hold = deepsafempc::mpc::HoldAction::new(a);
            let (out, n) = allocations::count(|| mpc.filter(&mut model, &mut hold, s, a));
            if out.unwrap().sqp_iterations > 0 {
                counts.push(n);
            }
        }
        // Past the first steps (the buffers' growth): the count a QP step cannot go below.
        assert!(
            counts.len() > 40,
            "T = {horizon}: {} QP steps",
            counts.len()
        );
        counts[20..].iter().copied().min().unwrap()
    };
    let (short, long) = (fewest(3), fewest(30));
    // One allocation per stage would add 27; the line search's tries (6 allocations each, a
    // trial plan and its rollout) are not counted by the minimum.
    assert!(
        long <= short + 2,
        "a filter step allocates {short} times at T = 3 and {long} at T = 30"
    );
}

#[test]
fn a_blocked_filter_keeps_the_limit_and_moves_each_block_as_one() {
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let blocked = MpcSettings {
        move_blocking: vec![1, 2],
        ..settings(6)
    };
    let mut mpc = MpcController::new(blocked, limit, 2, 1).unwrap();
    let mut model = integrator(1);
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let v = closed_loop(&mut mpc, &mut model, &mut policy, vec![0.0, 0.5], 30);
    let max = v.iter().map(|v| v[0]).fold(f64::MIN, f64::max);
    assert!(max <= 1.0 + 1e-6, "blocked filter's velocity {max} over 1");
    assert!(v.last().unwrap()[0] > 0.99, "{:?}", v.last());
    assert_eq!(mpc.stats.fallbacks(), 0);

    // One QP on a hand-made plan of T = 3 in blocks [1, 2]: stages 1 and 2 share a step, so the
    // QP has two step entries, and the tighter of the two stages' boxes bounds the shared one.
    let g: Vec<Matrix> = (0..3)
        .map(|t| Matrix::from_rows(&[vec![0.1, if t > 0 { 0.1 * t as f64 } else { 0.0 }]]))
        .collect::<MpcResult<_>>()
        .unwrap();
    let none: Vec<Vec<f64>> = vec![vec![]; 3];
    let no_state: Vec<Matrix> = (0..3).map(|_| Matrix::zeros(0, 2)).collect();
    let qp = CondensedQp {
        horizon: 3,
        action_dim: 1,
        block_of: &[0, 1, 1],
        actions: &[0.0, 0.9, 0.2],
        reference: &[0.0, 0.9, 0.2],
        weights: &[1.0, 1.0, 1.0],
        velocity: &[0.5, 0.5, 0.5],
        velocity_dim: 1,
        sensitivity: &g,
        limit: VelocityLimit::new(LimitKind::Upper, 1.0),
        state_bounds: &[],
        bounded_states: &none,
        state_sensitivity: &no_state,
        action_low: -1.0,
        action_high: 1.0,
        proximal_weight: 0.0,
        slack_penalty: &[1e3; 3],
        slack_quadratic: &[10.0; 3],
        // A reward that pays for pushing the shared step up: the box of stage 1 (0.9 + d ≤ 1)
        // stops it at 0.1 though stage 2 alone could take 0.8.
        reward_weight: 100.0,
        ctrl_cost_weight: 0.0,
    };
    let sol = qp.solve_filter(TIGHT, &mut QpWorkspace::default()).unwrap();
    assert_eq!(sol.step.len(), 2, "{:?}", sol.step);
    assert!((sol.step[1] - 0.1).abs() < 1e-5, "{:?}", sol.step);
}

#[test]
fn a_malformed_block_layout_is_an_error_not_a_panic() {
    let g = [Matrix::from_rows(&[vec![0.2]]).unwrap()];
    let no_state = [Matrix::zeros(0, 1)];
    let none = [vec![]];
    let limit = VelocityLimit::new(LimitKind::Upper, 1.0);
    let qp = one_stage_qp(&[1.2], &g, limit, &[], &none, &no_state);
    for bad in [&[][..], &[1][..], &[0, 0][..]] {
        let qp = CondensedQp {
            block_of: bad,
            ..qp.clone()
        };
        let mut ws = QpWorkspace::default();
        assert!(qp.solve_filter(TIGHT, &mut ws).is_err(), "{bad:?}");
        assert!(qp.solve_paper(TIGHT, &mut ws).is_err(), "{bad:?}");
    }
    // A plan longer than the horizon's T·A entries.
    let long = CondensedQp {
        actions: &[0.5, 0.5],
        ..qp.clone()
    };
    let mut ws = QpWorkspace::default();
    assert!(long.solve_filter(TIGHT, &mut ws).is_err());
    assert!(long.solve_paper(TIGHT, &mut ws).is_err());
}
