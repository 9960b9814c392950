//! The models (1)–(2) and observers (3) of any system and of §4, as dicts
//! of numpy arrays.
#![allow(non_snake_case)]

use ::ccmpc::eq01_continuous_model::{ContinuousModel, StateLayout};
use ::ccmpc::eq02_discretisation::DiscreteModel;
use ::ccmpc::eq03_observer::{LqeWeights, Observer};
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::dmatrix;
use crate::{matrix, value_error};

/// The dict of a discrete model (2) and, when given, its observer (3) with
/// the LQE weights it was computed from (when known): the one form of
/// `ccmpc.model`, `ccmpc.paper_model` and `Agent.model`.
pub(crate) fn model_dict<'py>(
    py: Python<'py>,
    model: &DiscreteModel,
    observer: Option<(&Observer, Option<&LqeWeights>)>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("A", matrix(model.A()).into_pyarray(py))?;
    d.set_item("B", matrix(model.B()).into_pyarray(py))?;
    d.set_item("C", matrix(model.C()).into_pyarray(py))?;
    d.set_item("Phi", matrix(model.Phi()).into_pyarray(py))?;
    d.set_item("T_s", model.T_s())?;
    let layout = model.layout();
    d.set_item("layout", (layout.n1, layout.n2))?;
    if let Some((observer, weights)) = observer {
        d.set_item("L", matrix(observer.L()).into_pyarray(py))?;
        d.set_item("A_L", matrix(observer.A_L()).into_pyarray(py))?;
        d.set_item("spectral_radius", observer.spectral_radius())?;
        if let Some(sol) = observer.riccati() {
            d.set_item("P", matrix(&sol.P).into_pyarray(py))?;
        }
        if let Some(w) = weights {
            d.set_item("Q_lqe", matrix(&w.Q).into_pyarray(py))?;
            d.set_item("R_lqe", matrix(&w.R).into_pyarray(py))?;
        }
    }
    Ok(d)
}

/// [`model_dict`] with the observer computed from `weights`, if given.
fn model_with_weights<'py>(
    py: Python<'py>,
    model: &DiscreteModel,
    weights: Option<&LqeWeights>,
) -> PyResult<Bound<'py, PyDict>> {
    let observer = weights
        .map(|w| Observer::steady_state_lqe(model, w).map_err(|e| value_error(&e)))
        .transpose()?;
    model_dict(py, model, observer.as_ref().map(|o| (o, weights)))
}

/// The weights `(Q, R)` given as two arrays, both or neither.
fn weights(
    Q: Option<&Bound<'_, PyAny>>,
    R: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<LqeWeights>> {
    match (Q, R) {
        (Some(Q), Some(R)) => Ok(Some(LqeWeights {
            Q: dmatrix("Q", Q)?,
            R: dmatrix("R", R)?,
        })),
        (None, None) => Ok(None),
        _ => Err(PyValueError::new_err(
            "Q and R: give both LQE weights or neither",
        )),
    }
}

/// The zero-order hold (2) of the continuous model (1) `(A_C, B_C, C)` at
/// `T_s`, with the position layout `(n1, n2)`, and with the weights `Q`,
/// `R` its steady-state LQE observer (3).
#[pyfunction]
#[pyo3(signature = (A_C, B_C, C, T_s, layout, Q = None, R = None))]
#[allow(clippy::too_many_arguments)] // the Python signature: seven arguments and `py`
pub(crate) fn model<'py>(
    py: Python<'py>,
    A_C: &Bound<'py, PyAny>,
    B_C: &Bound<'py, PyAny>,
    C: &Bound<'py, PyAny>,
    T_s: f64,
    layout: (usize, usize),
    Q: Option<&Bound<'py, PyAny>>,
    R: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let continuous = ContinuousModel::new(
        dmatrix("A_C", A_C)?,
        dmatrix("B_C", B_C)?,
        dmatrix("C", C)?,
        StateLayout::new(layout.0, layout.1),
    )
    .map_err(|e| value_error(&e))?;
    let discrete = DiscreteModel::from_continuous(&continuous, T_s).map_err(|e| value_error(&e))?;
    model_with_weights(py, &discrete, weights(Q, R)?.as_ref())
}

/// The model (18) of §4.1 as printed, at `T_s`, and its observer (3) with
/// the weights `Q`, `R` (default: §4.2's prediction weights `100 I₄`, `I₂`).
#[pyfunction]
#[pyo3(signature = (T_s = 0.2, Q = None, R = None))]
pub(crate) fn paper_model<'py>(
    py: Python<'py>,
    T_s: f64,
    Q: Option<&Bound<'py, PyAny>>,
    R: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let discrete = DiscreteModel::paper_model_18(T_s).map_err(|e| value_error(&e))?;
    let w = weights(Q, R)?.unwrap_or_else(LqeWeights::paper_prediction);
    model_with_weights(py, &discrete, Some(&w))
}

/// §4.2's LQE weights `(Q, R)`: `"prediction"` (the 0.2 s observer,
/// `100 I₄`, `I₂`) or `"fast"` (the 1 ms observer of Fig. 1, `10 I₄`, `I₂`).
#[pyfunction]
#[pyo3(signature = (which = "prediction"))]
pub(crate) fn paper_lqe_weights<'py>(
    py: Python<'py>,
    which: &str,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let w = match which {
        "prediction" => LqeWeights::paper_prediction(),
        "fast" => LqeWeights::paper_fast_observer(),
        other => {
            return Err(PyValueError::new_err(format!(
                "which = {other:?}: expected \"prediction\" or \"fast\""
            )))
        }
    };
    Ok((
        matrix(&w.Q).into_pyarray(py).into_any(),
        matrix(&w.R).into_pyarray(py).into_any(),
    ))
}
