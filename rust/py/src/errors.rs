//! Core errors -> Python exceptions. `InvalidInputError` and `UnreachableError` are
//! `ValueError`s; `ConvergenceError` is an `ArithmeticError` (the input was fine, the
//! iteration was not). One `From<Error> for PyErr` lets the binding use `?`.

use chainstiff_core::Error;
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError};
use pyo3::prelude::*;

// The classes are declared in Python (`chainstiff/_errors.py`) so that the pure-NumPy
// reference raises the very same ones.
pyo3::import_exception!(chainstiff._errors, InvalidInputError);
pyo3::import_exception!(chainstiff._errors, UnreachableError);
pyo3::import_exception!(chainstiff._errors, ConvergenceError);

/// Maps a core error to its Python exception.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidInput { .. } => InvalidInputError::new_err(msg),
        Error::Unreachable { .. } => UnreachableError::new_err(msg),
        Error::NoConvergence { .. } => ConvergenceError::new_err(msg),
        Error::OutOfMemory { .. } => PyMemoryError::new_err(msg),
        Error::Interrupted => PyKeyboardInterrupt::new_err(msg),
    }
}

/// Shorthand for an `InvalidInputError` raised by the binding itself (shape/dtype checks).
pub fn invalid(msg: impl Into<String>) -> PyErr {
    InvalidInputError::new_err(msg.into())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("UnreachableError", py.get_type::<UnreachableError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    Ok(())
}
