//! `chainstiff.Chain`: the validated, immutable chain, wrapping `chainstiff_core::Chain`.

use chainstiff_core::Chain;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};

use crate::convert::{check_bytes, int_arg, ro_array, vec1};
use crate::errors::{invalid, wrong_type, Result};

/// The one calling convention of every function that takes a chain: a `chainstiff.Chain`, or
/// a tuple (or list) `(lengths, stiffness[, initial_angles])` that is validated into one.
pub struct ChainArg<'py>(Bound<'py, PyChain>);

impl<'py> ChainArg<'py> {
    pub fn get(&self) -> &PyChain {
        self.0.get()
    }
    /// The chain as an owned reference (for a job that outlives the borrow).
    pub fn unbind(self) -> Py<PyChain> {
        self.0.unbind()
    }
}

impl<'py> FromPyObject<'_, 'py> for ChainArg<'py> {
    type Error = PyErr;

    fn extract(obj: Borrowed<'_, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(c) = obj.cast::<PyChain>() {
            return Ok(ChainArg(c.to_owned()));
        }
        let parts: Option<Vec<Bound<'py, PyAny>>> = if let Ok(t) = obj.cast::<PyTuple>() {
            Some(t.iter().collect())
        } else if let Ok(l) = obj.cast::<PyList>() {
            Some(l.iter().collect())
        } else {
            None
        };
        let vectors = |p: &[Bound<'py, PyAny>]| {
            p.iter().all(|v| {
                v.py()
                    .import("numpy")
                    .and_then(|np| np.call_method1("ndim", (v,)))
                    .and_then(|d| d.extract::<usize>())
                    .is_ok_and(|d| d == 1)
            })
        };
        match parts {
            Some(p) if (p.len() == 2 || p.len() == 3) && vectors(&p) => {
                let q0 = p.get(2).filter(|a| !a.is_none());
                let chain = PyChain::new(&p[0], &p[1], q0)?;
                Ok(ChainArg(Bound::new(obj.py(), chain)?))
            }
            _ => {
                let kind = obj
                    .get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_else(|_| "?".into());
                Err(wrong_type(format!(
                    "chain must be a chainstiff.Chain or a tuple (lengths, stiffness[, \
                     initial_angles]), got {kind}"
                ))
                .into())
            }
        }
    }
}

/// A planar serial chain of ``n >= 2`` rigid links joined by elastic revolute joints.
///
/// Parameters
/// ----------
/// lengths : array_like, shape (n,)
///     Link lengths ``L`` (> 0, finite).
/// stiffness : array_like, shape (n,)
///     Joint stiffnesses ``k`` (>= 0, finite; 0 is a passive joint; not all 0).
///     Joint 1 joins the ground to link 1.
/// initial_angles : array_like, shape (n,), optional
///     Relative joint angles ``q0`` of the unloaded shape (radians). Default: straight.
///
/// Raises
/// ------
/// InvalidInputError
///     (a ``ValueError``) naming the argument and the index of the bad entry.
///
/// Examples
/// --------
/// >>> import chainstiff as cs
/// >>> cs.Chain([1, 1, 1], [0, 1, 1])
/// Chain(lengths=[1, 1, 1], stiffness=[0, 1, 1])
#[pyclass(frozen, module = "chainstiff", name = "Chain")]
pub struct PyChain {
    pub inner: Chain,
}

fn fmt_list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{}", Fmt(*x))).collect();
    if items.len() > 8 {
        format!(
            "[{}, ..., {}] ({} values)",
            items[..3].join(", "),
            items[items.len() - 2..].join(", "),
            items.len()
        )
    } else {
        format!("[{}]", items.join(", "))
    }
}

/// A float with 6 significant digits, like Python's `format(x, ".6g")` (so `1e-07` is not
/// printed as 0): fixed notation for exponents -4..5, scientific otherwise, trailing zeros
/// dropped.
struct Fmt(f64);
impl std::fmt::Display for Fmt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if x == 0.0 {
            return f.write_str("0");
        }
        if !x.is_finite() {
            return write!(f, "{x}");
        }
        const DIGITS: i32 = 6;
        // Round to DIGITS significant digits first, then read the exponent off the result
        // (9.999995 rounds to 1.00000e1).
        let sci = format!("{:.*e}", (DIGITS - 1) as usize, x);
        let (mant, exp) = sci.split_once('e').unwrap_or((sci.as_str(), "0"));
        let exp: i32 = exp.parse().unwrap_or(0);
        let trim = |s: &str| -> String {
            if s.contains('.') {
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                s.to_string()
            }
        };
        if (-4..DIGITS).contains(&exp) {
            let decimals = (DIGITS - 1 - exp).max(0) as usize;
            f.write_str(&trim(&format!("{x:.decimals$}")))
        } else {
            write!(
                f,
                "{}e{}{:02}",
                trim(mant),
                if exp < 0 { '-' } else { '+' },
                exp.abs()
            )
        }
    }
}

/// The values of a 1-D array-like: one copy of the memory of a contiguous float64 array,
/// [`vec1`] for anything else.
fn values(obj: &Bound<'_, PyAny>, name: &str) -> Result<Vec<f64>> {
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        if let Ok(ro) = a.try_readonly() {
            if let Ok(s) = ro.as_slice() {
                let mut v =
                    chainstiff_core::alloc::try_with_capacity(name_of(name), s.len(), s.len())?;
                v.extend_from_slice(s);
                return Ok(v);
            }
        }
    }
    vec1(obj, name)
}

fn name_of(name: &str) -> &'static str {
    match name {
        "lengths" => "the link lengths",
        _ => "the joint stiffnesses",
    }
}

#[pymethods]
impl PyChain {
    #[new]
    #[pyo3(signature = (lengths, stiffness, initial_angles=None))]
    fn new(
        lengths: &Bound<'_, PyAny>,
        stiffness: &Bound<'_, PyAny>,
        initial_angles: Option<&Bound<'_, PyAny>>,
    ) -> Result<Self> {
        let l = values(lengths, "lengths")?;
        let k = values(stiffness, "stiffness")?;
        let q0 = match initial_angles {
            Some(a) if !a.is_none() => Some(vec1(a, "initial_angles")?),
            _ => None,
        };
        Ok(PyChain {
            inner: Chain::new(l, k, q0)?,
        })
    }

    /// A chain of ``n`` equal links and equal joints.
    ///
    /// Parameters
    /// ----------
    /// n : int
    ///     Number of links (>= 2).
    /// length, stiffness : float
    ///     Each link's length and each joint's stiffness (> 0).
    /// passive_base : bool
    ///     Make joint 1 passive (``k_1 = 0``), as in the paper's 2- and 3-link examples.
    ///
    /// Examples
    /// --------
    /// >>> cs.Chain.uniform(3, passive_base=True).stiffness
    /// array([0., 1., 1.])
    #[staticmethod]
    #[pyo3(signature = (n, length=1.0, stiffness=1.0, passive_base=false))]
    fn uniform(
        n: &Bound<'_, PyAny>,
        length: f64,
        stiffness: f64,
        passive_base: bool,
    ) -> Result<Self> {
        let n = int_arg(n, "n")?;
        if n < 2 {
            return Err(invalid(format!("n must be >= 2, got {n}")));
        }
        let n = usize::try_from(n).map_err(|_| invalid("n is too large"))?;
        // Three arrays of n floats (lengths, stiffnesses, initial angles).
        check_bytes(
            "the lengths, stiffnesses and angles",
            n,
            3 * (n as u128) * 8,
        )?;
        Ok(PyChain {
            inner: Chain::uniform(n, length, stiffness, passive_base)?,
        })
    }

    /// Link lengths ``L`` (read-only array).
    #[getter]
    fn lengths<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray1<f64>>> {
        ro_array(py, self.inner.lengths())
    }
    /// Joint stiffnesses ``k`` (read-only array).
    #[getter]
    fn stiffness<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray1<f64>>> {
        ro_array(py, self.inner.stiffness())
    }
    /// Unloaded joint angles ``q0`` (read-only array).
    #[getter]
    fn initial_angles<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyArray1<f64>>> {
        ro_array(py, self.inner.initial_angles())
    }
    /// Number of links.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }
    /// Total length ``sum L``.
    #[getter]
    fn total_length(&self) -> f64 {
        self.inner.total_length()
    }
    /// True when the unloaded shape is straight.
    #[getter]
    fn is_straight(&self) -> bool {
        self.inner.is_straight()
    }

    fn __len__(&self) -> usize {
        self.inner.n()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyChain>() {
            Ok(o) => o.get().inner == self.inner,
            Err(_) => false,
        }
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for v in self
            .inner
            .lengths()
            .iter()
            .chain(self.inner.stiffness())
            .chain(self.inner.initial_angles())
        {
            // `+ 0.0` maps -0.0 to 0.0: equal chains (eq compares values) hash alike.
            (v + 0.0).to_bits().hash(&mut h);
        }
        h.finish()
    }

    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> Result<(
        Bound<'py, PyAny>,
        (
            Bound<'py, PyArray1<f64>>,
            Bound<'py, PyArray1<f64>>,
            Bound<'py, PyArray1<f64>>,
        ),
    )> {
        let py = slf.py();
        let c = &slf.get().inner;
        Ok((
            slf.get_type().into_any(),
            (
                ro_array(py, c.lengths())?,
                ro_array(py, c.stiffness())?,
                ro_array(py, c.initial_angles())?,
            ),
        ))
    }

    fn __repr__(&self) -> String {
        let mut s = format!(
            "Chain(lengths={}, stiffness={}",
            fmt_list(self.inner.lengths()),
            fmt_list(self.inner.stiffness())
        );
        if !self.inner.is_straight() {
            s.push_str(&format!(
                ", initial_angles={}",
                fmt_list(self.inner.initial_angles())
            ));
        }
        s.push(')');
        s
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyChain>()
}
