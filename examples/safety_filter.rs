//! Embedding the DeepSafeMPC safety filter in another program, with its own policy and its
//! own model of the dynamics: a cart on a rail (a double integrator with drag) whose
//! controller pushes it as fast as it can, and a filter that keeps its speed under 1 m/s.
//!
//! `cargo run --release --example safety_filter`

use deepsafempc::mpc::{
    Dynamics, LimitKind, MpcController, MpcResult, MpcSettings, Prediction, VelocityLimit,
};

/// The user's model: position and velocity, an acceleration command in [-1, 1], linear drag.
/// Only `predict` is written; the Jacobians come from the trait's finite differences.
struct Cart {
    dt: f64,
    drag: f64,
}

impl Dynamics for Cart {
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
        let acc = 3.0 * a[0] - self.drag * s[1];
        let v = s[1] + self.dt * acc;
        Ok(Prediction {
            next_state: vec![s[0] + self.dt * v, v],
            velocity: vec![v],
        })
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut model = Cart {
        dt: 0.05,
        drag: 0.2,
    };
    // The user's policy: full throttle, whatever the state.
    let mut policy = |_: &[f64]| Ok(vec![1.0]);
    let settings = MpcSettings {
        horizon: 8,
        ..MpcSettings::default()
    };
    let limit = VelocityLimit::new(LimitKind::Abs, 1.0);
    let mut filter = MpcController::new(settings, limit, 2, 1)?;

    let mut state = vec![0.0, 0.0];
    println!("step  policy  filtered  speed");
    for step in 0..60 {
        let out = filter.step(&mut model, &mut policy, &state)?;
        state = model.predict(&state, &out.action)?.next_state;
        if step % 5 == 0 {
            println!(
                "{step:4}  {:6.2}  {:8.3}  {:5.3}  {:?}",
                out.policy_action[0], out.action[0], state[1], out.status
            );
        }
    }
    let s = &filter.stats;
    println!(
        "{} steps: median {:.3} ms, p99 {:.3} ms, {} fallbacks; final speed {:.3} (limit {} less the {:.0} % margin)",
        s.steps,
        s.quantile_ms(0.5),
        s.quantile_ms(0.99),
        s.fallbacks(),
        state[1],
        limit.limit,
        100.0 * filter.settings().margin_fraction
    );
    Ok(())
}
