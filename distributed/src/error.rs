//! The error type of a distributed run.

use std::path::PathBuf;

/// What can go wrong in a distributed run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Zenoh failed (opening a session, declaring, publishing).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A message could not be decoded.
    #[error("a message ({what}) that cannot be decoded: {message}")]
    Decode {
        /// The message's kind.
        what: String,
        /// bincode's message.
        message: String,
    },
    /// The run itself failed before it could start.
    #[error(transparent)]
    Experiment(#[from] ccmpc::experiment::ExperimentError),
    /// Waiting for the other processes took too long.
    #[error("{0}")]
    Timeout(String),
    /// Something else, said in words (bad arguments, an agent process that
    /// could not be started, an output that could not be written).
    #[error("{0}")]
    Other(String),
    /// A binary of this crate is not where
    /// [`binary_beside_exe`](crate::binary_beside_exe) looks for it.
    #[error(
        "the `{name}` binary is in none of the folders looked in ({}): build the binaries \
         first (cargo build --manifest-path distributed/Cargo.toml --bins, with --release \
         for a release executable)",
        folders(.looked_in)
    )]
    MissingBinary {
        /// The binary's file name.
        name: String,
        /// The folders looked in, in order.
        looked_in: Vec<PathBuf>,
    },
}

/// `folders`, shown one after the other.
fn folders(folders: &[PathBuf]) -> String {
    if folders.is_empty() {
        return "none: the executable's path has no folder".to_owned();
    }
    folders
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Error {
    /// A Zenoh error.
    pub fn zenoh(e: impl std::fmt::Display) -> Self {
        Self::Zenoh(e.to_string())
    }
}
