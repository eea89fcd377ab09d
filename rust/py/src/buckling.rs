//! Bindings of straight-chain buckling: convert, release the GIL, map errors.

use std::sync::atomic::{AtomicUsize, Ordering};

use chainstiff_core::buckling::{self, batch, lanes, Method, OnInvalid};
use numpy::{PyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::chain::ChainArg;
use crate::convert::{arr2, check_bytes, opt_index_arg, opt_int_arg, shape_str, Opt};
use crate::errors::{invalid, Result};
use crate::pool;
use crate::results;
use crate::run::{self, Work};

/// Estimated cost (ns) of a buckling solve: O(n) per mode for the banded solver, O(n^3) for
/// the dense pencil and the paper's algorithm (only the run mode depends on it).
fn buckling_cost(n: usize, method: Method, modes: usize) -> f64 {
    let n = n as f64;
    let cubic = n * n * n;
    match method {
        Method::Paper | Method::Dense => cubic,
        Method::Banded => 20.0 * n * modes as f64,
        Method::Auto if modes > 1 => cubic.max(20.0 * n * modes as f64),
        Method::Auto => 20.0 * n,
    }
}

/// Critical force of a straight chain (float). See ``chainstiff.critical_force``.
#[pyfunction]
#[pyo3(signature = (chain, method=Opt(Method::Auto)))]
fn critical_force(py: Python<'_>, chain: ChainArg<'_>, method: Opt<Method>) -> Result<f64> {
    let m = method.0;
    let inner = &chain.get().inner;
    match Work::from_cost_ns(buckling_cost(inner.n(), m, 1)) {
        // Small chains are cheaper than a GIL release.
        Work::Inline => Ok(buckling::critical_force(inner, m)?),
        work => {
            // The job holds a reference to the (immutable) chain, not a copy: copying a
            // chain of 10^6 links costs as much as a quarter of its solve.
            let chain = chain.unbind();
            Ok(run::owned(py, work, None, move || {
                buckling::critical_force(&chain.get().inner, m)
            })??)
        }
    }
}

/// Buckling modes: a ``chainstiff.BucklingAnalysis``.
#[pyfunction]
#[pyo3(signature = (chain, method=Opt(Method::Auto), count=None))]
fn buckling_modes<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    method: Opt<Method>,
    count: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyAny>> {
    let m = method.0;
    let count = match opt_int_arg(count, "count")? {
        None => None,
        Some(v) if v < 1 => {
            return Err(invalid(format!(
                "count must be between 1 and n - 1 = {}, got {v}",
                chain.get().inner.n() - 1
            )))
        }
        Some(v) => Some(v as usize),
    };
    let inner = chain.get().inner.clone();
    let modes = count.unwrap_or(inner.n().saturating_sub(1));
    // The mode shapes (n + 1 floats each) are held by the core and again by the returned
    // arrays: refuse up front what cannot fit rather than fail (or abort) half-way.
    // (With count=None the core decides how many modes it returns, and checks.)
    if let Some(c) = count {
        let c = c.min(inner.n().saturating_sub(1)) as u128;
        check_bytes(
            "the mode shapes (pass a smaller count=)",
            inner.n(),
            2 * c * (inner.n() as u128 + 8) * 8,
        )?;
    }
    let work = Work::from_cost_ns(buckling_cost(inner.n(), m, modes));
    let a = run::owned(py, work, None, move || {
        buckling::buckling_modes(&inner, m, count)
    })??;
    results::analysis(py, a)
}

/// Critical forces of the rows of ``lengths`` and ``stiffness`` (2-D float arrays of the
/// same shape ``(B, n)``), rows ``start..stop``, into a new ``(stop - start,)`` array, in one
/// parallel call. Errors name row ``row_offset + b``; ``progress``, if given, is called with
/// the number of rows done so far while a long batch runs (from the calling thread, every
/// 20 ms) and once at the end.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, threads=None, on_invalid=Opt(OnInvalid::Raise), start=None, stop=None, *, row_offset=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn critical_forces<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    on_invalid: Opt<OnInvalid>,
    start: Option<&Bound<'py, PyAny>>,
    stop: Option<&Bound<'py, PyAny>>,
    row_offset: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyArray1<f64>>> {
    let oi = on_invalid.0;
    let threads = pool::check_threads(opt_int_arg(threads, "threads")?)?;
    let row_offset = opt_index_arg(row_offset, "row_offset", 0)?;
    let progress = progress.filter(|p| !p.is_none());
    let start = opt_int_arg(start, "start")?.unwrap_or(0);
    let stop = opt_int_arg(stop, "stop")?;
    if start < 0 || stop.is_some_and(|s| s < 0) {
        return Err(invalid(format!(
            "start and stop must be >= 0, got start={start}, stop={stop:?}"
        )));
    }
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
    let clamp = |v: i64| usize::try_from(v).map_or(rows, |v| v.min(rows));
    let stop = stop.map_or(rows, clamp);
    let start = clamp(start).min(stop);
    let lv = l.as_array();
    let kv = k.as_array();
    let (ls, ks) = match (lv.as_slice(), kv.as_slice()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(invalid("lengths and stiffness must be C-contiguous")),
    };
    let (ls, ks) = (&ls[start * n..stop * n], &ks[start * n..stop * n]);
    let mut out = vec![0.0; stop - start];
    // Always on the pool (the batch is parallel), interruptible when long: the loop polls
    // the token between rows.
    let work = match Work::from_cost_ns(20.0 * ls.len() as f64 + 1e3) {
        Work::Inline => Work::Short,
        w => w,
    };
    let first_row = row_offset.checked_add(start).ok_or_else(|| {
        invalid(format!(
            "row_offset + start must fit in an index, got {row_offset} + {start}"
        ))
    })?;
    let done = AtomicUsize::new(0);
    let res = {
        let done = &done;
        let job = || batch::critical_forces_counted(ls, ks, n, &mut out, oi, first_row, Some(done));
        match progress {
            None => run::borrowed(py, work, threads, job)?,
            Some(p) => {
                let p = p.clone().unbind();
                let mut tick = move |py: Python<'_>| -> PyResult<()> {
                    p.call1(py, (done.load(Ordering::Relaxed),)).map(drop)
                };
                run::borrowed_ticking(py, work, threads, job, Some(&mut tick))?
            }
        }
    };
    res?;
    if let Some(p) = progress {
        p.call1((done.load(Ordering::Relaxed),))?;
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
