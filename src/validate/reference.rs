//! Reading reference trajectories (the `refdata` JSON layout): an initial state, a sequence of
//! global actions and, optionally, the per-step results MuJoCo produced.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{Error, Result};

#[derive(Debug, Clone, Deserialize)]
pub struct InitState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
}

/// Column-wise per-step records; row k is the state after `actions[k]`.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct StepColumns {
    #[serde(default)]
    pub qpos: Vec<Vec<f64>>,
    #[serde(default)]
    pub qvel: Vec<Vec<f64>>,
    #[serde(default)]
    pub x_velocity: Vec<f64>,
    #[serde(default)]
    pub y_velocity: Vec<f64>,
    #[serde(default)]
    pub sg_velocity: Vec<f64>,
    #[serde(default)]
    pub reward: Vec<f64>,
    #[serde(default)]
    pub cost: Vec<f64>,
    #[serde(default)]
    pub terminated: Vec<bool>,
}

/// A reference run: at least `init` and `actions`; `steps` when it came from a simulator.
#[derive(Debug, Clone, Deserialize)]
pub struct ReferenceRun {
    pub init: InitState,
    pub actions: Vec<Vec<f64>>,
    #[serde(default)]
    pub steps: StepColumns,
    #[serde(skip)]
    pub path: PathBuf,
}

impl ReferenceRun {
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
