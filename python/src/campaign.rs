//! Campaigns from Python (extension beyond the paper): a campaign file
//! read as the runner reads it, its trials as picklable values to hand to
//! any pool or cluster, one trial run with the GIL released, and the
//! summary of the rows, all identical to the Rust runner's
//! (`docs/python.md#campaigns`).

use std::path::{Path, PathBuf};

use ::ccmpc::campaign::{
    run_campaign, summarise_records, summarise_trials, Campaign, CampaignReport, FleetSource,
    RunOptions, TrialRecord, TrialRow, TrialSpec,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::{from_python, to_python, value_error};

/// A campaign file, its fleets resolved.
#[pyclass(name = "Campaign", module = "ccmpc", frozen)]
pub struct PyCampaign {
    inner: Campaign,
    fleets: Vec<FleetSource>,
}

#[pymethods]
impl PyCampaign {
    /// A campaign from a file's path (its scenario files relative to it) or
    /// from TOML text (its scenario files relative to the current folder).
    #[staticmethod]
    fn from_toml(path_or_text: &str) -> PyResult<Self> {
        let path = Path::new(path_or_text);
        let (text, dir, shown) = if !path_or_text.contains('\n') && path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| {
                PyValueError::new_err(format!("{}: cannot be read: {e}", path.display()))
            })?;
            let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
            (text, dir, format!("{}: ", path.display()))
        } else {
            (path_or_text.to_owned(), PathBuf::from("."), String::new())
        };
        let inner = Campaign::from_toml(&text)
            .map_err(|e| PyValueError::new_err(format!("{shown}{}", error_text(&e))))?;
        let fleets = inner
            .fleet_sources(&dir)
            .map_err(|e| PyValueError::new_err(format!("{shown}{}", error_text(&e))))?;
        Ok(Self { inner, fleets })
    }

    /// The campaign's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The campaign seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Trials per cell.
    #[getter]
    fn trials_per_cell(&self) -> usize {
        self.inner.trials
    }

    /// Every trial, in the campaign's order (fleet, cell, trial).
    #[pyo3(signature = (trials_per_cell = None))]
    fn trials(&self, trials_per_cell: Option<usize>) -> PyResult<Vec<PyTrialSpec>> {
        let specs = self
            .inner
            .trial_specs(&self.fleets, trials_per_cell.unwrap_or(self.inner.trials))
            .map_err(|e| value_error(&e))?;
        Ok(specs
            .into_iter()
            .map(|inner| PyTrialSpec { inner })
            .collect())
    }

    /// The summary of `rows` (dicts as `run_trial` returns, any order): the
    /// dict of `summary.json` and the text of `summary.md`.
    #[pyo3(signature = (rows, trials_per_cell = None))]
    fn summarize(
        &self,
        py: Python<'_>,
        rows: &Bound<'_, PyAny>,
        trials_per_cell: Option<usize>,
    ) -> PyResult<(Py<PyAny>, String)> {
        let mut records: Vec<TrialRecord> = Vec::new();
        for (i, row) in rows.try_iter()?.enumerate() {
            let value = from_python(py, &row?)?;
            let row: TrialRow = serde_json::from_value(value)
                .map_err(|e| PyValueError::new_err(format!("rows[{i}]: not a row: {e}")))?;
            records.push(
                row.record()
                    .map_err(|m| PyValueError::new_err(format!("rows[{i}]: {m}")))?,
            );
        }
        let trials = trials_per_cell.unwrap_or(self.inner.trials);
        let report = summarise_records(&self.inner, self.fleets.len(), trials, records)
            .and_then(|cells| CampaignReport::new(&self.inner, &self.fleets, cells))
            .map_err(|e| value_error(&e))?;
        Ok((to_python(py, &report)?, report.markdown()))
    }

    /// Runs the campaign with the Rust runner into `out` (`trials.csv`,
    /// `summary.json`, `summary.md`), on all cores, the GIL released.
    #[pyo3(signature = (out, trials_per_cell = None))]
    fn run(&self, py: Python<'_>, out: PathBuf, trials_per_cell: Option<usize>) -> PyResult<()> {
        let trials = trials_per_cell.unwrap_or(self.inner.trials);
        let options = RunOptions {
            trials: Some(trials),
            ..RunOptions::default()
        };
        py.detach(|| {
            run_campaign(&self.inner, &self.fleets, &out, options, &|_, _| {})?;
            let cells = summarise_trials(
                &out.join("trials.csv"),
                &self.inner,
                self.fleets.len(),
                trials,
            )?;
            CampaignReport::new(&self.inner, &self.fleets, cells)?.write(&out)
        })
        .map_err(|e| value_error(&e))
    }

    fn __repr__(&self) -> String {
        format!(
            "Campaign({:?}, seed {}, {} fleets, {} cells, {} trials per cell)",
            self.inner.name,
            self.inner.seed,
            self.fleets.len(),
            self.inner.grid.cell_count(),
            self.inner.trials
        )
    }
}

/// The message chain of a campaign error.
fn error_text(e: &::ccmpc::campaign::CampaignError) -> String {
    ::ccmpc::experiment::error_chain(e)
}

/// One trial of a campaign: picklable (as its JSON form), runnable
/// anywhere with `run_trial`.
#[pyclass(name = "TrialSpec", module = "ccmpc", frozen)]
#[derive(Clone)]
pub struct PyTrialSpec {
    inner: TrialSpec,
}

#[pymethods]
impl PyTrialSpec {
    /// The spec of `to_json`'s text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        TrialSpec::from_json(text)
            .map(|inner| Self { inner })
            .map_err(|e| value_error(&e))
    }

    /// The spec as JSON text.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// The fleet's index.
    #[getter]
    fn fleet(&self) -> usize {
        self.inner.fleet
    }

    /// The trial's index in its cell.
    #[getter]
    fn trial(&self) -> usize {
        self.inner.trial
    }

    /// The policy cell as a dict (`tightening`, `infeasible`,
    /// `disturbance`, `safeguard`, `input_map`).
    #[getter]
    fn policy(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_python(py, &self.inner.policy)
    }

    /// Pickled as `TrialSpec.from_json(to_json())`.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let from_json = py.get_type::<Self>().getattr("from_json")?;
        Ok((from_json, PyTuple::new(py, [self.inner.to_json()])?))
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "TrialSpec(fleet {}, policy {}, trial {})",
            self.inner.fleet, self.inner.policy, self.inner.trial
        )
    }
}

/// Runs one trial (the GIL released): the row of `trials.csv` as a dict,
/// its columns in the file's order.
#[pyfunction]
pub fn run_trial(py: Python<'_>, spec: &PyTrialSpec) -> PyResult<Py<PyAny>> {
    let spec = spec.inner.clone();
    let record = py.detach(move || spec.run());
    to_python(py, &TrialRow::from(&record))
}
