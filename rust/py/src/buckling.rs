//! Bindings of straight-chain buckling: convert, release the GIL, map errors.

use std::sync::Mutex;

use chainstiff_core::buckling::{self, lanes, Method, Mode, OnInvalid, RowError};
use chainstiff_core::cancel;
use chainstiff_core::Error;
use numpy::{PyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::chain::PyChain;
use crate::convert::{arr2, shape_str};
use crate::errors::{invalid, to_py};

fn chain_of<'a>(obj: &'a Bound<'_, PyAny>) -> PyResult<&'a Bound<'a, PyChain>> {
    obj.cast::<PyChain>().map_err(|_| {
        PyTypeError::new_err(format!(
            "chain must be a chainstiff.Chain, got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        ))
    })
}

fn method_of(s: &str) -> PyResult<Method> {
    s.parse::<Method>().map_err(to_py)
}

fn mode_dict<'py>(py: Python<'py>, m: &Mode) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("load", m.load)?;
    d.set_item("angles", PyArray1::from_slice(py, &m.angles))?;
    d.set_item("transverse_reaction", m.transverse_reaction)?;
    d.set_item("energy_factor", m.energy_factor)?;
    d.set_item("half_waves", m.half_waves)?;
    d.set_item("signs", &m.signs)?;
    d.set_item("label", m.label)?;
    d.set_item("stable", m.stable)?;
    Ok(d)
}

/// Critical force of a straight chain (float). See ``chainstiff.critical_force``.
#[pyfunction]
#[pyo3(signature = (chain, method="auto"))]
fn critical_force(py: Python<'_>, chain: &Bound<'_, PyAny>, method: &str) -> PyResult<f64> {
    let c = chain_of(chain)?;
    let m = method_of(method)?;
    let inner = &c.get().inner;
    // Small chains are cheaper than a GIL release.
    if inner.n() <= 64 {
        return buckling::critical_force(inner, m).map_err(to_py);
    }
    py.detach(|| buckling::critical_force(inner, m))
        .map_err(to_py)
}

/// Buckling modes as ``(critical_force, [mode dicts], eigenvalues or None, method)``.
#[pyfunction]
#[pyo3(signature = (chain, method="auto", count=None))]
fn buckling_modes<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyAny>,
    method: &str,
    count: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = chain_of(chain)?;
    let m = method_of(method)?;
    let count = match count {
        None => None,
        Some(v) if v < 1 => {
            return Err(invalid(format!(
                "count must be between 1 and n - 1 = {}, got {v}",
                c.get().inner.n() - 1
            )))
        }
        Some(v) => Some(v as usize),
    };
    let inner = &c.get().inner;
    let a = py
        .detach(|| buckling::buckling_modes(inner, m, count))
        .map_err(to_py)?;
    let out = PyDict::new(py);
    out.set_item("critical_force", a.critical_force)?;
    let modes = PyList::empty(py);
    for md in &a.modes {
        modes.append(mode_dict(py, md)?)?;
    }
    out.set_item("modes", modes)?;
    match &a.eigenvalues {
        Some(ev) => out.set_item("eigenvalues", PyArray1::from_slice(py, ev))?,
        None => out.set_item("eigenvalues", py.None())?,
    }
    out.set_item("method", a.method.name())?;
    Ok(out)
}

fn row_err(e: RowError) -> PyErr {
    let msg = e.to_string();
    match e.error {
        Error::InvalidInput { .. } => invalid(msg),
        Error::NoConvergence { .. } => crate::errors::ConvergenceError::new_err(msg),
        other => to_py(other),
    }
}

/// Critical forces of the rows of ``lengths`` and ``stiffness`` (2-D float arrays of the
/// same shape ``(B, n)``), rows ``start..stop``, into a new ``(stop - start,)`` array.
/// Batches larger than one chunk run in chunks inside one call: between chunks Ctrl-C is
/// honoured and ``progress(rows_done_in_chunk)`` is called (e.g. a tqdm bar's ``update``).
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, threads=None, on_invalid="raise", start=0, stop=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn critical_forces<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    threads: Option<i64>,
    on_invalid: &str,
    start: usize,
    stop: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let oi: OnInvalid = on_invalid.parse().map_err(to_py)?;
    let threads = match threads {
        None => None,
        Some(t) if t >= 1 => Some(t as usize),
        Some(t) => return Err(invalid(format!("threads must be >= 1 or None, got {t}"))),
    };
    let l = arr2(lengths, "lengths")?;
    let k = arr2(stiffness, "stiffness")?;
    if l.shape() != k.shape() {
        return Err(invalid(format!(
            "stiffness must have the shape of lengths {}, got {}",
            shape_str(l.shape()),
            shape_str(k.shape())
        )));
    }
    let (rows, n) = (l.shape()[0], l.shape()[1]);
    let stop = stop.unwrap_or(rows).min(rows);
    let start = start.min(stop);
    let lv = l.as_array();
    let kv = k.as_array();
    let (ls, ks) = match (lv.as_slice(), kv.as_slice()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(invalid("lengths and stiffness must be C-contiguous")),
    };
    let (ls, ks) = (&ls[start * n..stop * n], &ks[start * n..stop * n]);
    let mut out = vec![0.0; stop - start];
    if progress.is_none() && out.len() <= lanes::CHUNK_ROWS {
        let res = py.detach(|| {
            buckling::batch::with_threads(threads, || {
                buckling::critical_forces(ls, ks, n, &mut out, oi, start)
            })
        });
        res.map_err(to_py)?.map_err(row_err)?;
    } else {
        // one core call in chunks; between chunks (on this, the calling thread) the GIL is
        // taken back briefly to check for Ctrl-C and report progress
        let token = cancel::Token::new();
        let raised: Mutex<Option<PyErr>> = Mutex::new(None);
        let tick = |done: usize| {
            Python::attach(|py| {
                let r = py.check_signals().and_then(|_| match &progress {
                    Some(cb) => cb.call1(py, (done,)).map(|_| ()),
                    None => Ok(()),
                });
                if let Err(e) = r {
                    if let Ok(mut g) = raised.lock() {
                        g.get_or_insert(e);
                    }
                    token.cancel();
                }
            })
        };
        let res = py.detach(|| {
            cancel::scope(&token, || {
                lanes::critical_forces_chunked(ls, ks, n, &mut out, oi, start, threads, &tick)
            })
        });
        if let Some(e) = raised.into_inner().ok().flatten() {
            return Err(e);
        }
        res.map_err(row_err)?;
    }
    let arr = PyArray1::from_vec(py, out);
    Ok(arr)
}

/// The instruction set of the batch kernel (``"baseline"``, ``"avx2"``, ``"avx512"``; the
/// environment variable ``CHAINSTIFF_SIMD=baseline`` forces the baseline).
#[pyfunction]
fn simd_level() -> &'static str {
    lanes::isa().name()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simd_level, m)?)?;
    m.add_function(wrap_pyfunction!(critical_force, m)?)?;
    m.add_function(wrap_pyfunction!(buckling_modes, m)?)?;
    m.add_function(wrap_pyfunction!(critical_forces, m)?)?;
    Ok(())
}
