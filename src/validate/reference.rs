//! Reading reference trajectories (the `refdata` JSON layout): an initial state, a sequence of
//! global actions and, optionally, the per-step results MuJoCo produced.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Error, Result};

/// The exact generalized state a reference run starts from.
#[derive(Debug, Clone, Deserialize)]
pub struct InitState {
    /// `qpos` at the start, MuJoCo order (length nq; Ant's quaternion w-first).
    pub qpos: Vec<f64>,
    /// `qvel` at the start (length nv).
    pub qvel: Vec<f64>,
}

/// Column-wise per-step records; row k is the state after `actions[k]`.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct StepColumns {
    /// Generalized positions after each step (length nq each).
    #[serde(default)]
    pub qpos: Vec<Vec<f64>>,
    /// Generalized velocities after each step (length nv each).
    #[serde(default)]
    pub qvel: Vec<Vec<f64>>,
    /// Finite-difference torso x velocity of each step.
    #[serde(default)]
    pub x_velocity: Vec<f64>,
    /// Finite-difference torso y velocity of each step.
    #[serde(default)]
    pub y_velocity: Vec<f64>,
    /// The velocity the Safety-Gymnasium cost thresholds, per step.
    #[serde(default)]
    pub sg_velocity: Vec<f64>,
    /// Reward of each step.
    #[serde(default)]
    pub reward: Vec<f64>,
    /// Safety-Gymnasium cost (0 or 1) of each step.
    #[serde(default)]
    pub cost: Vec<f64>,
    /// Whether each step is unhealthy (Ant-v4's termination; the run steps on regardless).
    #[serde(default)]
    pub terminated: Vec<bool>,
}

/// A reference run: at least `init` and `actions`; `steps` when it came from a simulator.
#[derive(Debug, Clone, Deserialize)]
pub struct ReferenceRun {
    /// The initial state.
    pub init: InitState,
    /// Global actions in actuator order, one per step (length nu each).
    pub actions: Vec<Vec<f64>>,
    /// What the simulator recorded (empty columns when the file has none).
    #[serde(default)]
    pub steps: StepColumns,
    /// The file it was read from (not in the JSON).
    #[serde(skip)]
    pub path: PathBuf,
}

impl ReferenceRun {
    /// Reads a reference file; fails with [`Error::Reference`] if it is not the `refdata` layout.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let text = crate::validate::refdata::read_text(&path)?;
        let mut run: ReferenceRun = serde_json::from_str(&text).map_err(|e| Error::Reference {
            path: path.clone(),
            message: e.to_string(),
        })?;
        run.path = path;
        Ok(run)
    }

    /// Checks the file against a model's dimensions: `init` of length nq / nv, every action of
    /// length nu, every recorded qpos / qvel row of length nq / nv, all finite. Names the first
    /// row that is not.
    pub fn check_dims(&self, nq: usize, nv: usize, nu: usize) -> Result<()> {
        let bad = |message: String| Error::Reference {
            path: self.path.clone(),
            message,
        };
        let check = |what: &str, row: &[f64], len: usize| -> Result<()> {
            if row.len() != len {
                return Err(bad(format!(
                    "{what} has {} entries, expected {len}",
                    row.len()
                )));
            }
            if let Some(i) = row.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!("{what}[{i}] is not finite ({})", row[i])));
            }
            Ok(())
        };
        check("init.qpos", &self.init.qpos, nq)?;
        check("init.qvel", &self.init.qvel, nv)?;
        for (k, a) in self.actions.iter().enumerate() {
            check(&format!("actions[{k}]"), a, nu)?;
        }
        for (k, q) in self.steps.qpos.iter().enumerate() {
            check(&format!("steps.qpos[{k}]"), q, nq)?;
        }
        for (k, v) in self.steps.qvel.iter().enumerate() {
            check(&format!("steps.qvel[{k}]"), v, nv)?;
        }
        Ok(())
    }
}
