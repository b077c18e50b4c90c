#![allow(dead_code)]
//! Shared helpers of the integration tests.

use std::path::PathBuf;

use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};

/// The reference data: the compressed copy in `assets/refdata`, or `$DEEPSAFEMPC_REFDATA`.
pub fn refdata() -> PathBuf {
    let p = deepsafempc::validate::refdata::default_refdata_dir();
    assert!(
        p.join("mujoco_3_17").is_dir(),
        "reference data not found at {} (set DEEPSAFEMPC_REFDATA)",
        p.display()
    );
    p
}

pub fn json(path: PathBuf) -> serde_json::Value {
    let text = deepsafempc::validate::refdata::read_text(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

pub fn env(task: TaskId) -> MultiAgentEnv {
    MultiAgentEnv::new(&EnvConfig::new(task)).unwrap()
}

pub fn assets_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/urdf")
}

/// A fresh directory of one test's own: a unique random name under the system's temp folder
/// (kept after the test, for inspection), so that no two tests, test binaries or concurrent runs
/// share a path.
pub fn scratch_dir(tag: &str) -> PathBuf {
    tempfile::Builder::new()
        .prefix(&format!("dsm-{tag}-"))
        .tempdir()
        .expect("a temporary directory")
        .keep()
}
