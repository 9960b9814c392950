//! Array arguments: whatever `numpy.asarray(x, dtype=numpy.float64)` takes
//! (lists, tuples, integer or float32 arrays, views of any strides), each
//! refusal naming the argument.
//!
//! A float64 array of the right dimension is read in place (the fast path
//! of `Agent.control`); anything else goes through `numpy.asarray` once.
//! The arrays read here may be non-contiguous: they are read through
//! `as_array()` views, never as slices.

use ::ccmpc::linalg::Num;
use ::ccmpc::nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Dimension, Ix1, Ix2};
use numpy::{PyArray, PyArrayMethods, PyReadonlyArray, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

/// `numpy.asarray` and `numpy.float64`, looked up on the first conversion.
static ASARRAY: PyOnceLock<(Py<PyAny>, Py<PyAny>)> = PyOnceLock::new();

/// A shape as Python prints it: `()`, `(4,)`, `(2, 3)`.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// The error of `numpy.asarray` on `obj`, naming the argument: a
/// `TypeError` where numpy raised one, else a `ValueError`, with numpy's
/// exception as its cause.
fn conversion_error(name: &str, obj: &Bound<'_, PyAny>, err: PyErr) -> PyErr {
    let py = obj.py();
    let ty = obj
        .get_type()
        .name()
        .map_or_else(|_| "the object".to_owned(), |n| n.to_string());
    let why = err
        .value(py)
        .str()
        .map_or_else(|_| err.to_string(), |s| s.to_string());
    let msg = format!("{name}: could not convert {ty} to a float64 array ({why})");
    let new = if err.is_instance_of::<PyTypeError>(py) {
        PyTypeError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    };
    new.set_cause(py, Some(err));
    new
}

/// `obj` as a float64 array of `D`'s dimension, as `numpy.asarray(obj,
/// dtype=numpy.float64)` makes it; `expected` describes the shape for the
/// message of an array of another dimension, `"{name} has shape (4,),
/// expected {expected}"`.
pub(crate) fn float_array<'py, D: Dimension>(
    name: &str,
    obj: &Bound<'py, PyAny>,
    expected: &dyn Fn() -> String,
) -> PyResult<PyReadonlyArray<'py, f64, D>> {
    if let Ok(a) = obj.cast::<PyArray<f64, D>>() {
        return Ok(a.try_readonly()?);
    }
    let py = obj.py();
    let (asarray, float64) = ASARRAY.get_or_try_init(py, || -> PyResult<_> {
        let np = py.import("numpy")?;
        Ok((
            np.getattr("asarray")?.unbind(),
            np.getattr("float64")?.unbind(),
        ))
    })?;
    let converted = asarray
        .bind(py)
        .call1((obj, float64.bind(py)))
        .map_err(|e| conversion_error(name, obj, e))?;
    let untyped = converted.cast::<PyUntypedArray>()?;
    if D::NDIM != Some(untyped.ndim()) {
        return Err(PyValueError::new_err(format!(
            "{name} has shape {}, expected {}",
            shape_text(untyped.shape()),
            expected()
        )));
    }
    Ok(converted.cast::<PyArray<f64, D>>()?.try_readonly()?)
}

/// A vector of `len` finite entries named `name`: a shape (or length)
/// other than `(len,)` and a non-finite entry `name[i]` are `ValueError`s.
pub(crate) fn dvector(name: &str, obj: &Bound<'_, PyAny>, len: usize) -> PyResult<DVector<f64>> {
    let expected = || format!("({len},)");
    let a = float_array::<Ix1>(name, obj, &expected)?;
    let a = a.as_array();
    if a.len() != len {
        return Err(PyValueError::new_err(format!(
            "{name} has shape ({},), expected {}",
            a.len(),
            expected()
        )));
    }
    if let Some((i, v)) = a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{i}] = {} is not finite",
            Num(*v)
        )));
    }
    Ok(DVector::from_iterator(len, a.iter().copied()))
}

/// The rows of a `(k, 2)` array as points.
pub(crate) fn points(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 2]>> {
    let a = float_array::<Ix2>(name, obj, &|| "(k, 2)".to_owned())?;
    let a = a.as_array();
    let (rows, cols) = a.dim();
    if cols != 2 {
        return Err(PyValueError::new_err(format!(
            "{name} has shape ({rows}, {cols}), expected (k, 2)"
        )));
    }
    Ok(a.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

/// A matrix from a 2-D array (its shape and entries are the crate's to
/// check, with its messages).
pub(crate) fn dmatrix(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<DMatrix<f64>> {
    let a = float_array::<Ix2>(name, obj, &|| "a 2-D array".to_owned())?;
    let a = a.as_array();
    Ok(DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]))
}
