//! Typed errors of the library. The binary wraps them in `anyhow`.

use std::path::PathBuf;

/// Everything that can go wrong when loading assets, building worlds or stepping environments.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file that could not be read.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A URDF file did not parse.
    #[error("{path}: malformed URDF: {message}")]
    Urdf {
        /// The URDF file.
        path: PathBuf,
        /// What the parser rejected.
        message: String,
    },
    /// A sidecar file did not parse.
    #[error("{path}: malformed sidecar: {message}")]
    Sidecar {
        /// The sidecar file.
        path: PathBuf,
        /// What the parser rejected.
        message: String,
    },
    /// URDF and sidecar parsed but disagree or describe something unsupported.
    #[error("{path}: {element}: {message}")]
    Asset {
        /// The URDF or sidecar file at fault.
        path: PathBuf,
        /// The offending element (a link, joint, section or task name).
        element: String,
        /// What is wrong with it.
        message: String,
    },
    /// An action of the wrong length was given.
    #[error("action for {who} has length {got}, expected {expected}")]
    ActionLength {
        /// Which action it was (e.g. "the joint action", an agent's name).
        who: String,
        /// Length given.
        got: usize,
        /// Length required.
        expected: usize,
    },
    /// An action contained NaN or infinity.
    #[error("action for {who} has a non-finite entry at index {index} ({value})")]
    NonFiniteAction {
        /// Which action it was (e.g. "the joint action", an agent's name).
        who: String,
        /// Index of the first non-finite entry.
        index: usize,
        /// The non-finite value found there.
        value: f64,
    },
    /// A setting (physics, environment, training, CLI number) outside its valid range.
    #[error("invalid setting {field} = {value}: {expected}")]
    Setting {
        /// Name of the setting.
        field: String,
        /// The value given, as text.
        value: String,
        /// What a valid value would be.
        expected: String,
    },
    /// An input to a learned model (observations for a policy, state and action for the
    /// predictor) of the wrong shape or with non-finite entries.
    #[error("invalid input: {0}")]
    Input(String),
    /// A state vector of the wrong length or with non-finite entries was given.
    #[error("invalid state: {0}")]
    InvalidState(String),
    /// An unknown task name.
    #[error("unknown task '{0}' (known: halfcheetah-2x3, swimmer-2x1, ant-2x4)")]
    UnknownTask(String),
    /// `step` was called on an episode that already ended.
    #[error("step() called after the episode ended; call reset() first")]
    EpisodeOver,
    /// A reference-data file did not have the expected layout.
    #[error("{path}: {message}")]
    Reference {
        /// The reference-data file.
        path: PathBuf,
        /// How its layout differs from the expected one.
        message: String,
    },
    /// A training or evaluation configuration that cannot run.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A checkpoint, policy or transition file that is missing parts or does not fit the task.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The checkpoint, policy or transition file.
        path: PathBuf,
        /// What is missing or does not fit.
        message: String,
    },
    /// Training produced a non-finite number (loss, gradient or parameter).
    #[error("training diverged: {0}")]
    Diverged(String),
    /// A picture (SVG or GIF) could not be written.
    #[error("{path}: {message}")]
    Render {
        /// The picture being written.
        path: PathBuf,
        /// Why writing it failed.
        message: String,
    },
    /// The MPC refused its inputs or settings (a failing control step falls back instead).
    #[error("MPC: {0}")]
    Mpc(#[from] crate::mpc::MpcError),
}

/// For `map_err` on a file operation: the I/O error with the file it happened on.
pub(crate) fn io_at(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Error {
    /// An [`Error::Setting`] naming the field, the value given and what was expected.
    pub fn setting(field: &str, value: impl std::fmt::Display, expected: &str) -> Self {
        Error::Setting {
            field: field.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

/// Fails with [`Error::Setting`] unless `value` is finite and within `[min, max]`.
pub fn check_range(field: &str, value: f64, min: f64, max: f64) -> Result<()> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(Error::setting(
            field,
            value,
            &format!("expected a finite number in [{min}, {max}]"),
        ))
    }
}

/// Fails with [`Error::Setting`] unless `min <= value <= max` (counts: iterations, envs, ...).
pub fn check_count(field: &str, value: usize, min: usize, max: usize) -> Result<()> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(Error::setting(
            field,
            value,
            &format!("expected a whole number in [{min}, {max}]"),
        ))
    }
}

/// Library result type.
pub type Result<T> = std::result::Result<T, Error>;
