//! The Rapier backend with MuJoCo contacts against the MuJoCo backend, state by state
//! (cargo feature `mujoco`).
//!
//! Along a MuJoCo trajectory, each control step starts both engines from MuJoCo's exact state:
//! the contacts and forces of the forward pass there (count, penetration, normal and friction
//! force) and the state one control step later are compared. Errors therefore do not
//! compound: a wrong formula shows up at the step it acts, not as chaotic drift later.

use serde::Serialize;

use crate::env::{AssetSource, TaskId};
use crate::error::{Error, Result};
use crate::physics::mujoco::MujocoBackend;
use crate::physics::rapier::Contacts;
use crate::physics::{PhysicsBackend, RapierBackend, RapierSettings};

/// Worst per-step differences along one run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StepComparison {
    /// Control steps compared.
    pub steps: usize,
    /// Control steps where the number of detected contacts (MuJoCo's `ncon`) or of active ones
    /// differs.
    pub contact_count_mismatches: usize,
    /// Mean number of active contacts per state.
    pub mean_active_contacts: f64,
    /// Max |Δ| of the deepest contact distance (m).
    pub max_penetration_err: f64,
    /// Max |Δ| of the summed normal force, relative to MuJoCo's summed normal force (floored at
    /// 1 N).
    pub max_normal_force_rel_err: f64,
    /// Max |Δ| of the summed friction force magnitude, relative as above.
    pub max_friction_force_rel_err: f64,
    /// Max |Δ qpos| after one control step from the same state.
    pub max_qpos_err: f64,
    /// Max |Δ qvel| after one control step from the same state.
    pub max_qvel_err: f64,
}

/// Compares the engines along MuJoCo's trajectory from `(qpos0, qvel0)` under `actions`
/// (global actuator order).
pub fn compare_along(
    task: TaskId,
    qpos0: &[f64],
    qvel0: &[f64],
    actions: &[Vec<f64>],
) -> Result<StepComparison> {
    let model = AssetSource::Embedded.load(task.spec().asset)?;
    let settings = RapierSettings {
        contacts: Contacts::Mujoco,
        ..Default::default()
    };
    let mut rapier = RapierBackend::new(model.clone(), &settings)?;
    let mut mujoco = MujocoBackend::new(model.clone())?;
    let (nq, nv) = (model.nq(), model.nv());
    mujoco.set_state(qpos0, qvel0)?;
    let (mut q, mut v) = (vec![0.0; nq], vec![0.0; nv]);
    let (mut q_r, mut v_r) = (vec![0.0; nq], vec![0.0; nv]);
    let mut out = StepComparison::default();
    let mut active_sum = 0usize;
    for a in actions {
        mujoco.get_state(&mut q, &mut v);
        rapier.set_state(&q, &v)?;
        rapier
            .constraint_snapshot(a)
            .ok_or_else(|| Error::Diverged("the Rapier forward pass is not finite".into()))?;
        let ours = rapier.contact_report().cloned().unwrap_or_default();
        let theirs = mujoco.forward_report(a)?;
        if ours.contacts != theirs.contacts || ours.active_contacts != theirs.active_contacts {
            out.contact_count_mismatches += 1;
        }
        active_sum += theirs.active_contacts;
        let scale = theirs.normal_force.max(1.0);
        out.max_penetration_err = out
            .max_penetration_err
            .max((ours.min_dist - theirs.min_dist).abs());
        out.max_normal_force_rel_err = out
            .max_normal_force_rel_err
            .max((ours.normal_force - theirs.normal_force).abs() / scale);
        out.max_friction_force_rel_err = out
            .max_friction_force_rel_err
            .max((ours.friction_force - theirs.friction_force).abs() / scale);
        rapier.step(a)?;
        mujoco.step(a)?;
        rapier.get_state(&mut q_r, &mut v_r);
        mujoco.get_state(&mut q, &mut v);
        for (x, y) in q_r.iter().zip(&q) {
            out.max_qpos_err = out.max_qpos_err.max((x - y).abs());
        }
        for (x, y) in v_r.iter().zip(&v) {
            out.max_qvel_err = out.max_qvel_err.max((x - y).abs());
        }
        out.steps += 1;
        if !q.iter().chain(&v).all(|x| x.is_finite()) {
            break;
        }
    }
    out.mean_active_contacts = active_sum as f64 / out.steps.max(1) as f64;
    Ok(out)
}
