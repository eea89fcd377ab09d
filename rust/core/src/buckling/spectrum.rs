//! Every buckling load and mode of a chain from one bidiagonal matrix: loads by the dqds
//! algorithm (high relative accuracy, O(n^2) for all of them), each certified by the Sturm
//! counts of [`super::bidiagonal`], shapes by the twisted factorisation of the Golub-Kahan
//! matrix (O(n) each).
//!
//! # The bidiagonal of the full pencil
//!
//! `T = E^T diag(a) E` (`a_j = 1/L_j`, `E` the difference matrix) is factorised **from the
//! bottom** as `T = U U^T`, `U` upper bidiagonal, with positive arithmetic only:
//!
//! ```text
//! U_ii^2 = a_i + 1 / (L_{i+1} + .. + L_{n-1}),   U_{i,i+1} = -a_{i+1} / U_{i+1,i+1}
//! ```
//!
//! (0-based links; the pivot recurrence `delta_i = a_i + a_{i+1} - a_{i+1}^2 / delta_{i+1}`
//! collapses to the harmonic suffix sum, so no entry suffers cancellation). With
//! `P = T K' T + kappa e_1 e_1^T` (`K' = diag(k_2..k_n)`, `kappa = k_1 / L_1^2`) and
//! `z = U^T y`, the pencil `P y = lambda T y` is the symmetric problem
//!
//! ```text
//! (B^T B + c e_1 e_1^T) z = lambda z,   B = K'^1/2 U,   c = kappa / U_11^2
//! ```
//!
//! (`U^-1 e_1 = e_1 / U_11` because `U` is upper triangular). The rank-one term is absorbed
//! exactly: `B^T B + c e_1 e_1^T = G^T G` with the extra row `sqrt(c) e_1^T` appended to `B`,
//! and Givens rotations of that row into rows `1, 2, ..` of `B` (a chase down the diagonal:
//! `d_i <- hypot(d_i, x)`, `e_i <- (d_i / r) e_i`, `x <- -(x / r) e_i`) leave an upper
//! bidiagonal `B'` with `B'^T B' = G^T G`. Every step is a product, a quotient or a `hypot`
//! of positive numbers, so each entry of `B'` is within a few ulps of the exact one, and the
//! loads `lambda = sigma^2` are its squared singular values, determined by the entries to
//! high relative accuracy (Demmel and Kahan). A passive interior joint makes a zero row of
//! `B`; the Golub-Kahan matrix (zero diagonal, off-diagonals `d_1, e_1, d_2, .., d_m`) then
//! splits into blocks. A block with an even number of off-diagonals is a rectangular
//! `r x (r+1)` bidiagonal `G`: one zero load (a mechanism mode) plus the squared singular
//! values of the square `H` with `H^T H = G G^T`, obtained by one zero-shift qd step
//! (positive arithmetic again).
//!
//! # Loads: dqds
//!
//! The differential quotient-difference algorithm with shifts (Fernando and Parlett 1994,
//! Parlett and Marques 2000) works on `q_i = d_i^2`, `e_i = e_i^2`; one transform
//! `B -> B'` with `B'^T B' = B B^T - tau I` is
//!
//! ```text
//! d = q_1 - tau;  for i: q'_i = d + e_i,  t = q_{i+1} / q'_i,  e'_i = e_i t,  d = d t - tau
//! ```
//!
//! positive throughout while `tau` is below the smallest remaining eigenvalue, which keeps the
//! relative accuracy; the accumulated shift `S` is a sum of positive terms. The bottom `e`
//! deflates when `e_{N-1} <= tol^2 (S + q_N)`, `tol = 100 eps`. Shifts follow LAPACK `dlasq4`
//! case 1 (`tau = d_N (1 - sqrt(a)) / (1 + a)`, `a` the bottom ratios `e_i/q_i` accumulated
//! up the array) with `dlasq3`'s retries after a failed transform (`tau <- tau + d_N` when
//! only the last pivot failed, else `tau / 4`, then zero, which cannot fail).
//!
//! # Certificate
//!
//! Each load `v_j` is then checked by two counts of the independent bordered Sturm sweep of
//! [`super::bidiagonal::Tgk`]: exactly `j` loads below `v_j (1 - delta)` and `j + 1` below
//! `v_j (1 + delta)` (`delta` as in [`super::banded`]). A load that fails is recomputed by
//! the banded solver's Laguerre iteration in its own Sturm bracket, so no load is returned
//! uncertified.
//!
//! # Shapes: twisted factorisation
//!
//! The right singular vector `z` of `B'` for `sigma` is the `v` part of the eigenvector
//! `(v_1, u_1, v_2, u_2, ..)` of the Golub-Kahan matrix `TGK` for `+sigma`. With the
//! stationary pivots from the top `D+_1 = -sigma`, `D+_{k+1} = -sigma - c_k^2 / D+_k` and
//! from the bottom `D-` likewise, the twist index `r = argmin |D+_r + D-_r + sigma|` and
//!
//! ```text
//! x_r = 1,   x_k = -(c_k / D+_k) x_{k+1} (k < r),   x_k = -(c_{k-1} / D-_k) x_{k-1} (k > r)
//! ```
//!
//! is the eigenvector (Dhillon and Parlett's MRRR kernel, on the zero-diagonal tridiagonal
//! whose entries determine its eigenvalues to high relative accuracy, so the vector is
//! accurate to `O(n eps / relgap)`). Loads closer than `1e-8` relatively are a cluster: their
//! `z` are orthogonalised within it (Gram-Schmidt twice), and a vector that loses most of its
//! norm there falls back to the banded solver's inverse iteration. The joint angles follow
//! without solving for `y`: `q_1 = z_1 / (U_11 L_1)`, `q_{i+1} = -(U z)_i` (because
//! `T y = -(q_2, .., q_n)` and `U^T y = z`). A shape whose Rayleigh quotient misses its
//! certified load by more than `1e-6` is an error, never a result.
//!
//! Why hand-written: the loads span up to 24 decades, and only a relatively accurate method
//! keeps the small ones; neither faer nor nalgebra has a relatively accurate bidiagonal SVD
//! (both compute singular values to `eps * sigma_max`), and LAPACK's `dlasq`/`dstemr` are not
//! available as pure Rust.

use super::banded::{Banded, ShapeSolver};
use super::bidiagonal::Tgk;
use super::pencil::energy_factor;
use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::alloc;
use crate::cancel;
use crate::error::{Error, Result};

const EPS: f64 = f64::EPSILON;
/// `(100 eps)^2`, dqds deflation tolerance.
const TOL2: f64 = (100.0 * EPS) * (100.0 * EPS);
/// Relative gap below which shapes are orthogonalised within a cluster.
const CLUSTER: f64 = 1e-8;

fn fail(n: usize, what: &str) -> Error {
    Error::NoConvergence {
        method: "banded",
        iterations: 0,
        residual: f64::NAN,
        hint: format!("chain of {n} links: {what}"),
    }
}

/// The bidiagonal of the full pencil and the factor `U` of `T = U U^T` (module notes).
#[derive(Debug, Clone)]
pub struct Spectrum {
    n: usize,
    /// `U`'s diagonal and super-diagonal.
    u0: Vec<f64>,
    u1: Vec<f64>,
    /// Off-diagonals of the Golub-Kahan matrix of `B'`: `d_1, e_1, d_2, .., d_m` (`2m - 1`).
    c: Vec<f64>,
    /// `B'^T B' = L D L^T` in `B'`'s terms: `q = d^2`, `ee = e^2`, `de = d e`.
    q: Vec<f64>,
    ee: Vec<f64>,
    de: Vec<f64>,
    pivmin: f64,
}

/// Work vectors of [`Spectrum::twisted`].
struct Scratch {
    lp: Vec<f64>,
    um: Vec<f64>,
    s: Vec<f64>,
    p: Vec<f64>,
}

impl Spectrum {
    /// Builds `U` and `B'` for a validated chain (`n >= 2`, `L > 0`, `k >= 0`). O(n).
    pub fn new(lengths: &[f64], stiffness: &[f64]) -> Result<Self> {
        let n = lengths.len();
        let m = n - 1;
        let what = "the bidiagonal of the buckling pencil";
        let mut u0 = alloc::try_filled(what, n, m, 0.0)?;
        let mut u1 = alloc::try_filled(what, n, m, 0.0)?;
        let mut suffix = lengths[n - 1];
        for i in (0..m).rev() {
            u0[i] = (1.0 / lengths[i] + 1.0 / suffix).sqrt();
            if i + 1 < m {
                u1[i] = -(1.0 / lengths[i + 1]) / u0[i + 1];
            }
            suffix += lengths[i];
        }
        let mut d: Vec<f64> = alloc::try_filled(what, n, m, 0.0)?;
        let mut e: Vec<f64> = alloc::try_filled(what, n, m, 0.0)?;
        for i in 0..m {
            let s = stiffness[i + 1].sqrt();
            d[i] = s * u0[i];
            e[i] = s * u1[i];
        }
        // The elastic base: chase the row sqrt(c) e_1^T down the diagonal.
        let mut x = stiffness[0].sqrt() / (lengths[0] * u0[0]);
        for i in 0..m {
            if x == 0.0 {
                break;
            }
            let r = d[i].hypot(x);
            if i + 1 < m {
                let (cs, sn) = (d[i] / r, x / r);
                x = -sn * e[i];
                e[i] *= cs;
            }
            d[i] = r;
        }
        let mut c = alloc::try_with_capacity(what, n, 2 * m - 1)?;
        for i in 0..m {
            c.push(d[i]);
            if i + 1 < m {
                c.push(e[i]);
            }
        }
        let q: Vec<f64> = d.iter().map(|v| v * v).collect();
        let mut ee: Vec<f64> = e[..m - 1].iter().map(|v| v * v).collect();
        let mut de: Vec<f64> = d.iter().zip(&e[..m - 1]).map(|(a, b)| a * b).collect();
        ee.push(0.0);
        de.push(0.0);
        let big = q.iter().chain(&ee).fold(1.0f64, |a, &v| a.max(v));
        let pivmin = f64::MIN_POSITIVE * big;
        Ok(Spectrum {
            n,
            u0,
            u1,
            c,
            q,
            ee,
            de,
            pivmin,
        })
    }

    /// Every load, ascending, from dqds on the blocks of `B'` (uncertified), and the number
    /// of zero loads. `Ok(None)` when dqds exceeds its iteration cap.
    pub fn dqds_loads(&self) -> Result<Option<(Vec<f64>, usize)>> {
        let m = self.n - 1;
        let mut out = alloc::try_with_capacity("the buckling loads", self.n, m)?;
        let mut tgk_zeros = 0usize;
        let c = &self.c;
        let mut p = 0;
        while p < c.len() {
            if c[p] == 0.0 {
                // an isolated row of TGK (or the left end of a block at p + 1)
                if p == 0 || c[p - 1] == 0.0 {
                    tgk_zeros += 1;
                }
                p += 1;
                continue;
            }
            let start = p;
            while p < c.len() && c[p] != 0.0 {
                p += 1;
            }
            let run = &c[start..p];
            let ok = if run.len() % 2 == 1 {
                let q: Vec<f64> = run.iter().step_by(2).map(|v| v * v).collect();
                let e: Vec<f64> = run.iter().skip(1).step_by(2).map(|v| v * v).collect();
                dqds(q, e, &mut out)?
            } else {
                tgk_zeros += 1;
                let (q, e) = rectangular_to_square(run);
                dqds(q, e, &mut out)?
            };
            if !ok {
                return Ok(None);
            }
        }
        if c.is_empty() || c[c.len() - 1] == 0.0 {
            tgk_zeros += 1; // the last row of TGK, isolated
        }
        if tgk_zeros % 2 != 0 {
            return Ok(None);
        }
        let zeros = tgk_zeros / 2;
        out.extend(std::iter::repeat(0.0).take(zeros));
        if out.len() != m || out.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Ok(None);
        }
        out.sort_by(|a, b| a.total_cmp(b));
        Ok(Some((out, zeros)))
    }

    /// The right singular vector `z` of `B'` for the load `lambda = sigma^2 > 0` (unit norm)
    /// by the twisted factorisation of `B'^T B' - lambda I` in `B'`'s own representation
    /// (module notes), into `z`; `lp`, `um`, `s`, `p` are scratch of length `m`. Returns
    /// false when it is not finite.
    fn twisted(&self, lambda: f64, z: &mut [f64], sc: &mut Scratch) -> bool {
        let (q, ee, de) = (&self.q, &self.ee, &self.de);
        let m = q.len();
        let pivmin = self.pivmin;
        let fix = |v: f64| if v.abs() < pivmin { -pivmin } else { v };
        let Scratch { lp, um, s, p } = sc;
        s[0] = -lambda;
        p[m - 1] = q[m - 1] - lambda;
        for i in 0..m - 1 {
            // stationary (from the top) and progressive (from the bottom) transforms, two
            // independent dependency chains interleaved
            let dp = fix(q[i] + s[i]);
            lp[i] = de[i] / dp;
            s[i + 1] = s[i] * (ee[i] / dp) - lambda;
            let k = m - 2 - i;
            let dm = fix(ee[k] + p[k + 1]);
            um[k] = de[k] / dm;
            p[k] = p[k + 1] * (q[k] / dm) - lambda;
        }
        let mut r = 0;
        let mut gmin = f64::INFINITY;
        for k in 0..m {
            let g = (s[k] + p[k] + lambda).abs();
            if g < gmin {
                gmin = g;
                r = k;
            }
        }
        z[r] = 1.0;
        for k in (0..r).rev() {
            z[k] = -lp[k] * z[k + 1];
        }
        for k in r..m - 1 {
            z[k + 1] = -um[k] * z[k];
        }
        let nrm: f64 = z.iter().map(|v| v * v).sum();
        if !(nrm > 0.0 && nrm.is_finite()) {
            return false;
        }
        let f = 1.0 / nrm.sqrt();
        z.iter_mut().for_each(|v| *v *= f);
        true
    }

    /// `z = U^T y`, normalised.
    fn z_of(&self, y: &[f64], z: &mut [f64]) {
        let m = self.n - 1;
        for i in 0..m {
            let prev = if i > 0 {
                self.u1[i - 1] * y[i - 1]
            } else {
                0.0
            };
            z[i] = self.u0[i] * y[i] + prev;
        }
        let s = z.iter().map(|v| v * v).sum::<f64>().sqrt();
        if s > 0.0 {
            z.iter_mut().for_each(|v| *v /= s);
        }
    }

    /// `(y, T y)` of `z` (`y = U^-T z`, `T y = U z`).
    fn y_pair(&self, z: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let m = self.n - 1;
        let mut y = vec![0.0; m];
        let mut ty = vec![0.0; m];
        for i in 0..m {
            let prev = if i > 0 {
                self.u1[i - 1] * y[i - 1]
            } else {
                0.0
            };
            y[i] = (z[i] - prev) / self.u0[i];
            let next = if i + 1 < m {
                self.u1[i] * z[i + 1]
            } else {
                0.0
            };
            ty[i] = self.u0[i] * z[i] + next;
        }
        (y, ty)
    }

    /// Joint angles `q` (length n) of the shape `z = U^T y`.
    fn angles(&self, lengths: &[f64], z: &[f64], q: &mut [f64]) {
        let m = self.n - 1;
        q[0] = z[0] / (self.u0[0] * lengths[0]);
        for i in 0..m {
            let mut v = self.u0[i] * z[i];
            if i + 1 < m {
                v += self.u1[i] * z[i + 1];
            }
            q[i + 1] = -v;
        }
    }
}

/// `H^T H = G G^T` for the rectangular `r x (r+1)` bidiagonal `G` whose Golub-Kahan
/// off-diagonals are `run` (`d_1, e_1, .., d_r, e_r`): one zero-shift qd step, positive
/// arithmetic. Returns `H`'s qd array `(q, e)`.
fn rectangular_to_square(run: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let r = run.len() / 2;
    let a = |k: usize| run[2 * k] * run[2 * k];
    let b = |k: usize| run[2 * k + 1] * run[2 * k + 1];
    let mut q = Vec::with_capacity(r);
    let mut e = Vec::with_capacity(r.saturating_sub(1));
    let mut t = a(0);
    for k in 0..r {
        let h = t + b(k);
        q.push(h);
        if k + 1 < r {
            e.push(b(k) * (a(k + 1) / h));
            t *= a(k + 1) / h;
        }
    }
    (q, e)
}

/// Outcome of one dqds transform.
enum Step {
    /// Accepted: `(dmin, dn, dmin1, dn1)`: the smallest pivot, the last one, and the same
    /// without the last (the pivots of the array once its last row deflates).
    Ok(f64, f64, f64, f64),
    /// A pivot went negative; `last` when it was the last one, with its value.
    Fail { last: bool, dn: f64 },
}

fn dqds_step(q: &[f64], e: &[f64], qh: &mut [f64], eh: &mut [f64], tau: f64) -> Step {
    let n = q.len();
    let mut d = q[0] - tau;
    if d.is_nan() || d < 0.0 {
        return Step::Fail {
            last: n == 1,
            dn: d,
        };
    }
    let mut dmin = d;
    let (mut dmin1, mut dn1) = (d, d);
    for i in 0..n - 1 {
        let qi = d + e[i];
        qh[i] = qi;
        let t = q[i + 1] / qi;
        eh[i] = e[i] * t;
        dmin1 = dmin;
        dn1 = d;
        d = d * t - tau;
        if d.is_nan() || d < 0.0 {
            return Step::Fail {
                last: i + 2 == n,
                dn: d,
            };
        }
        dmin = dmin.min(d);
    }
    qh[n - 1] = d;
    Step::Ok(dmin, d, dmin1, dn1)
}

/// dlasq4's case-1 shift from the bottom of the current array, `gamma` the last pivot.
fn shift(q: &[f64], e: &[f64], dmin: f64, dn: f64) -> f64 {
    let n = q.len();
    if dmin < dn || n < 2 {
        return 0.25 * dmin;
    }
    let mut b2 = e[n - 2] / q[n - 2];
    if b2.is_nan() || b2 > 1.0 {
        return 0.25 * dmin;
    }
    let mut a2 = b2;
    for i in (n.saturating_sub(40)..n - 2).rev() {
        b2 *= e[i] / q[i];
        a2 += b2;
        if 100.0 * b2 < a2 || a2 > 0.563 {
            break;
        }
    }
    a2 *= 1.05;
    if a2 < 0.563 {
        dn * (1.0 - a2.sqrt()) / (1.0 + a2)
    } else {
        0.25 * dmin
    }
}

/// Eigenvalues of the qd array `(q, e)` (`B^T B` of the square bidiagonal with squared
/// diagonal `q` and squared off-diagonal `e`, all positive), appended to `out`. Returns
/// false past the iteration cap.
fn dqds(mut q: Vec<f64>, mut e: Vec<f64>, out: &mut Vec<f64>) -> Result<bool> {
    let len = q.len();
    // exact power-of-two scaling to ~1
    let mx = q.iter().chain(&e).fold(0.0f64, |a, &v| a.max(v));
    if !(mx > 0.0 && mx.is_finite()) {
        return Ok(false);
    }
    let scale = 2f64.powi(-(mx.log2().round() as i32));
    q.iter_mut().chain(e.iter_mut()).for_each(|v| *v *= scale);
    let mut qh = vec![0.0; len];
    let mut eh = vec![0.0; len.saturating_sub(1)];
    let mut n = len;
    let mut sigma = 0.0f64;
    let cap = 60 * len + 100;
    let mut passes = 0usize;
    let mut prev: Option<(f64, f64)> = None; // (dmin, dn) of the current array
    let mut prev1: Option<(f64, f64)> = None; // the same once the last row deflates
    let push = |out: &mut Vec<f64>, v: f64| out.push(v / scale);
    loop {
        // deflation at the bottom
        loop {
            if n == 0 {
                return Ok(true);
            }
            if n == 1 {
                push(out, sigma + q[0]);
                n = 0;
                continue;
            }
            if e[n - 2] <= TOL2 * (sigma + q[n - 1]) {
                push(out, sigma + q[n - 1]);
                n -= 1;
                prev = prev1.take();
                continue;
            }
            if n == 2 {
                let (q1, q2, ee) = (q[0], q[1], e[0]);
                let dq = q1 - q2;
                let disc = dq * dq + ee * (2.0 * (q1 + q2) + ee);
                let big = 0.5 * ((q1 + q2 + ee) + disc.sqrt());
                let small = (q1 * q2) / big;
                push(out, sigma + big);
                push(out, sigma + small);
                n = 0;
                continue;
            }
            break;
        }
        cancel::check()?;
        let mut tau = match prev {
            Some((dmin, dn)) => shift(&q[..n], &e[..n - 1], dmin.min(dn), dn),
            None => 0.0,
        };
        let mut fails = 0;
        loop {
            passes += 1;
            if passes > cap {
                return Ok(false);
            }
            match dqds_step(&q[..n], &e[..n - 1], &mut qh[..n], &mut eh[..n - 1], tau) {
                Step::Ok(dmin, dn, dmin1, dn1) => {
                    sigma += tau;
                    std::mem::swap(&mut q, &mut qh);
                    std::mem::swap(&mut e, &mut eh);
                    prev = Some((dmin, dn));
                    prev1 = Some((dmin1, dn1));
                    break;
                }
                Step::Fail { last, dn } => {
                    fails += 1;
                    tau = if fails >= 3 || tau == 0.0 {
                        0.0
                    } else if last {
                        ((tau + dn) * (1.0 - 2.0 * EPS)).max(0.0)
                    } else {
                        0.25 * tau
                    };
                    if fails > 3 {
                        return Ok(false);
                    }
                }
            }
        }
    }
}

/// The lowest `count` loads (all for `None`), certified; uses dqds for all loads, the banded
/// Laguerre iteration for those that fail their certificate or when dqds does not converge.
pub fn loads(lengths: &[f64], stiffness: &[f64], count: Option<usize>) -> Result<Vec<f64>> {
    let n = lengths.len();
    let m = n - 1;
    let take = count.unwrap_or(m).min(m);
    let sp = Spectrum::new(lengths, stiffness)?;
    let Some((mut v, zeros)) = sp.dqds_loads()? else {
        return Banded::new().loads(lengths, stiffness, take);
    };
    if zeros != passive_count(stiffness).saturating_sub(1).min(m) {
        return Banded::new().loads(lengths, stiffness, take);
    }
    v.truncate(take);
    let mut tgk = Tgk::default();
    tgk.setup(lengths, stiffness);
    let delta = 1e-13 * (m as f64 / 1e4).sqrt().max(1.0);
    let count_at = |s: f64| {
        tgk.count(s)
            .ok_or_else(|| fail(n, "overflow in the Sturm sweep"))
    };
    let mut banded: Option<Banded> = None;
    #[allow(clippy::needless_range_loop)] // v[j] is replaced in the loop
    for j in zeros..take {
        if j % 64 == 0 {
            cancel::check()?;
        }
        let x = v[j];
        let ok = x > 0.0 && count_at(x * (1.0 - delta))? <= j && count_at(x * (1.0 + delta))? > j;
        if !ok {
            let b = banded.get_or_insert_with(Banded::new);
            v[j] = b.load(lengths, stiffness, j)?;
        }
    }
    // a recomputed load may have moved past a neighbour: keep the order
    v.sort_by(|a, b| a.total_cmp(b));
    if zeros == 0 && take > 0 {
        // the critical force exactly as `critical_force` reports it (both are certified;
        // this way the two agree to the last digit)
        let first = banded
            .get_or_insert_with(Banded::new)
            .critical_force(lengths, stiffness)?;
        if first <= v.get(1).copied().unwrap_or(f64::INFINITY) {
            v[0] = first;
        }
    }
    Ok(v)
}

/// The lowest `take` loads of a validated chain, exactly as [`analysis`] reports them (so
/// batch paths give the same numbers as single calls). dqds is O(n^2) for all loads,
/// Laguerre O(n) per load: the latter for a few modes of a long chain.
pub fn lowest_loads(
    ws: &mut Banded,
    lengths: &[f64],
    stiffness: &[f64],
    take: usize,
) -> Result<Vec<f64>> {
    let m = lengths.len().saturating_sub(1);
    if take.saturating_mul(4) <= m && m > 64 {
        let mut v = ws.loads(lengths, stiffness, take)?;
        // the critical force exactly as `critical_force` reports it (both are certified; this
        // way the two agree to the last digit)
        if v.first().is_some_and(|&f| f > 0.0) {
            let first = ws.critical_force(lengths, stiffness)?;
            if first <= v.get(1).copied().unwrap_or(f64::INFINITY) {
                v[0] = first;
            }
        }
        Ok(v)
    } else {
        loads(lengths, stiffness, Some(take))
    }
}

/// The lowest `count` modes (every mode for `None`): certified loads ([`loads`], or the
/// banded solver's Laguerre iteration for a few modes of a long chain) and twisted-
/// factorisation shapes. Errors: [`Error::OutOfMemory`] when the `count x n` angles cannot be
/// allocated, [`Error::NoConvergence`] when a shape fails its Rayleigh check.
pub fn analysis(
    lengths: &[f64],
    stiffness: &[f64],
    count: Option<usize>,
) -> Result<BucklingAnalysis> {
    let n = lengths.len();
    let m = n - 1;
    let take = count.unwrap_or(m).min(m);
    // The whole result must fit: probe it once (a failed reservation is an error, not an
    // abort), then build it mode by mode.
    drop(alloc::try_with_capacity::<f64>(
        if count.is_none() {
            "every buckling mode shape (ask for fewer with count=)"
        } else {
            "the buckling mode shapes (ask for fewer with count=)"
        },
        n,
        take.saturating_mul(n).saturating_mul(2),
    )?);
    let loads = lowest_loads(&mut Banded::new(), lengths, stiffness, take)?;
    let sp = Spectrum::new(lengths, stiffness)?;
    let what = "the twisted factorisation";
    let mut sc = Scratch {
        lp: alloc::try_filled(what, n, m, 0.0)?,
        um: alloc::try_filled(what, n, m, 0.0)?,
        s: alloc::try_filled(what, n, m, 0.0)?,
        p: alloc::try_filled(what, n, m, 0.0)?,
    };
    let mut z = alloc::try_filled(what, n, m, 0.0)?;
    let mut q = alloc::try_filled(what, n, n, 0.0)?;
    let mut fallback: Option<ShapeSolver> = None;
    // z of the current cluster, for orthogonalisation
    let mut cluster: Vec<Vec<f64>> = Vec::new();
    let mut modes: Vec<Mode> = alloc::try_with_capacity("the buckling modes", n, take)?;
    for (j, &load) in loads.iter().enumerate() {
        cancel::check()?;
        if load == 0.0 {
            let f = fallback.get_or_insert_with(|| ShapeSolver::new(lengths, stiffness));
            let y = f
                .mechanism(lengths, stiffness, j)
                .ok_or_else(|| fail(n, "a mechanism mode vanished"))?;
            sp.z_of(&y, &mut z);
            cluster.clear();
        } else {
            let close = j > 0 && loads[j - 1] > 0.0 && load - loads[j - 1] <= CLUSTER * load;
            if !close {
                cluster.clear();
            }
            let mut good = sp.twisted(load, &mut z, &mut sc);
            if good && !cluster.is_empty() {
                for _ in 0..2 {
                    for y in &cluster {
                        let s: f64 = y.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
                        z.iter_mut().zip(y).for_each(|(zi, yi)| *zi -= s * yi);
                    }
                }
                let nrm = z.iter().map(|v| v * v).sum::<f64>().sqrt();
                good = nrm > 0.5;
                if good {
                    z.iter_mut().for_each(|v| *v /= nrm);
                }
            }
            if good {
                sp.angles(lengths, &z, &mut q);
                let rq = energy_factor(lengths, stiffness, &q);
                good = (rq - load).abs() <= 1e-6 * load;
            }
            if !good {
                // inverse iteration, T-orthogonal to the shapes of this cluster
                let found: Vec<(Vec<f64>, Vec<f64>)> =
                    cluster.iter().map(|zc| sp.y_pair(zc)).collect();
                let f = fallback.get_or_insert_with(|| ShapeSolver::new(lengths, stiffness));
                let y = f
                    .shape(lengths, stiffness, j, load, found)
                    .ok_or_else(|| fail(n, "the mode shape did not converge"))?;
                sp.z_of(&y, &mut z);
            }
            cluster.push(z.clone());
        }
        sp.angles(lengths, &z, &mut q);
        let mut mode = make_mode(lengths, stiffness, alloc_copy(&q, n)?, None, load, j == 0);
        let miss = (mode.energy_factor - load).abs();
        if load > 0.0 && (miss.is_nan() || miss > 1e-6 * load) {
            return Err(fail(n, "the mode shape did not converge"));
        }
        if (mode.energy_factor - load).abs() > 1e-12 * load || !mode.energy_factor.is_finite() {
            mode.energy_factor = load;
        }
        modes.push(mode);
    }
    Ok(BucklingAnalysis {
        critical_force: loads.first().copied().unwrap_or(0.0),
        modes,
        eigenvalues: None,
        method: Method::Banded,
    })
}

fn alloc_copy(q: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut v = alloc::try_with_capacity("a buckling mode shape", n, q.len())?;
    v.extend_from_slice(q);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::super::pencil::joint_angles;
    use super::*;

    #[test]
    fn angles_from_z_match_the_node_displacements() {
        let l = [1.0, 0.5, 2.0, 0.7, 1.3];
        let k = [0.3, 2.0, 1.0, 3.0, 0.5];
        let sp = Spectrum::new(&l, &k).unwrap();
        let z = [0.3, -0.2, 0.9, 0.1];
        // y = U^-T z
        let mut y = [0.0; 4];
        for i in 0..4 {
            let prev = if i > 0 { sp.u1[i - 1] * y[i - 1] } else { 0.0 };
            y[i] = (z[i] - prev) / sp.u0[i];
        }
        let (mut q1, mut q2) = ([0.0; 5], [0.0; 5]);
        joint_angles(&l, &y, &mut q1);
        sp.angles(&l, &z, &mut q2);
        for i in 0..5 {
            assert!((q1[i] - q2[i]).abs() < 1e-14, "{q1:?} {q2:?}");
        }
    }

    #[test]
    fn uniform_closed_form() {
        // passive base, uniform: lambda_j = 4 k/L sin^2(j pi / 2n)
        let n = 9;
        let l = vec![1.0; n];
        let mut k = vec![1.0; n];
        k[0] = 0.0;
        let v = loads(&l, &k, None).unwrap();
        for (j, x) in v.iter().enumerate() {
            let s = ((j + 1) as f64 * std::f64::consts::PI / (2.0 * n as f64)).sin();
            let want = 4.0 * s * s;
            assert!((x - want).abs() < 1e-14 * want, "{j}: {x} vs {want}");
        }
    }
}
