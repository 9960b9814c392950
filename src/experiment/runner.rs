//! What a command-line runner of scenarios needs beyond [`super::run`]
//! (`examples/four_uav.rs` is one): reading a scenario file with errors
//! that name it, errors printed as one line for people, and the exit
//! codes.

use std::error::Error;
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::scenario::{Scenario, ScenarioError};

/// The exit code of a runner whose run stopped mid-way
/// ([`super::ExperimentError::Stopped`]) and whose partial outputs were
/// written.
pub const EXIT_STOPPED: u8 = 2;

/// The exit code of a runner that wrote nothing: a bad argument, scenario
/// or output folder, a run that could not start, or outputs that could not
/// be written.
pub const EXIT_ERROR: u8 = 1;

/// A scenario file that cannot be used; its message starts with the file.
#[derive(Debug, Error)]
#[error("{}", path.display())]
pub struct LoadError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: LoadErrorKind,
}

/// Why a scenario file cannot be used.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LoadErrorKind {
    /// The file cannot be read.
    #[error(transparent)]
    Read(#[from] std::io::Error),
    /// Its text is not a valid scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// Reads and validates the scenario in the file `path`
/// ([`Scenario::from_toml`]).
///
/// # Errors
/// [`LoadError`] naming `path`: the file cannot be read, or its text is not
/// a valid scenario (TOML syntax errors keep their line and column).
///
/// # Example
/// ```
/// use ccmpc::experiment::{error_chain, load_scenario};
/// let err = load_scenario(std::path::Path::new("no/such.toml")).unwrap_err();
/// assert!(error_chain(&err).starts_with("no/such.toml: "));
/// ```
pub fn load_scenario(path: &Path) -> Result<Scenario, LoadError> {
    let fail = |source| LoadError {
        path: path.to_owned(),
        source,
    };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.into()))?;
    Scenario::from_toml(&text).map_err(|e| fail(e.into()))
}

/// The message of `error` and of each of its [`Error::source`]s, joined by
/// `": "`; a source whose message already ends the text so far (an error
/// that prints its source itself) is not repeated.
///
/// # Example
/// ```
/// use ccmpc::experiment::{error_chain, Scenario};
/// let err = Scenario::from_toml("[controller]\nP = 1.5\n").unwrap_err();
/// assert_eq!(error_chain(&err), "controller.P = 1.5: expected a probability in (0, 1)");
/// ```
#[must_use]
pub fn error_chain(error: &(dyn Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut next = error.source();
    while let Some(e) = next {
        let message = e.to_string();
        if !text.ends_with(&message) {
            text.push_str(": ");
            text.push_str(&message);
        }
        next = e.source();
    }
    text
}

/// `Ok(())` for a write that failed because the reader went away (a
/// closed pipe: `four_uav | head -1`), so that the runner ends quietly;
/// any other result unchanged.
///
/// # Errors
/// `result`'s error, unless it is [`std::io::ErrorKind::BrokenPipe`].
///
/// # Example
/// ```
/// use std::io::{Error, ErrorKind};
/// use ccmpc::experiment::quiet_broken_pipe;
/// assert!(quiet_broken_pipe(Err(Error::from(ErrorKind::BrokenPipe))).is_ok());
/// assert!(quiet_broken_pipe(Err(Error::from(ErrorKind::Other))).is_err());
/// ```
pub fn quiet_broken_pipe(result: std::io::Result<()>) -> std::io::Result<()> {
    match result {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other,
    }
}
