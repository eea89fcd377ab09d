//! Straight-chain buckling (docs/theory.md §2, paper section 4): critical force and buckling modes.
//!
//! Boundary condition: base pinned at the origin, tip guided along the x axis (`dy = 0`,
//! rotation free), compressive axial load `P = -fx > 0` (force units). Joint angles in
//! radians, lengths in length units, stiffnesses in force x length / radian, so loads are
//! `k / L`-like.
//!
//! Three solvers of the same eigenproblem:
//! - [`Method::Paper`] ([`paper`]): Algorithm 1 as written, eigenvalues of `B^-1 A` (eq. 33-36).
//! - [`Method::Dense`] ([`dense`]): the symmetric-definite pencil `P y = lambda T y` of
//!   [`pencil`], all `n - 1` modes, O(n^3).
//! - [`Method::Banded`]: the same pencil as the squared singular values of a bidiagonal,
//!   to high relative accuracy: the lowest loads in O(n) each ([`banded`]), every load by
//!   dqds in O(n^2) and every shape in O(n) ([`spectrum`]).
//!
//! [`batch`] runs the critical force of many chains in parallel.

pub mod banded;
pub mod batch;
pub mod bidiagonal;
pub mod dense;
mod dqds;
pub mod lanes;
pub mod lean;
pub mod loads;
pub mod multishift;
pub mod paper;
pub mod pencil;
pub mod sensitivity;
pub mod spectrum;
mod tolerances;
mod tridiagonal;

use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::shape;

pub use batch::{critical_forces, OnInvalid, RowError};

crate::named_options! {
    /// Which solver computes the buckling loads.
    pub enum Method("method") {
        /// Banded, the fastest and most accurate at every `n` (see [`critical_force`] and
        /// [`buckling_modes`]).
        Auto = "auto",
        /// The paper's Algorithm 1 (eigenvalues of `B^-1 A`), for reproduction; also returns
        /// the `n + 1` eigenvalues.
        Paper = "paper",
        /// Dense symmetric-definite pencil, every mode.
        Dense = "dense",
        /// Bidiagonal form of the pencil, to high relative accuracy: O(n) per mode for a few
        /// modes, O(n^2) for all of them.
        Banded = "banded",
    }
}

/// One buckling mode of a straight chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// Axial compressive load `P` of this mode (force units).
    pub load: f64,
    /// Joint angles `q` of the mode shape; `(q, fy)` has unit norm, first non-zero angle > 0.
    pub angles: Vec<f64>,
    /// Transverse tip reaction `fy` of the guide for this shape (same scaling as `angles`).
    pub transverse_reaction: f64,
    /// Eq. 39 from `q`: `sum k q^2 / sum_s L_s (sum_{j<=s} q_j)^2`; equals `load`.
    pub energy_factor: f64,
    /// 1 + sign changes of the node lateral displacements.
    pub half_waves: usize,
    /// Joint sign pattern, e.g. `"+---"`.
    pub signs: String,
    /// `"U"`, `"Z"` or `"ZU"`.
    pub label: &'static str,
    /// True for the lowest mode only.
    pub stable: bool,
}

/// Result of [`buckling_modes`].
#[derive(Debug, Clone, PartialEq)]
pub struct BucklingAnalysis {
    /// Lowest buckling load (force units); `0.0` for a mechanism.
    pub critical_force: f64,
    /// Modes, lowest load first.
    pub modes: Vec<Mode>,
    /// [`Method::Paper`] only: the `n + 1` eigenvalues `lambda = -1/P` of `B^-1 A`, ascending
    /// (two exact zeros; `-inf` for the zero-load modes of a mechanism, where `B` is singular).
    pub eigenvalues: Option<Vec<f64>>,
    /// The solver actually used (never `Auto`).
    pub method: Method,
}

/// The error of a dense eigensolver (`what`) that ran through its iteration cap: no residual
/// is known, so none is reported.
pub(crate) fn solver_failure(method: &'static str, cap: usize, what: &str, n: usize) -> Error {
    Error::NoConvergence {
        method,
        iterations: cap,
        residual: f64::NAN,
        hint: format!("{what}, chain of {n} links"),
    }
}

/// The error of a direct step (`what`: a factorisation, a solve, an extraction) that broke
/// down.
pub(crate) fn direct_failure(method: &'static str, what: &str, n: usize) -> Error {
    Error::breakdown(method, format!("{what} failed for a chain of {n} links"))
}

/// Number of passive joints (`k == 0`). Two or more make the chain a mechanism.
pub(crate) fn passive_count(stiffness: &[f64]) -> usize {
    stiffness.iter().filter(|&&k| k == 0.0).count()
}

/// Builds a [`Mode`] from joint angles `q` (any scale and sign) at `load`.
pub(crate) fn make_mode(
    lengths: &[f64],
    stiffness: &[f64],
    mut q: Vec<f64>,
    fy: Option<f64>,
    load: f64,
    stable: bool,
) -> Mode {
    // One pass: the transverse reaction's least-squares terms (as
    // `pencil::transverse_reaction`), the sum of squares, the largest entry and the energy
    // factor's two sums (eq. 39 is scale-free, so it is formed before the scaling).
    let want_fy = fy.is_none();
    let (mut s0, mut yy, mut theta) = (lengths.iter().sum::<f64>(), 0.0f64, 0.0f64);
    let (mut tn, mut td) = (0.0f64, 0.0f64);
    let (mut sq, mut qmax, mut en, mut ed) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((&v, &l), &k) in q.iter().zip(lengths).zip(stiffness) {
        if want_fy {
            let r = k * v + load * yy;
            tn += s0 * r;
            td += s0 * s0;
        }
        theta += v;
        yy += l * theta;
        s0 -= l;
        sq += v * v;
        qmax = qmax.max(v.abs());
        en += k * v * v;
        ed += l * theta * theta;
    }
    let mut fy = fy.unwrap_or(tn / td);
    let energy_factor = if ed > 0.0 { en / ed } else { f64::NAN };
    let norm = (sq + fy * fy).sqrt();
    let first = q
        .iter()
        .find(|v| v.abs() > 1e-8 * qmax)
        .copied()
        .unwrap_or(1.0);
    let s = if first < 0.0 { -1.0 } else { 1.0 } / if norm > 0.0 { norm } else { 1.0 };
    q.iter_mut().for_each(|v| *v *= s);
    fy *= s;
    let (half_waves, signs) = shape::mode_descriptors(lengths, &q);
    let label = shape::label(half_waves, &signs);
    Mode {
        load,
        angles: q,
        transverse_reaction: fy,
        energy_factor,
        half_waves,
        signs,
        label,
        stable,
    }
}

fn check_count(n: usize, count: Option<usize>) -> Result<Option<usize>> {
    match count {
        Some(c) if c == 0 || c > n - 1 => Err(Error::invalid(
            "count",
            None,
            format!("must be between 1 and n - 1 = {}, got {c}", n - 1),
        )),
        c => Ok(c),
    }
}

/// Buckling modes of the straight `chain`, lowest load first.
///
/// `count` limits the number of modes (`1..=n-1`); `None` means every mode, for every
/// method and every `n`. [`Method::Auto`] is [`Method::Banded`] ([`spectrum::analysis`]:
/// certified loads to ~1e-15 relative, shapes by twisted factorisation); `Paper` and `Dense`
/// stay the paper's Algorithm 1 and the dense pencil, for reproduction.
///
/// The chain's `initial_angles` are ignored: buckling concerns the straight chain with the
/// same lengths and stiffnesses (as in `chainstiff.reference`).
///
/// Errors: [`Error::InvalidInput`] for a bad `count`; [`Error::OutOfMemory`] when the
/// result (`count x n` angles, or the dense `n x n` matrices) cannot be allocated;
/// [`Error::NoConvergence`] when an eigensolver fails (never a wrong number);
/// [`Error::Interrupted`] on cancellation.
pub fn buckling_modes(
    chain: &Chain,
    method: Method,
    count: Option<usize>,
) -> Result<BucklingAnalysis> {
    let count = check_count(chain.n(), count)?;
    let (l, k) = (chain.lengths(), chain.stiffness());
    match method {
        Method::Paper => paper::analysis(l, k, count),
        Method::Dense => dense::analysis(l, k, count),
        Method::Auto | Method::Banded => spectrum::analysis(l, k, count),
    }
}

/// Critical (lowest) buckling load of the straight `chain` (force units, `>= 0`; `0.0` for a
/// mechanism). [`Method::Auto`] uses the banded solver, which is the fastest at every `n`
/// (see `benches/bench_buckling.py`), and falls back to the dense one should it not converge.
pub fn critical_force(chain: &Chain, method: Method) -> Result<f64> {
    let (l, k) = (chain.lengths(), chain.stiffness());
    match method {
        Method::Paper => paper::analysis(l, k, Some(1)).map(|a| a.critical_force),
        Method::Dense => dense::analysis(l, k, Some(1)).map(|a| a.critical_force),
        // a Chain is validated: the banded solver skips its own check
        Method::Banded => banded::Banded::new().critical_force_valid(l, k),
        // where the banded iteration cannot resolve the load, every load by dqds (relatively
        // accurate and certified, O(n^2): bounded in n) rather than the dense pencil (which
        // is accurate only to eps times the largest load)
        Method::Auto => match banded::Banded::new().critical_force_valid(l, k) {
            Err(Error::NoConvergence { .. } | Error::Breakdown { .. }) if chain.n() <= 2000 => {
                spectrum::loads(l, k, Some(1)).map(|v| v.first().copied().unwrap_or(0.0))
            }
            r => r,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_parses() {
        assert_eq!("banded".parse::<Method>().unwrap(), Method::Banded);
        let e = "qr".parse::<Method>().unwrap_err();
        assert!(e.to_string().starts_with("method must be one of"));
    }
}
