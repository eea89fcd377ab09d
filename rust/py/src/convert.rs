//! Array-like -> Rust conversions with errors that name the argument.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

use crate::errors::invalid;

/// `numpy.asarray(obj, dtype=float64)` with a clear error naming `name`.
fn as_f64_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| invalid(format!("{name} must be an array of numbers: {e}")))?;
    arr.cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| invalid(format!("{name} must be an array of numbers")))
}

/// A 1-D float vector from any array-like (copied).
pub fn vec1(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let a = as_f64_array(obj, name)?;
    if a.ndim() != 1 {
        return Err(invalid(format!(
            "{name} must be 1-D, got shape {}",
            shape_str(a.shape())
        )));
    }
    let ro = a.readonly();
    Ok(ro.as_array().iter().copied().collect())
}

/// A 2-D float array from any array-like, as a read-only numpy borrow (no copy when the
/// input is already float64).
pub fn arr2<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<PyReadonlyArray2<'py, f64>> {
    let a = as_f64_array(obj, name)?;
    if a.ndim() != 2 {
        return Err(invalid(format!(
            "{name} must be 2-D (rows x links), got shape {}",
            shape_str(a.shape())
        )));
    }
    let np = obj.py().import("numpy")?;
    let c = np.call_method1("ascontiguousarray", (a,))?;
    Ok(c.cast_into::<numpy::PyArray2<f64>>()
        .map_err(|_| invalid(format!("{name} must be 2-D")))?
        .readonly())
}

/// A read-only numpy copy of a slice.
pub fn ro_array<'py>(py: Python<'py>, v: &[f64]) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let a = PyArray1::from_slice(py, v);
    a.call_method1("setflags", (false,))?;
    Ok(a)
}

/// `(2, 3)`-style shape text, as numpy prints it.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}
