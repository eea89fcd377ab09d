//! Bindings of equilibria, force control, tip stiffness and force-deflection curves
//! (`chainstiff_core::equilibrium`). Thin: convert, release the GIL, map errors. The Python
//! layer (`chainstiff._equilibrium`) builds the result objects from the tuples returned here.

use chainstiff_core::equilibrium::{
    self as eq, curve::Curve, events::Event, CurveOptions, Equilibrium, Follow, GridOptions,
};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::chain::PyChain;
use crate::convert::{arr2, check_bytes, opt_int_arg, vec1};
use crate::errors::{invalid, to_py};
use crate::run::{self, Work};

type Arr1<'py> = Bound<'py, PyArray1<f64>>;
type Arr2<'py> = Bound<'py, PyArray2<f64>>;

fn grid_opts(grid: Option<&Bound<'_, PyAny>>, span: f64) -> PyResult<GridOptions> {
    let grid = match opt_int_arg(grid, "grid")? {
        None => None,
        Some(g) if g < 3 => return Err(invalid(format!("grid must be >= 3, got {g}"))),
        Some(g) => Some(g as usize),
    };
    Ok(GridOptions { grid, span })
}

fn mat2<'py, M: std::ops::Index<(usize, usize), Output = f64>>(
    py: Python<'py>,
    m: &M,
) -> Arr2<'py> {
    Array2::from_shape_fn((2, 2), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// `(angles, fx, fy, energy, kind, label, dx, dy, tip_stiffness)`.
fn eq_tuple<'py>(py: Python<'py>, e: &Equilibrium) -> PyResult<Bound<'py, PyTuple>> {
    (
        PyArray1::from_slice(py, &e.q),
        e.f.x,
        e.f.y,
        e.energy,
        e.kind.as_str(),
        e.label.as_str(),
        e.dx,
        e.dy,
        mat2(py, &e.tip_stiffness),
    )
        .into_pyobject(py)
}

/// `(kind, index, dx, axial_load, stiffness_before, stiffness_after, angles_before,
/// angles_after, label_before, label_after)`.
fn ev_tuple<'py>(py: Python<'py>, e: &Event) -> PyResult<Bound<'py, PyTuple>> {
    (
        e.kind.as_str(),
        e.index,
        e.dx,
        e.axial_load,
        e.stiffness_before,
        e.stiffness_after,
        PyArray1::from_slice(py, &e.q_before),
        PyArray1::from_slice(py, &e.q_after),
        e.label_before.as_str(),
        e.label_after.as_str(),
    )
        .into_pyobject(py)
}

/// Equilibria at the tip displacement `(dx, dy)`: list of tuples
/// `(angles, fx, fy, energy, kind, label, dx, dy, tip_stiffness)`, lowest energy first.
#[pyfunction]
#[pyo3(signature = (chain, dx, dy=0.0, grid=None, span=std::f64::consts::PI))]
fn equilibria<'py>(
    py: Python<'py>,
    chain: &PyChain,
    dx: f64,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
) -> PyResult<Vec<Bound<'py, PyTuple>>> {
    let opts = grid_opts(grid, span)?;
    let c = chain.inner.clone();
    // A grid search over n - 2 angles: milliseconds and up, except for two links.
    let work = if c.n() <= 2 { Work::Short } else { Work::Long };
    let eqs =
        run::owned(py, work, None, move || eq::equilibria(&c, dx, dy, &opts))?.map_err(to_py)?;
    eqs.iter().map(|e| eq_tuple(py, e)).collect()
}

/// Force-controlled equilibrium: a tuple like [`equilibria`]'s entries.
#[pyfunction]
#[pyo3(signature = (chain, fx, fy, start=None))]
fn equilibrium_under_force<'py>(
    py: Python<'py>,
    chain: &PyChain,
    fx: f64,
    fy: f64,
    start: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyTuple>> {
    let start = match start {
        Some(s) if !s.is_none() => Some(vec1(s, "start")?),
        _ => None,
    };
    let c = chain.inner.clone();
    // Newton: up to 100 dense n x n solves.
    let work = Work::from_cost_ns(50.0 * cube(c.n()) + 2e3);
    let e = run::owned(py, work, None, move || {
        eq::equilibrium_under_force(&c, fx, fy, start.as_deref())
    })?
    .map_err(to_py)?;
    eq_tuple(py, &e)
}

/// `dF / d tip` (2, 2) at `angles` under `(fx, fy)`.
#[pyfunction]
fn tip_stiffness<'py>(
    py: Python<'py>,
    chain: &PyChain,
    angles: &Bound<'py, PyAny>,
    fx: f64,
    fy: f64,
) -> PyResult<Arr2<'py>> {
    let q = vec1(angles, "angles")?;
    let c = chain.inner.clone();
    // One dense (n + 2) x (n + 2) KKT solve.
    let work = Work::from_cost_ns(cube(c.n() + 2) + 1e3);
    let m =
        run::owned(py, work, None, move || eq::tip_stiffness(&c, &q, fx, fy))?.map_err(to_py)?;
    Ok(mat2(py, &m))
}

fn curve_opts(
    grid: Option<&Bound<'_, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
) -> PyResult<CurveOptions> {
    Ok(CurveOptions {
        grid: grid_opts(grid, span)?,
        quasi_ratio,
        quasi_window,
        ..CurveOptions::default()
    })
}

fn cube(n: usize) -> f64 {
    (n as f64).powi(3)
}

/// Estimated cost (ns) of `b` curves of `m` points of `n` links: a few Newton steps with a
/// dense solve per point, a grid search per point for `"global"`.
fn curve_cost(b: usize, m: usize, n: usize, follow: Follow) -> f64 {
    let per_point = match follow {
        Follow::Global => 1e6,
        _ => 5.0 * cube(n) + 2e3,
    };
    b as f64 * m as f64 * per_point
}

/// `MemoryError` before computing `b` curves of `m` points of `n` links that cannot be held
/// (about `n + 8` floats per point, in the core and again in the returned arrays).
fn check_curve_bytes(b: usize, m: usize, n: usize) -> PyResult<()> {
    let bytes = 2 * (b as u128) * (m as u128) * (n as u128 + 8) * 8;
    check_bytes("the force-deflection curves", n, bytes)
}

fn parse_follow(follow: &str) -> PyResult<Follow> {
    Follow::parse(follow).map_err(to_py)
}

/// `(dx, dy, fx, fy, energy, angles, stiffness, stable, labels, events)`.
fn curve_tuple<'py>(py: Python<'py>, c: &Curve, n: usize) -> PyResult<Bound<'py, PyTuple>> {
    let p = &c.points;
    let col = |f: &dyn Fn(&eq::curve::CurvePoint) -> f64| -> Arr1<'py> {
        PyArray1::from_iter(py, p.iter().map(f))
    };
    let angles = Array2::from_shape_fn((p.len(), n), |(i, j)| p[i].q[j]).into_pyarray(py);
    let stable: Vec<bool> = p.iter().map(|x| x.stable).collect();
    let labels: Vec<&str> = p.iter().map(|x| x.label.as_str()).collect();
    let events = c
        .events
        .iter()
        .map(|e| ev_tuple(py, e))
        .collect::<PyResult<Vec<_>>>()?;
    (
        col(&|x| x.dx),
        col(&|x| x.dy),
        col(&|x| x.f.x),
        col(&|x| x.f.y),
        col(&|x| x.energy),
        angles,
        col(&|x| x.stiffness),
        PyArray1::from_vec(py, stable),
        labels,
        events,
    )
        .into_pyobject(py)
}

/// Force-deflection curve: `(dx, dy, fx, fy, energy, angles, stiffness, stable, labels,
/// events)` with events as tuples (see `ev_tuple`).
#[pyfunction]
#[pyo3(signature = (chain, dx_values, follow="stable", dy=0.0, grid=None, span=std::f64::consts::PI, quasi_ratio=5.0, quasi_window=0.05))]
#[allow(clippy::too_many_arguments)]
fn force_deflection<'py>(
    py: Python<'py>,
    chain: &PyChain,
    dx_values: &Bound<'py, PyAny>,
    follow: &str,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
) -> PyResult<Bound<'py, PyTuple>> {
    let follow = parse_follow(follow)?;
    let opts = curve_opts(grid, span, quasi_ratio, quasi_window)?;
    let dxs = vec1(dx_values, "dx_values")?;
    let c = chain.inner.clone();
    let (n, m) = (c.n(), dxs.len());
    check_curve_bytes(1, m, n)?;
    let work = Work::from_cost_ns(curve_cost(1, m, n, follow));
    let curve = run::owned(py, work, None, move || {
        eq::force_deflection(&c, &dxs, follow, dy, &opts)
    })?
    .map_err(to_py)?;
    curve_tuple(py, &curve, chain.inner.n())
}

fn rows(a: &numpy::PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    a.as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect()
}

/// Batch of curves: `(dx, dy, fx, fy, energy, angles, stiffness, stable, labels, events)` with
/// `(B, m)` arrays (angles `(B, m, n)`), labels and events as lists per chain.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, initial_angles, dx_values, follow="stable", dy=0.0, grid=None, span=std::f64::consts::PI, quasi_ratio=5.0, quasi_window=0.05))]
#[allow(clippy::too_many_arguments)]
fn force_deflection_curves<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    stiffness: &Bound<'py, PyAny>,
    initial_angles: Option<&Bound<'py, PyAny>>,
    dx_values: &Bound<'py, PyAny>,
    follow: &str,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
) -> PyResult<Bound<'py, PyTuple>> {
    let follow = parse_follow(follow)?;
    let opts = curve_opts(grid, span, quasi_ratio, quasi_window)?;
    let l = arr2(lengths, "lengths")?;
    let k = arr2(stiffness, "stiffness")?;
    let (b, n) = (l.shape()[0], l.shape()[1]);
    if k.shape() != [b, n] {
        return Err(invalid(format!(
            "stiffness must have the shape of lengths ({b}, {n}), got ({}, {})",
            k.shape()[0],
            k.shape()[1]
        )));
    }
    let q0 = match initial_angles {
        Some(a) if !a.is_none() => {
            let a = arr2(a, "initial_angles")?;
            if a.shape() != [b, n] {
                return Err(invalid(format!(
                    "initial_angles must have the shape of lengths ({b}, {n}), got ({}, {})",
                    a.shape()[0],
                    a.shape()[1]
                )));
            }
            Some(rows(&a))
        }
        _ => None,
    };
    let dxs = vec1(dx_values, "dx_values")?;
    let m = dxs.len();
    check_curve_bytes(b, m, n)?;
    let (lr, kr) = (rows(&l), rows(&k));
    let work = match Work::from_cost_ns(curve_cost(b, m, n, follow)) {
        Work::Inline => Work::Short, // parallel: always on the pool
        w => w,
    };
    let curves = run::owned(py, work, None, move || {
        eq::force_deflection_curves(&lr, &kr, q0.as_deref(), &dxs, follow, dy, &opts)
    })?
    .map_err(to_py)?;
    let grid2 = |f: &dyn Fn(&eq::curve::CurvePoint) -> f64| -> Arr2<'py> {
        Array2::from_shape_fn((b, m), |(i, j)| f(&curves[i].points[j])).into_pyarray(py)
    };
    let angles: Bound<'py, PyArray3<f64>> =
        Array3::from_shape_fn((b, m, n), |(i, j, s)| curves[i].points[j].q[s]).into_pyarray(py);
    let stable =
        Array2::from_shape_fn((b, m), |(i, j)| curves[i].points[j].stable).into_pyarray(py);
    let labels: Vec<Vec<&str>> = curves
        .iter()
        .map(|c| c.points.iter().map(|p| p.label.as_str()).collect())
        .collect();
    let events = curves
        .iter()
        .map(|c| {
            c.events
                .iter()
                .map(|e| ev_tuple(py, e))
                .collect::<PyResult<Vec<_>>>()
        })
        .collect::<PyResult<Vec<_>>>()?;
    (
        grid2(&|x| x.dx),
        grid2(&|x| x.dy),
        grid2(&|x| x.f.x),
        grid2(&|x| x.f.y),
        grid2(&|x| x.energy),
        angles,
        grid2(&|x| x.stiffness),
        stable,
        labels,
        events,
    )
        .into_pyobject(py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(equilibria, m)?)?;
    m.add_function(wrap_pyfunction!(equilibrium_under_force, m)?)?;
    m.add_function(wrap_pyfunction!(tip_stiffness, m)?)?;
    m.add_function(wrap_pyfunction!(force_deflection, m)?)?;
    m.add_function(wrap_pyfunction!(force_deflection_curves, m)?)?;
    Ok(())
}
