//! The physics backend trait: what a task needs from a simulator, and nothing more.
//!
//! A backend owns one robot instance. State is exchanged in MuJoCo's generalized coordinates
//! (`qpos`, `qvel`, in the order of [`RobotModel`]), so tasks are defined once over any backend
//! and trajectories can be compared across engines.

use super::math::Pose;
use super::model::{RobotModel, RootKind};
use crate::error::{Error, Result};

/// Checks a generalized state against the model before a backend accepts it: lengths, finite
/// entries, and a non-zero root quaternion for free roots.
pub fn validate_state(model: &RobotModel, qpos: &[f64], qvel: &[f64]) -> Result<()> {
    let (nq, nv) = (model.nq(), model.nv());
    if qpos.len() != nq || qvel.len() != nv {
        return Err(Error::InvalidState(format!(
            "expected qpos of length {nq} and qvel of length {nv}, got {} and {}",
            qpos.len(),
            qvel.len()
        )));
    }
    if let Some(i) = qpos.iter().chain(qvel.iter()).position(|x| !x.is_finite()) {
        return Err(Error::InvalidState(format!(
            "non-finite entry at index {i} of [qpos, qvel]"
        )));
    }
    if model.root.kind == RootKind::Free && qpos[3..7].iter().map(|x| x * x).sum::<f64>() < 1e-20 {
        return Err(Error::InvalidState(
            "root quaternion qpos[3..7] is zero".into(),
        ));
    }
    Ok(())
}

/// A simulator holding one robot instance, driven in MuJoCo's generalized coordinates.
pub trait PhysicsBackend: Send {
    /// Short engine name, e.g. `"rapier"`.
    fn name(&self) -> &'static str;
    /// The model this world was built from.
    fn model(&self) -> &RobotModel;
    /// Sets the full generalized state and clears any solver history (contact warm starts),
    /// so that the future depends on `(qpos, qvel)` and the controls only.
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()>;
    /// Writes the generalized state into `qpos` (len nq) and `qvel` (len nv).
    fn get_state(&self, qpos: &mut [f64], qvel: &mut [f64]);
    /// Advances one control step: `frame_skip` MuJoCo timesteps with `ctrl` (len nu, finite,
    /// raw: the backend applies each actuator's ctrlrange clamp) held constant. A control vector
    /// of the wrong length or with NaN/infinity is refused (see [`check_ctrl`]) before anything
    /// moves.
    fn step(&mut self, ctrl: &[f64]) -> Result<()>;
    /// World pose of a link's frame (index into `model().links`), where the last step's final
    /// forward evaluation left it, as `mj_step` leaves `xpos` (at the state after a reset).
    fn link_pose(&self, link: usize) -> Pose;
    /// MuJoCo's per-body quantities (`xipos`, `cinert`, `cvel`, `cfrc_ext`, `qfrc_actuator`) as
    /// the last step left them ([`super::bodies`]). Fails where the backend's contact model is
    /// not MuJoCo's (Rapier's own contacts).
    fn body_quantities(&self) -> crate::error::Result<super::bodies::BodyQuantities>;
}

/// Every backend's check of a control vector: exactly `nu` entries, all finite.
pub fn check_ctrl(ctrl: &[f64], nu: usize) -> Result<()> {
    if ctrl.len() != nu {
        return Err(crate::error::Error::ActionLength {
            who: "the control vector".into(),
            got: ctrl.len(),
            expected: nu,
        });
    }
    match ctrl.iter().position(|c| !c.is_finite()) {
        Some(index) => Err(crate::error::Error::NonFiniteAction {
            who: "the control vector".into(),
            index,
            value: ctrl[index],
        }),
        None => Ok(()),
    }
}
