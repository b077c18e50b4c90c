//! The MuJoCo backend (cargo feature `mujoco`, MuJoCo 3.17.0 through `mujoco-rs`).
//!
//! The MuJoCo model is compiled from the same URDF + sidecar assets as the Rapier world, via
//! [`super::mjcf::to_mjcf`] — not from Gymnasium's XML — so running it cross-checks the assets.
//! A step is Gymnasium's: `ctrl = a; mj_step × frame_skip`. `set_state` is Gymnasium's
//! `set_state`: qpos, qvel, then `mj_forward`.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::backend::PhysicsBackend;
use super::constraint::ContactReport;
use super::math::Pose;
use super::mjcf::to_mjcf;
use super::model::RobotModel;
use crate::error::{Error, Result};

/// MuJoCo 3.17 (feature `mujoco`) behind the same [`PhysicsBackend`] trait as Rapier: the
/// robot's MJCF is generated from the shared URDF assets ([`to_mjcf`]), so both engines step
/// the same model.
pub struct MujocoBackend {
    model: Arc<RobotModel>,
    mj: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    /// MuJoCo body id of every model link (world is body 0).
    body_of_link: Vec<usize>,
}

impl MujocoBackend {
    /// Compiles the model's MJCF with MuJoCo; an XML MuJoCo rejects is an asset error.
    pub fn new(model: Arc<RobotModel>) -> Result<Self> {
        let xml = to_mjcf(&model);
        let mj = MjModel::from_xml_string(&xml).map_err(|e| Error::Asset {
            path: model.sidecar_path.clone(),
            element: "MuJoCo model".into(),
            message: format!("MuJoCo rejected the generated MJCF: {e}"),
        })?;
        let (nq, nv, nu) = (
            mj.ffi().nq as usize,
            mj.ffi().nv as usize,
            mj.ffi().nu as usize,
        );
        if (nq, nv, nu) != (model.nq(), model.nv(), model.nu()) {
            return Err(Error::Asset {
                path: model.sidecar_path.clone(),
                element: "MuJoCo model".into(),
                message: format!(
                    "MuJoCo compiled nq/nv/nu {nq}/{nv}/{nu}, the assets say {}/{}/{}",
                    model.nq(),
                    model.nv(),
                    model.nu()
                ),
            });
        }
        // Bodies are written depth-first in link order, so body i + 1 is link i.
        // MuJoCo's bodies are the model's (joint frames fold into theirs), world first.
        let bodies: Vec<usize> = model.bodies().collect();
        let body_of_link = model
            .links
            .iter()
            .map(|l| 1 + bodies.iter().position(|&b| b == l.body).expect("a body"))
            .collect();
        let mj = Arc::new(mj);
        let mut data = MjData::new(mj.clone());
        data.forward();
        Ok(Self {
            model,
            mj,
            data,
            body_of_link,
        })
    }
}

impl MujocoBackend {
    /// After [`Self::forward_report`]: MuJoCo's dense mass matrix (nv × nv), `qfrc_smooth`,
    /// `qacc_smooth` and `qacc`, for comparisons of the smooth dynamics.
    pub fn smooth_dynamics(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let nv = self.model.nv();
        let mut m = vec![0.0; nv * nv];
        self.data
            .full_m(&mut m)
            .expect("dense M has nv × nv entries");
        (
            m,
            self.data.qfrc_smooth().to_vec(),
            self.data.qacc_smooth().to_vec(),
            self.data.qacc().to_vec(),
        )
    }

    /// MuJoCo's counts of bad-value warnings (BADQPOS, BADQVEL, BADQACC), each raised when it
    /// resets a simulation that blew up.
    fn bad_value_warnings(&self) -> [i32; 3] {
        let w = &self.data.ffi().warning;
        [3, 4, 5].map(|i| w[i].number)
    }

    /// Runs `mj_forward` at the current state with `ctrl` (nothing is stepped) and summarises
    /// MuJoCo's contacts and their forces, for cross-checks of the Rapier backend's contacts.
    pub fn forward_report(&mut self, ctrl: &[f64]) -> Result<ContactReport> {
        let nu = self.model.nu();
        super::backend::check_ctrl(ctrl, nu)?;
        self.data.ctrl_mut()[..nu].copy_from_slice(ctrl);
        self.data.forward();
        let contacts = self.data.contact();
        let mut r = ContactReport {
            contacts: contacts.len(),
            rows: self.data.ffi().nefc as usize,
            ..Default::default()
        };
        for (i, c) in contacts.iter().enumerate() {
            r.min_dist = r.min_dist.min(c.dist);
            if c.exclude == 0 {
                r.active_contacts += 1;
                let f = self.data.contact_force(i);
                r.normal_force += f[0];
                r.friction_force += f[1].hypot(f[2]);
            }
        }
        Ok(r)
    }
}

impl PhysicsBackend for MujocoBackend {
    fn name(&self) -> &'static str {
        "mujoco"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        super::backend::validate_state(&self.model, qpos, qvel)?;
        // A fresh mjData: no solver warm start or time survives a state reset.
        self.data = MjData::new(self.mj.clone());
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(())
    }

    fn get_state(&self, qpos: &mut [f64], qvel: &mut [f64]) {
        qpos.copy_from_slice(self.data.qpos());
        qvel.copy_from_slice(self.data.qvel());
    }

    fn step(&mut self, ctrl: &[f64]) -> Result<()> {
        let nu = self.model.nu();
        super::backend::check_ctrl(ctrl, nu)?;
        self.data.ctrl_mut()[..nu].copy_from_slice(ctrl);
        let before = self.bad_value_warnings();
        for _ in 0..self.model.options.frame_skip {
            self.data.step();
        }
        // Gymnasium's `do_simulation` calls mj_rnePostConstraint after the steps, for cfrc_ext
        // (it reads what the last forward evaluation left and changes no state).
        self.data.rne_post_constraint();
        if self.bad_value_warnings() != before {
            // MuJoCo met a NaN, infinity or |x| > 1e10 in qpos, qvel or qacc and silently reset
            // the simulation to qpos0. Hand out a non-finite state instead, so that the env
            // sees the blow-up as a divergence (it restores the previous state and ends the
            // episode), as it does on Rapier, rather than a teleport to the initial pose.
            self.data.qpos_mut().fill(f64::NAN);
        }
        Ok(())
    }

    fn body_quantities(&self) -> Result<crate::physics::bodies::BodyQuantities> {
        let d = &self.data;
        Ok(crate::physics::bodies::BodyQuantities {
            xipos: d.xipos().to_vec(),
            mass: self.mj.body_mass().to_vec(),
            cinert: d.cinert().to_vec(),
            cvel: d.cvel().to_vec(),
            cfrc_ext: d.cfrc_ext().to_vec(),
            qfrc_actuator: d.qfrc_actuator().to_vec(),
        })
    }

    /// A joint frame's pose is its body's here (MuJoCo has no frame between a body's joints).
    fn link_pose(&self, link: usize) -> Pose {
        let b = self.body_of_link[link];
        Pose {
            pos: self.data.xpos()[b],
            quat: self.data.xquat()[b],
        }
    }
}
