//! Bindings of the design tools: critical-force sensitivities (single chain and batch).
//! Convert, release the GIL, map errors; the core computes.

use chainstiff_core::buckling::sensitivity::{self, GradientsOut};
use chainstiff_core::buckling::OnInvalid;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::chain::ChainArg;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::convert::{arr2, check_bytes, opt_index_arg, opt_int_arg, shape_str, Opt};
use crate::errors::{invalid, Result};
use crate::run::{self, Work};

type Grad1<'py> = (
    f64,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    bool,
);
type GradB<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<bool>>,
);

/// ``(force, d_lengths, d_stiffness, degenerate)`` of a straight chain.
/// See ``chainstiff.critical_force(chain, gradient=True)``.
#[pyfunction]
fn critical_force_gradient<'py>(py: Python<'py>, chain: ChainArg<'py>) -> Result<Grad1<'py>> {
    let inner = &chain.get().inner;
    let (l, k) = (inner.lengths(), inner.stiffness());
    let g = if inner.n() <= 64 {
        sensitivity::critical_force_gradient(l, k)
    } else {
        py.detach(|| sensitivity::critical_force_gradient(l, k))
    }?;
    Ok((
        g.force,
        PyArray1::from_vec(py, g.d_lengths),
        PyArray1::from_vec(py, g.d_stiffness),
        g.degenerate,
    ))
}

/// ``(F (B,), dL (B, n), dk (B, n), degenerate (B,))`` of the ``(B, n)`` arrays, in one
/// parallel call; errors name row ``row_offset + b``; ``progress``, if given, is called with
/// the rows done so far while a long batch runs (every 20 ms) and once at the end. See
/// ``chainstiff.critical_forces(..., gradient=True)``.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, threads=None, on_invalid=Opt(OnInvalid::Raise), *, row_offset=None, progress=None))]
fn critical_force_gradients<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    threads: Option<&Bound<'py, PyAny>>,
    on_invalid: Opt<OnInvalid>,
    row_offset: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
) -> Result<GradB<'py>> {
    let oi = on_invalid.0;
    let threads = crate::pool::check_threads(opt_int_arg(threads, "threads")?)?;
    let row_offset = opt_index_arg(row_offset, "row_offset", 0)?;
    let progress = progress.filter(|p| !p.is_none());
    let l = arr2(lengths, "lengths")?;
    let k = arr2(stiffness, "stiffness")?;
    if l.shape() != k.shape() {
        return Err(invalid(format!(
            "stiffness must have the shape of lengths {}, got {}",
            shape_str(l.shape()),
            shape_str(k.shape())
        )));
    }
    let (b, n) = (l.shape()[0], l.shape()[1]);
    let (lv, kv) = (l.as_array(), k.as_array());
    let (ls, ks) = match (lv.as_slice(), kv.as_slice()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(invalid("lengths and stiffness must be C-contiguous")),
    };
    check_bytes("the gradients", n, (b as u128) * (2 * n as u128 + 2) * 8)?;
    let mut f = vec![0.0; b];
    let mut dl = vec![0.0; b * n];
    let mut dk = vec![0.0; b * n];
    let mut dg = vec![false; b];
    // Always on the pool (the batch is parallel), interruptible when long.
    let work = match Work::from_cost_ns(60.0 * ls.len() as f64 + 1e3) {
        Work::Inline => Work::Short,
        w => w,
    };
    let done = AtomicUsize::new(0);
    {
        let done = &done;
        let job = || {
            let out = GradientsOut {
                force: &mut f,
                d_lengths: &mut dl,
                d_stiffness: &mut dk,
                degenerate: &mut dg,
                done: Some(done),
            };
            sensitivity::critical_force_gradients(ls, ks, n, out, oi, row_offset)
        };
        match progress {
            None => run::borrowed(py, work, threads, job)??,
            Some(p) => {
                let p = p.clone().unbind();
                let mut tick = move |py: Python<'_>| -> PyResult<()> {
                    p.call1(py, (done.load(Ordering::Relaxed),)).map(drop)
                };
                run::borrowed_ticking(py, work, threads, job, Some(&mut tick))??
            }
        }
    };
    if let Some(p) = progress {
        p.call1((done.load(Ordering::Relaxed),))?;
    }
    let shape = [b, n];
    let dl = PyArray1::from_vec(py, dl).reshape(shape)?;
    let dk = PyArray1::from_vec(py, dk).reshape(shape)?;
    Ok((
        PyArray1::from_vec(py, f),
        dl,
        dk,
        PyArray1::from_vec(py, dg),
    ))
}

fn vec1(a: &Bound<'_, PyAny>, name: &str) -> Result<Vec<f64>> {
    a.extract()
        .map_err(|_| invalid(format!("{name} must be a 1-D float array")))
}

/// ``log det W(x)`` of the stiffness-allocation barrier, or ``None`` outside the feasible set
/// (used by ``optimize_stiffness``; O(n)).
#[pyfunction]
fn barrier_logdet(lengths: &Bound<'_, PyAny>, x: &Bound<'_, PyAny>) -> Result<Option<f64>> {
    let (l, x) = (vec1(lengths, "lengths")?, vec1(x, "x")?);
    if l.len() < 2 || x.len() != l.len() {
        return Err(invalid("lengths and x must have the same length >= 2"));
    }
    Ok(sensitivity::barrier_logdet(&l, &x)?)
}

/// ``(log det W, M)`` of the stiffness-allocation barrier at ``x`` (``M`` an ``(n, n)``
/// array, see the core), or ``None`` outside the feasible set (used by ``optimize_stiffness``).
#[pyfunction]
fn barrier_matrix<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> Result<Option<(f64, Bound<'py, PyArray2<f64>>)>> {
    let (l, x) = (vec1(lengths, "lengths")?, vec1(x, "x")?);
    if l.len() < 2 || x.len() != l.len() {
        return Err(invalid("lengths and x must have the same length >= 2"));
    }
    let n = l.len();
    let r = py.detach(|| sensitivity::barrier_matrix(&l, &x))?;
    match r {
        None => Ok(None),
        Some((ld, m)) => Ok(Some((ld, PyArray1::from_vec(py, m).reshape([n, n])?))),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(barrier_logdet, m)?)?;
    m.add_function(wrap_pyfunction!(barrier_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(critical_force_gradient, m)?)?;
    m.add_function(wrap_pyfunction!(critical_force_gradients, m)?)?;
    Ok(())
}
