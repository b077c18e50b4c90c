//! # deepsafempc
//!
//! A pure-Rust implementation of *DeepSafeMPC: Deep Learning-Based Model Predictive Control for
//! Safe Multi-Agent Reinforcement Learning* (Wang, Pu, Kim, Li, 2024), starting with its
//! benchmark: the Safety-Gymnasium multi-agent velocity tasks (HalfCheetah 2x3, Swimmer 2x1,
//! Ant 2x4) rebuilt on Rapier from shared URDF assets.
//!
//! Layers, each depending only on the ones before it:
//! - [`physics`]: URDF + sidecar assets → [`physics::RobotModel`] → a physics backend.
//! - [`env`]: task definitions, the multi-agent environment and its vectorised form.
//! - [`learn`]: MAPPO / MAPPO-Lagrangian in dfdx, trained policies, the transition buffer D.

pub mod env;
pub mod error;
pub mod learn;
pub mod mpc;
pub mod physics;
pub mod safe;
pub mod stats;
pub mod sweep;
pub mod validate;
pub mod viz;

pub use error::{Error, Result};
