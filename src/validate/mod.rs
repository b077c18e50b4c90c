//! Checking the physics against MuJoCo: the reference data (shipped compressed in
//! `assets/refdata`), replaying it, the fidelity tables, the NumPy generator the reference
//! scripts used, and (with the `mujoco` feature) live cross-checks.

#[cfg(feature = "mujoco")]
pub mod crosscheck;
pub mod fidelity;
pub mod numpy_rng;
pub mod refdata;
pub mod reference;
pub mod rollout;
pub mod soak;
