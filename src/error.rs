//! The one error type of the workbench, and the mapping of errors to exit codes.
//!
//! Library code returns [`Error`]; `main` prints it and exits with [`Error::exit_code`].

use std::path::PathBuf;

/// Every way a workbench command can fail.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The experiment name matches no file in the experiments folder nor a built-in case.
    #[error("unknown experiment `{name}`; valid names: {valid}")]
    UnknownExperiment { name: String, valid: String },

    /// A TOML file (or built-in experiment) could not be parsed into the experiment schema:
    /// malformed TOML, unknown key, wrong type.
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },

    /// A `--set key=value` override is malformed or names an unknown key.
    #[error("--set {spec}: {message}")]
    Override { spec: String, message: String },

    /// A field parsed but holds a value outside its valid range.
    #[error("{origin}: field `{field}`: {message}")]
    Invalid {
        origin: String,
        field: String,
        message: String,
    },

    /// A command-line argument that clap cannot check (e.g. an unknown policy name).
    #[error("{0}")]
    Usage(String),

    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A checkpoint is corrupt or belongs to another experiment / network shape.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint { path: PathBuf, message: String },

    /// Training diverged or another run-time failure happened.
    #[error("{0}")]
    Runtime(String),
}

impl Error {
    /// Exit code for this error: 2 for bad input (usage, configuration, checkpoint),
    /// 1 for failures while working (I/O, divergence).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::UnknownExperiment { .. }
            | Error::Parse { .. }
            | Error::Override { .. }
            | Error::Invalid { .. }
            | Error::Usage(_)
            | Error::Checkpoint { .. } => 2,
            Error::Io { .. } | Error::Runtime(_) => 1,
        }
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result alias used across the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
