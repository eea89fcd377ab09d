//! Bindings of equilibria, force control, tip stiffness and force-deflection curves
//! (`chainstiff_core::equilibrium`). Thin: convert, release the GIL, map errors; the result
//! objects are built in [`crate::results`].

use chainstiff_core::equilibrium::{self as eq, CurveOptions, Follow, GridOptions};
use chainstiff_core::options::Named;
use numpy::{PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::chain::ChainArg;
use crate::convert::{arr2, check_bytes, opt_int_arg, vec1, Opt};
use crate::errors::{invalid, Result};
use crate::results;
use crate::run::{self, Work};

type Arr2<'py> = Bound<'py, PyArray2<f64>>;

/// The grid options, checked once here (`grid >= 3`).
pub fn grid_opts(grid: Option<&Bound<'_, PyAny>>, span: f64) -> Result<GridOptions> {
    let grid = match opt_int_arg(grid, "grid")? {
        None => None,
        Some(g) if g < 3 => return Err(invalid(format!("grid must be >= 3, got {g}"))),
        Some(g) => Some(g as usize),
    };
    Ok(GridOptions { grid, span })
}

/// Equilibria at the tip displacement `(dx, dy)`: a list of `chainstiff.Equilibrium`,
/// lowest energy first.
#[pyfunction]
#[pyo3(signature = (chain, dx, dy=0.0, grid=None, span=std::f64::consts::PI))]
fn equilibria<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    dx: f64,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
) -> Result<Vec<Bound<'py, PyAny>>> {
    let opts = grid_opts(grid, span)?;
    let c = chain.get().inner.clone();
    // A grid search over n - 2 angles: milliseconds and up, except for two links.
    let work = if c.n() <= 2 { Work::Short } else { Work::Long };
    let eqs = run::owned(py, work, None, move || eq::equilibria(&c, dx, dy, &opts))??;
    eqs.iter().map(|e| results::equilibrium(py, e)).collect()
}

/// Force-controlled equilibrium: a `chainstiff.Equilibrium`.
#[pyfunction]
#[pyo3(signature = (chain, fx, fy, start=None))]
fn equilibrium_under_force<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    fx: f64,
    fy: f64,
    start: Option<&Bound<'py, PyAny>>,
) -> Result<Bound<'py, PyAny>> {
    let start = match start {
        Some(s) if !s.is_none() => Some(vec1(s, "start")?),
        _ => None,
    };
    let c = chain.get().inner.clone();
    // Newton: up to 100 dense n x n solves.
    let work = Work::from_cost_ns(50.0 * cube(c.n()) + 2e3);
    let e = run::owned(py, work, None, move || {
        eq::equilibrium_under_force(&c, fx, fy, start.as_deref())
    })??;
    results::equilibrium(py, &e)
}

/// `dF / d tip` (2, 2) at `angles` under `(fx, fy)`.
#[pyfunction]
fn tip_stiffness<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    angles: &Bound<'py, PyAny>,
    fx: f64,
    fy: f64,
) -> Result<Arr2<'py>> {
    let q = vec1(angles, "angles")?;
    let c = chain.get().inner.clone();
    // One dense (n + 2) x (n + 2) KKT solve.
    let work = Work::from_cost_ns(cube(c.n() + 2) + 1e3);
    let m = run::owned(py, work, None, move || eq::tip_stiffness(&c, &q, fx, fy))??;
    Ok(results::mat2(py, &m))
}

pub fn curve_opts(
    grid: Option<&Bound<'_, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
) -> Result<CurveOptions> {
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
fn check_curve_bytes(b: usize, m: usize, n: usize) -> Result<()> {
    let bytes = 2 * (b as u128) * (m as u128) * (n as u128 + 8) * 8;
    check_bytes("the force-deflection curves", n, bytes)
}

/// Force-deflection curve: a `chainstiff.Curve`.
#[pyfunction]
#[pyo3(signature = (chain, dx_values, follow=Opt(Follow::Stable), dy=0.0, grid=None, span=std::f64::consts::PI, quasi_ratio=5.0, quasi_window=0.05))]
#[allow(clippy::too_many_arguments)]
fn force_deflection<'py>(
    py: Python<'py>,
    chain: ChainArg<'py>,
    dx_values: &Bound<'py, PyAny>,
    follow: Opt<Follow>,
    dy: f64,
    grid: Option<&Bound<'py, PyAny>>,
    span: f64,
    quasi_ratio: f64,
    quasi_window: f64,
) -> Result<Bound<'py, PyAny>> {
    let follow = follow.0;
    let opts = curve_opts(grid, span, quasi_ratio, quasi_window)?;
    let dxs = vec1(dx_values, "dx_values")?;
    let c = chain.get().inner.clone();
    let (n, m) = (c.n(), dxs.len());
    check_curve_bytes(1, m, n)?;
    let work = Work::from_cost_ns(curve_cost(1, m, n, follow));
    let curve = run::owned(py, work, None, move || {
        eq::force_deflection(&c, &dxs, follow, dy, &opts)
    })??;
    results::curve(py, &curve, n, follow.name())
}

fn rows(a: &numpy::PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    a.as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect()
}

/// Batch of curves: a `chainstiff.Curves`.
#[pyfunction]
#[pyo3(signature = (lengths, stiffness, initial_angles, dx_values, follow=Opt(Follow::Stable), dy=0.0, grid=None, span=std::f64::consts::PI, quasi_ratio=5.0, quasi_window=0.05))]
#[allow(clippy::too_many_arguments)]
fn force_deflection_curves<'py>(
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
) -> Result<Bound<'py, PyAny>> {
    let follow = follow.0;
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
    let dxs_out = dxs.clone();
    let m = dxs.len();
    check_curve_bytes(b, m, n)?;
    let (lr, kr) = (rows(&l), rows(&k));
    let work = match Work::from_cost_ns(curve_cost(b, m, n, follow)) {
        Work::Inline => Work::Short, // parallel: always on the pool
        w => w,
    };
    let curves = run::owned(py, work, None, move || {
        eq::force_deflection_curves(&lr, &kr, q0.as_deref(), &dxs, follow, dy, &opts)
    })??;
    let all: Vec<_> = curves.iter().map(Some).collect();
    results::curves(py, &all, (m, n), &|_, j| dxs_out[j], follow.name())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(equilibria, m)?)?;
    m.add_function(wrap_pyfunction!(equilibrium_under_force, m)?)?;
    m.add_function(wrap_pyfunction!(tip_stiffness, m)?)?;
    m.add_function(wrap_pyfunction!(force_deflection, m)?)?;
    m.add_function(wrap_pyfunction!(force_deflection_curves, m)?)?;
    Ok(())
}
