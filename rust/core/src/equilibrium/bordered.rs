//! The KKT system in absolute link angles: a tridiagonal matrix bordered by two rows and
//! columns, solved and classified in O(n).
//!
//! In absolute angles `theta_j = q_1 + ... + q_j` the strain energy
//! `E = 1/2 sum_j k_j (theta_j - theta_{j-1} - q0_j)^2` has the tridiagonal Hessian
//! `K_theta` (`d_j = k_j + k_{j+1}`, `e_j = -k_{j+1}`), and the load part of the Lagrangian
//! `-F . tip` is diagonal: `d2/dtheta_j^2 (-fx x - fy y) = fx L_j cos theta_j + fy L_j sin theta_j`.
//! The tip Jacobian has the two dense rows `dx/dtheta_j = -L_j sin theta_j`,
//! `dy/dtheta_j = L_j cos theta_j`. So the symmetric KKT matrix
//!
//! ```text
//! M = [[T, J^T], [J, 0]],   T = K_theta + diag(fx L cos theta + fy L sin theta) - sigma G
//! ```
//!
//! is a tridiagonal `T` bordered by `J`. With `Y = T^-1 J^T` (two tridiagonal solves) and the
//! 2 x 2 Schur complement `S = J Y`, `M [x; nu] = [r; g]` is `nu = S^-1 (J T^-1 r - g)`,
//! `x = T^-1 r - Y nu`: O(n) per Newton step.
//!
//! Stability. `G = D^T D` (`q = D theta`) is the metric of the relative angles: the pencil
//! `(Z^T T Z, Z^T G Z)` on the null space of `J` has the eigenvalues of the reduced Hessian
//! `Z_q^T H_q Z_q - sigma` in relative angles with an orthonormal `Z_q`. By Haynsworth's
//! inertia additivity `In(M) = In(T) + In(-S)`, and `In(M) = In(Z^T T Z) + (r, r, 0)` for a
//! Jacobian of rank `r`, so the number of eigenvalues of the reduced Hessian below `sigma` is
//! `neg(T) + pos(S) - r`, read off the pivot signs of the `LDL^T` of `T` (Sylvester) and the
//! 2 x 2 `S`.
//!
//! Zero pivots. Passive joints (`k_i = 0`) make `K_theta` singular, so `T` may be singular
//! while `M` is not. A pivot below `1e-4` of its row's size is replaced by one of the row's
//! size (the factor is then that of `T_eps = T + U D U^T`, `U` the unit columns of the
//! replaced pivots, `D` the changes), and the change is undone exactly: solves by Woodbury,
//! `M^-1 = M_eps^-1 + W C^-1 W^T` with `W = M_eps^-1 U`, `C = D^-1 - U^T W`; inertia by
//! Haynsworth on `[[M_eps, U], [U^T, D^-1]]`: `In(M) = In(M_eps) + In(C) - In(D)`. Two steps
//! of iterative refinement against the true `T` polish the solve.
// The kernels index several arrays of the same length in one loop, as the equations do;
// `!(x >= y)` is deliberate: it is also true for NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};

use super::{kkt::KKT_TOL, pool, reduced::INERTIA_TOL, tscale, Equilibrium, Kind};
use crate::chain::Chain;
use crate::error::Result;
use crate::kinematics::energy;
use crate::norms::{max_abs, max_entry};
use crate::shape::equilibrium_label;

const WHAT: &str = "a bordered KKT buffer";

pub(crate) fn zeros(n: usize) -> Result<Vec<f64>> {
    let mut v = pool::take(WHAT, n)?;
    v.resize(n, 0.0);
    Ok(v)
}

/// `n` values of `values` (exactly `n` of them), in a buffer from [`pool::take`] written
/// once (no zero fill first).
fn filled(n: usize, values: impl Iterator<Item = f64>) -> Result<Vec<f64>> {
    let mut v = pool::take(WHAT, n)?;
    v.extend(values.take(n));
    Ok(v)
}

/// Gives the buffer of a shared vector back to the pool where it is the last owner.
fn give_shared(v: &mut Arc<Vec<f64>>) {
    if let Some(v) = Arc::get_mut(v) {
        pool::give(std::mem::take(v));
    }
}

/// Link projections at the angles `q`: `c_j = L_j cos theta_j`, `s_j = L_j sin theta_j` and
/// the suffix sums `Sx_i = sum_{j>=i} c_j`, `Sy_i = sum_{j>=i} s_j` (relative-angle Jacobian).
pub struct Links {
    /// Shared with the factorizations made from these projections (the rows of `J`).
    pub c: Arc<Vec<f64>>,
    pub s: Arc<Vec<f64>>,
    pub sx: Vec<f64>,
    pub sy: Vec<f64>,
    /// `J J^T` of the relative-angle Jacobian: `(sum Sy^2, -sum Sy Sx, sum Sx^2)`.
    jjt: (f64, f64, f64),
}

impl Links {
    pub fn new(lengths: &[f64], q: &[f64]) -> Result<Links> {
        let n = lengths.len();
        // the absolute angles, in sx until the suffix sums overwrite them
        let mut th = 0.0;
        let mut sx = filled(
            n,
            q.iter().map(|&qj| {
                th += qj;
                th
            }),
        )?;
        let (mut c, mut s) = (zeros(n)?, zeros(n)?);
        super::sincos::projections(lengths, &sx, &mut c, &mut s);
        // the suffix sums of s, from the end, in place
        let mut ay = 0.0;
        let mut sy = filled(
            n,
            s.iter().rev().map(|&v| {
                ay += v;
                ay
            }),
        )?;
        sy.reverse();
        let mut ax = 0.0;
        let (mut aa, mut ab, mut bb) = (0.0, 0.0, 0.0);
        for j in (0..n).rev() {
            ax += c[j];
            sx[j] = ax;
            aa += sy[j] * sy[j];
            ab -= sy[j] * ax;
            bb += ax * ax;
        }
        Ok(Links {
            c: Arc::new(c),
            s: Arc::new(s),
            sx,
            sy,
            jjt: (aa, ab, bb),
        })
    }
    pub fn tip(&self) -> Vector2<f64> {
        Vector2::new(self.sx[0], self.sy[0])
    }
    /// Rank of the relative-angle Jacobian `[[-Sy], [Sx]]`, decided against `1e-10 sum L` on
    /// its singular values (the same rule as the dense null basis).
    fn rank(&self, sum_l: f64) -> usize {
        let (aa, ab, bb) = self.jjt;
        let disc = (0.25 * (aa - bb) * (aa - bb) + ab * ab).sqrt();
        let l1 = 0.5 * (aa + bb) + disc;
        let l2 = ((aa * bb - ab * ab) / l1.max(1e-300)).max(0.0);
        let thr = 1e-10 * sum_l.max(1e-300);
        (l1.sqrt() > thr) as usize + (l2.sqrt() > thr) as usize
    }
}

impl Drop for Links {
    fn drop(&mut self) {
        give_shared(&mut self.c);
        give_shared(&mut self.s);
        pool::give(std::mem::take(&mut self.sx));
        pool::give(std::mem::take(&mut self.sy));
    }
}

/// Spring torques `tau_i = k_i (q_i - q0_i)` and the relative-angle residual
/// `r_i = tau_i - (-Sy_i fx + Sx_i fy)` (the gradient of the Lagrangian in `q`).
fn q_residual(chain: &Chain, lk: &Links, q: &[f64], f: Vector2<f64>) -> Result<Vec<f64>> {
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    let r = (0..q.len()).map(|i| k[i] * (q[i] - q0[i]) - (-lk.sy[i] * f.x + lk.sx[i] * f.y));
    filled(q.len(), r)
}

/// `theta`-gradient from the `q`-gradient: `g_theta_j = g_q_j - g_q_{j+1}` (`q = D theta`).
fn to_theta_gradient(gq: &[f64]) -> Result<Vec<f64>> {
    let n = gq.len();
    filled(
        n,
        (0..n).map(|j| gq[j] - if j + 1 < n { gq[j + 1] } else { 0.0 }),
    )
}

/// `q`-increment of a `theta`-increment: `dq_j = dtheta_j - dtheta_{j-1}`.
pub(crate) fn to_q(dth: &[f64]) -> Result<Vec<f64>> {
    let mut prev = 0.0;
    filled(
        dth.len(),
        dth.iter().map(|&v| {
            let d = v - prev;
            prev = v;
            d
        }),
    )
}

/// Every entry finite (no early exit, so that the loop vectorises).
fn all_finite(v: &[f64]) -> bool {
    !v.iter().fold(false, |bad, x| bad | !x.is_finite())
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The guarded `LDL^T` of `T = K_theta + diag(fx c + fy s) - sigma G` and the bordered solve.
pub struct Bordered {
    /// Diagonal and off-diagonal of `T`, kept only where pivots were replaced (for the
    /// refinement's residual); empty otherwise.
    d: Vec<f64>,
    e: Vec<f64>,
    /// Inverse pivots `1 / p_j` of the guarded `LDL^T`.
    ipiv: Vec<f64>,
    l: Vec<f64>,
    /// Rows of `J` (theta): `a = -s` (x), `b = c` (y), as the link projections `s`, `c`.
    sin_l: Arc<Vec<f64>>,
    cos_l: Arc<Vec<f64>>,
    ya: Vec<f64>,
    yb: Vec<f64>,
    s: Matrix2<f64>,
    s_inv: Option<Matrix2<f64>>,
    /// Replaced pivots `(j, delta_j)`: the factor is that of `T_eps = T + sum delta_j e_j e_j^T`.
    fixes: Vec<(usize, f64)>,
    /// `M_eps^-1 [e_j; 0]` per replaced pivot and the LU of the capacitance
    /// `C = D^-1 - U^T M_eps^-1 U` (Woodbury), with the inertia correction it implies.
    w: Vec<(Vec<f64>, Vector2<f64>)>,
    cap: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    cap_neg: usize,
    d_neg: usize,
    neg_t: usize,
    rank: usize,
}

/// Number of positive eigenvalues of the symmetric 2 x 2 Schur complement `S` (those below
/// `1e-13 max |S|` count as zero; a negative determinant with a Jacobian of rank 2: one).
fn positive_eigenvalues(s: &Matrix2<f64>, rank: usize) -> usize {
    let big = max_abs(s.as_slice());
    let tr = s[(0, 0)] + s[(1, 1)];
    let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
    let disc = (0.25 * (s[(0, 0)] - s[(1, 1)]).powi(2) + s[(0, 1)] * s[(1, 0)])
        .max(0.0)
        .sqrt();
    let (l1, l2) = (0.5 * tr + disc, 0.5 * tr - disc);
    let zero = 1e-13 * big;
    if det < 0.0 && rank == 2 {
        1
    } else {
        (l1 > zero) as usize + (l2 > zero) as usize
    }
}

/// [`Bordered::reduced_negative`] in one pass and no storage, where no pivot needs
/// replacing: the pivots `p_j` of `T - sigma G`, the forward substitution
/// `z = L^-1 [a b]` of the Jacobian's columns and the Schur complement
/// `S = J T^-1 J^T = z^T D^-1 z`. `None` where the guarded factorization would replace a
/// pivot (the caller then factors in full).
fn reduced_negative_unguarded(
    chain: &Chain,
    lk: &Links,
    f: Vector2<f64>,
    sigma: f64,
) -> Option<usize> {
    let n = chain.n();
    let k = chain.stiffness();
    let last = n.saturating_sub(1);
    let (mut lp, mut ep) = (0.0f64, 0.0f64);
    let (mut za, mut zb) = (0.0f64, 0.0f64);
    let (mut saa, mut sab, mut sbb) = (0.0f64, 0.0f64, 0.0f64);
    let (mut neg, mut scale, mut min_row) = (0usize, 0.0f64, f64::INFINITY);
    for j in 0..n {
        let inner = j < last;
        let kn = if inner { k[j + 1] } else { 0.0 };
        let gjj = if inner { 2.0 } else { 1.0 };
        let d = k[j] + kn + f.x * lk.c[j] + f.y * lk.s[j] - sigma * gjj;
        let en = if inner { -kn + sigma } else { 0.0 };
        scale = scale.max(d.abs()).max(en.abs());
        let p = d - ep * lp;
        let row = d.abs() + ep.abs() + en.abs();
        min_row = min_row.min(row);
        let rel = if inner { 1e-4 } else { 1e-13 };
        if !(p.abs() >= rel * row) {
            return None;
        }
        neg += (p < 0.0) as usize;
        let ip = 1.0 / p;
        za = -lk.s[j] - lp * za;
        zb = lk.c[j] - lp * zb;
        saa += za * za * ip;
        sab += za * zb * ip;
        sbb += zb * zb * ip;
        lp = en * ip;
        ep = en;
    }
    // the guarded factorization floors each row at 1e-14 of the largest entry
    if !(min_row >= 1e-14 * scale.max(1e-300)) {
        return None;
    }
    let rank = lk.rank(chain.total_length());
    let s = Matrix2::new(saa, sab, sab, sbb);
    Some((neg + positive_eigenvalues(&s, rank)).saturating_sub(rank))
}

/// The entries of `T` in row `j`: `d_j = k_j + k_{j+1} + fx c_j + fy s_j - sigma G_jj` and
/// `e_j = -k_{j+1} + sigma` (`e` of the last row: 0).
#[inline(always)]
fn t_entries(
    k: &[f64],
    (c, s): (&[f64], &[f64]),
    f: Vector2<f64>,
    sigma: f64,
    j: usize,
) -> (f64, f64) {
    let inner = j + 1 < k.len();
    let kn = if inner { k[j + 1] } else { 0.0 };
    let gjj = if inner { 2.0 } else { 1.0 };
    let dj = k[j] + kn + f.x * c[j] + f.y * s[j] - sigma * gjj;
    (dj, if inner { sigma - kn } else { 0.0 })
}

impl Drop for Bordered {
    fn drop(&mut self) {
        for v in [
            &mut self.d,
            &mut self.e,
            &mut self.ipiv,
            &mut self.l,
            &mut self.ya,
            &mut self.yb,
        ] {
            pool::give(std::mem::take(v));
        }
        give_shared(&mut self.sin_l);
        give_shared(&mut self.cos_l);
    }
}

/// Most replaced pivots handled exactly (each is a passive joint or a pivot through zero;
/// a non-singular KKT matrix has at most two in exact arithmetic).
const MAX_FIXES: usize = 16;

impl Bordered {
    /// Factors `M` at the angles `q` under the force `f`, with the metric shift `sigma`.
    pub fn new(chain: &Chain, lk: &Links, f: Vector2<f64>, sigma: f64) -> Result<Bordered> {
        let n = chain.n();
        let k = chain.stiffness();
        let last = n.saturating_sub(1);
        let buffer = |len: usize| pool::take(WHAT, len);
        // the entries of T, stored only where pivots are replaced (the refinement's residual
        // needs them)
        let (c, s) = (&lk.c[..], &lk.s[..]);
        let entry = |j: usize| t_entries(k, (c, s), f, sigma, j);
        let scale = (0..n)
            .map(entry)
            .fold(0.0f64, |m, (dj, ej)| m.max(dj.abs()).max(ej.abs()))
            .max(1e-300);
        let (sin_l, cos_l) = (Arc::clone(&lk.s), Arc::clone(&lk.c));
        // the guarded LDL^T of T and, in the same pass, the forward substitution of the two
        // columns of J^T: z_j = r_j - l_{j-1} z_{j-1}
        let (mut piv, mut l) = (buffer(n)?, buffer(last)?);
        let (mut ya, mut yb) = (buffer(n)?, buffer(n)?);
        let mut fixes = Vec::new();
        let mut neg_t = 0;
        let (mut za, mut zb) = (0.0, 0.0);
        let mut ep = 0.0;
        for j in 0..n {
            let lp = if j > 0 { l[j - 1] } else { 0.0 };
            let (dj, en) = entry(j);
            let mut p = dj - ep * lp;
            let row = (dj.abs() + ep.abs() + en.abs()).max(1e-14 * scale);
            // an inner pivot below 1e-4 of its row would amplify round-off in the pivots
            // after it: replace it by a pivot of the row's size and undo the change exactly
            // (Woodbury) below. The last pivot feeds no other: only a zero one is replaced.
            let rel = if j < last { 1e-4 } else { 1e-13 };
            if !(p.abs() >= rel * row) {
                let pn = if p < 0.0 { -row } else { row };
                fixes.push((j, pn - if p.is_finite() { p } else { 0.0 }));
                p = pn;
            }
            neg_t += (p < 0.0) as usize;
            let ip = 1.0 / p;
            piv.push(ip);
            if j < last {
                l.push(en * ip);
            }
            za = -sin_l[j] - lp * za;
            zb = cos_l[j] - lp * zb;
            ya.push(za);
            yb.push(zb);
            ep = en;
        }
        let (d, e) = if fixes.is_empty() {
            (Vec::new(), Vec::new())
        } else {
            (
                filled(n, (0..n).map(|j| entry(j).0))?,
                filled(last, (0..last).map(|j| entry(j).1))?,
            )
        };
        // back substitution x_j = z_j / p_j - l_j x_{j+1} of both columns, and the Schur
        // complement S = J T^-1 J^T
        let (mut xa, mut xb) = (0.0, 0.0);
        let (mut s_aa, mut s_ab, mut s_ba, mut s_bb) = (0.0, 0.0, 0.0, 0.0);
        for j in (0..n).rev() {
            let lj = if j < last { l[j] } else { 0.0 };
            xa = ya[j] * piv[j] - lj * xa;
            xb = yb[j] * piv[j] - lj * xb;
            ya[j] = xa;
            yb[j] = xb;
            let (aj, bj) = (-sin_l[j], cos_l[j]);
            s_aa += aj * xa;
            s_ab += aj * xb;
            s_ba += bj * xa;
            s_bb += bj * xb;
        }
        let sm = Matrix2::new(s_aa, s_ab, s_ba, s_bb);
        let sm = 0.5 * (sm + sm.transpose());
        let mut m = Bordered {
            d,
            e,
            ipiv: piv,
            l,
            ya,
            yb,
            sin_l,
            cos_l,
            s: sm,
            s_inv: sm.try_inverse().filter(|i| i.iter().all(|v| v.is_finite())),
            fixes,
            w: Vec::new(),
            cap: None,
            cap_neg: 0,
            d_neg: 0,
            neg_t,
            rank: lk.rank(chain.total_length()),
        };
        let r = m.fixes.len();
        if r > 0 && r <= MAX_FIXES {
            let mut w = Vec::with_capacity(r);
            for &(j, _) in &m.fixes {
                let mut ej = zeros(n)?;
                ej[j] = 1.0;
                match m.solve_eps(&ej, Vector2::zeros())? {
                    Some(x) => w.push(x),
                    None => break,
                }
            }
            if w.len() == r {
                let mut c = nalgebra::DMatrix::zeros(r, r);
                for (ia, &(ja, da)) in m.fixes.iter().enumerate() {
                    for (ib, wb) in w.iter().enumerate() {
                        c[(ia, ib)] = -wb.0[ja];
                    }
                    c[(ia, ia)] += 1.0 / da;
                }
                let c = 0.5 * (&c + c.transpose());
                m.d_neg = m.fixes.iter().filter(|x| x.1 < 0.0).count();
                m.cap_neg = nalgebra::SymmetricEigen::try_new(c.clone(), 1e-15, 1000)
                    .map(|e| e.eigenvalues.iter().filter(|&&v| v < 0.0).count())
                    .unwrap_or(0);
                m.cap = Some(c.lu());
                m.w = w;
            }
        }
        Ok(m)
    }

    /// `T_eps^-1 r`: forward `z_j = r_j - l_{j-1} z_{j-1}`, back `x_j = z_j / p_j - l_j x_{j+1}`.
    fn tri_solve(&self, r: &[f64]) -> Result<Vec<f64>> {
        let n = self.ipiv.len();
        let mut prev = 0.0;
        let forward = r
            .iter()
            .zip(std::iter::once(&0.0).chain(&self.l))
            .map(|(&rj, &lj)| {
                prev = rj - lj * prev;
                prev
            });
        let mut z = filled(n, forward)?;
        let mut next = 0.0;
        for j in (0..n).rev() {
            let lj = if j + 1 < n { self.l[j] } else { 0.0 };
            next = z[j] * self.ipiv[j] - lj * next;
            z[j] = next;
        }
        Ok(z)
    }

    /// One solve with `M_eps` (the factor with the replaced pivots).
    fn solve_eps(&self, r: &[f64], g: Vector2<f64>) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
        self.solve_eps_of(r.len(), r.iter().copied(), g)
    }

    /// [`Bordered::solve_eps`] with the right-hand side `r` given by its entries in order:
    /// `w = T_eps^-1 r` (forward and back substitution, `J w` summed in the back
    /// substitution), `nu = S^-1 (J w - g)`, `x = w - Y nu`.
    fn solve_eps_of(
        &self,
        n: usize,
        r: impl Iterator<Item = f64>,
        g: Vector2<f64>,
    ) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
        let Some(si) = self.s_inv else {
            return Ok(None);
        };
        let mut prev = 0.0;
        let forward = r
            .zip(std::iter::once(&0.0).chain(&self.l))
            .map(|(rj, &lj)| {
                prev = rj - lj * prev;
                prev
            });
        let mut w = filled(n, forward)?;
        let (mut next, mut jx, mut jy) = (0.0, 0.0, 0.0);
        for j in (0..n).rev() {
            let lj = if j + 1 < n { self.l[j] } else { 0.0 };
            next = w[j] * self.ipiv[j] - lj * next;
            w[j] = next;
            jx -= self.sin_l[j] * next;
            jy += self.cos_l[j] * next;
        }
        let nu = si * (Vector2::new(jx, jy) - g);
        for j in 0..n {
            w[j] -= self.ya[j] * nu.x + self.yb[j] * nu.y;
        }
        Ok(Some((w, nu)))
    }

    /// The Newton step `M [dq; dF] = -[r_q; e_t]` for the residual `r_q` (relative angles)
    /// and the tip error `e_t`, without forming `D^T r_q`: `dq = D dtheta`, `dF = -nu`.
    /// `None` where pivots were replaced (the caller then solves in full) or `M` is
    /// singular.
    #[allow(clippy::type_complexity)]
    fn newton_step(
        &self,
        rq: &[f64],
        et: Vector2<f64>,
    ) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
        if !self.fixes.is_empty() {
            return Ok(None);
        }
        let n = rq.len();
        let rt = (0..n).map(|j| -(rq[j] - if j + 1 < n { rq[j + 1] } else { 0.0 }));
        let Some((mut w, nu)) = self.solve_eps_of(n, rt, -et)? else {
            return Ok(None);
        };
        if !(all_finite(&w) && nu.x.is_finite() && nu.y.is_finite()) {
            return Ok(None);
        }
        // dq_j = dtheta_j - dtheta_{j-1}, in place
        for j in (1..n).rev() {
            w[j] -= w[j - 1];
        }
        Ok(Some((w, -nu)))
    }

    /// One solve with `M = M_eps - U D U^T` by Woodbury:
    /// `M^-1 b = M_eps^-1 b + W C^-1 U^T M_eps^-1 b`.
    fn solve_once(&self, r: &[f64], g: Vector2<f64>) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
        let Some((mut x, mut nu)) = self.solve_eps(r, g)? else {
            return Ok(None);
        };
        if self.fixes.is_empty() {
            return Ok(Some((x, nu)));
        }
        let Some(cap) = &self.cap else {
            return Ok(None);
        };
        let ub = nalgebra::DVector::from_iterator(
            self.fixes.len(),
            self.fixes.iter().map(|&(j, _)| x[j]),
        );
        let Some(z) = cap.solve(&ub) else {
            return Ok(None);
        };
        for (c, (wx, wn)) in self.w.iter().enumerate() {
            for j in 0..x.len() {
                x[j] += wx[j] * z[c];
            }
            nu += wn * z[c];
        }
        Ok(Some((x, nu)))
    }

    /// The sensitivities `M [dtheta; nu] = [0; e_k]` without a tridiagonal solve (no replaced
    /// pivots): `nu = -S^-1 e_k`, `dtheta = Y S^-1 e_k` with `Y = T^-1 J^T`; returned as
    /// `dq = D dtheta` and `dF = -nu`.
    #[allow(clippy::type_complexity)]
    fn unit_tip_response(&self) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>)>> {
        let Some(si) = self.s_inv else {
            return Ok(None);
        };
        let n = self.ya.len();
        // column k of Y S^-1, ya S^-1[0, k] + yb S^-1[1, k], as q-increments
        let column = |k: usize| {
            let mut prev = 0.0;
            let t = self.ya.iter().zip(&self.yb).map(move |(a, b)| {
                let t = a * si[(0, k)] + b * si[(1, k)];
                let dq = t - prev;
                prev = t;
                dq
            });
            filled(n, t)
        };
        let (dx, dy) = (column(0)?, column(1)?);
        let ok = all_finite(&dx) && all_finite(&dy);
        Ok(ok.then_some(([dx, dy], si)))
    }

    /// Residual `[r - T x - J^T nu; g - J x]` with the true `T`.
    fn residual(
        &self,
        r: &[f64],
        g: Vector2<f64>,
        x: &[f64],
        nu: Vector2<f64>,
    ) -> Result<(Vec<f64>, Vector2<f64>)> {
        let n = x.len();
        let mut res = zeros(n)?;
        let mut jx = Vector2::zeros();
        for j in 0..n {
            let mut tx = self.d[j] * x[j];
            if j > 0 {
                tx += self.e[j - 1] * x[j - 1];
            }
            if j + 1 < n {
                tx += self.e[j] * x[j + 1];
            }
            let (aj, bj) = (-self.sin_l[j], self.cos_l[j]);
            res[j] = r[j] - tx - aj * nu.x - bj * nu.y;
            jx.x += aj * x[j];
            jx.y += bj * x[j];
        }
        Ok((res, g - jx))
    }

    /// Solves `M [x; nu] = [r; g]`, with one step of iterative refinement against the true `T`
    /// when pivots were replaced. `None` when `M` is singular (numerically so).
    pub fn solve(&self, r: &[f64], g: Vector2<f64>) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
        let Some((mut x, mut nu)) = self.solve_once(r, g)? else {
            return Ok(None);
        };
        if !self.fixes.is_empty() {
            for _ in 0..2 {
                let (rr, rg) = self.residual(r, g, &x, nu)?;
                let Some((dx, dnu)) = self.solve_once(&rr, rg)? else {
                    return Ok(None);
                };
                for j in 0..x.len() {
                    x[j] += dx[j];
                }
                nu += dnu;
            }
        }
        let ok = all_finite(&x) && nu.x.is_finite() && nu.y.is_finite();
        Ok(ok.then_some((x, nu)))
    }

    /// Number of eigenvalues of the reduced Hessian below the shift:
    /// `neg(M) - rank` with `neg(M) = neg(T_eps) + pos(S_eps) + neg(C) - neg(D)`
    /// (Haynsworth on `M_eps` and on `[[M_eps, U], [U^T, D^-1]]`).
    pub fn reduced_negative(&self) -> usize {
        (self.neg_t + positive_eigenvalues(&self.s, self.rank) + self.cap_neg)
            .saturating_sub(self.rank + self.d_neg)
    }

    /// Solves `T x = r` (force control) by Woodbury on the replaced pivots.
    fn solve_t(&self, r: &[f64]) -> Result<Vec<f64>> {
        let mut x = self.tri_solve(r)?;
        if self.fixes.is_empty() {
            return Ok(x);
        }
        let n = self.ipiv.len();
        let nf = self.fixes.len();
        let mut c = nalgebra::DMatrix::zeros(nf, nf);
        let mut w = Vec::with_capacity(nf);
        for (ib, &(jb, _)) in self.fixes.iter().enumerate() {
            let mut ej = zeros(n)?;
            ej[jb] = 1.0;
            let wb = self.tri_solve(&ej)?;
            for (ia, &(ja, _)) in self.fixes.iter().enumerate() {
                c[(ia, ib)] = -wb[ja];
            }
            w.push(wb);
        }
        for (ia, &(_, da)) in self.fixes.iter().enumerate() {
            c[(ia, ia)] += 1.0 / da;
        }
        let ub = nalgebra::DVector::from_iterator(nf, self.fixes.iter().map(|&(j, _)| x[j]));
        match c.lu().solve(&ub) {
            Some(z) => {
                for (ci, wc) in w.iter().enumerate() {
                    for j in 0..n {
                        x[j] += wc[j] * z[ci];
                    }
                }
            }
            None => x.iter_mut().for_each(|v| *v = f64::NAN),
        }
        Ok(x)
    }

    /// Negative eigenvalues of `T` itself (force control): `neg(T_eps) + neg(C_T) - neg(D)`
    /// with the capacitance of `T` alone.
    pub fn negative_pivots(&self) -> Result<usize> {
        if self.fixes.is_empty() {
            return Ok(self.neg_t);
        }
        let n = self.ipiv.len();
        let r = self.fixes.len();
        let mut c = nalgebra::DMatrix::zeros(r, r);
        for (ib, &(jb, _)) in self.fixes.iter().enumerate() {
            let mut ej = zeros(n)?;
            ej[jb] = 1.0;
            let w = self.tri_solve(&ej)?;
            for (ia, &(ja, _)) in self.fixes.iter().enumerate() {
                c[(ia, ib)] = -w[ja];
            }
        }
        for (ia, &(_, da)) in self.fixes.iter().enumerate() {
            c[(ia, ia)] += 1.0 / da;
        }
        let c = 0.5 * (&c + c.transpose());
        let cn = nalgebra::SymmetricEigen::try_new(c, 1e-15, 1000)
            .map(|e| e.eigenvalues.iter().filter(|&&v| v <= 0.0).count())
            .unwrap_or(r);
        let dn = self.fixes.iter().filter(|x| x.1 < 0.0).count();
        Ok((self.neg_t + cn).saturating_sub(dn))
    }
}

/// Newton on the KKT system from `(q, F)` towards `target`, in relative angles with O(n)
/// bordered steps; the same iteration, step cap (0.5 rad on `q`) and acceptance test
/// ([`KKT_TOL`]) as the dense solver, so it converges to the same state.
pub fn newton(
    chain: &Chain,
    target: Vector2<f64>,
    q: &[f64],
    f: Vector2<f64>,
    maxit: usize,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    Ok(newton_links(chain, target, (q, f), maxit, None)?.map(|(q, f, _)| (q, f)))
}

/// [`newton`], with the link projections at the converged state. With `first` (the factor of
/// a nearby state, that of the tangent a continuation step was predicted with) the first
/// step is a chord step with it: from a tangent prediction `O(h^2)` off the branch it lands
/// `O(h^3)` off, and the full Newton steps that follow (at least one) converge as from
/// Newton's own first step. Where it does not cut the residual by [`CHORD_GAIN`], or Newton does not converge
/// after it, Newton starts over from `(q, F)` without it (the plain iteration).
#[allow(clippy::type_complexity)]
pub(crate) fn newton_links(
    chain: &Chain,
    target: Vector2<f64>,
    (q0, f0): (&[f64], Vector2<f64>),
    maxit: usize,
    first: Option<&Bordered>,
) -> Result<Option<(Vec<f64>, Vector2<f64>, Links)>> {
    if let Some(m) = first {
        if let Some(found) = newton_iterate(chain, target, (q0, f0), maxit, Some(m))?.flatten() {
            return Ok(Some(found));
        }
    }
    Ok(newton_iterate(chain, target, (q0, f0), maxit, None)?.flatten())
}

/// A chord step that does not cut the relative residual by this factor is undone.
const CHORD_GAIN: f64 = 1e-1;

/// The Newton iteration of [`newton_links`]: `Ok(None)` only when the chord step with
/// `first` was undone (then the caller starts over without it).
#[allow(clippy::type_complexity)]
fn newton_iterate(
    chain: &Chain,
    target: Vector2<f64>,
    (q0, f0): (&[f64], Vector2<f64>),
    maxit: usize,
    first: Option<&Bordered>,
) -> Result<Option<Option<(Vec<f64>, Vector2<f64>, Links)>>> {
    let sum_l = chain.total_length();
    let mut q = q0.to_vec();
    let mut f = f0;
    let mut chord_from = None;
    for it in 0..=maxit {
        crate::cancel::check()?;
        let lk = Links::new(chain.lengths(), &q)?;
        let rq = q_residual(chain, &lk, &q, f)?;
        let et = lk.tip() - target;
        let ts = tscale(chain, f) + 1e-300;
        let res = (norm(&rq) / ts).max(et.norm() / sum_l.max(1e-300));
        // after the chord step a full step follows, so that the state is a Newton step's
        let after_chord = chord_from.take();
        if let Some(before) = after_chord {
            if !(res <= CHORD_GAIN * before) {
                return Ok(None);
            }
        }
        let converged = norm(&rq) <= KKT_TOL * ts && et.norm() <= KKT_TOL * sum_l;
        if converged && after_chord.is_none() {
            return Ok(Some(Some((q, f, lk))));
        }
        if it == maxit || !(all_finite(&q) && f.x.is_finite() && f.y.is_finite()) {
            return Ok(Some(None));
        }
        let fresh;
        let m = match first {
            Some(m) if it == 0 => {
                chord_from = Some(res);
                m
            }
            _ => {
                fresh = Bordered::new(chain, &lk, f, 0.0)?;
                &fresh
            }
        };
        let step = match m.newton_step(&rq, et)? {
            Some(step) => Some(step),
            None => {
                let mut rt = to_theta_gradient(&rq)?;
                rt.iter_mut().for_each(|v| *v = -*v);
                match m.solve(&rt, -et)? {
                    Some((dth, nu)) => Some((to_q(&dth)?, -nu)),
                    None => None,
                }
            }
        };
        pool::give(rq);
        let Some((mut dq, mut df)) = step else {
            return Ok(Some(None));
        };
        let big = max_abs(&dq);
        if big > 0.5 {
            let s = 0.5 / big;
            dq.iter_mut().for_each(|v| *v *= s);
            df *= s;
        }
        for i in 0..q.len() {
            q[i] += dq[i];
        }
        f += df;
        pool::give(dq);
    }
    Ok(Some(None))
}

/// Sensitivities of an equilibrium: `dq / d target` (two columns of length n) and
/// `dF / d target` (rows fx, fy; columns x, y), from `M [dtheta; nu] = [0; e_k]`,
/// `dF = -nu`. `None` when `M` is singular.
#[allow(clippy::type_complexity)]
pub fn sensitivities(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>)>> {
    let lk = Links::new(chain.lengths(), q)?;
    tangent_of(&Bordered::new(chain, &lk, f, 0.0)?, q.len())
}

/// The sensitivities from the factor `m` (`n` links).
#[allow(clippy::type_complexity)]
fn tangent_of(m: &Bordered, n: usize) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>)>> {
    if m.fixes.is_empty() {
        return m.unit_tip_response();
    }
    let z = zeros(n)?;
    let Some((t0, n0)) = m.solve(&z, Vector2::new(1.0, 0.0))? else {
        return Ok(None);
    };
    let Some((t1, n1)) = m.solve(&z, Vector2::new(0.0, 1.0))? else {
        return Ok(None);
    };
    let df = Matrix2::new(-n0.x, -n1.x, -n0.y, -n1.y);
    Ok(Some(([to_q(&t0)?, to_q(&t1)?], df)))
}

/// Solves `M [dq; dF] = [r; g]` (relative angles, tip force; the KKT Jacobian of the
/// residual `[k (q - q0) - J^T F ; tip - target]`) through the bordered system in absolute
/// angles: `r` maps to `D^T r`, `dq = D dtheta`, `dF = -nu`. `None` when `M` is singular.
pub fn kkt_solve(
    chain: &Chain,
    (q, f): (&[f64], Vector2<f64>),
    rhs: (&[f64], Vector2<f64>),
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let lk = Links::new(chain.lengths(), q)?;
    solve_q(&Bordered::new(chain, &lk, f, 0.0)?, rhs)
}

/// [`kkt_solve`] with the factor `m`.
fn solve_q(
    m: &Bordered,
    (r, g): (&[f64], Vector2<f64>),
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let rt = to_theta_gradient(r)?;
    let Some((dth, nu)) = m.solve(&rt, g)? else {
        return Ok(None);
    };
    Ok(Some((to_q(&dth)?, -nu)))
}

/// [`sensitivities`] and the fall rate `s = d^2 fx / d x^2` of the branch (the second-order
/// sensitivity `M u'' = -D^2 R[u', u']` along the first column, [`super::kkt::second_variation`])
/// with one factorization; the rate is NaN where its solve fails.
#[allow(clippy::type_complexity)]
pub fn sensitivities_and_rate(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>, f64)>> {
    let lk = Links::new(chain.lengths(), q)?;
    Ok(sensitivities_and_rate_at(chain, &lk, q, f)?.map(|(dq, df, rate, _)| (dq, df, rate)))
}

/// [`sensitivities_and_rate`] with the link projections `lk` of `q`, and the factor.
#[allow(clippy::type_complexity)]
pub(crate) fn sensitivities_and_rate_at(
    chain: &Chain,
    lk: &Links,
    q: &[f64],
    f: Vector2<f64>,
) -> Result<Option<([Vec<f64>; 2], Matrix2<f64>, f64, Bordered)>> {
    let m = Bordered::new(chain, lk, f, 0.0)?;
    let Some((dq, df)) = tangent_of(&m, q.len())? else {
        return Ok(None);
    };
    let b = Vector2::new(df[(0, 0)], df[(1, 0)]);
    let (w, wt) = super::kkt::second_variation_of(&lk.c, &lk.s, f, (&dq[0], b))?;
    let rate = solve_q(&m, (&w, wt))?.map_or(f64::NAN, |(_, d2f)| -d2f.x);
    Ok(Some((dq, df, rate, m)))
}

/// `dF / d tip` at `(q, F)`, NaN where the KKT matrix is singular.
pub fn kkt_stiffness(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<Matrix2<f64>> {
    Ok(sensitivities(chain, q, f)?
        .map(|(_, df)| df)
        .unwrap_or_else(|| Matrix2::from_element(f64::NAN)))
}

/// Number of eigenvalues of the reduced Hessian `Z_q^T H_q Z_q` (orthonormal `Z_q` in
/// relative angles) below `sigma`.
pub fn count_below(chain: &Chain, lk: &Links, f: Vector2<f64>, sigma: f64) -> Result<usize> {
    match reduced_negative_unguarded(chain, lk, f, sigma) {
        Some(c) => Ok(c),
        None => Ok(Bordered::new(chain, lk, f, sigma)?.reduced_negative()),
    }
}

/// Strict minimum under displacement control: every eigenvalue of the reduced Hessian
/// above `1e-9 tscale` (the dense rule). `n == 2`: no free motion, a minimum.
pub fn is_min(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<bool> {
    if chain.n() == 2 {
        return Ok(true);
    }
    is_min_at(chain, &Links::new(chain.lengths(), q)?, f)
}

/// [`is_min`] with the link projections of the angles.
pub(crate) fn is_min_at(chain: &Chain, lk: &Links, f: Vector2<f64>) -> Result<bool> {
    if chain.n() == 2 {
        return Ok(true);
    }
    let tol = INERTIA_TOL * tscale(chain, f);
    Ok(count_below(chain, lk, f, tol)? == 0)
}

/// Stability index: the number of eigenvalues of the reduced Hessian below `1e-9 tscale`.
pub fn index(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<usize> {
    if chain.n() == 2 {
        return Ok(0);
    }
    let lk = Links::new(chain.lengths(), q)?;
    let tol = INERTIA_TOL * tscale(chain, f);
    count_below(chain, &lk, f, tol)
}

/// Number of free directions `n - rank J`.
fn free_dim(chain: &Chain, lk: &Links) -> usize {
    chain.n() - lk.rank(chain.total_length())
}

/// Kind from the inertia of the reduced Hessian, its lowest eigenvalue and the unit
/// direction (relative angles) of its eigenvector: bisection on [`count_below`] (Sturm), then
/// inverse iteration on the bordered pencil `M(sigma) [x; nu] = [G v; 0]`.
pub fn classify(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<(Kind, f64, Vec<f64>)> {
    let n = chain.n();
    if n == 2 {
        return Ok((Kind::Min, f64::INFINITY, zeros(n)?));
    }
    let lk = Links::new(chain.lengths(), q)?;
    let m = free_dim(chain, &lk);
    if m == 0 {
        return Ok((Kind::Min, f64::INFINITY, zeros(n)?));
    }
    let ts = tscale(chain, f);
    let tol = INERTIA_TOL * ts;
    let kind = if count_below(chain, &lk, f, tol)? == 0 {
        Kind::Min
    } else if count_below(chain, &lk, f, -tol)? == m {
        Kind::Max
    } else {
        Kind::Saddle
    };
    let (lam, dir) = lowest_pair(chain, &lk, f)?;
    Ok((kind, lam, dir))
}

/// Lowest eigenvalue of the reduced Hessian and its unit eigenvector in relative angles.
pub(crate) fn lowest_pair(chain: &Chain, lk: &Links, f: Vector2<f64>) -> Result<(f64, Vec<f64>)> {
    let n = chain.n();
    let kmax = max_entry(chain.stiffness());
    // |H_q| <= max k + |F| sum_j j L_j
    let wl: f64 = chain
        .lengths()
        .iter()
        .enumerate()
        .map(|(j, l)| (j + 1) as f64 * l)
        .sum();
    let bound = kmax + f.norm() * wl + 1e-300;
    let (mut lo, mut hi) = (-2.0 * bound, 2.0 * bound);
    for _ in 0..200 {
        crate::cancel::check()?;
        let mid = 0.5 * (lo + hi);
        if count_below(chain, lk, f, mid)? >= 1 {
            hi = mid;
        } else {
            lo = mid;
        }
        if hi - lo <= 1e-13 * bound {
            break;
        }
    }
    // inverse iteration just below the eigenvalue
    let sigma = lo - 1e-10 * bound;
    let m = Bordered::new(chain, lk, f, sigma)?;
    let mut v = zeros(n)?;
    for (j, x) in v.iter_mut().enumerate() {
        *x = 1.0 + 0.1 * ((j as f64) * 0.7).sin();
    }
    let gmul = |x: &[f64]| -> Result<Vec<f64>> {
        let mut g = zeros(x.len())?;
        let nn = x.len();
        for j in 0..nn {
            let dj = if j + 1 < nn { 2.0 } else { 1.0 };
            g[j] = dj * x[j]
                - if j > 0 { x[j - 1] } else { 0.0 }
                - if j + 1 < nn { x[j + 1] } else { 0.0 };
        }
        Ok(g)
    };
    for _ in 0..8 {
        let gv = gmul(&v)?;
        let Some((x, _)) = m.solve(&gv, Vector2::zeros())? else {
            break;
        };
        let qn = norm(&to_q(&x)?);
        if !(qn > 0.0 && qn.is_finite()) {
            break;
        }
        v = x.iter().map(|t| t / qn).collect();
    }
    let dq = to_q(&v)?;
    Ok((0.5 * (lo + hi), dq))
}

/// Builds an [`Equilibrium`] with the O(n) tip stiffness.
pub(crate) fn build(
    chain: &Chain,
    q: Vec<f64>,
    f: Vector2<f64>,
    kind: Kind,
) -> Result<Equilibrium> {
    let lk = Links::new(chain.lengths(), &q)?;
    let p = lk.tip();
    let p0 = Links::new(chain.lengths(), chain.initial_angles())?.tip();
    let ks = kkt_stiffness(chain, &q, f)?;
    Ok(Equilibrium {
        energy: energy(chain, &q),
        label: equilibrium_label(chain.lengths(), &q),
        dx: p0.x - p.x,
        dy: p.y - p0.y,
        tip_stiffness: ks,
        angles: q,
        force: f,
        kind,
    })
}

/// Force control in O(n): `k (q - q0) = J^T F` with `F` given, damped Newton on the
/// tridiagonal `T` (the Hessian of the potential in absolute angles) with the dense solver's
/// step cap (1 rad on `q`) and residual line search; `kind` from the pivot signs of
/// `T -+ 1e-9 tscale G`.
pub fn equilibrium_under_force(
    chain: &Chain,
    fx: f64,
    fy: f64,
    start: Option<&[f64]>,
) -> Result<Equilibrium> {
    use crate::error::Error;
    super::check_finite("fx", fx)?;
    super::check_finite("fy", fy)?;
    let f = Vector2::new(fx, fy);
    let n = chain.n();
    let mut q = match start {
        Some(s) => {
            chain.check_angles("start", s)?;
            s.to_vec()
        }
        None => chain.initial_angles().to_vec(),
    };
    const MAXIT: usize = 100;
    let ts = tscale(chain, f) + 1e-300;
    let res = |q: &[f64]| -> Result<Vec<f64>> {
        let lk = Links::new(chain.lengths(), q)?;
        q_residual(chain, &lk, q, f)
    };
    let mut r = res(&q)?;
    let mut converged = false;
    for _ in 0..MAXIT {
        crate::cancel::check()?;
        let nr = norm(&r);
        if nr <= KKT_TOL * ts {
            converged = true;
            break;
        }
        let lk = Links::new(chain.lengths(), &q)?;
        let m = Bordered::new(chain, &lk, f, 0.0)?;
        let mut rt = to_theta_gradient(&r)?;
        rt.iter_mut().for_each(|v| *v = -*v);
        let dth = m.solve_t(&rt)?;
        if !dth.iter().all(|v| v.is_finite()) {
            break;
        }
        let mut dq = to_q(&dth)?;
        let big = max_abs(&dq);
        if big > 1.0 {
            dq.iter_mut().for_each(|v| *v /= big);
        }
        let mut a = 1.0;
        let mut qt = q.clone();
        let mut rtr = r.clone();
        for _ in 0..30 {
            qt = q.iter().zip(&dq).map(|(x, d)| x + a * d).collect();
            rtr = res(&qt)?;
            if norm(&rtr) < (1.0 - 1e-4 * a) * nr {
                break;
            }
            a *= 0.5;
        }
        q = qt;
        r = rtr;
    }
    if !converged && norm(&r) <= KKT_TOL * ts {
        converged = true;
    }
    if !converged || !q.iter().all(|v| v.is_finite()) {
        return Err(Error::NoConvergence {
            method: "force-controlled Newton",
            iterations: MAXIT,
            residual: norm(&r) / ts,
            hint: format!(
                "no equilibrium found under F=({fx}, {fy}); try another start, or a smaller force"
            ),
        });
    }
    let lk = Links::new(chain.lengths(), &q)?;
    let tol = 1e-9 * ts;
    let kind = if Bordered::new(chain, &lk, f, tol)?.negative_pivots()? == 0 {
        Kind::Min
    } else if Bordered::new(chain, &lk, f, -tol)?.negative_pivots()? == n {
        Kind::Max
    } else {
        Kind::Saddle
    };
    build(chain, q, f, kind)
}

/// Moves `q` onto `tip(q) = target` by minimum-norm Gauss-Newton steps in relative angles
/// (`dq = J^T (J J^T)^-1 e`, capped at 0.3 rad), O(n) each.
pub(crate) fn project(
    chain: &Chain,
    q: &[f64],
    t: Vector2<f64>,
    maxit: usize,
) -> Result<Option<Vec<f64>>> {
    let sum_l = chain.total_length();
    let n = chain.n();
    let mut q = q.to_vec();
    for _ in 0..maxit {
        let lk = Links::new(chain.lengths(), &q)?;
        let e = lk.tip() - t;
        if e.norm() <= 1e-13 * sum_l {
            return Ok(Some(q));
        }
        let (mut aa, mut ab, mut bb) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let (a, b) = (-lk.sy[i], lk.sx[i]);
            aa += a * a;
            ab += a * b;
            bb += b * b;
        }
        let jj = Matrix2::new(aa, ab, ab, bb);
        // pseudo-inverse of J J^T (rank 1 near straight shapes)
        let eig = jj.symmetric_eigen();
        let lmax = eig.eigenvalues.max();
        let mut w = Vector2::zeros();
        for c in 0..2 {
            let lam = eig.eigenvalues[c];
            if lam > 1e-24 * lmax.max(1e-300) {
                let v = eig.eigenvectors.column(c);
                w += v * (v.dot(&e) / lam);
            }
        }
        let mut dq = zeros(n)?;
        for i in 0..n {
            dq[i] = -lk.sy[i] * w.x + lk.sx[i] * w.y;
        }
        let big = max_abs(&dq);
        let s = if big > 0.3 { 0.3 / big } else { 1.0 };
        for i in 0..n {
            q[i] -= s * dq[i];
        }
        if !q.iter().all(|v| v.is_finite()) {
            return Ok(None);
        }
    }
    let lk = Links::new(chain.lengths(), &q)?;
    Ok(((lk.tip() - t).norm() <= 1e-11 * sum_l).then_some(q))
}

/// Least-squares tip force `argmin |k (q - q0) - J^T F|` (relative angles), O(n).
fn lsq_force(chain: &Chain, lk: &Links, q: &[f64]) -> Vector2<f64> {
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    let (mut a, mut b, mut c, mut g0, mut g1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..q.len() {
        let (j0, j1) = (-lk.sy[i], lk.sx[i]);
        let t = k[i] * (q[i] - q0[i]);
        a += j0 * j0;
        b += j0 * j1;
        c += j1 * j1;
        g0 += j0 * t;
        g1 += j1 * t;
    }
    let m = Matrix2::new(a, b, b, c);
    let eig = m.symmetric_eigen();
    let lmax = eig.eigenvalues.max();
    let g = Vector2::new(g0, g1);
    let mut f = Vector2::zeros();
    for col in 0..2 {
        let lam = eig.eigenvalues[col];
        if lam > 1e-20 * lmax.max(1e-300) {
            let v = eig.eigenvectors.column(col);
            f += v * (v.dot(&g) / lam);
        }
    }
    f
}

/// Minimises the strain energy on `tip(q) = target` from `q` in O(n) per iteration: a
/// projected Newton step on the constraint's tangent with the Hessian shifted by `sigma G`
/// (Levenberg: the smallest `sigma` that makes the reduced Hessian positive definite, found by
/// doubling), an Armijo line search on the energy with each trial projected back, negative
/// curvature followed at near-stationary saddles; polished by KKT Newton and accepted only
/// as a strict minimum.
pub(crate) fn constrained_min(
    chain: &Chain,
    t: Vector2<f64>,
    q: &[f64],
    maxit: usize,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let n = chain.n();
    let Some(mut q) = project(chain, q, t, 40)? else {
        return Ok(None);
    };
    for _ in 0..maxit {
        crate::cancel::check()?;
        let lk = Links::new(chain.lengths(), &q)?;
        let f = lsq_force(chain, &lk, &q);
        let ts = tscale(chain, f) + 1e-300;
        let tol = INERTIA_TOL * ts;
        let gq = q_residual(chain, &lk, &q, f)?; // Lagrangian gradient; its tangential part
        let gnorm = norm(&gq);
        let pd = n == 2 || count_below(chain, &lk, f, tol)? == 0;
        if gnorm <= 1e-10 * ts && pd {
            break;
        }
        let mut dq;
        if gnorm <= 1e-8 * ts && !pd {
            let (_, v) = lowest_pair(chain, &lk, f)?;
            let slope: f64 = v.iter().zip(&gq).map(|(a, b)| a * b).sum();
            let s = if slope <= 0.0 { 0.05 } else { -0.05 };
            dq = v.iter().map(|x| s * x).collect();
        } else {
            let mut sigma = 0.0;
            if !pd {
                let (lam, _) = lowest_pair(chain, &lk, f)?;
                sigma = -lam + 1e-6 * ts;
            }
            let m = Bordered::new(chain, &lk, f, -sigma)?;
            let mut rt = to_theta_gradient(&gq)?;
            rt.iter_mut().for_each(|v| *v = -*v);
            let Some((dth, _)) = m.solve(&rt, Vector2::zeros())? else {
                break;
            };
            dq = to_q(&dth)?;
        }
        let big = max_abs(&dq);
        if big > 0.3 {
            dq.iter_mut().for_each(|v| *v *= 0.3 / big);
        }
        let e0 = energy(chain, &q);
        let k = chain.stiffness();
        let q0 = chain.initial_angles();
        let slope: f64 = (0..n).map(|i| k[i] * (q[i] - q0[i]) * dq[i]).sum();
        let mut a = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let trial: Vec<f64> = (0..n).map(|i| q[i] + a * dq[i]).collect();
            if let Some(qt) = project(chain, &trial, t, 40)? {
                let et = energy(chain, &qt);
                if (et <= e0 + 1e-4 * a * slope.min(0.0) && et < e0)
                    || (et <= e0 && gnorm <= 1e-8 * ts)
                {
                    accepted = Some(qt);
                    break;
                }
            }
            a *= 0.5;
        }
        match accepted {
            Some(qt) => q = qt,
            None => break,
        }
    }
    let lk = Links::new(chain.lengths(), &q)?;
    let f = lsq_force(chain, &lk, &q);
    let Some((qs, fs)) = newton(chain, t, &q, f, 60)? else {
        return Ok(None);
    };
    Ok(is_min(chain, &qs, fs)?.then_some((qs, fs)))
}
