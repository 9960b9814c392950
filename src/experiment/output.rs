//! Where a run's files go: an output folder checked before the run and
//! written atomically ([`OutputDir`]), so that a failure never leaves files
//! that look complete beside a missing one.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::report::{write_csv, CsvSink, RunResult, Summary};

/// An output folder that cannot be prepared, written or put in place.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum OutputError {
    /// The folder (or its staging folder beside it) cannot be created.
    #[error("cannot create the output folder {}", path.display())]
    Create {
        /// The output folder asked for.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The path exists and is not a folder.
    #[error("the output path {} is not a folder", path.display())]
    NotAFolder {
        /// The path.
        path: PathBuf,
    },
    /// The path names no folder that can be replaced (`/`, `.`, `..`).
    #[error("the output path {} names no folder that can be replaced; give one such as out/run1", path.display())]
    Unnamed {
        /// The path.
        path: PathBuf,
    },
    /// A file of the run cannot be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The staged folder cannot be moved onto the output folder.
    #[error("cannot move {} onto {}", from.display(), to.display())]
    Commit {
        /// The staging folder.
        from: PathBuf,
        /// The output folder.
        to: PathBuf,
        /// Why.
        source: io::Error,
    },
}

/// A staging folder beside an output folder: files written into it appear
/// in the output folder together at [`OutputDir::commit`]; dropped without
/// a commit, it is removed and the output folder is left as it was.
///
/// # Example
/// ```
/// use ccmpc::experiment::OutputDir;
/// let out = std::env::temp_dir().join(format!("ccmpc-doc-output-{}", std::process::id()));
/// let staged = OutputDir::prepare(&out)?;
/// std::fs::write(staged.file("notes.txt"), "hello")?;
/// assert!(!out.exists()); // nothing there before the commit
/// staged.commit()?;
/// assert_eq!(std::fs::read_to_string(out.join("notes.txt"))?, "hello");
/// std::fs::remove_dir_all(&out)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct OutputDir {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
}

/// `<dir>/<name><suffix>-<pid>`: a sibling of `target` for this process.
fn sibling(target: &Path, suffix: &str) -> Option<PathBuf> {
    let name = target.file_name()?.to_str()?;
    let pid = std::process::id();
    Some(target.with_file_name(format!("{name}{suffix}-{pid}")))
}

impl OutputDir {
    /// Checks that `out` can be the output folder and creates its staging
    /// folder `<out>.tmp-<pid>` beside it (and `out`'s parent folders).
    ///
    /// # Errors
    /// [`OutputError::NotAFolder`] if `out` exists and is not a folder,
    /// [`OutputError::Unnamed`] for `/`, `.`, `..`, [`OutputError::Create`]
    /// if the folders cannot be created; each names `out`.
    pub fn prepare(out: &Path) -> Result<Self, OutputError> {
        if out.exists() && !out.is_dir() {
            return Err(OutputError::NotAFolder {
                path: out.to_owned(),
            });
        }
        let staging = sibling(out, ".tmp").ok_or_else(|| OutputError::Unnamed {
            path: out.to_owned(),
        })?;
        let create = |source: io::Error| OutputError::Create {
            path: out.to_owned(),
            source: match out.ancestors().skip(1).find(|a| a.is_file()) {
                Some(file) => io::Error::other(format!("{} is a file", file.display())),
                None => source,
            },
        };
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).map_err(create)?;
        }
        if staging.exists() {
            fs::remove_dir_all(&staging).map_err(create)?;
        }
        fs::create_dir(&staging).map_err(create)?;
        Ok(Self {
            target: out.to_owned(),
            staging,
            committed: false,
        })
    }

    /// The staging folder.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The path of the file `name` in the staging folder.
    #[must_use]
    pub fn file(&self, name: &str) -> PathBuf {
        self.staging.join(name)
    }

    /// Writes `result`'s `trajectory.csv` ([`write_csv`]) and
    /// `summary.json` ([`OutputDir::write_summary`]) into the staging folder.
    ///
    /// # Errors
    /// [`OutputError::Write`] naming the file.
    pub fn write_run(&self, result: &RunResult) -> Result<(), OutputError> {
        let fail = |source| self.write_error("trajectory.csv", source);
        let mut csv = self.create("trajectory.csv")?;
        write_csv(&result.rows, &mut csv)
            .and_then(|()| io::Write::flush(&mut csv))
            .map_err(fail)?;
        self.write_summary(&result.summary)
    }

    /// Creates `trajectory.csv` in the staging folder as a sink for
    /// [`super::run_with`]; end it with [`OutputDir::finish_trajectory`].
    ///
    /// # Errors
    /// [`OutputError::Write`] if the file cannot be created.
    pub fn trajectory(&self) -> Result<CsvSink<io::BufWriter<fs::File>>, OutputError> {
        CsvSink::new(self.create("trajectory.csv")?)
            .map_err(|source| self.write_error("trajectory.csv", source))
    }

    /// The file `name` in the staging folder, created and buffered.
    fn create(&self, name: &str) -> Result<io::BufWriter<fs::File>, OutputError> {
        fs::File::create(self.file(name))
            .map(io::BufWriter::new)
            .map_err(|source| self.write_error(name, source))
    }

    /// Flushes a [`OutputDir::trajectory`] sink.
    ///
    /// # Errors
    /// [`OutputError::Write`] naming the file.
    pub fn finish_trajectory(
        &self,
        csv: CsvSink<io::BufWriter<fs::File>>,
    ) -> Result<(), OutputError> {
        csv.finish()
            .map(drop)
            .map_err(|source| self.write_error("trajectory.csv", source))
    }

    /// Writes `summary.json` (`summary`'s serde form) into the staging
    /// folder.
    ///
    /// # Errors
    /// [`OutputError::Write`] naming the file.
    pub fn write_summary(&self, summary: &Summary) -> Result<(), OutputError> {
        let text = serde_json::to_string_pretty(summary)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
            .map_err(|source| self.write_error("summary.json", source))?;
        fs::write(self.file("summary.json"), text)
            .map_err(|source| self.write_error("summary.json", source))
    }

    fn write_error(&self, name: &str, source: io::Error) -> OutputError {
        OutputError::Write {
            path: self.file(name),
            source,
        }
    }

    /// Renames the staging folder onto the output folder (an old one moved
    /// aside, then removed) and returns the output folder.
    ///
    /// # Errors
    /// [`OutputError::Commit`] if a rename fails (the old folder is put back
    /// where possible).
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        let fail = |source| OutputError::Commit {
            from: self.staging.clone(),
            to: self.target.clone(),
            source,
        };
        let old = if self.target.exists() {
            let old = sibling(&self.target, ".old").ok_or_else(|| OutputError::Unnamed {
                path: self.target.clone(),
            })?;
            if old.exists() {
                fs::remove_dir_all(&old).map_err(fail)?;
            }
            fs::rename(&self.target, &old).map_err(fail)?;
            Some(old)
        } else {
            None
        };
        if let Err(e) = fs::rename(&self.staging, &self.target) {
            if let Some(old) = &old {
                let _ = fs::rename(old, &self.target);
            }
            return Err(fail(e));
        }
        self.committed = true;
        if let Some(old) = old {
            // The new folder is in place; an old one that cannot be removed
            // is left beside it rather than failing the run.
            let _ = fs::remove_dir_all(old);
        }
        Ok(self.target.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.staging);
        }
    }
}
