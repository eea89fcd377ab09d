//! Array-like and integer conversions with errors that name the argument, and the size check
//! of buffers a call is about to allocate.

use chainstiff_core::options::{quoted, Named};
use chainstiff_core::Error;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyAnyMethods, PyBool, PyString};

use crate::errors::{invalid, wrong_type, Failure, Result};

/// An option passed by name (`method="banded"`), parsed here, once, against the core's list
/// of names ([`Named`]). A string that is not one of them is an `InvalidInputError`; a value
/// that is not a string an `InvalidTypeError` (also a `TypeError`).
#[derive(Debug, Clone, Copy)]
pub struct Opt<T>(pub T);

impl<'py, T: Named> FromPyObject<'_, 'py> for Opt<T> {
    type Error = PyErr;

    fn extract(obj: Borrowed<'_, 'py, PyAny>) -> PyResult<Self> {
        let arg = T::ARGUMENT;
        if let Ok(s) = obj.cast::<PyString>() {
            if let Ok(v) = s.to_cow()?.parse::<T>() {
                return Ok(Opt(v));
            }
            // the message is built only for a bad value (a call passes here in ~50 ns)
            return Err(invalid(format!(
                "{arg} must be one of {}, got str {}",
                quoted(T::NAMES),
                repr(&obj.to_owned())
            ))
            .into());
        }
        let kind = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        let array = obj.hasattr("__len__").unwrap_or(false);
        let hint = if array {
            " (arrays go into the chain: pass a Chain or a (lengths, stiffness) tuple first)"
        } else {
            ""
        };
        Err(wrong_type(format!(
            "{arg} must be one of {}, got {kind}{hint}",
            quoted(T::NAMES)
        ))
        .into())
    }
}

/// `_core.OPTIONS`: every option's accepted names, `{argument: (name, ...)}`, from the
/// core's declarations (the Python `Literal` aliases are checked against it).
pub fn register_options(m: &Bound<'_, PyModule>) -> PyResult<()> {
    use chainstiff_core::buckling::{Method, OnInvalid};
    use chainstiff_core::equilibrium::Follow;
    let d = pyo3::types::PyDict::new(m.py());
    fn add<T: Named>(d: &Bound<'_, pyo3::types::PyDict>) -> PyResult<()> {
        d.set_item(T::ARGUMENT, pyo3::types::PyTuple::new(d.py(), T::NAMES)?)
    }
    add::<Method>(&d)?;
    add::<Follow>(&d)?;
    add::<OnInvalid>(&d)?;
    m.add("OPTIONS", d)
}

fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// Rejects arrays whose values are not real numbers (complex, bool, strings, dates, times,
/// objects that are not all real numbers): `numpy.asarray(x, float64)` would silently drop an
/// imaginary part, turn dates into nanosecond counts and parse strings.
fn check_dtype(arr: &Bound<'_, PyAny>, name: &str) -> Result<()> {
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    match kind.as_str() {
        "f" | "i" | "u" => Ok(()),
        "O" => {
            // Object arrays (e.g. lists mixing Fractions and floats) are accepted when every
            // entry is a real number and not a bool.
            let numbers = arr.py().import("numbers")?.getattr("Real")?;
            for (i, v) in arr.call_method0("ravel")?.try_iter()?.enumerate() {
                let v = v?;
                if v.is_instance_of::<PyBool>() || !v.is_instance(&numbers)? {
                    return Err(invalid(format!(
                        "{name} must be an array of real numbers, got {} at flat index {i}",
                        repr(&v)
                    )));
                }
            }
            Ok(())
        }
        _ => {
            let what = match kind.as_str() {
                "c" => "complex numbers",
                "b" => "booleans",
                "M" => "dates (datetime64)",
                "m" => "time spans (timedelta64)",
                "U" | "S" => "strings",
                _ => "values that are not numbers",
            };
            Err(invalid(format!(
                "{name} must be an array of real numbers, got {what} (dtype {})",
                dtype.str()?
            )))
        }
    }
}

/// `numpy.asarray(obj, dtype=float64)` of an array of real numbers, with a clear error naming
/// `name`.
fn as_f64_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> Result<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let np = obj.py().import("numpy")?;
    let raw = np
        .call_method1("asarray", (obj,))
        .map_err(|e| invalid(format!("{name} must be an array of numbers: {e}")))?;
    check_dtype(&raw, name)?;
    let arr = np
        .call_method1("asarray", (raw, "float64"))
        .map_err(|e| invalid(format!("{name} must be an array of numbers: {e}")))?;
    arr.cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| invalid(format!("{name} must be an array of numbers")))
}

/// A 1-D float vector from any array-like (copied).
pub fn vec1(obj: &Bound<'_, PyAny>, name: &str) -> Result<Vec<f64>> {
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
/// input is already C-contiguous float64).
pub fn arr2<'py>(obj: &Bound<'py, PyAny>, name: &str) -> Result<PyReadonlyArray2<'py, f64>> {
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

/// An integer argument as `i64`. A bool, a non-integer or an integer outside the 64-bit
/// range (`2**70`) is an `InvalidInputError` naming the argument, not a `TypeError` or an
/// `OverflowError`.
pub fn int_arg(obj: &Bound<'_, PyAny>, name: &str) -> Result<i64> {
    if obj.is_instance_of::<PyBool>() {
        return Err(invalid(format!(
            "{name} must be an integer, got {}",
            repr(obj)
        )));
    }
    obj.extract::<i64>().map_err(|e| {
        let py = obj.py();
        if e.is_instance_of::<PyOverflowError>(py) {
            invalid(format!(
                "{name} is too large: got {}, the limit is {}",
                repr(obj),
                i64::MAX
            ))
        } else if e.is_instance_of::<PyTypeError>(py) {
            invalid(format!("{name} must be an integer, got {}", repr(obj)))
        } else {
            Failure::Python(e)
        }
    })
}

/// [`int_arg`] of an optional argument (`None` stays `None`).
pub fn opt_int_arg(obj: Option<&Bound<'_, PyAny>>, name: &str) -> Result<Option<i64>> {
    match obj {
        Some(o) if !o.is_none() => int_arg(o, name).map(Some),
        _ => Ok(None),
    }
}

/// A non-negative integer argument (an index, an offset, a count) as `usize`; `None` gives
/// `default`. Negative or too large values are an `InvalidInputError` naming the argument.
pub fn opt_index_arg(obj: Option<&Bound<'_, PyAny>>, name: &str, default: usize) -> Result<usize> {
    match opt_int_arg(obj, name)? {
        None => Ok(default),
        Some(v) => usize::try_from(v)
            .map_err(|_| invalid(format!("{name} must be an integer >= 0, got {v}"))),
    }
}

/// Memory the machine can give a new allocation now, in bytes, where the OS tells it (Linux:
/// `MemAvailable` of `/proc/meminfo`: free memory plus what the kernel can reclaim without
/// swapping; `MemTotal` would let through a request the OOM killer then ends).
fn available_memory() -> Option<u128> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Requests below this size are not compared with the available memory (reading it costs
/// tens of microseconds, more than a small call).
const CHECKED_FROM: u128 = 1 << 26;

/// `MemoryError` (naming `what`, `n` and the bytes) when `bytes` cannot be held in this
/// process: more than the address space, or (from 64 MB on) more than the memory available
/// now. The allocations themselves are checked too (a failure is an error, not an abort);
/// this check refuses up front what could only end in swapping or the OOM killer.
pub fn check_bytes(what: &'static str, n: usize, bytes: u128) -> Result<()> {
    let too_big = bytes > isize::MAX as u128
        || (bytes >= CHECKED_FROM && available_memory().is_some_and(|m| bytes > m));
    if too_big {
        return Err(Error::OutOfMemory { what, n, bytes }.into());
    }
    Ok(())
}

/// A read-only numpy copy of a slice.
pub fn ro_array<'py>(py: Python<'py>, v: &[f64]) -> Result<Bound<'py, PyArray1<f64>>> {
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
