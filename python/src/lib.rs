//! Python bindings of `ccmpc` (module `ccmpc`): thin wrappers of the Rust
//! crate's functions, numpy arrays out and anything `numpy.asarray` takes in
//! (`arrays`), every error of the crate a Python exception carrying its
//! message (`ValueError` for input the crate refuses). The stubs with the
//! docs of every function are `ccmpc.pyi`.
#![allow(non_snake_case)]

mod arrays;
mod campaign;
mod model;

use std::error::Error;
use std::path::Path;

use ::ccmpc::eq03_observer::LqeWeights;
use ::ccmpc::eq06_voronoi_cell::voronoi_cells as rust_voronoi_cells;
use ::ccmpc::eq13_chi_squared::alpha as rust_alpha;
use ::ccmpc::experiment::{error_chain, load_scenario, run, ExperimentError, RunResult, Scenario};
use ::ccmpc::ext_input_map::InputMap;
use ::ccmpc::geometry::chebyshev_centre;
use ::ccmpc::nalgebra::{DMatrix, DVector};
use ::ccmpc::qp::SelectedBackend;
use ::ccmpc::{AppliedInput, ConvexPolygon, DeploymentAgent};
use arrays::{dvector, points};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyUntypedArray};
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;

/// The crate's error as a `ValueError` with its message chain.
pub(crate) fn value_error(e: &(dyn Error + 'static)) -> PyErr {
    PyValueError::new_err(error_chain(e))
}

pub(crate) fn matrix(m: &DMatrix<f64>) -> Array2<f64> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)])
}

fn vector(v: &DVector<f64>) -> Array1<f64> {
    Array1::from_iter(v.iter().copied())
}

/// A vector as a new numpy array, copied straight from its slice.
fn array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

fn pairs(p: &[[f64; 2]]) -> Array2<f64> {
    Array2::from_shape_fn((p.len(), 2), |(i, j)| p[i][j])
}

/// `json.dumps`'s `default` for numpy values: an array (of any dtype) as
/// its nested lists, a numpy scalar (`np.float32(2.0)`, `np.int64(3)`) as
/// the Python number; anything else refused as `json` refuses it.
#[pyfunction]
fn json_default<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let py = obj.py();
    let generic = py.import("numpy")?.getattr("generic")?;
    if obj.cast::<PyUntypedArray>().is_ok() || obj.is_instance(&generic)? {
        return obj.call_method0("tolist");
    }
    let ty = obj.get_type().name()?;
    Err(PyTypeError::new_err(format!(
        "Object of type {ty} is not JSON serializable"
    )))
}

/// A Python object (dicts, lists, tuples, numbers, strings, numpy arrays
/// and scalars) as a JSON value, through the `json` module.
pub(crate) fn from_python(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    let kwargs = PyDict::new(py);
    kwargs.set_item("default", wrap_pyfunction!(json_default, py)?)?;
    // JSON has no NaN or infinity: refused by `json` with its message
    // rather than by serde_json's parser with a position in the text.
    kwargs.set_item("allow_nan", false)?;
    let text: String = py
        .import("json")?
        .call_method("dumps", (obj,), Some(&kwargs))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// A scenario from its JSON form, checked as a scenario file is; `what`
/// prefixes a message of the form's own (an unknown field, a wrong type).
fn checked_scenario(v: Value, what: &str) -> PyResult<Scenario> {
    let inner: Scenario =
        serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    inner.validate().map_err(|e| value_error(&e))?;
    Ok(inner)
}

/// A serde value as a Python object, through the `json` module.
pub(crate) fn to_python<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<Py<PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// `α(dof, P)`, eq. (13): the `P`-quantile of the chi-squared law with
/// `dof` degrees of freedom.
#[pyfunction]
fn alpha(dof: usize, P: f64) -> PyResult<f64> {
    rust_alpha(dof, P).map_err(|e| value_error(&e))
}

/// Every agent's Voronoi cell in the convex region `W_vertices` (eq. (6)),
/// with its Chebyshev centre.
#[pyfunction]
fn voronoi_cells<'py>(
    py: Python<'py>,
    W_vertices: &Bound<'py, PyAny>,
    positions: &Bound<'py, PyAny>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let region = ConvexPolygon::from_vertices(points("W_vertices", W_vertices)?)
        .map_err(|e| value_error(&e))?;
    let positions = points("positions", positions)?;
    let cells = rust_voronoi_cells(&region, &positions).map_err(|e| value_error(&e))?;
    cells
        .iter()
        .map(|cell| {
            let centre = chebyshev_centre(&cell.H_W, &cell.theta).map_err(|e| value_error(&e))?;
            let d = PyDict::new(py);
            d.set_item("agent", cell.agent)?;
            d.set_item("H", matrix(&cell.H_W).into_pyarray(py))?;
            d.set_item("theta", vector(&cell.theta).into_pyarray(py))?;
            d.set_item("vertices", pairs(cell.polygon.vertices()).into_pyarray(py))?;
            d.set_item(
                "centre",
                Array1::from_vec(centre.centre.to_vec()).into_pyarray(py),
            )?;
            d.set_item("radius", centre.radius)?;
            Ok(d)
        })
        .collect()
}

/// A scenario of the closed loop (the §4.4 experiment and its variants).
#[pyclass(name = "Scenario", module = "ccmpc")]
#[derive(Clone)]
struct PyScenario {
    inner: Scenario,
}

/// The trajectory of a run as one array per column of `trajectory.csv`.
fn trajectory<'py>(py: Python<'py>, result: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let rows = &result.rows;
    let column = |f: &dyn Fn(&::ccmpc::experiment::StepRow) -> f64| {
        Array1::from_iter(rows.iter().map(f)).into_pyarray(py)
    };
    let d = PyDict::new(py);
    d.set_item("t", column(&|r| r.t))?;
    d.set_item(
        "agent",
        Array1::from_iter(rows.iter().map(|r| r.agent as i64)).into_pyarray(py),
    )?;
    for (k, name) in ["x", "vx", "y", "vy"].iter().enumerate() {
        d.set_item(*name, column(&|r| r.state[k]))?;
    }
    d.set_item("z", column(&|r| r.z))?;
    for (k, name) in ["x_hat", "vx_hat", "y_hat", "vy_hat"].iter().enumerate() {
        d.set_item(*name, column(&|r| r.x_hat[k]))?;
    }
    d.set_item("cx", column(&|r| r.centre[0]))?;
    d.set_item("cy", column(&|r| r.centre[1]))?;
    d.set_item("radius", column(&|r| r.radius))?;
    d.set_item(
        "status",
        rows.iter().map(|r| r.label.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item("solve_us", column(&|r| r.solve_us))?;
    Ok(d)
}

/// The value at the dotted `path` of a scenario's JSON form (`"timing.duration"`,
/// `"agents.0.position"`), or an error naming what is there instead.
fn field<'a>(mut v: &'a mut Value, path: &str) -> PyResult<&'a mut Value> {
    let mut at = String::new();
    for key in path.split('.') {
        let here = if at.is_empty() {
            "the scenario".to_owned()
        } else {
            format!("'{at}'")
        };
        v = match v {
            Value::Object(map) => {
                if !map.contains_key(key) {
                    let fields: Vec<&str> = map.keys().map(String::as_str).collect();
                    return Err(PyKeyError::new_err(format!(
                        "no field '{key}' in {here} (its fields: {})",
                        fields.join(", ")
                    )));
                }
                map.get_mut(key).expect("checked above")
            }
            Value::Array(items) => {
                let len = items.len();
                match key.parse::<usize>().ok().and_then(|i| items.get_mut(i)) {
                    Some(item) => item,
                    None => {
                        return Err(PyKeyError::new_err(format!(
                            "'{key}' is not an index of {here} (a list of {len})"
                        )))
                    }
                }
            }
            _ => {
                return Err(PyKeyError::new_err(format!(
                    "{here} is a value, not a table: no field '{key}'"
                )))
            }
        };
        if !at.is_empty() {
            at.push('.');
        }
        at.push_str(key);
    }
    Ok(v)
}

#[pymethods]
impl PyScenario {
    /// A scenario from a TOML file's path or from TOML text.
    #[staticmethod]
    fn from_toml(path_or_text: &str) -> PyResult<Self> {
        let path = Path::new(path_or_text);
        let inner = if !path_or_text.contains('\n') && path.is_file() {
            load_scenario(path).map_err(|e| value_error(&e))?
        } else {
            Scenario::from_toml(path_or_text).map_err(|e| value_error(&e))?
        };
        Ok(Self { inner })
    }

    /// A scenario from a dict of the scenario file's tables, checked.
    #[staticmethod]
    fn from_dict(py: Python<'_>, d: &Bound<'_, PyAny>) -> PyResult<Self> {
        let inner = checked_scenario(from_python(py, d)?, "not a scenario")?;
        Ok(Self { inner })
    }

    /// The scenario as a dict of its tables (edit it, then `from_dict`).
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_python(py, &self.inner)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The scenario as the text of a scenario file (`from_toml` reads it back).
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.inner).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The value of a field by its dotted path, `s["timing.duration"]`,
    /// `s["agents.0.position"]` (a copy: set it with `s[path] = value`).
    fn __getitem__(&self, py: Python<'_>, path: &str) -> PyResult<Py<PyAny>> {
        let mut v = serde_json::to_value(&self.inner)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let value = field(&mut v, path)?;
        to_python(py, value)
    }

    /// Sets a field by its dotted path, `s["timing.duration"] = 2.0`; the
    /// scenario is checked as `from_dict` does, and left as it was if the
    /// value is refused (`KeyError` for a path that is not a field,
    /// `ValueError` for a value).
    fn __setitem__(
        &mut self,
        py: Python<'_>,
        path: &str,
        value: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let new =
            from_python(py, value).map_err(|e| PyValueError::new_err(format!("{path}: {e}")))?;
        let mut v = serde_json::to_value(&self.inner)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        *field(&mut v, path)? = new;
        let inner = checked_scenario(v, path)?;
        self.inner = inner;
        Ok(())
    }

    /// Runs the closed loop with the GIL released; returns the trajectory
    /// (a dict of arrays, one per column of `trajectory.csv`) and the
    /// summary (the dict of `summary.json`). A run that stops mid-way
    /// returns what it simulated, its summary's `stopped` saying why.
    fn run<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyDict>, Py<PyAny>)> {
        let scenario = self.inner.clone();
        let result = py.detach(move || run(&scenario));
        let result = match result {
            Ok(r) => r,
            Err(ExperimentError::Stopped { partial, .. }) => *partial,
            Err(e) => return Err(value_error(&e)),
        };
        Ok((trajectory(py, &result)?, to_python(py, &result.summary)?))
    }

    fn __repr__(&self) -> String {
        format!("Scenario({:?})", self.inner.name)
    }
}

/// What one `Agent.control` step did; each array is made when it is read.
#[pyclass(name = "Step", module = "ccmpc", frozen)]
struct PyStep {
    u: Vec<f64>,
    references: Vec<f64>,
    applied: &'static str,
    status: &'static str,
    plan: Option<Vec<f64>>,
    tightening: Vec<f64>,
    centre: [f64; 2],
    radius: f64,
    solve_us: f64,
    safeguard: Option<&'static str>,
    confidence: Option<f64>,
}

#[pymethods]
impl PyStep {
    /// The input applied, shape (m,).
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, &self.u)
    }
    /// The inner loops' angle references `[φ_ref, θ_ref]` of `u` under the
    /// scenario's `input_map` (`u` itself under `"linear"`), shape (2,).
    #[getter]
    fn references<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, &self.references)
    }
    /// What was applied: `"optimal"`, `"shifted_plan"`,
    /// `"clipped_unconstrained"`, `"softened"` or (with `safeguard =
    /// "recursive"`) `"relaxed"`.
    #[getter]
    fn applied(&self) -> &'static str {
        self.applied
    }
    /// The QP's outcome: `"solved"`, `"softened"`, `"infeasible"`, ….
    #[getter]
    fn status(&self) -> &'static str {
        self.status
    }
    /// The stacked plan `U*`, shape (m N_p,), or None.
    #[getter]
    fn plan<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.plan.as_deref().map(|p| array(py, p))
    }
    /// The tightening `b` of (17), shape (s N_p,).
    #[getter]
    fn tightening<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, &self.tightening)
    }
    /// The cell's Chebyshev centre, shape (2,).
    #[getter]
    fn centre<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, &self.centre)
    }
    /// Its radius.
    #[getter]
    fn radius(&self) -> f64 {
        self.radius
    }
    /// The step's wall time, µs.
    #[getter]
    fn solve_us(&self) -> f64 {
        self.solve_us
    }
    /// Extension beyond the paper: with `controller.safeguard =
    /// "recursive"`, the step's case (`"full"`, `"relaxed"`, `"softened"`;
    /// docs/safety.md); None without the safeguard.
    #[getter]
    fn safeguard(&self) -> Option<&'static str> {
        self.safeguard
    }
    /// With the safeguard, the confidence `P_k` of the step's plan (`P` in
    /// full, below it when relaxed, 0 when softened); None without it.
    #[getter]
    fn confidence(&self) -> Option<f64> {
        self.confidence
    }
    fn __repr__(&self) -> String {
        format!(
            "Step(applied={:?}, status={:?}, u={:?})",
            self.applied, self.status, self.u
        )
    }
}

/// One agent's controller (the crate's `DeploymentAgent`): its CCMPC, its
/// policies and its error moments, built as the closed loop of a scenario
/// builds each agent.
#[pyclass(name = "Agent", module = "ccmpc")]
struct PyAgent {
    inner: DeploymentAgent<SelectedBackend>,
    n: usize,
    m: usize,
    mu_zero: DVector<f64>,
    weights: Option<LqeWeights>,
    /// How `u` becomes the angle references.
    input_map: InputMap,
    /// The last cell's vertices and polygon: a cell passed again (the usual
    /// case between two changes of the partition) is not checked again.
    last_cell: Option<(Vec<[f64; 2]>, ConvexPolygon)>,
}

/// The vertices of a cell given as a `(k, 2)` array-like or as a dict of
/// `voronoi_cells` (its `vertices`).
fn cell_vertices(cell: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 2]>> {
    match cell.cast::<PyDict>() {
        Ok(d) => {
            let vertices = d
                .get_item(pyo3::intern!(cell.py(), "vertices"))?
                .ok_or_else(|| PyValueError::new_err("cell has no key 'vertices'"))?;
            points("cell", &vertices)
        }
        Err(_) => points("cell", cell),
    }
}

impl PyAgent {
    /// Makes `cell` the cached cell unless its vertices are those of the
    /// cached one (bit for bit), which is then not checked again.
    fn cache_cell(&mut self, cell: &Bound<'_, PyAny>) -> PyResult<()> {
        let vertices = cell_vertices(cell)?;
        if self.last_cell.as_ref().is_some_and(|(v, _)| *v == vertices) {
            return Ok(());
        }
        let polygon =
            ConvexPolygon::from_vertices(vertices.clone()).map_err(|e| value_error(&e))?;
        self.last_cell = Some((vertices, polygon));
        Ok(())
    }
}

#[pymethods]
impl PyAgent {
    /// The agent of `scenario`'s closed loop (default: the §4.4 scenario):
    /// its controller settings, policies, QP back end and 1 ms estimator.
    #[new]
    #[pyo3(signature = (scenario = None))]
    fn new(scenario: Option<&PyScenario>) -> PyResult<Self> {
        let s = scenario.map_or_else(Scenario::default, |s| s.inner.clone());
        let inner = s.deployment_agent().map_err(|e| value_error(&e))?;
        let model = inner.plant().model();
        let (n, m) = (model.n(), model.m());
        Ok(Self {
            inner,
            n,
            m,
            mu_zero: DVector::zeros(n),
            // Under `estimated` the observer's weights are the augmented
            // ones (with `Q_d`), which the plant does not keep.
            weights: (!s.controller.disturbance.estimates_mean())
                .then(|| s.controller.prediction_weights()),
            input_map: s.controller.input_map,
            last_cell: None,
        })
    }

    /// One control step from the estimate `x_hat` (shape (n,)) in the
    /// agent's cell (an `(k, 2)` array of vertices, or a dict of
    /// `voronoi_cells`) under the known disturbance mean `mu_d` (shape
    /// (n,), default 0; under `disturbance = "estimated"` the gust is a
    /// state of the estimate and `mu_d` stays 0): a `Step`.
    #[pyo3(signature = (x_hat, cell, mu_d = None))]
    fn control<'py>(
        &mut self,
        x_hat: &Bound<'py, PyAny>,
        cell: &Bound<'py, PyAny>,
        mu_d: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<PyStep> {
        let x_hat = dvector("x_hat", x_hat, self.n)?;
        self.cache_cell(cell)?;
        let mu_d = match mu_d {
            Some(m) => dvector("mu_d", m, self.n)?,
            None => self.mu_zero.clone(),
        };
        let (_, polygon) = self
            .last_cell
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the agent has no cell"))?;
        let step = self
            .inner
            .control(&x_hat, polygon, &mu_d)
            .map_err(|e| value_error(&e))?;
        debug_assert_eq!(step.u.len(), self.m);
        Ok(PyStep {
            applied: match step.applied {
                AppliedInput::Optimal => "optimal",
                AppliedInput::ShiftedPlan(_) => "shifted_plan",
                AppliedInput::ClippedUnconstrained => "clipped_unconstrained",
                AppliedInput::Softened => "softened",
                AppliedInput::Relaxed => "relaxed",
            },
            status: step.report.outcome.label(),
            plan: step.plan().map(|p| p.U.as_slice().to_vec()),
            u: step.u.as_slice().to_vec(),
            references: match step.u.as_slice() {
                &[u_phi, u_theta] => self.input_map.references([u_phi, u_theta]).to_vec(),
                u => u.to_vec(),
            },
            tightening: step.report.tightening.as_slice().to_vec(),
            centre: step.centre.centre,
            radius: step.centre.radius,
            solve_us: step.solve_time.as_secs_f64() * 1e6,
            safeguard: step.report.safeguard.as_ref().map(|g| g.case.name()),
            confidence: step.report.safeguard.as_ref().map(|g| g.confidence),
        })
    }

    /// `α` of the agent's controller, eq. (13).
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.controller().alpha()
    }

    /// The controller's prediction model (2) at the control period and its
    /// observer (3): the dict of `ccmpc.model`, its LQE weights `Q_lqe`,
    /// `R_lqe` absent under `disturbance = "estimated"` (whose augmented
    /// weights are in the scenario's `controller` table).
    fn model<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let plant = self.inner.plant();
        model::model_dict(
            py,
            plant.model(),
            Some((plant.observer(), self.weights.as_ref())),
        )
    }
}

/// The mean wall time of `iterations` calls of the Rust step that
/// `Agent.control` wraps, with the same inputs, in seconds: the baseline of
/// `python/benches/bench_control.py`. The agent's state moves on as with
/// `control`.
#[pyfunction]
#[pyo3(signature = (agent, x_hat, cell, iterations))]
fn rust_control_seconds(
    agent: &mut PyAgent,
    x_hat: &Bound<'_, PyAny>,
    cell: &Bound<'_, PyAny>,
    iterations: usize,
) -> PyResult<f64> {
    let x_hat = dvector("x_hat", x_hat, agent.n)?;
    agent.cache_cell(cell)?;
    let polygon = agent
        .last_cell
        .as_ref()
        .map(|(_, p)| p.clone())
        .ok_or_else(|| PyRuntimeError::new_err("no cell"))?;
    let mu_d = agent.mu_zero.clone();
    let start = std::time::Instant::now();
    for _ in 0..iterations {
        std::hint::black_box(
            agent
                .inner
                .control(&x_hat, &polygon, &mu_d)
                .map_err(|e| value_error(&e))?,
        );
    }
    Ok(start.elapsed().as_secs_f64() / iterations.max(1) as f64)
}

/// The module `ccmpc`.
#[pymodule(name = "ccmpc")]
fn ccmpc_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(alpha, m)?)?;
    m.add_function(wrap_pyfunction!(voronoi_cells, m)?)?;
    m.add_function(wrap_pyfunction!(model::model, m)?)?;
    m.add_function(wrap_pyfunction!(model::paper_model, m)?)?;
    m.add_function(wrap_pyfunction!(model::paper_lqe_weights, m)?)?;
    m.add_class::<PyScenario>()?;
    m.add_class::<PyAgent>()?;
    m.add_class::<PyStep>()?;
    m.add_function(wrap_pyfunction!(rust_control_seconds, m)?)?;
    m.add_class::<campaign::PyCampaign>()?;
    m.add_class::<campaign::PyTrialSpec>()?;
    m.add_function(wrap_pyfunction!(campaign::run_trial, m)?)?;
    Ok(())
}
