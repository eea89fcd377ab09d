//! Null space of the tip Jacobian, the reduced Hessian `Z^T H Z` and its inertia: the
//! stability of an equilibrium under displacement control (docs/theory.md §3).

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector2};

use super::kkt::dense_zeros;
use super::{tscale, Kind};
use crate::chain::Chain;
use crate::error::Result;
use crate::kinematics::LinkSums;

/// Relative tolerance of the inertia: eigenvalues within `1e-9 tscale` of zero are "zero".
pub const INERTIA_TOL: f64 = 1e-9;

/// Orthonormal basis (columns) of the null space of `J` (2 x n), rank decided against
/// `1e-10 sum L` like a rank-revealing SVD. Dense (`n^2` entries: checked allocation).
pub fn null_basis(sums: &LinkSums, sum_l: f64) -> Result<DMatrix<f64>> {
    let n = sums.sx.len();
    // J^T columns: a = -Sy, b = Sx
    let a = DVector::from_iterator(n, sums.sy.iter().map(|v| -v));
    let b = DVector::from_column_slice(&sums.sx);
    let (aa, ab, bb) = (a.dot(&a), a.dot(&b), b.dot(&b));
    // singular values of J are sqrt of the eigenvalues of J J^T
    let tr = aa + bb;
    let det = aa * bb - ab * ab;
    let disc = (0.25 * (aa - bb) * (aa - bb) + ab * ab).sqrt();
    let l1 = 0.5 * tr + disc;
    let l2 = (det / l1.max(1e-300)).max(0.0);
    let thr = 1e-10 * sum_l.max(1e-300);
    let rank = (l1.sqrt() > thr) as usize + (l2.sqrt() > thr) as usize;
    let identity = || -> Result<DMatrix<f64>> {
        let mut m = dense_zeros("the null space of the tip Jacobian", n, n, n)?;
        m.fill_diagonal(1.0);
        Ok(m)
    };
    let basis: DMatrix<f64> = match rank {
        0 => return identity(),
        1 => {
            // dominant right singular vector: J^T u1 with u1 the top eigenvector of J J^T
            let u = if ab != 0.0 {
                Vector2::new(l1 - bb, ab).normalize()
            } else if aa >= bb {
                Vector2::new(1.0, 0.0)
            } else {
                Vector2::new(0.0, 1.0)
            };
            let v = &a * u.x + &b * u.y;
            DMatrix::from_column_slice(n, 1, v.as_slice())
        }
        _ => {
            let mut m = DMatrix::zeros(n, 2);
            m.set_column(0, &a);
            m.set_column(1, &b);
            m
        }
    };
    if rank >= n {
        return Ok(DMatrix::zeros(n, 0));
    }
    // full Q of the QR of the range basis; its last n - rank columns span the null space
    let qr = basis.qr();
    let mut qt = identity()?;
    qr.q_tr_mul(&mut qt);
    Ok(qt.transpose().columns(rank, n - rank).into_owned())
}

/// `(Z^T H Z, Z)` at `(q, F)`.
pub fn reduced_hessian(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let sums = LinkSums::new(chain.lengths(), q);
    let z = null_basis(&sums, chain.total_length())?;
    let h = hessian_from(chain, &sums, f)?;
    let hz = &h * &z;
    Ok((z.transpose() * hz, z))
}

/// The Lagrangian Hessian `H = K - fx d2x/dq2 - fy d2y/dq2` (dense, `n^2` entries: checked
/// allocation).
pub(crate) fn hessian_from(
    chain: &Chain,
    sums: &LinkSums,
    f: Vector2<f64>,
) -> Result<DMatrix<f64>> {
    let n = chain.n();
    let k = chain.stiffness();
    let mut h = dense_zeros("the Hessian of the energy", n, n, n)?;
    for j in 0..n {
        for i in 0..n {
            let mx = i.max(j);
            h[(i, j)] = f.x * sums.sx[mx] + f.y * sums.sy[mx];
        }
        h[(j, j)] += k[j];
    }
    Ok(h)
}

/// Kind from the eigenvalues of `Z^T H Z` (`n == 2`: `Min`), the lowest eigenvalue and the
/// direction `Z w` of its eigenvector (zeros when there is no free motion).
pub fn classify(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<(Kind, f64, Vec<f64>)> {
    let n = chain.n();
    if n == 2 {
        return Ok((Kind::Min, f64::INFINITY, vec![0.0; n]));
    }
    let (hr, z) = reduced_hessian(chain, q, f)?;
    if z.ncols() == 0 {
        return Ok((Kind::Min, f64::INFINITY, vec![0.0; n]));
    }
    let tol = INERTIA_TOL * tscale(chain, f);
    let Some(eig) = SymmetricEigen::try_new(hr, 1e-15, 10_000) else {
        return Ok((Kind::Saddle, f64::NAN, vec![0.0; n]));
    };
    let mut imin = 0;
    for i in 0..eig.eigenvalues.len() {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
    }
    let w = eig.eigenvalues[imin];
    let kind = if eig.eigenvalues.iter().all(|&v| v > tol) {
        Kind::Min
    } else if eig.eigenvalues.iter().all(|&v| v < -tol) {
        Kind::Max
    } else {
        Kind::Saddle
    };
    let dir = &z * eig.eigenvectors.column(imin);
    Ok((kind, w, dir.iter().copied().collect()))
}

/// True when `Z^T H Z - tol I` has a Cholesky factor (all eigenvalues `> tol`): the cheap
/// stability test used along curves. Same answer as `classify(..).0 == Min`.
pub fn is_min(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<bool> {
    if chain.n() == 2 {
        return Ok(true);
    }
    let (mut hr, z) = reduced_hessian(chain, q, f)?;
    if z.ncols() == 0 {
        return Ok(true);
    }
    let tol = INERTIA_TOL * tscale(chain, f);
    for i in 0..hr.nrows() {
        hr[(i, i)] -= tol;
    }
    Ok(hr.cholesky().is_some())
}
