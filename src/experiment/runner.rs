//! Helpers for runners of scenario files (`examples/four_uav.rs`): loading
//! a file with errors that name it, and one-line error messages.

use std::error::Error;
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::scenario::{Scenario, ScenarioError};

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
/// [`LoadError`] naming `path`: unreadable, or not a valid scenario (TOML
/// syntax errors keep their line and column).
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

/// Joins the messages of `error` and its [`Error::source`]s with `": "`,
/// skipping a source whose message already ends the text.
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
