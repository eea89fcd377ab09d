//! Bindings of the sweep kernels: batched loads and first modes
//! (`chainstiff_core::buckling::loads`), critical forces with a global row offset, and
//! force-deflection curves of rows with per-row sweeps (`chainstiff_core::equilibrium::rows`).
//! Thin: convert, release the GIL, map errors.

use chainstiff_core::buckling::loads::{self, FirstModes, Policy};
use chainstiff_core::buckling::{self, Method, OnInvalid, RowError};
use chainstiff_core::equilibrium::rows::force_deflection_rows;
use chainstiff_core::equilibrium::Follow;
use chainstiff_core::options::Named;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyString, PyTuple};

use crate::convert::{arr2, opt_index_arg, opt_int_arg, shape_str, Opt};
use crate::equilibrium::curve_opts;
use crate::errors::{invalid, Result};
use crate::pool;
use crate::results;
use crate::run::{self, Work};

/// How a batch over `values` inputs of about `ns_each` nanoseconds each is run: always on the
/// pool (the batch is parallel), interruptible when long (the loops poll between rows).
fn batch_work(values: usize, ns_each: f64) -> Work {
    match Work::from_cost_ns(ns_each * values as f64 + 1e3) {
        Work::Inline => Work::Short,
        w => w,
    }
}

/// The batch policy: the public `on_invalid` options, or `"collect"` (the sweep's own: NaN
/// for every failing row, all errors returned).
fn policy_of(on_invalid: &Bound<'_, PyAny>) -> Result<Policy> {
    if on_invalid
        .cast::<PyString>()
        .is_ok_and(|s| s.to_cow().is_ok_and(|s| s == "collect"))
    {
        return Ok(Policy::Collect);
    }
    Ok(Policy::Batch(on_invalid.extract::<Opt<OnInvalid>>()?.0))
}

/// Row-major slices of two `(B, n)` arrays of the same shape.
fn pair<'a>(
    l: &'a PyReadonlyArray2<'_, f64>,
    k: &'a PyReadonlyArray2<'_, f64>,
) -> Result<(&'a [f64], &'a [f64], usize, usize)> {
    if l.shape() != k.shape() {
        return Err(invalid(format!(
            "stiffness must have the shape of lengths {}, got {}",
            shape_str(l.shape()),
            shape_str(k.shape())
        )));
    }
    let (rows, n) = (l.shape()[0], l.shape()[1]);
    match (l.as_slice(), k.as_slice()) {
        (Ok(a), Ok(b)) => Ok((a, b, rows, n)),
        _ => Err(invalid("lengths and stiffness must be C-contiguous")),
    }
}

/// `(message list)` of the collected row errors: `[(row, message), ...]`.
fn errors_list<'py>(py: Python<'py>, errs: &[RowError]) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for e in errs {
        out.append((e.row, e.error.to_string()))?;
    }
    Ok(out)
}

/// Critical forces of the rows of ``(B, n)`` arrays; errors name row ``row_offset + b``.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, threads=None, on_invalid=Opt(OnInvalid::Raise), row_offset=None))]
fn critical_forces_at<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    on_invalid: Opt<OnInvalid>,
    row_offset: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyArray1<f64>>> {
    let oi = on_invalid.0;
    let threads = pool::check_threads(opt_int_arg(threads, "threads")?)?;
    let row_offset = opt_index_arg(row_offset, "row_offset", 0)?;
    let (l, k) = (arr2(lengths, "lengths")?, arr2(stiffness, "stiffness")?);
    let (ls, ks, rows, n) = pair(&l, &k)?;
    let mut out = vec![0.0; rows];
    run::borrowed(py, batch_work(ls.len(), 20.0), threads, || {
        buckling::critical_forces(ls, ks, n, &mut out, oi, row_offset)
    })??;
    Ok(PyArray1::from_vec(py, out))
}

/// The ``count`` lowest loads of each row: ``(loads (B, count), label codes (B,) uint8 or
/// None, half_waves (B,) uint32 or None, signs (B, n) uint8 ASCII or None, angles (B, n) or
/// None, errors [(row, message)])``. ``on_invalid`` is ``"raise"``, ``"nan"`` or
/// ``"collect"`` (NaN for every failing row, all errors returned).
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, count=None, first_mode=false, threads=None, on_invalid=None, row_offset=None, method=Opt(Method::Banded)))]
#[allow(clippy::too_many_arguments)]
fn buckling_loads<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    count: Option<&Bound<'py, PyAny>>,
    first_mode: bool,
    threads: Option<&Bound<'py, PyAny>>,
    on_invalid: Option<&Bound<'py, PyAny>>,
    row_offset: Option<&Bound<'py, PyAny>>,
    method: Opt<Method>,
) -> Result<Bound<'py, PyTuple>> {
    let policy = on_invalid.map_or(Ok(Policy::Batch(OnInvalid::Raise)), policy_of)?;
    let threads = pool::check_threads(opt_int_arg(threads, "threads")?)?;
    let row_offset = opt_index_arg(row_offset, "row_offset", 0)?;
    let method = method.0;
    let (l, k) = (arr2(lengths, "lengths")?, arr2(stiffness, "stiffness")?);
    let (ls, ks, rows, n) = pair(&l, &k)?;
    let count = opt_int_arg(count, "count")?.unwrap_or(1);
    if count < 1 || (n >= 2 && count as u64 > n as u64 - 1) {
        return Err(invalid(format!(
            "count must be between 1 and n - 1 = {}, got {count}",
            n.saturating_sub(1)
        )));
    }
    let count = count as usize;
    let mut out = chainstiff_core::alloc::try_filled("loads", n, rows * count, 0.0)?;
    let (mut label, mut hw, mut signs, mut angles) = if first_mode {
        (
            chainstiff_core::alloc::try_filled("labels", n, rows, 0u8)?,
            chainstiff_core::alloc::try_filled("half-waves", n, rows, 0u32)?,
            chainstiff_core::alloc::try_filled("signs", n, rows * n, 0u8)?,
            chainstiff_core::alloc::try_filled("mode angles", n, rows * n, 0.0)?,
        )
    } else {
        (Vec::new(), Vec::new(), Vec::new(), Vec::new())
    };
    let work = batch_work(ls.len(), 60.0 * count as f64);
    let errs = run::borrowed(py, work, threads, || {
        let first = first_mode.then(|| FirstModes {
            label: &mut label,
            half_waves: &mut hw,
            signs: &mut signs,
            angles: &mut angles,
        });
        loads::buckling_loads(
            ls, ks, n, count, method, &mut out, first, policy, row_offset,
        )
    })??;
    let shape_err = |e: numpy::ndarray::ShapeError| invalid(format!("internal shape error: {e}"));
    let loads_arr = Array2::from_shape_vec((rows, count), out)
        .map_err(shape_err)?
        .into_pyarray(py);
    let errors = errors_list(py, &errs)?;
    if first_mode {
        let signs = Array2::from_shape_vec((rows, n), signs)
            .map_err(shape_err)?
            .into_pyarray(py);
        let angles = Array2::from_shape_vec((rows, n), angles)
            .map_err(shape_err)?
            .into_pyarray(py);
        Ok((
            loads_arr,
            PyArray1::from_vec(py, label),
            PyArray1::from_vec(py, hw),
            signs,
            angles,
            errors,
        )
            .into_pyobject(py)?)
    } else {
        Ok((
            loads_arr,
            py.None(),
            py.None(),
            py.None(),
            py.None(),
            errors,
        )
            .into_pyobject(py)?)
    }
}

/// Curves of rows with a shared ``(m,)`` or per-row ``(B, m)`` sweep: ``(curves, ok,
/// errors)``, a ``chainstiff.Curves``, ``(B,)`` bools (row computed) and the collected errors
/// ``[(row, message)]``. Rows left out have NaN values and no events.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, initial_angles, dx_values, follow=Opt(Follow::Stable), dy=0.0, grid=None, span=std::f64::consts::PI, quasi_ratio=5.0, quasi_window=0.05, threads=None, on_invalid=None, row_offset=None))]
#[allow(clippy::too_many_arguments)]
fn force_deflection_rows_at<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    initial_angles: Option<&Bound<'py, PyAny>>,
    dx_values: &Bound<'py, PyAny>,
    follow: Opt<Follow>,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
    threads: Option<&Bound<'py, PyAny>>,
    on_invalid: Option<&Bound<'py, PyAny>>,
    row_offset: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyTuple>> {
    let follow = follow.0;
    let opts = curve_opts(grid, span, quasi_ratio, quasi_window)?;
    let policy = on_invalid.map_or(Ok(Policy::Batch(OnInvalid::Raise)), policy_of)?;
    let threads = pool::check_threads(opt_int_arg(threads, "threads")?)?;
    let row_offset = opt_index_arg(row_offset, "row_offset", 0)?;
    let (l, k) = (arr2(lengths, "lengths")?, arr2(stiffness, "stiffness")?);
    let (ls, ks, b, n) = pair(&l, &k)?;
    let q0 = match initial_angles {
        Some(a) if !a.is_none() => Some(arr2(a, "initial_angles")?),
        _ => None,
    };
    let q0s = match &q0 {
        Some(a) if a.shape() != [b, n] => {
            return Err(invalid(format!(
                "initial_angles must have the shape of lengths ({b}, {n}), got {}",
                shape_str(a.shape())
            )))
        }
        Some(a) => Some(
            a.as_slice()
                .map_err(|_| invalid("initial_angles must be C-contiguous"))?,
        ),
        None => None,
    };
    let dx = arr2(dx_values, "dx_values")?;
    let (drows, m) = (dx.shape()[0], dx.shape()[1]);
    if drows != b && drows != 1 {
        return Err(invalid(format!(
            "dx_values must have shape (m,), (1, m) or ({b}, m), got {}",
            shape_str(dx.shape())
        )));
    }
    let per_row = drows == b && b != 1;
    let dxs = dx
        .as_slice()
        .map_err(|_| invalid("dx_values must be C-contiguous"))?;
    let work = batch_work(ls.len() * m, 2e3);
    let (curves, errs) = run::borrowed(py, work, threads, || {
        force_deflection_rows(
            ls, ks, q0s, n, dxs, m, per_row, follow, dy, &opts, policy, row_offset,
        )
    })??;
    let rows: Vec<_> = curves.iter().map(Option::as_ref).collect();
    let dx_of = |i: usize, j: usize| dxs[if per_row { i * m + j } else { j }];
    let out = results::curves(py, &rows, (m, n), &dx_of, follow.name())?;
    let ok: Vec<bool> = curves.iter().map(|c| c.is_some()).collect();
    Ok((out, PyArray1::from_vec(py, ok), errors_list(py, &errs)?).into_pyobject(py)?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(critical_forces_at, m)?)?;
    m.add_function(wrap_pyfunction!(buckling_loads, m)?)?;
    m.add_function(wrap_pyfunction!(force_deflection_rows_at, m)?)?;
    Ok(())
}
