//! The learned predictor as MPC dynamics, with its exact Jacobians: the adapter between `learn`
//! (the model) and `mpc` (which knows only the [`Dynamics`] trait).

use crate::learn::Predictor;
use crate::mpc::{Dynamics, Linearization, Matrix, MpcError, MpcResult, Prediction, check_vector};

impl Predictor {
    fn mpc_inputs(&self, state: &[f64], action: &[f64]) -> MpcResult<()> {
        check_vector("state", state, self.state_dim)?;
        check_vector("action", action, self.action_dim)
    }
}

impl Dynamics for Predictor {
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn velocity_dim(&self) -> usize {
        self.velocity_dim
    }
    fn predict(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Prediction> {
        self.mpc_inputs(state, action)?;
        let (next_state, velocity) = Predictor::predict(self, state, action)
            .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        Ok(Prediction {
            next_state,
            velocity,
        })
    }
    fn linearize(&mut self, state: &[f64], action: &[f64]) -> MpcResult<Linearization> {
        self.mpc_inputs(state, action)?;
        let (next_state, velocity, jac) = self
            .predict_with_jacobian(state, action)
            .map_err(|e| MpcError::Dynamics(e.to_string()))?;
        let (s, a) = (self.state_dim, self.action_dim);
        let rows = s + self.velocity_dim;
        let mut d_state = Matrix::zeros(rows, s);
        let mut d_action = Matrix::zeros(rows, a);
        for r in 0..rows {
            let row = &jac[r * (s + a)..(r + 1) * (s + a)];
            d_state.row_mut(r).copy_from_slice(&row[..s]);
            d_action.row_mut(r).copy_from_slice(&row[s..]);
        }
        Ok(Linearization {
            prediction: Prediction {
                next_state,
                velocity,
            },
            d_state,
            d_action,
        })
    }
}
