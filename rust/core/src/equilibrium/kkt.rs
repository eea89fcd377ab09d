//! Newton on the KKT system of the displacement-controlled problem and its sensitivities.
//!
//! Unknowns `(q, F)`; residual `r = [k (q - q0) - J^T F ; tip(q) - target]`; Jacobian
//! `M = [[H, -J^T], [J, 0]]` with `H = K - fx d2x/dq2 - fy d2y/dq2` (docs/theory.md §3). Differentiating
//! the system with respect to the target gives `M [dq; dF] = [0; I]`: the tangent of a branch
//! and the tip stiffness `dF / d tip`.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

use super::tscale;
use crate::alloc::{try_filled, try_zeros_2d};
use crate::chain::Chain;
use crate::error::Result;
use crate::kinematics::LinkSums;

/// A `rows x cols` zero matrix for a chain of `n` links, allocated through
/// [`crate::alloc::try_zeros_2d`]: [`crate::Error::OutOfMemory`] (naming `what`, `n` and the
/// bytes) instead of an abort when it cannot be allocated.
pub(crate) fn dense_zeros(
    what: &'static str,
    n: usize,
    rows: usize,
    cols: usize,
) -> Result<DMatrix<f64>> {
    Ok(DMatrix::from_vec(
        rows,
        cols,
        try_zeros_2d(what, n, rows, cols)?,
    ))
}

/// Relative tolerance of converged KKT residuals (torques vs `tscale`, tip vs `sum L`).
pub const KKT_TOL: f64 = 1e-12;

/// The KKT matrix `[[H, -J^T], [J, 0]]` at `(q, F)` (dense, `(n + 2)^2` entries:
/// [`crate::Error::OutOfMemory`] when it cannot be allocated).
pub fn kkt_matrix(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<DMatrix<f64>> {
    let sums = LinkSums::new(chain.lengths(), q);
    kkt_matrix_from(chain, &sums, f)
}

pub(crate) fn kkt_matrix_from(
    chain: &Chain,
    sums: &LinkSums,
    f: Vector2<f64>,
) -> Result<DMatrix<f64>> {
    let n = chain.n();
    let k = chain.stiffness();
    let mut m = dense_zeros("the KKT matrix", n, n + 2, n + 2)?;
    for j in 0..n {
        for i in 0..n {
            let mx = i.max(j);
            m[(i, j)] = f.x * sums.sx[mx] + f.y * sums.sy[mx];
        }
        m[(j, j)] += k[j];
        // -J^T: J[0,i] = -Sy_i, J[1,i] = Sx_i
        m[(j, n)] = sums.sy[j];
        m[(j, n + 1)] = -sums.sx[j];
        m[(n, j)] = -sums.sy[j];
        m[(n + 1, j)] = sums.sx[j];
    }
    Ok(m)
}

/// Residual `[k (q - q0) - J^T F ; tip(q) - target]` and its two norms (torque, tip).
fn residual(
    chain: &Chain,
    sums: &LinkSums,
    q: &[f64],
    f: Vector2<f64>,
    target: Vector2<f64>,
) -> (DVector<f64>, f64, f64) {
    let n = chain.n();
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    let mut r = DVector::zeros(n + 2);
    let mut n1 = 0.0;
    for i in 0..n {
        let v = k[i] * (q[i] - q0[i]) - (-sums.sy[i] * f.x + sums.sx[i] * f.y);
        r[i] = v;
        n1 += v * v;
    }
    r[n] = sums.sx[0] - target.x;
    r[n + 1] = sums.sy[0] - target.y;
    let n2 = r[n].hypot(r[n + 1]);
    (r, n1.sqrt(), n2)
}

/// Solves `m x = b` by LU, falling back to least squares (SVD) when singular.
pub(crate) fn solve(m: &DMatrix<f64>, b: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    if let Some(x) = m.clone().lu().solve(b) {
        if x.iter().all(|v| v.is_finite()) {
            return Some(x);
        }
    }
    // nalgebra's SVD panics on a NaN singular value: no solution of a non-finite system
    if !m.iter().chain(b.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let svd = m.clone().try_svd(true, true, 1e-15, 200)?;
    let smax = svd.singular_values.max();
    let x = svd.solve(b, 1e-15 * smax.max(1e-300)).ok()?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Newton on the KKT system from `(q, F)` towards `target`: at most `maxit` iterations, the
/// angle part of a step capped at 0.5 rad. `None` unless both residual norms fall below
/// [`KKT_TOL`] (relative): an unconverged state is never returned. `Err` only when the KKT
/// matrix cannot be allocated (or on cancellation).
pub fn newton(
    chain: &Chain,
    target: Vector2<f64>,
    q: &[f64],
    f: Vector2<f64>,
    maxit: usize,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let n = chain.n();
    let sum_l = chain.total_length();
    let mut q = q.to_vec();
    let mut f = f;
    for _ in 0..maxit {
        let sums = LinkSums::new(chain.lengths(), &q);
        let (r, n1, n2) = residual(chain, &sums, &q, f, target);
        let ts = tscale(chain, f) + 1e-300;
        if n1 <= KKT_TOL * ts && n2 <= KKT_TOL * sum_l {
            return Ok(Some((q, f)));
        }
        if !(q.iter().all(|v| v.is_finite()) && f.x.is_finite() && f.y.is_finite()) {
            return Ok(None);
        }
        let m = kkt_matrix_from(chain, &sums, f)?;
        let rhs = DMatrix::from_column_slice(n + 2, 1, (-r).as_slice());
        let Some(mut step) = solve(&m, &rhs) else {
            return Ok(None);
        };
        let big = (0..n).fold(0.0f64, |a, i| a.max(step[i].abs()));
        if big > 0.5 {
            step *= 0.5 / big;
        }
        for i in 0..n {
            q[i] += step[i];
        }
        f += Vector2::new(step[n], step[n + 1]);
    }
    let sums = LinkSums::new(chain.lengths(), &q);
    let (_, n1, n2) = residual(chain, &sums, &q, f, target);
    let ts = tscale(chain, f) + 1e-300;
    Ok((n1 <= KKT_TOL * ts && n2 <= KKT_TOL * sum_l).then_some((q, f)))
}

/// Least-squares tip force of a configuration, `argmin |k (q - q0) - J^T F|`.
pub(crate) fn lsq_force(chain: &Chain, sums: &LinkSums, q: &[f64]) -> Vector2<f64> {
    let n = chain.n();
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    // normal equations J J^T F = J tau, solved by a guarded 2x2 pseudo-inverse
    let (mut a, mut b, mut c, mut g0, mut g1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let j0 = -sums.sy[i];
        let j1 = sums.sx[i];
        let t = k[i] * (q[i] - q0[i]);
        a += j0 * j0;
        b += j0 * j1;
        c += j1 * j1;
        g0 += j0 * t;
        g1 += j1 * t;
    }
    let m = Matrix2::new(a, b, b, c);
    let g = Vector2::new(g0, g1);
    if !m.iter().all(|v| v.is_finite()) {
        return Vector2::zeros();
    }
    match m.try_svd(true, true, 1e-15, 100) {
        Some(svd) => {
            let smax = svd.singular_values.max();
            svd.solve(&g, 1e-20 * smax.max(1e-300))
                .unwrap_or_else(|_| Vector2::zeros())
        }
        None => Vector2::zeros(),
    }
}

/// Sensitivities of an equilibrium: `dq / d target` (two columns of length n) and
/// `dF / d target` (2 x 2). `None` when the KKT matrix is singular (or numerically so); `Err`
/// when it cannot be allocated.
#[allow(clippy::type_complexity)]
pub(crate) fn sensitivities(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>)>> {
    let n = chain.n();
    let m = kkt_matrix(chain, q, f)?;
    let lu = m.clone().lu();
    let u = lu.u();
    let (mut umin, mut umax) = (f64::INFINITY, 0.0f64);
    for i in 0..n + 2 {
        let v = u[(i, i)].abs();
        umin = umin.min(v);
        umax = umax.max(v);
    }
    if !(umin.is_finite() && umax > 0.0) || umin <= 1e-13 * umax {
        return Ok(None);
    }
    let mut rhs = DMatrix::zeros(n + 2, 2);
    rhs[(n, 0)] = 1.0;
    rhs[(n + 1, 1)] = 1.0;
    let Some(x) = lu.solve(&rhs) else {
        return Ok(None);
    };
    if !x.iter().all(|v| v.is_finite()) {
        return Ok(None);
    }
    let column = |c: usize| x.column(c).rows(0, n).iter().copied().collect();
    let df = Matrix2::new(x[(n, 0)], x[(n, 1)], x[(n + 1, 0)], x[(n + 1, 1)]);
    Ok(Some(([column(0), column(1)], df)))
}

/// `dF / d tip` at `(q, F)`, NaN where the KKT matrix is singular.
pub(crate) fn kkt_stiffness(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<Matrix2<f64>> {
    Ok(sensitivities(chain, q, f)?
        .map(|(_, df)| df)
        .unwrap_or_else(|| Matrix2::from_element(f64::NAN)))
}

/// Tip stiffness `dF / d tip` (2 x 2; rows `fx, fy`, columns `x, y`) of the chain at angles `q`
/// under the tip force `(fx, fy)`, from `[[H, -J^T], [J, 0]] [dq; dF] = [0; I]` (valid with
/// passive joints). NaN entries where the KKT matrix is singular (e.g. a straight chain).
/// `d axial_load / d dx` at fixed `dy` is entry `(0, 0)`.
pub fn tip_stiffness(chain: &Chain, q: &[f64], fx: f64, fy: f64) -> Result<Matrix2<f64>> {
    chain.check_angles("angles", q)?;
    super::check_finite("fx", fx)?;
    super::check_finite("fy", fy)?;
    super::bordered::kkt_stiffness(chain, q, Vector2::new(fx, fy))
}

/// Solves `M [dq; dF] = [r; g]` with the dense KKT matrix at `(q, F)` (LU, least squares
/// when singular); `None` when there is no finite solution.
pub(crate) fn kkt_solve(
    chain: &Chain,
    (q, f): (&[f64], Vector2<f64>),
    (r, g): (&[f64], Vector2<f64>),
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let n = chain.n();
    let m = kkt_matrix(chain, q, f)?;
    let rhs = DMatrix::from_iterator(n + 2, 1, r.iter().copied().chain([g.x, g.y]));
    Ok(solve(&m, &rhs).map(|x| {
        (
            x.rows(0, n).iter().copied().collect(),
            Vector2::new(x[n], x[n + 1]),
        )
    }))
}

/// The second variation `D^2 R(q, F)[v, v]` of the KKT residual
/// `R = [k (q - q0) - J^T F ; tip(q) - target]` in the direction `v = (a, b)` (`a` angles,
/// `b` force), O(n). With `phi_j = a_1 + ... + a_j` and the link projections
/// `c_j = L_j cos theta_j`, `s_j = L_j sin theta_j`, the suffix sums
/// `A_i = sum_{j>=i} s_j phi_j^2`, `B_i = sum_{j>=i} c_j phi_j^2`, `C_i = sum_{j>=i} c_j phi_j`,
/// `E_i = sum_{j>=i} s_j phi_j` give
///
/// ```text
/// D^2 R_i   = -fx A_i + fy B_i + 2 bx C_i + 2 by E_i     (i = 1..n; J^T F is linear in F)
/// D^2 tip   = (-B_1, -A_1)
/// ```
///
/// Along a branch `R(u(t), t) = 0` with `u' = M^-1 [0; e]`, `M u'' = -D^2 R[u', u']`.
pub(crate) fn second_variation(
    chain: &Chain,
    (q, f): (&[f64], Vector2<f64>),
    (a, b): (&[f64], Vector2<f64>),
) -> Result<(Vec<f64>, Vector2<f64>)> {
    let n = chain.n();
    let what = "the link projections";
    let (mut c, mut s) = (try_filled(what, n, n, 0.0)?, try_filled(what, n, n, 0.0)?);
    let mut th = 0.0f64;
    for j in 0..n {
        th += q[j];
        let (sn, cs) = th.sin_cos();
        c[j] = chain.lengths()[j] * cs;
        s[j] = chain.lengths()[j] * sn;
    }
    second_variation_of(&c, &s, f, (a, b))
}

/// [`second_variation`] from the link projections `c_j = L_j cos theta_j`,
/// `s_j = L_j sin theta_j`.
pub(crate) fn second_variation_of(
    c: &[f64],
    s: &[f64],
    f: Vector2<f64>,
    (a, b): (&[f64], Vector2<f64>),
) -> Result<(Vec<f64>, Vector2<f64>)> {
    let n = c.len();
    let mut w = try_filled("the second variation of the KKT residual", n, n, 0.0)?;
    // phi_j is a prefix sum, A..E suffix sums: phi first, then one backward pass
    let mut phi = try_filled("the second variation of the KKT residual", n, n, 0.0)?;
    let mut acc = 0.0f64;
    for (p, &aj) in phi.iter_mut().zip(a) {
        acc += aj;
        *p = acc;
    }
    let (mut sa, mut sb, mut sc, mut se) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in (0..n).rev() {
        let (p, cj, sj) = (phi[i], c[i], s[i]);
        sa += sj * p * p;
        sb += cj * p * p;
        sc += cj * p;
        se += sj * p;
        w[i] = -f.x * sa + f.y * sb + 2.0 * b.x * sc + 2.0 * b.y * se;
    }
    Ok((w, Vector2::new(-sb, -sa)))
}

/// Follows the equilibrium `(q, F)` at the target `t0` along the straight target path
/// `t0 -> t1` by continuation with the dense kernels ([`super::continuation::trace`]).
pub(crate) fn trace(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
    t0: Vector2<f64>,
    t1: Vector2<f64>,
    hmax: f64,
    hmin: f64,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    super::continuation::trace(
        super::kernels::Kernels::Dense,
        chain,
        q,
        f,
        None,
        t0,
        t1,
        hmax,
        hmin,
    )
}
