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
use super::dqds;
use super::multishift;
use super::pencil::energy_factor;
use super::tolerances::{certificate_width, RAYLEIGH_EXACT, SHAPE_OF_LOAD};
use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::alloc;
use crate::cancel;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Relative gap below which shapes are orthogonalised within a cluster.
const CLUSTER: f64 = 1e-8;
/// Work (loads x links) from which the certificate and the shapes fan out over the pool.
const PARALLEL_WORK: usize = 1 << 17;

fn fail(n: usize, what: &str) -> Error {
    Error::breakdown("banded", format!("chain of {n} links: {what}"))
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
        self.dqds_loads_tapped(&mut |_| {})
    }

    /// [`Spectrum::dqds_loads`], handing each non-zero load to `tap` as dqds finds it.
    fn dqds_loads_tapped(&self, tap: &mut dyn FnMut(f64)) -> Result<Option<(Vec<f64>, usize)>> {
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
                dqds::eigenvalues(q, e, &mut out, tap)?
            } else {
                tgk_zeros += 1;
                let (q, e) = rectangular_to_square(run);
                dqds::eigenvalues(q, e, &mut out, tap)?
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

/// Whether to fan out over the current thread pool: only on one of its workers (a caller
/// holding no pool, such as an interpreter thread running a short call, stays on its own
/// thread) and for work worth a task's overhead.
fn parallel(work: usize) -> bool {
    work >= PARALLEL_WORK && rayon::current_thread_index().is_some()
}

/// Runs `f` on each chunk, in parallel when [`parallel`] (with the caller's cancellation
/// token installed in every task), in order otherwise; the first error wins.
fn for_chunks<T: Send, F>(items: &mut [T], chunk: usize, work: usize, f: F) -> Result<()>
where
    F: Fn(usize, &mut [T]) -> Result<()> + Sync,
{
    if parallel(work) {
        let token = cancel::current();
        items
            .par_chunks_mut(chunk)
            .enumerate()
            .try_for_each(|(c, part)| match &token {
                Some(t) => cancel::scope(t, || f(c * chunk, part)),
                None => f(c * chunk, part),
            })
    } else {
        for (c, part) in items.chunks_mut(chunk).enumerate() {
            f(c * chunk, part)?;
        }
        Ok(())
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
    let delta = certificate_width(m);
    // Certificate: exactly j loads below v_j (1 - delta) and j + 1 below v_j (1 + delta),
    // W / 2 loads (two shifts each) per multi-shift sweep.
    let half = multishift::W / 2;
    // (fewer loads asked for than the mechanism's zero loads: nothing to certify)
    let mut certified: Vec<(f64, bool)> = v[zeros.min(v.len())..]
        .iter()
        .map(|&x| (x, false))
        .collect();
    let work = certified.len() * n;
    for_chunks(&mut certified, half * 16, work, |start, part| {
        cancel::check()?;
        for (g, group) in part.chunks_mut(half).enumerate() {
            let mut s = [1.0; multishift::W];
            for (i, &(x, _)) in group.iter().enumerate() {
                s[2 * i] = x * (1.0 - delta);
                s[2 * i + 1] = x * (1.0 + delta);
            }
            let c = multishift::counts(&tgk, &s);
            for (i, slot) in group.iter_mut().enumerate() {
                let j = zeros + start + g * half + i;
                let (lo, hi) = (c[2 * i], c[2 * i + 1]);
                if lo.is_none() || hi.is_none() {
                    return Err(fail(n, "overflow in the Sturm sweep"));
                }
                slot.1 = slot.0 > 0.0 && lo.is_some_and(|c| c <= j) && hi.is_some_and(|c| c > j);
            }
        }
        Ok(())
    })?;
    let mut banded: Option<Banded> = None;
    for (i, &(_, ok)) in certified.iter().enumerate() {
        if !ok {
            let j = zeros + i;
            if j % 64 == 0 {
                cancel::check()?;
            }
            let b = banded.get_or_insert_with(Banded::new);
            v[j] = b.load(lengths, stiffness, j)?;
        }
    }
    // a recomputed load may have moved past a neighbour: keep the order
    v.sort_by(|a, b| a.total_cmp(b));
    if zeros == 0 && take > 0 {
        // the critical force exactly as `critical_force` reports it (both are certified;
        // this way the two agree to the last digit); where the banded iteration cannot
        // resolve it (a load far below its coefficients' scale), dqds's certified value stays
        let b = banded.get_or_insert_with(Banded::new);
        if let Ok(first) = b.critical_force(lengths, stiffness) {
            if first <= v.get(1).copied().unwrap_or(f64::INFINITY) {
                v[0] = first;
            }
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
///
/// Well-separated loads (relative gap above `1e-8` to both neighbours) take their shapes
/// [`multishift::W`] at a time ([`multishift::twisted`]), in parallel over the current thread
/// pool for long chains; mechanism modes, clusters and any shape that fails its Rayleigh
/// check are then done one by one (orthogonalised within their cluster, inverse iteration
/// as the fallback). Each mode's numbers depend only on the chain and its load, never on
/// the grouping, so 1 or N threads give the same bits.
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
    let sp = Spectrum::new(lengths, stiffness)?;
    let dqds_path = take.saturating_mul(4) > m || m <= 64;
    let piped = if dqds_path && parallel(take.saturating_mul(n)) {
        pipelined(lengths, stiffness, &sp, take)?
    } else {
        None
    };
    let (loads, mut slots) = match piped {
        Some(v) => v,
        None => (
            lowest_loads(&mut Banded::new(), lengths, stiffness, take)?,
            alloc::try_filled("the buckling modes", n, take, None)?,
        ),
    };
    let separated = |j: usize| {
        let x = loads[j];
        x > 0.0
            && (j == 0 || x - loads[j - 1] > CLUSTER * x)
            && loads.get(j + 1).map_or(true, |&y| y - x > CLUSTER * y)
    };
    // the modes of well-separated loads, W at a time
    let mut todo: Vec<(usize, f64)> = Vec::new();
    for j in 0..take {
        if !separated(j) {
            slots[j] = None;
        } else if slots[j].is_none() {
            todo.push((j, loads[j]));
        }
    }
    let per_group = if m > LANE_ROWS { 1 } else { multishift::W };
    let mut groups: Vec<LaneGroup<'_>> = todo.chunks(per_group).map(|g| (g, Vec::new())).collect();
    let work = todo.len() * n;
    // a few groups of a long chain: one task each, so that both cores get one
    let per_task = if groups.len() < 16 { 1 } else { 4 };
    for_chunks(&mut groups, per_task, work, |_, part| {
        cancel::check()?;
        let mut lanes = LaneShapes::new(n)?;
        for (group, modes) in part.iter_mut() {
            lanes.modes(&sp, lengths, stiffness, group, modes)?;
        }
        Ok(())
    })?;
    for (group, modes) in groups {
        for (&(j, _), mode) in group.iter().zip(modes) {
            slots[j] = mode;
        }
    }
    // mechanisms, clusters and failed shapes, one by one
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
    for (j, &load) in loads.iter().enumerate() {
        if slots[j].is_some() {
            cluster.clear();
            continue;
        }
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
                good = rq.is_finite() && is_mode(lengths, &q, rq, load);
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
        let mode = checked_mode(lengths, stiffness, &q, load)?
            .ok_or_else(|| fail(n, "the mode shape did not converge"))?;
        slots[j] = Some(mode);
    }
    let mut modes: Vec<Mode> = alloc::try_with_capacity("the buckling modes", n, take)?;
    modes.extend(slots.into_iter().flatten());
    for (j, mode) in modes.iter_mut().enumerate() {
        mode.stable = j == 0;
    }
    if modes.len() != take {
        return Err(fail(n, "a mode shape is missing"));
    }
    Ok(BucklingAnalysis {
        critical_force: loads.first().copied().unwrap_or(0.0),
        modes,
        eigenvalues: None,
        method: Method::Banded,
    })
}

/// Relative rounding bound of the Rayleigh quotient (eq. 39) evaluated from the joint
/// angles `q`: the link rotations `theta_j = q_1 + .. + q_j` are sums that may cancel
/// (links over many decades), each with an absolute error up to `j eps sum_{i<=j} |q_i|`, so
/// `sum L theta^2` is known to `~ 4 n eps sum L (sum |q|)^2` only.
fn rayleigh_slack(lengths: &[f64], q: &[f64]) -> f64 {
    let (mut theta, mut abs) = (0.0f64, 0.0f64);
    let (mut den, mut bound) = (0.0f64, 0.0f64);
    for (&l, &v) in lengths.iter().zip(q) {
        theta += v;
        abs += v.abs();
        den += l * theta * theta;
        bound += l * abs * abs;
    }
    4.0 * q.len() as f64 * f64::EPSILON * bound / den
}

/// Whether the shape `q` is a mode at `load`: its Rayleigh quotient `rq` within `1e-6`
/// relative of the load, or within the rounding bound of evaluating it from the angles.
fn is_mode(lengths: &[f64], q: &[f64], rq: f64, load: f64) -> bool {
    let miss = (rq - load).abs();
    miss <= SHAPE_OF_LOAD * load || miss <= rayleigh_slack(lengths, q) * load
}

/// The mode of the joint angles `q` at `load`, or `None` when it fails [`is_mode`] (a shape
/// that must be recomputed). The energy factor is reported as the certified load where the
/// evaluated quotient differs from it (by less than the check allows).
fn checked_mode(lengths: &[f64], stiffness: &[f64], q: &[f64], load: f64) -> Result<Option<Mode>> {
    let n = lengths.len();
    let mut mode = make_mode(lengths, stiffness, alloc_copy(q, n)?, None, load, false);
    let rq = mode.energy_factor;
    if load > 0.0 && !(rq.is_finite() && is_mode(lengths, &mode.angles, rq, load)) {
        return Ok(None);
    }
    if (rq - load).abs() > RAYLEIGH_EXACT * load || !rq.is_finite() {
        mode.energy_factor = load;
    }
    Ok(Some(mode))
}

/// Up to [`multishift::W`] loads `(index, load)` and their modes.
type LaneGroup<'a> = (&'a [(usize, f64)], Vec<Option<Mode>>);

/// Longest bidiagonal whose shapes are computed [`multishift::W`] at a time: the lanes'
/// work arrays take `5 W` doubles a row (`2^17` rows: 42 MB), and beyond that writing them
/// costs more than the lanes save; longer chains (few modes, as a rule) take the one-shift
/// factorisation load by load, each load its own task.
const LANE_ROWS: usize = 1 << 17;

/// Work arrays for the shapes of [`multishift::W`] loads at a time.
struct LaneShapes {
    work: multishift::TwistedWork,
    one: Option<Scratch>,
    z: Vec<f64>,
    q: Vec<f64>,
}

impl LaneShapes {
    fn new(n: usize) -> Result<Self> {
        let what = "the twisted factorisation";
        let m = n - 1;
        let lanes = if m > LANE_ROWS { 1 } else { multishift::W };
        let one = if m > LANE_ROWS {
            Some(Scratch {
                lp: alloc::try_filled(what, n, m, 0.0)?,
                um: alloc::try_filled(what, n, m, 0.0)?,
                s: alloc::try_filled(what, n, m, 0.0)?,
                p: alloc::try_filled(what, n, m, 0.0)?,
            })
        } else {
            None
        };
        Ok(LaneShapes {
            work: multishift::TwistedWork::default(),
            one,
            z: alloc::try_filled(what, n, lanes * m, 0.0)?,
            q: alloc::try_filled(what, n, n, 0.0)?,
        })
    }

    /// The checked modes ([`checked_mode`]) of up to `W` loads `(index, load)`, appended to
    /// `out` (`None` for a shape to recompute one by one).
    fn modes(
        &mut self,
        sp: &Spectrum,
        lengths: &[f64],
        stiffness: &[f64],
        group: &[(usize, f64)],
        out: &mut Vec<Option<Mode>>,
    ) -> Result<()> {
        let m = sp.n - 1;
        if let Some(sc) = self.one.as_mut() {
            for &(_, x) in group {
                let mut mode = None;
                if x > 0.0 && sp.twisted(x, &mut self.z, sc) {
                    sp.angles(lengths, &self.z, &mut self.q);
                    mode = checked_mode(lengths, stiffness, &self.q, x)?;
                }
                out.push(mode);
            }
            return Ok(());
        }
        let mut lambda = [group[0].1; multishift::W];
        for (i, &(_, x)) in group.iter().enumerate() {
            lambda[i] = x;
        }
        let mut ok = [false; multishift::W];
        let b = multishift::Bidiagonal {
            q: &sp.q,
            ee: &sp.ee,
            de: &sp.de,
            pivmin: sp.pivmin,
        };
        multishift::twisted(b, &lambda, &mut self.work, &mut self.z, &mut ok);
        for (i, &(_, x)) in group.iter().enumerate() {
            let mut mode = None;
            if ok[i] && x > 0.0 {
                sp.angles(lengths, &self.z[i * m..(i + 1) * m], &mut self.q);
                mode = checked_mode(lengths, stiffness, &self.q, x)?;
            }
            out.push(mode);
        }
        Ok(())
    }
}

/// A load from dqds with its two certificate counts and its shape.
struct Found {
    load: f64,
    lo: Option<usize>,
    hi: Option<usize>,
    mode: Option<Mode>,
}

/// Every load and most shapes with dqds and the shapes overlapped: dqds runs on this
/// thread and hands each load as it converges to a task on the pool, which counts its
/// certificate and computes its shape meanwhile. The loads are then certified exactly as
/// [`loads`] does (same counts, same recomputation, same order, the same critical force)
/// and each shape is the one the one-thread path computes for that load, so the result
/// does not depend on the threads. `Ok(None)` where dqds fails or its output is not what
/// [`loads`] certifies (the caller then takes the plain path).
#[allow(clippy::type_complexity)]
fn pipelined(
    lengths: &[f64],
    stiffness: &[f64],
    sp: &Spectrum,
    take: usize,
) -> Result<Option<(Vec<f64>, Vec<Option<Mode>>)>> {
    const W: usize = multishift::W;
    let n = lengths.len();
    let m = n - 1;
    let mut tgk = Tgk::default();
    tgk.setup(lengths, stiffness);
    let delta = certificate_width(m);
    let (tx, rx) = std::sync::mpsc::channel::<Vec<f64>>();
    let token = cancel::current();
    let (produced, consumed) = rayon::join(
        move || {
            let mut batch = Vec::with_capacity(W);
            let r = sp.dqds_loads_tapped(&mut |x| {
                batch.push(x);
                if batch.len() == W {
                    let _ = tx.send(std::mem::replace(&mut batch, Vec::with_capacity(W)));
                }
            });
            if !batch.is_empty() {
                let _ = tx.send(batch);
            }
            r
        },
        || {
            let run = || -> Result<Vec<Found>> {
                let mut lanes = LaneShapes::new(n)?;
                let mut found = Vec::new();
                let mut modes = Vec::with_capacity(W);
                for batch in rx {
                    cancel::check()?;
                    let mut c = Vec::with_capacity(2 * W);
                    for part in batch.chunks(W / 2) {
                        let mut s = [1.0; W];
                        for (i, &x) in part.iter().enumerate() {
                            s[2 * i] = x * (1.0 - delta);
                            s[2 * i + 1] = x * (1.0 + delta);
                        }
                        c.extend_from_slice(&multishift::counts(&tgk, &s)[..2 * part.len()]);
                    }
                    let group: Vec<(usize, f64)> = batch.iter().map(|&x| (0, x)).collect();
                    modes.clear();
                    lanes.modes(sp, lengths, stiffness, &group, &mut modes)?;
                    for (i, (&x, mode)) in batch.iter().zip(modes.drain(..)).enumerate() {
                        found.push(Found {
                            load: x,
                            lo: c[2 * i],
                            hi: c[2 * i + 1],
                            mode,
                        });
                    }
                }
                Ok(found)
            };
            match &token {
                Some(t) => cancel::scope(t, run),
                None => run(),
            }
        },
    );
    let found = consumed?;
    let Some((v, zeros)) = produced? else {
        return Ok(None);
    };
    if zeros != passive_count(stiffness).saturating_sub(1).min(m) {
        return Ok(None);
    }
    let mut found = found;
    found.sort_by(|a, b| a.load.total_cmp(&b.load));
    if found.len() != m - zeros || found.iter().zip(&v[zeros..]).any(|(f, &x)| f.load != x) {
        return Ok(None);
    }
    let mut pairs: Vec<(f64, Option<Mode>)> = v[..take].iter().map(|&x| (x, None)).collect();
    let mut banded: Option<Banded> = None;
    for j in zeros..take {
        let f = &mut found[j - zeros];
        let (Some(lo), Some(hi)) = (f.lo, f.hi) else {
            return Err(fail(n, "overflow in the Sturm sweep"));
        };
        if f.load > 0.0 && lo <= j && hi > j {
            pairs[j].1 = f.mode.take();
        } else {
            if j % 64 == 0 {
                cancel::check()?;
            }
            let b = banded.get_or_insert_with(Banded::new);
            pairs[j].0 = b.load(lengths, stiffness, j)?;
        }
    }
    // a recomputed load may have moved past a neighbour: keep the order
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    if zeros == 0 && take > 0 {
        // the critical force exactly as `critical_force` reports it (see `loads`)
        let b = banded.get_or_insert_with(Banded::new);
        if let Ok(first) = b.critical_force(lengths, stiffness) {
            if first <= pairs.get(1).map_or(f64::INFINITY, |p| p.0) && first != pairs[0].0 {
                pairs[0] = (first, None);
            }
        }
    }
    Ok(Some(pairs.into_iter().unzip()))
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
