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

pub mod emit;
pub mod execute;
pub mod report;
pub mod spec;

pub use execute::{JobOutcome, RESULT_FILE, compare_results, run_job};
pub use spec::{EvalMode, Job, Method, SweepSpec};
