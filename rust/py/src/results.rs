//! The core's results as the public result objects of `chainstiff._results` (frozen
//! dataclasses shared with the pure-NumPy reference). Each is built here by keyword, once per
//! kind, so a field is named in its dataclass and at one call site below; nothing crosses the
//! boundary as a positional tuple or a dict.

use chainstiff_core::buckling::{BucklingAnalysis, Mode};
use chainstiff_core::equilibrium::curve::{Curve, CurvePoint};
use chainstiff_core::equilibrium::events::Event;
use chainstiff_core::equilibrium::Equilibrium;
use chainstiff_core::options::Named;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

use crate::errors::Result;

/// The result classes, imported once.
struct Classes {
    mode: PyOnceLock<Py<PyType>>,
    analysis: PyOnceLock<Py<PyType>>,
    equilibrium: PyOnceLock<Py<PyType>>,
    event: PyOnceLock<Py<PyType>>,
    curve: PyOnceLock<Py<PyType>>,
    curves: PyOnceLock<Py<PyType>>,
}

static CLASSES: Classes = Classes {
    mode: PyOnceLock::new(),
    analysis: PyOnceLock::new(),
    equilibrium: PyOnceLock::new(),
    event: PyOnceLock::new(),
    curve: PyOnceLock::new(),
    curves: PyOnceLock::new(),
};

/// `cls(**kwargs)` of the class `name` of `chainstiff._results`, cached in `cell`.
fn build<'py>(
    py: Python<'py>,
    cell: &PyOnceLock<Py<PyType>>,
    name: &str,
    kwargs: &Bound<'py, PyDict>,
) -> Result<Bound<'py, PyAny>> {
    let cls = cell.import(py, "chainstiff._results", name)?;
    Ok(cls.call((), Some(kwargs))?)
}

/// `{name: value, ...}` as a keyword dict.
macro_rules! kwargs {
    ($py:expr, { $($key:literal => $value:expr),+ $(,)? }) => {{
        let d = PyDict::new($py);
        $( d.set_item($key, $value)?; )+
        d
    }};
}

/// A `chainstiff.Mode`; its angles become a NumPy array without a copy.
pub fn mode<'py>(py: Python<'py>, m: Mode) -> Result<Bound<'py, PyAny>> {
    let kw = kwargs!(py, {
        "load" => m.load,
        "angles" => PyArray1::from_vec(py, m.angles),
        "transverse_reaction" => m.transverse_reaction,
        "energy_factor" => m.energy_factor,
        "half_waves" => m.half_waves,
        "signs" => m.signs,
        "label" => m.label,
        "stable" => m.stable,
    });
    build(py, &CLASSES.mode, "Mode", &kw)
}

/// A `chainstiff.BucklingAnalysis`.
pub fn analysis<'py>(py: Python<'py>, a: BucklingAnalysis) -> Result<Bound<'py, PyAny>> {
    let modes = a
        .modes
        .into_iter()
        .map(|m| mode(py, m))
        .collect::<Result<Vec<_>>>()?;
    let kw = kwargs!(py, {
        "critical_force" => a.critical_force,
        "modes" => PyTuple::new(py, modes)?,
        "method" => a.method.name(),
        "eigenvalues" => a.eigenvalues.map(|ev| PyArray1::from_vec(py, ev)),
    });
    build(py, &CLASSES.analysis, "BucklingAnalysis", &kw)
}

pub fn mat2<'py, M: std::ops::Index<(usize, usize), Output = f64>>(
    py: Python<'py>,
    m: &M,
) -> Bound<'py, numpy::PyArray2<f64>> {
    Array2::from_shape_fn((2, 2), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A `chainstiff.Equilibrium`.
pub fn equilibrium<'py>(py: Python<'py>, e: &Equilibrium) -> Result<Bound<'py, PyAny>> {
    let kw = kwargs!(py, {
        "angles" => PyArray1::from_slice(py, &e.angles),
        "fx" => e.force.x,
        "fy" => e.force.y,
        "axial_load" => e.axial_load(),
        "energy" => e.energy,
        "kind" => e.kind.as_str(),
        "stable" => e.stable(),
        "label" => e.label.as_str(),
        "dx" => e.dx,
        "dy" => e.dy,
        "tip_stiffness" => mat2(py, &e.tip_stiffness),
    });
    build(py, &CLASSES.equilibrium, "Equilibrium", &kw)
}

/// A `chainstiff.Event`.
pub fn event<'py>(py: Python<'py>, e: &Event) -> Result<Bound<'py, PyAny>> {
    let kw = kwargs!(py, {
        "kind" => e.kind.as_str(),
        "index" => e.index,
        "dx" => e.dx,
        "axial_load" => e.axial_load,
        "stiffness_before" => e.stiffness_before,
        "stiffness_after" => e.stiffness_after,
        "angles_before" => PyArray1::from_slice(py, &e.angles_before),
        "angles_after" => PyArray1::from_slice(py, &e.angles_after),
        "label_before" => e.label_before.as_str(),
        "label_after" => e.label_after.as_str(),
    });
    build(py, &CLASSES.event, "Event", &kw)
}

fn events<'py>(py: Python<'py>, evs: &[Event]) -> Result<Bound<'py, PyTuple>> {
    let v = evs
        .iter()
        .map(|e| event(py, e))
        .collect::<Result<Vec<_>>>()?;
    Ok(PyTuple::new(py, v)?)
}

/// A `chainstiff.Curve` of `n`-link chain's curve, followed by the policy `follow`.
pub fn curve<'py>(py: Python<'py>, c: &Curve, n: usize, follow: &str) -> Result<Bound<'py, PyAny>> {
    let p = &c.points;
    let col = |f: &dyn Fn(&CurvePoint) -> f64| PyArray1::from_iter(py, p.iter().map(f));
    let kw = kwargs!(py, {
        "dx" => col(&|x| x.dx),
        "dy" => col(&|x| x.dy),
        "fx" => col(&|x| x.force.x),
        "fy" => col(&|x| x.force.y),
        "axial_load" => col(&|x| -x.force.x),
        "energy" => col(&|x| x.energy),
        "angles" => Array2::from_shape_fn((p.len(), n), |(i, j)| p[i].angles[j]).into_pyarray(py),
        "stiffness" => col(&|x| x.stiffness),
        "stable" => PyArray1::from_iter(py, p.iter().map(|x| x.stable)),
        "labels" => PyTuple::new(py, p.iter().map(|x| x.label.as_str()))?,
        "events" => events(py, &c.events)?,
        "follow" => follow,
    });
    build(py, &CLASSES.curve, "Curve", &kw)
}

/// A `chainstiff.Curves` of `b` rows of `m` points of `n` links; a row that is `None` (left
/// out by the batch policy) has NaN values, `dx` from `dx_of(row, point)`, no labels and no
/// events.
pub fn curves<'py>(
    py: Python<'py>,
    rows: &[Option<&Curve>],
    (m, n): (usize, usize),
    dx_of: &dyn Fn(usize, usize) -> f64,
    follow: &str,
) -> Result<Bound<'py, PyAny>> {
    let b = rows.len();
    let point = |i: usize, j: usize| rows[i].map(|c| &c.points[j]);
    let grid = |f: &dyn Fn(&CurvePoint) -> f64| {
        Array2::from_shape_fn((b, m), |(i, j)| point(i, j).map_or(f64::NAN, f)).into_pyarray(py)
    };
    let labels = rows
        .iter()
        .map(|c| {
            let lb: Vec<&str> = c.map_or_else(
                || vec![""; m],
                |c| c.points.iter().map(|p| p.label.as_str()).collect(),
            );
            PyTuple::new(py, lb)
        })
        .collect::<PyResult<Vec<_>>>()?;
    let evs = rows
        .iter()
        .map(|c| events(py, c.map_or(&[][..], |c| &c.events)))
        .collect::<Result<Vec<_>>>()?;
    let kw = kwargs!(py, {
        "dx" => Array2::from_shape_fn((b, m), |(i, j)| point(i, j).map_or_else(|| dx_of(i, j), |p| p.dx)).into_pyarray(py),
        "dy" => grid(&|x| x.dy),
        "fx" => grid(&|x| x.force.x),
        "fy" => grid(&|x| x.force.y),
        "axial_load" => grid(&|x| -x.force.x),
        "energy" => grid(&|x| x.energy),
        "angles" => Array3::from_shape_fn((b, m, n), |(i, j, s)| point(i, j).map_or(f64::NAN, |p| p.angles[s])).into_pyarray(py),
        "stiffness" => grid(&|x| x.stiffness),
        "stable" => Array2::from_shape_fn((b, m), |(i, j)| point(i, j).is_some_and(|p| p.stable)).into_pyarray(py),
        "labels" => PyTuple::new(py, labels)?,
        "events" => PyTuple::new(py, evs)?,
        "follow" => follow,
    });
    build(py, &CLASSES.curves, "Curves", &kw)
}
