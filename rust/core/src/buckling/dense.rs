//! Dense solver of the symmetric-definite pencil `P y = lambda T y` (docs/theory.md §2), all `n - 1`
//! modes in O(n^3).
//!
//! With the Cholesky factor `T = L L^T` the pencil becomes the standard symmetric problem
//! `C z = lambda z`, `C = L^-1 P L^-T`, `y = L^-T z`, solved by nalgebra's
//! `SymmetricEigen::try_new` (implicit QR with an iteration cap). Each load is then refined as
//! the Rayleigh quotient `sum k q^2 / sum L theta^2` of its mode (eq. 39), computed from the
//! differences of `y` directly, which keeps the lowest loads accurate when `P` is
//! ill-conditioned. A mechanism (`P` singular: two or more passive joints) has
//! `passive - 1` modes of load exactly `0.0`; round-off negatives are clipped to `0.0`.

use nalgebra::{DMatrix, SymmetricEigen};

use super::pencil::{joint_angles, rayleigh_parts, Pencil};
use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::error::{Error, Result};
use crate::{alloc, cancel};

const MAX_SWEEPS: usize = 10_000;

fn no_convergence(what: &str, n: usize) -> Error {
    super::solver_failure("dense", MAX_SWEEPS, what, n)
}

fn breakdown(what: &str, n: usize) -> Error {
    super::direct_failure("dense", what, n)
}

/// The pencil as dense matrices `(P, T)`, each `(n-1) x (n-1)`.
pub fn dense_pencil(lengths: &[f64], stiffness: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut pen = Pencil::default();
    pen.assemble(lengths, stiffness);
    let m = pen.m();
    let p = DMatrix::from_fn(m, m, |i, j| {
        let (a, b) = (i.min(j), i.max(j));
        match b - a {
            0 => pen.p0[a],
            1 => pen.p1[a],
            2 => pen.p2[a],
            _ => 0.0,
        }
    });
    let t = DMatrix::from_fn(m, m, |i, j| {
        let (a, b) = (i.min(j), i.max(j));
        match b - a {
            0 => pen.t0[a],
            1 => pen.t1[a],
            _ => 0.0,
        }
    });
    (p, t)
}

/// Every mode (or the lowest `count`), lowest load first.
pub fn analysis(
    lengths: &[f64],
    stiffness: &[f64],
    count: Option<usize>,
) -> Result<BucklingAnalysis> {
    crate::chain::validate(lengths, stiffness)?;
    let n = lengths.len();
    let m = n - 1;
    // P, T, the two triangular solves, the eigenvectors and y: six m x m matrices. Probed
    // at once so that a chain too long for them is an error, not an abort.
    let cells = m
        .checked_mul(m)
        .and_then(|c| c.checked_mul(6))
        .unwrap_or(usize::MAX / 8);
    drop(alloc::try_with_capacity::<f64>(
        "the dense pencil (use method=\"banded\")",
        n,
        cells,
    )?);
    cancel::check()?;
    let (p, t) = dense_pencil(lengths, stiffness);
    let chol = t
        .cholesky()
        .ok_or_else(|| breakdown("the Cholesky factorisation of T", n))?;
    let l = chol.l();
    let x = l
        .solve_lower_triangular(&p)
        .ok_or_else(|| breakdown("a triangular solve", n))?;
    let mut c = l
        .solve_lower_triangular(&x.transpose())
        .ok_or_else(|| breakdown("a triangular solve", n))?;
    // Symmetrise round-off.
    for i in 0..m {
        for j in (i + 1)..m {
            let v = 0.5 * (c[(i, j)] + c[(j, i)]);
            c[(i, j)] = v;
            c[(j, i)] = v;
        }
    }
    cancel::check()?;
    let eig = SymmetricEigen::try_new(c, f64::EPSILON, MAX_SWEEPS)
        .ok_or_else(|| no_convergence("the symmetric eigensolver", n))?;
    cancel::check()?;
    let z = eig.eigenvectors;
    let y_all = l
        .transpose()
        .solve_upper_triangular(&z)
        .ok_or_else(|| breakdown("a triangular solve", n))?;
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let zeros = passive_count(stiffness).saturating_sub(1);
    let mut loads: Vec<(f64, usize)> = order
        .iter()
        .enumerate()
        .map(|(rank, &idx)| {
            if rank < zeros {
                return (0.0, idx);
            }
            let y: Vec<f64> = y_all.column(idx).iter().copied().collect();
            let (num, den) = rayleigh_parts(lengths, stiffness, &y);
            let rq = if den > 0.0 { num / den } else { f64::NAN };
            let v = if rq.is_finite() {
                rq
            } else {
                eig.eigenvalues[idx]
            };
            (v.max(0.0), idx)
        })
        .collect();
    loads.sort_by(|a, b| a.0.total_cmp(&b.0));
    if loads.iter().any(|(v, _)| !v.is_finite()) {
        return Err(breakdown("the Rayleigh refinement (non-finite load)", n));
    }
    let take = count.unwrap_or(m).min(m);
    let mut q = vec![0.0; n];
    let modes: Vec<Mode> = loads[..take]
        .iter()
        .enumerate()
        .map(|(rank, &(load, idx))| {
            let y: Vec<f64> = y_all.column(idx).iter().copied().collect();
            joint_angles(lengths, &y, &mut q);
            make_mode(lengths, stiffness, q.clone(), None, load, rank == 0)
        })
        .collect();
    Ok(BucklingAnalysis {
        critical_force: loads[0].0,
        modes,
        eigenvalues: None,
        method: Method::Dense,
    })
}
