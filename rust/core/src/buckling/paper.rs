//! The paper's Algorithm 1 (section 4.2), kept as written for reproduction.
//!
//! `S0[i] = sum_{j>=i} L_j`, `S1[r,c] = -sum_{j>=max(r,c)} L_j` (eq. 28),
//! `A = [[S1, 0], [0, 0]]`, `B = [[K, S0], [S0^T, 0]]` (eq. 33); the linearised equilibrium
//! with the tip guided on the x axis is `(A Fx + B) v = 0`, `v = (q, Fy)` (eq. 32) in the
//! paper's sign (eq. 29 is written for `-F`: `Fx = P` is the compressive load and the last
//! entry of `v` is `-fy`). The eigenvalues `lambda` of `B^-1 A` (eq. 34; `n + 1` of them, two
//! exactly zero, a 2x2 Jordan block for the unconstrained `Fy` direction) give the loads
//! `P = -1/lambda` (eq. 35) and the critical force `min P = -1/lambda*` (eq. 36).
//!
//! The eigenvalues come from nalgebra's real Schur form (`try_schur`, iteration cap). The two
//! structural zeros, computed as `O(sqrt(eps))` round-off, are set to exactly `0`. When `B`
//! is singular (a mechanism: two or more passive joints) the pencil is shifted: with
//! `s < 0` (a tension, below every buckling load, so `B + s A` is invertible) the eigenvalues
//! `mu` of `(B + s A)^-1 A` give `P = s - 1/mu`, and the `passive - 1` zero-load mechanism
//! modes appear with load `0.0`. Each mode's `v` is the right singular vector of the smallest
//! singular value of `B + P A` (the `r` smallest for a load of multiplicity `r`), O(n^3) per
//! mode: this path is meant for the paper's small chains; use dense or banded for large ones.

use nalgebra::{DMatrix, SVD};

use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::error::{Error, Result};
use crate::norms::max_entry;
use crate::{alloc, cancel};

const MAX_ITER: usize = 10_000;

fn no_convergence(what: &str, n: usize) -> Error {
    super::solver_failure("paper", MAX_ITER, what, n)
}

fn breakdown(what: &str, n: usize) -> Error {
    super::direct_failure("paper", what, n)
}

/// The paper's matrices `(A, B)` of eq. 33, `(n+1) x (n+1)`.
pub fn matrices(lengths: &[f64], stiffness: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = lengths.len();
    let mut s0 = vec![0.0; n];
    let mut acc = 0.0;
    for j in (0..n).rev() {
        acc += lengths[j];
        s0[j] = acc;
    }
    let a = DMatrix::from_fn(n + 1, n + 1, |r, c| {
        if r < n && c < n {
            -s0[r.max(c)]
        } else {
            0.0
        }
    });
    let b = DMatrix::from_fn(n + 1, n + 1, |r, c| match (r < n, c < n) {
        (true, true) if r == c => stiffness[r],
        (true, true) => 0.0,
        (true, false) => s0[r],
        (false, true) => s0[c],
        (false, false) => 0.0,
    });
    (a, b)
}

/// Algorithm 1: loads, modes and the eigenvalues of `B^-1 A`.
///
/// The chain is first made dimensionless by power-of-two units (`L_ref ~ mean L`,
/// `k_ref ~ max k`), which is exact in floating point and balances `B`; loads and
/// eigenvalues are scaled back exactly (`P = (k_ref / L_ref) P'`).
pub fn analysis(
    lengths: &[f64],
    stiffness: &[f64],
    count: Option<usize>,
) -> Result<BucklingAnalysis> {
    crate::chain::validate(lengths, stiffness)?;
    let n = lengths.len();
    // A, B, B + sA, B^-1 A, its Schur form (two matrices) and one SVD per mode: probed at
    // once so that a chain too long for them is an error, not an abort.
    let cells = (n + 1)
        .checked_mul(n + 1)
        .and_then(|c| c.checked_mul(9))
        .unwrap_or(usize::MAX / 8);
    drop(alloc::try_with_capacity::<f64>(
        "the matrices of Algorithm 1 (use method=\"banded\")",
        n,
        cells,
    )?);
    let pow2 = |v: f64| 2f64.powi(v.log2().round() as i32);
    let lref = pow2(lengths.iter().sum::<f64>() / n as f64);
    let kref = pow2(max_entry(stiffness));
    let ls: Vec<f64> = lengths.iter().map(|l| l / lref).collect();
    let ks: Vec<f64> = stiffness.iter().map(|k| k / kref).collect();
    let unit = kref / lref;
    let mut res = analysis_scaled(&ls, &ks, count)?;
    res.critical_force *= unit;
    if let Some(ev) = res.eigenvalues.as_mut() {
        ev.iter_mut().for_each(|v| *v /= unit);
    }
    for m in &mut res.modes {
        *m = make_mode(
            lengths,
            stiffness,
            m.angles.clone(),
            Some(m.transverse_reaction * unit),
            m.load * unit,
            m.stable,
        );
    }
    Ok(res)
}

fn analysis_scaled(
    lengths: &[f64],
    stiffness: &[f64],
    count: Option<usize>,
) -> Result<BucklingAnalysis> {
    let n = lengths.len();
    let (a, b) = matrices(lengths, stiffness);
    let passive = passive_count(stiffness);
    let kmax = max_entry(stiffness);
    let total: f64 = lengths.iter().sum();
    // Shift only when B is singular (exactly when two or more joints are passive).
    let shift = if passive >= 2 { -kmax / total } else { 0.0 };
    let lhs = &b + &a * shift;
    let m = lhs
        .lu()
        .solve(&a)
        .ok_or_else(|| breakdown("the LU solve with B", n))?;
    if !m.iter().all(|v| v.is_finite()) {
        return Err(breakdown("the LU solve with B (non-finite)", n));
    }
    cancel::check()?;
    let schur = m
        .try_schur(f64::EPSILON, MAX_ITER)
        .ok_or_else(|| no_convergence("the Schur decomposition of B^-1 A", n))?;
    let mut mu: Vec<f64> = schur.complex_eigenvalues().iter().map(|z| z.re).collect();
    // The two structural zeros: the two of smallest magnitude, a non-negative value first
    // (every load is positive, so `mu = -1/P < 0`: a computed `mu >= 0` is round-off of a
    // structural zero, even where a stiff mode's `mu` is as small as that round-off).
    let mut by_mag: Vec<usize> = (0..mu.len()).collect();
    let key = |v: f64| {
        if shift == 0.0 && v >= 0.0 {
            -1.0 / (1.0 + v.abs())
        } else {
            v.abs()
        }
    };
    by_mag.sort_by(|&i, &j| key(mu[i]).total_cmp(&key(mu[j])));
    for &i in by_mag.iter().take(2) {
        mu[i] = 0.0;
    }
    let mut loads: Vec<f64> = mu
        .iter()
        .filter(|v| **v != 0.0)
        .map(|&v| {
            if shift == 0.0 {
                -1.0 / v
            } else {
                shift - 1.0 / v
            }
        })
        .collect();
    loads.sort_by(|x, y| x.total_cmp(y));
    let zeros = passive.saturating_sub(1);
    for (i, p) in loads.iter_mut().enumerate() {
        if i < zeros || *p < 0.0 {
            *p = 0.0;
        }
    }
    if loads.len() != n - 1 || loads.iter().any(|p| !p.is_finite()) {
        return Err(breakdown("the eigenvalue extraction", n));
    }
    if loads[zeros.min(n - 1)..].iter().any(|&p| p <= 0.0) {
        // Only a mechanism has zero loads: here round-off took one, and reporting 0.0 would
        // call the chain a mechanism.
        return Err(breakdown(
            "the eigenvalues of B^-1 A (a load was lost to round-off; method=\"banded\" is exact)",
            n,
        ));
    }
    let mut eigenvalues: Vec<f64> = if shift == 0.0 {
        mu.clone()
    } else {
        // lambda = -1/P; the zero eigenvalues stay 0, mechanism modes are at -infinity.
        let mut v: Vec<f64> = loads
            .iter()
            .map(|&p| {
                if p == 0.0 {
                    f64::NEG_INFINITY
                } else {
                    -1.0 / p
                }
            })
            .collect();
        v.extend([0.0, 0.0]);
        v
    };
    eigenvalues.sort_by(|x, y| x.total_cmp(y));

    let take = count.unwrap_or(n - 1).min(n - 1);
    let mut modes: Vec<Mode> = Vec::with_capacity(take);
    let mut i = 0;
    while i < take {
        cancel::check()?;
        // Cluster of equal loads starting at i.
        let p = loads[i];
        let mut r = 1;
        while i + r < loads.len() && (loads[i + r] - p).abs() <= 1e-9 * p.abs().max(1e-300) {
            r += 1;
        }
        let mat = &b + &a * p;
        // nalgebra's SVD panics on a NaN singular value
        if !mat.iter().all(|v| v.is_finite()) {
            return Err(breakdown(
                "the SVD for an eigenvector (non-finite pencil)",
                n,
            ));
        }
        let svd = SVD::try_new(mat, false, true, f64::EPSILON, MAX_ITER)
            .ok_or_else(|| no_convergence("the SVD for an eigenvector", n))?;
        let vt = svd
            .v_t
            .ok_or_else(|| no_convergence("the SVD for an eigenvector", n))?;
        let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
        idx.sort_by(|&x, &y| svd.singular_values[x].total_cmp(&svd.singular_values[y]));
        for (c, &col) in idx.iter().take(r).enumerate() {
            if i + c >= take {
                break;
            }
            let v: Vec<f64> = vt.row(col).iter().copied().collect();
            let q = v[..n].to_vec();
            let fy = -v[n];
            modes.push(make_mode(
                lengths,
                stiffness,
                q,
                Some(fy),
                loads[i + c],
                i + c == 0,
            ));
        }
        i += r;
    }
    Ok(BucklingAnalysis {
        critical_force: loads[0],
        modes,
        eigenvalues: Some(eigenvalues),
        method: Method::Paper,
    })
}
