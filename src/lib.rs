//! # deepsafempc
//!
//! A pure-Rust implementation of *DeepSafeMPC: Deep Learning-Based Model Predictive Control for
//! Safe Multi-Agent Reinforcement Learning* (Wang, Pu, Kim, Li, 2024), starting with its
//! benchmark: the Safety-Gymnasium multi-agent velocity tasks (HalfCheetah 2x3, Swimmer 2x1,
//! Ant 2x4) rebuilt on Rapier from shared URDF assets.
//!
//! Layers, each depending only on the ones before it:
//! - [`physics`]: URDF + sidecar assets → [`physics::RobotModel`] → a physics backend (Rapier
//!   with MuJoCo's soft constraints, or MuJoCo itself with the `mujoco` feature).
//! - [`env`](mod@env): task definitions, the multi-agent environment and its vectorised form.
//! - [`learn`]: MAPPO / MAPPO-Lagrangian in dfdx, trained policies, the transition buffer D,
//!   the dynamics predictor.
//! - [`mpc`]: the SQP-MPC safety filter over a [`mpc::Dynamics`] trait (Clarabel QPs).
//! - [`safe`]: DeepSafeMPC put together: evaluation with the filter, the predictor's data loop,
//!   the pipeline.
//! - [`validate`]: reference data, replays, fidelity tables, soak; [`viz`]: SVG/GIF output.
//! - [`sweep`], [`stats`]: grids of runs on local, Slurm or Kubernetes runners, and statistics
//!   over seeds.
//!
//! Features: `cli` (default) builds the binary; `gif` adds GIF output; `mujoco` the MuJoCo
//! backend. `default-features = false` compiles the library alone.

// Every public item says what it is (CI builds the docs with `-D warnings`).
#![warn(missing_docs)]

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

/// The git revision this build was made from (`abc1234`, with `-dirty` when tracked files had
/// uncommitted changes; `unknown` outside a git checkout, e.g. from crates.io). Measurements
/// (`machine` records) and training runs (`run.json`'s `built_by`) record it, since a revision can
/// change the numbers.
pub const REVISION: &str = env!("DEEPSAFEMPC_REVISION");

/// The README's quick start, compiled and run with the doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
