//! Binding of bifurcation diagrams (`chainstiff_core::equilibrium::branches`): converts the
//! arguments (each parsed once, here or in the core), runs the continuation with the GIL
//! released and Ctrl-C honoured, and builds the frozen result objects of
//! `chainstiff._diagram` by keyword.

use chainstiff_core::equilibrium::branches::{self as br, BranchOptions, Diagram};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyComplex, PyDict, PyTuple, PyType};

use crate::chain::ChainArg;
use crate::convert::{check_bytes, opt_int_arg};
use crate::errors::{invalid, Result};
use crate::run::{self, Work};

static BRANCH: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static POINT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static DIAGRAM: PyOnceLock<Py<PyType>> = PyOnceLock::new();

const MODULE: &str = "chainstiff._diagram";

fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// A real number argument: a bool, a complex or a non-number is an `InvalidInputError`
/// naming it.
fn float_arg(obj: &Bound<'_, PyAny>, name: &str) -> Result<f64> {
    if obj.is_instance_of::<PyBool>() || obj.is_instance_of::<PyComplex>() {
        return Err(invalid(format!(
            "{name} must be a real number, got {}",
            repr(obj)
        )));
    }
    if let Ok(kind) = obj
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>())
    {
        if !matches!(kind.as_str(), "f" | "i" | "u") {
            return Err(invalid(format!(
                "{name} must be a real number, got {}",
                repr(obj)
            )));
        }
    }
    obj.extract::<f64>()
        .map_err(|_| invalid(format!("{name} must be a number, got {}", repr(obj))))
}

/// A read-only array owning `v` (the frozen results keep it without a copy).
fn ro<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> Result<Bound<'py, PyArray1<T>>> {
    let a = PyArray1::from_vec(py, v);
    a.call_method1("setflags", (false,))?;
    Ok(a)
}

fn diagram_object<'py>(py: Python<'py>, d: Diagram, n: usize) -> Result<Bound<'py, PyAny>> {
    let branch_t = BRANCH.import(py, MODULE, "Branch")?;
    let point_t = POINT.import(py, MODULE, "SpecialPoint")?;
    let diagram_t = DIAGRAM.import(py, MODULE, "BifurcationDiagram")?;
    let mut branches = Vec::with_capacity(d.branches.len());
    for b in d.branches {
        let m = b.len();
        let stable = b.stable();
        // (+ 0.0: no negative zero for an unloaded point)
        let axial: Vec<f64> = b.fx.iter().map(|v| -v + 0.0).collect();
        let index: Vec<i64> = b.index.iter().map(|&i| i as i64).collect();
        let angles = Array2::from_shape_vec((m, n), b.angles)
            .map_err(|e| invalid(format!("internal: branch angles of the wrong size: {e}")))?
            .into_pyarray(py);
        angles.call_method1("setflags", (false,))?;
        let kw = PyDict::new(py);
        kw.set_item("dx", ro(py, b.dx)?)?;
        kw.set_item("fx", ro(py, b.fx)?)?;
        kw.set_item("fy", ro(py, b.fy)?)?;
        kw.set_item("axial_load", ro(py, axial)?)?;
        kw.set_item("energy", ro(py, b.energy)?)?;
        kw.set_item("angles", angles)?;
        kw.set_item("stiffness", ro(py, b.stiffness)?)?;
        kw.set_item("index", ro(py, index)?)?;
        kw.set_item("stable", ro(py, stable)?)?;
        kw.set_item("label", b.label)?;
        kw.set_item("labels", PyTuple::new(py, b.labels)?)?;
        kw.set_item("end", b.end.as_str())?;
        branches.push(branch_t.call((), Some(&kw))?);
    }
    let mut points = Vec::with_capacity(d.points.len());
    for p in d.points {
        let kw = PyDict::new(py);
        kw.set_item("kind", p.kind.as_str())?;
        kw.set_item("dx", p.dx)?;
        kw.set_item("load", -p.f.x + 0.0)?;
        kw.set_item("fx", p.f.x)?;
        kw.set_item("fy", p.f.y)?;
        kw.set_item("angles", ro(py, p.angles)?)?;
        kw.set_item("energy", p.energy)?;
        kw.set_item("branches", PyTuple::new(py, p.branches)?)?;
        points.push(point_t.call((), Some(&kw))?);
    }
    let kw = PyDict::new(py);
    kw.set_item("branches", PyTuple::new(py, branches)?)?;
    kw.set_item("points", PyTuple::new(py, points)?)?;
    kw.set_item("dx_min", d.dx_min)?;
    kw.set_item("dx_max", d.dx_max)?;
    kw.set_item("load_max", d.load_max)?;
    Ok(diagram_t.call((), Some(&kw))?)
}

/// The bifurcation diagram of `chain` in the window `[dx_min, dx_max]`: a
/// `chainstiff.BifurcationDiagram`.
#[pyfunction]
#[pyo3(signature = (chain, dx_max, count=None, *, dx_min=None, resolution=None, load_max=None))]
fn branches<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    dx_max: &Bound<'py, PyAny>,
    count: Option<&Bound<'py, PyAny>>,
    dx_min: Option<&Bound<'py, PyAny>>,
    resolution: Option<&Bound<'py, PyAny>>,
    load_max: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyAny>> {
    let mut opts = BranchOptions::new(float_arg(dx_max, "dx_max")?);
    if let Some(v) = dx_min.filter(|v| !v.is_none()) {
        opts.dx_min = float_arg(v, "dx_min")?;
    }
    opts.count = match opt_int_arg(count, "count")? {
        None => None,
        Some(c) if c < 1 => {
            return Err(invalid(format!(
                "count must be an integer >= 1 or None, got {c}"
            )))
        }
        Some(c) => Some(usize::try_from(c).unwrap_or(usize::MAX)),
    };
    if let Some(r) = opt_int_arg(resolution, "resolution")? {
        opts.resolution = usize::try_from(r)
            .map_err(|_| invalid(format!("resolution must be between 10 and 100000, got {r}")))?;
    }
    if let Some(v) = load_max.filter(|v| !v.is_none()) {
        opts.load_max = Some(float_arg(v, "load_max")?);
    }
    let c = chain.get().inner.clone();
    let n = c.n();
    // a branch of a few `resolution` points of n angles each, twice (core and arrays), per
    // mode pair of a straight chain (about 2 count + 1 branches); refused up front when that
    // cannot be held
    let count = opts.count.unwrap_or((n - 1).min(5)) as u128;
    let bytes = (2 * count + 1) * 2 * opts.resolution as u128 * (n as u128 + 8) * 16;
    check_bytes("the branches of the bifurcation diagram", n, bytes)?;
    let d = run::owned(py, Work::Long, None, move || br::branches(&c, &opts))??;
    diagram_object(py, d, n)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(branches, m)?)?;
    Ok(())
}
