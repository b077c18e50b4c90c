//! Sweeps: a grid of training runs and their evaluations, described by one JSON spec, planned
//! into jobs that each write their own folder, named by a hash of the job's exact configuration.
//!
//! - [`spec`]: the spec format and its expansion into [`Job`]s ([`SweepSpec::plan`]).
//! - [`execute`]: one job, idempotent: a finished job is skipped, a killed one resumes its
//!   training from the last checkpoint and redoes only what is missing, so re-submitting a
//!   sweep is always safe. Every runner (the local pool, a Slurm array, a Kubernetes Indexed
//!   Job) runs the same `sweep job SPEC INDEX`, so results land in one tree, filled the same way.
//! - [`emit`]: the Slurm `sbatch` array script, the Kubernetes manifest and the Dockerfile.
//!
//! A job's `result.json` holds only numbers that the seed fixes (no timings, no paths), so two
//! runners' trees can be compared file by file ([`compare_results`]).

pub mod cost_curves;
pub mod emit;
pub mod eval_curves;
pub mod execute;
pub mod report;
pub mod spec;

pub use execute::{
    EvalResult, JobOutcome, JobResult, RESULT_FILE, SnapshotEval, compare_results, run_job,
};
pub use spec::{EvalKind, EvalMode, Job, Method, SweepBackend, SweepSpec};

/// 64-bit FNV-1a of a byte stream: job folder names, weight checksums, resampling seeds.
pub(crate) fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `base` with the fields of `overrides` replaced (as serde sees them), checked by
/// deserialising again; `what` prefixes the error.
pub(crate) fn with_overrides<T>(
    base: &T,
    overrides: &serde_json::Map<String, serde_json::Value>,
    what: &str,
) -> crate::Result<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut v = serde_json::to_value(base).expect("settings serialise");
    for (k, x) in overrides {
        v[k] = x.clone();
    }
    serde_json::from_value(v).map_err(|e| crate::Error::Config(format!("{what}: {e}")))
}
