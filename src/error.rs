//! The one error type of the workbench, and the mapping of errors to exit codes.
//!
//! Library code returns [`Error`]; `main` prints it and exits with [`Error::exit_code`].

use std::path::PathBuf;

/// Every way a workbench command can fail.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The experiment name matches no file in the experiments folder nor a built-in case.
    #[error("unknown experiment `{name}`; valid names: {valid}")]
    UnknownExperiment {
        /// What was asked for.
        name: String,
        /// The valid names, comma-separated.
        valid: String,
    },

    /// A TOML file (or built-in experiment) could not be parsed into the experiment schema:
    /// malformed TOML, unknown key, wrong type.
    #[error("{origin}: {message}")]
    Parse {
        /// File (or built-in case) that failed.
        origin: String,
        /// The parser's message.
        message: String,
    },

    /// A `--set key=value` override is malformed or names an unknown key.
    #[error("--set {spec}: {message}")]
    Override {
        /// The `key=value` given.
        spec: String,
        /// What is wrong with it.
        message: String,
    },

    /// A field parsed but holds a value outside its valid range.
    #[error("{origin}: field `{field}`: {message}")]
    Invalid {
        /// File (or built-in case, with its overrides).
        origin: String,
        /// Dotted field path.
        field: String,
        /// What is wrong with the value.
        message: String,
    },

    /// A command-line argument that clap cannot check (e.g. an unknown policy name).
    #[error("{0}")]
    Usage(String),

    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },

    /// A checkpoint is corrupt or belongs to another experiment / network shape.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },

    /// Training diverged or another run-time failure happened.
    #[error("{0}")]
    Runtime(String),
}

/// The process exit codes, all in one place.
pub mod exit {
    /// Success.
    pub const OK: i32 = 0;
    /// A failure while working (I/O, divergence, a failed training process).
    pub const FAILURE: i32 = 1;
    /// Bad input: usage, configuration, checkpoint (also clap's code for bad arguments).
    pub const BAD_INPUT: i32 = 2;
    /// Stopped by Ctrl-C after writing a checkpoint and a summary (128 + SIGINT).
    pub const INTERRUPTED: i32 = 130;
}

impl Error {
    /// Exit code for this error: [`exit::BAD_INPUT`] for bad input (usage, configuration,
    /// checkpoint), [`exit::FAILURE`] for failures while working (I/O, divergence).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::UnknownExperiment { .. }
            | Error::Parse { .. }
            | Error::Override { .. }
            | Error::Invalid { .. }
            | Error::Usage(_)
            | Error::Checkpoint { .. } => exit::BAD_INPUT,
            Error::Io { .. } | Error::Runtime(_) => exit::FAILURE,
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
