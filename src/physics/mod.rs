//! Physics: robot assets, the backend trait and the Rapier backend.
//!
//! Data flows one way: `assets/urdf/*.urdf` + `*.sim.json` → [`model::RobotModel`] → a
//! [`backend::PhysicsBackend`] world. Nothing here knows about tasks or learning.

pub mod backend;
pub mod bodies;
pub mod constraint;
pub mod fluid;
pub mod math;
pub mod mjcf;
pub mod model;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod rapier;
pub mod sidecar;

pub use backend::PhysicsBackend;
pub use model::RobotModel;
pub use rapier::{RapierBackend, RapierSettings};
