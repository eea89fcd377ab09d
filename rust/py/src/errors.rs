//! Core errors -> Python exceptions, in one place. `InvalidInputError` and
//! `UnreachableError` are `ValueError`s; `ConvergenceError` is an `ArithmeticError` (the
//! input was fine, the iteration was not). The binding's functions return [`Result`], whose
//! error converts from a core [`Error`], a batch [`RowError`] and a [`PyErr`], so `?` works
//! on all three and the mapping to an exception class is written once, in
//! `From<Failure> for PyErr`.

use chainstiff_core::buckling::RowError;
use chainstiff_core::Error;
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError};
use pyo3::prelude::*;

// The classes are declared in Python (`chainstiff/_errors.py`) so that the pure-NumPy
// reference raises the very same ones.
pyo3::import_exception!(chainstiff._errors, InvalidInputError);
pyo3::import_exception!(chainstiff._errors, InvalidTypeError);
pyo3::import_exception!(chainstiff._errors, UnreachableError);
pyo3::import_exception!(chainstiff._errors, ConvergenceError);

/// Every error a binding function returns.
pub enum Failure {
    /// An error of the core.
    Core(Error),
    /// The error of one row of a batch (the message names the row).
    Row(RowError),
    /// A Python exception raised on the way (a conversion, a callback).
    Python(PyErr),
}

/// Result of the binding's functions.
pub type Result<T> = std::result::Result<T, Failure>;

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure::Core(e)
    }
}

impl From<RowError> for Failure {
    fn from(e: RowError) -> Self {
        Failure::Row(e)
    }
}

impl From<PyErr> for Failure {
    fn from(e: PyErr) -> Self {
        Failure::Python(e)
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> PyErr {
        let (error, msg) = match f {
            Failure::Python(e) => return e,
            Failure::Core(e) => {
                let msg = e.to_string();
                (e, msg)
            }
            // the row's message ("row 7: ..."), the class of its error
            Failure::Row(r) => {
                let msg = r.to_string();
                (r.error, msg)
            }
        };
        match error {
            Error::InvalidInput { .. } => InvalidInputError::new_err(msg),
            Error::Unreachable { .. } => UnreachableError::new_err(msg),
            Error::NoConvergence { .. } | Error::Breakdown { .. } => ConvergenceError::new_err(msg),
            Error::OutOfMemory { .. } => PyMemoryError::new_err(msg),
            Error::Interrupted => PyKeyboardInterrupt::new_err(msg),
        }
    }
}

/// Shorthand for an `InvalidInputError` raised by the binding itself (shape/dtype checks).
pub fn invalid(msg: impl Into<String>) -> Failure {
    Failure::Python(InvalidInputError::new_err(msg.into()))
}

/// An argument of the wrong kind: an `InvalidTypeError`, both an `InvalidInputError` and a
/// `TypeError`.
pub fn wrong_type(msg: impl Into<String>) -> Failure {
    Failure::Python(InvalidTypeError::new_err(msg.into()))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("UnreachableError", py.get_type::<UnreachableError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    Ok(())
}
