//! Banded solver: the lowest buckling loads of the pencil `P y = lambda T y` ([`super::pencil`])
//! in O(n) time and memory per mode.
//!
//! # Method: Sturm-safeguarded shift-and-invert Rayleigh-quotient iteration
//!
//! Every step factors `P - sigma T = L D L^T` (pentadiagonal, `L` unit lower with two
//! sub-diagonals, no pivoting, O(n)) and uses that one factorisation twice:
//!
//! 1. **Sturm count.** By Sylvester's law of inertia (T is SPD), the number of negative pivots
//!    of `D` is the number of loads below `sigma`. Pivots smaller than `pivmin` in magnitude
//!    are replaced by `-pivmin`, as LAPACK's `dstebz` guards its tridiagonal Sturm count, so a
//!    singular shift neither divides by zero nor loses the count. The counts keep a bracket
//!    `[lo, hi]` with `count(lo) <= j < count(hi)` around the wanted `j`-th load.
//! 2. **Inverse iteration.** `x <- (P - sigma T)^-1 T x`, T-orthogonalised against the modes
//!    already found (for `count > 1`), then the shift becomes the Rayleigh quotient of the new
//!    `x` while it lies in the bracket (RQI, cubic convergence), the bracket's midpoint
//!    otherwise (bisection, which cannot lose the wanted load).
//!
//! The first steps (shift 0: `P` itself, SPD unless the chain is a mechanism) are plain
//! inverse iteration from a positive bump, which lands in the lowest mode's basin; RQI then
//! converges in two or three factorisations. On convergence the result is **certified**: the
//! Sturm count at `rho (1 - delta)` must be `<= j`, so no load was skipped (`delta` is
//! `1e-9` plus the round-off level of the count, `~1e3 eps cond`). A failed certificate
//! shrinks the bracket and the iteration goes on; after `MAX_ITER` factorisations the
//! result is [`Error::NoConvergence`], never a number.
//!
//! Why this combination: RQI alone is fastest but may converge to a wrong mode; bisection on
//! Sturm counts alone is safe but needs ~50 factorisations for full precision. Together:
//! about five O(n) factorisations per mode, with a proof (the count) that it is the lowest.
//!
//! **Accuracy at large n.** With `L = l/n`, `k = EI n/l` the pencil's condition grows like
//! `n^2`, so the shift seen by the factorisation is only accurate to `~eps n^2`. The load is
//! therefore never taken from the shift: it is the Rayleigh quotient
//! `sum k q^2 / sum L theta^2` computed from the differences of `y` directly, which is
//! accurate to the square of the vector's error.
//!
//! **Why hand-written.** Neither faer nor nalgebra has a banded (or any generalized
//! symmetric-definite) eigensolver, and LAPACK's banded driver `dsbgvx` first reduces the
//! band to tridiagonal form, O(n^2) work, which does not scale to `n = 10^6`.
//!
//! Memory: five pencil diagonals, three factor vectors and three work vectors, `8 * 11 n`
//! bytes (about 90 MB at `n = 10^6`), plus one vector per extra mode requested.

use super::pencil::{joint_angles, rayleigh_parts, Pencil};
use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::error::{Error, Result};

/// Cap on factorisations per mode.
pub const MAX_ITER: usize = 200;

/// Reusable workspace of the banded solver (no allocation once sized).
#[derive(Debug, Clone, Default)]
pub struct Banded {
    pen: Pencil,
    d: Vec<f64>,
    l1: Vec<f64>,
    l2: Vec<f64>,
    x: Vec<f64>,
    w: Vec<f64>,
    pmax: f64,
    tmax: f64,
    /// Found modes (T-normalised) and `T y` of each, for deflation.
    found: Vec<(Vec<f64>, Vec<f64>)>,
}

/// Deterministic pseudo-random numbers in `[-1, 1]` (a 64-bit LCG), so that start vectors
/// and results do not depend on anything but the input.
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

impl Banded {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    fn setup(&mut self, lengths: &[f64], stiffness: &[f64]) {
        self.pen.assemble(lengths, stiffness);
        let m = self.pen.m();
        for v in [
            &mut self.d,
            &mut self.l1,
            &mut self.l2,
            &mut self.x,
            &mut self.w,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        self.pmax = self.pen.p0.iter().fold(0.0f64, |a, &v| a.max(v.abs()));
        self.tmax = self.pen.t0.iter().fold(0.0f64, |a, &v| a.max(v.abs()));
        self.found.clear();
    }

    /// `L D L^T` of `P - sigma T`; returns the number of negative pivots (the Sturm count:
    /// loads below `sigma`).
    fn factor(&mut self, sigma: f64) -> usize {
        let m = self.pen.m();
        let pivmin = f64::EPSILON * f64::EPSILON * (self.pmax + sigma.abs() * self.tmax);
        let pivmin = pivmin.max(f64::MIN_POSITIVE);
        let (p0, p1, p2) = (&self.pen.p0, &self.pen.p1, &self.pen.p2);
        let (t0, t1) = (&self.pen.t0, &self.pen.t1);
        let (d, l1, l2) = (&mut self.d[..m], &mut self.l1[..m], &mut self.l2[..m]);
        let mut neg = 0;
        // Carried values of the two previous rows.
        let (mut d1, mut d2) = (0.0, 0.0); // d[i-1], d[i-2]
        let (mut a1, mut a2) = (0.0, 0.0); // l1[i-1], l1[i-2]
        let (mut b1, mut b2) = (0.0, 0.0); // l2[i-1], l2[i-2]
        for i in 0..m {
            let mut di = p0[i] - sigma * t0[i] - a1 * a1 * d1 - b2 * b2 * d2;
            if di.abs() < pivmin {
                di = -pivmin;
            }
            if di < 0.0 {
                neg += 1;
            }
            d[i] = di;
            let li1 = if i + 1 < m {
                (p1[i] - sigma * t1[i] - b1 * a1 * d1) / di
            } else {
                0.0
            };
            let li2 = if i + 2 < m { p2[i] / di } else { 0.0 };
            l1[i] = li1;
            l2[i] = li2;
            d2 = d1;
            d1 = di;
            a2 = a1;
            a1 = li1;
            b2 = b1;
            b1 = li2;
        }
        let _ = a2;
        neg
    }

    /// Solves `L D L^T x = b` in place.
    fn solve(&self, b: &mut [f64]) {
        let m = self.pen.m();
        let (d, l1, l2) = (&self.d[..m], &self.l1[..m], &self.l2[..m]);
        let b = &mut b[..m];
        for i in 0..m {
            let mut v = b[i];
            if i >= 1 {
                v -= l1[i - 1] * b[i - 1];
            }
            if i >= 2 {
                v -= l2[i - 2] * b[i - 2];
            }
            b[i] = v;
        }
        for i in 0..m {
            b[i] /= d[i];
        }
        for i in (0..m).rev() {
            let mut v = b[i];
            if i + 1 < m {
                v -= l1[i] * b[i + 1];
            }
            if i + 2 < m {
                v -= l2[i] * b[i + 2];
            }
            b[i] = v;
        }
    }

    /// T-orthogonalises `x` against the found modes (twice, for stability) and scales it to
    /// unit max-norm. Returns false when nothing is left.
    fn deflate_normalise(x: &mut [f64], found: &[(Vec<f64>, Vec<f64>)]) -> bool {
        for _ in 0..2 {
            for (y, ty) in found {
                let c: f64 = ty.iter().zip(x.iter()).map(|(a, b)| a * b).sum();
                x.iter_mut().zip(y).for_each(|(xi, yi)| *xi -= c * yi);
            }
        }
        let mx = x.iter().fold(0.0f64, |a, &v| a.max(v.abs()));
        if !(mx > 0.0 && mx.is_finite()) {
            return false;
        }
        let s = 1.0 / mx;
        x.iter_mut().for_each(|v| *v *= s);
        true
    }

    /// One inverse-iteration step with the current factorisation: `x <- (LDL^T)^-1 T x`.
    fn step(&mut self) -> bool {
        let m = self.pen.m();
        let mut w = std::mem::take(&mut self.w);
        self.pen.t_mul(&self.x, &mut w);
        self.solve(&mut w);
        std::mem::swap(&mut self.x, &mut w);
        self.w = w;
        let _ = m;
        Self::deflate_normalise(&mut self.x, &self.found)
    }

    fn start_vector(&mut self, lengths: &[f64], j: usize) {
        let m = self.pen.m();
        let total: f64 = lengths.iter().sum();
        let mut seed = 0x9E37_79B9_7F4A_7C15u64 ^ (j as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut s = 0.0;
        for i in 0..m {
            s += lengths[i];
            let bump = if j == 0 {
                s * (total - s) / (total * total)
            } else {
                0.0
            };
            let r = lcg(&mut seed);
            self.x[i] = bump + if j == 0 { 1e-3 * r } else { r };
        }
    }

    /// The `j`-th load (0-based) and its vector (left in `self.x`). `lo0` is a lower bound
    /// with `count(lo0) <= j`; `sigma0` is the first shift (its count is not trusted).
    fn eig(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        j: usize,
        lo0: f64,
        sigma0: f64,
    ) -> Result<f64> {
        self.start_vector(lengths, j);
        if !Self::deflate_normalise(&mut self.x, &self.found) {
            return Err(self.fail(0, "the start vector vanished"));
        }
        let (mut lo, mut hi) = (lo0, f64::INFINITY);
        let mut sigma = sigma0;
        let (mut rho_prev, mut change_prev) = (f64::NAN, f64::INFINITY);
        let mut first = true;
        let mut rho = f64::NAN;
        for it in 0..MAX_ITER {
            let c = self.factor(sigma);
            if !first {
                if c <= j {
                    lo = lo.max(sigma);
                } else {
                    hi = hi.min(sigma);
                }
            }
            let steps = if first { 2 } else { 1 };
            first = false;
            for _ in 0..steps {
                if !self.step() {
                    return Err(self.fail(it, "the iteration vector vanished or overflowed"));
                }
            }
            let (num, den) = rayleigh_parts(lengths, stiffness, &self.x);
            rho = num / den;
            if !rho.is_finite() {
                return Err(self.fail(it, "non-finite Rayleigh quotient"));
            }
            let change = (rho - rho_prev).abs();
            let scale = rho.abs().max(f64::MIN_POSITIVE);
            let converged = change <= 1e-14 * scale
                || (change <= 1e-9 * scale && change >= 0.5 * change_prev)
                || rho <= 0.0;
            if converged {
                // Certificate: no load below rho (1 - delta) beyond the j already found.
                let sumsq: f64 = self.x.iter().map(|v| v * v).sum();
                let cond = if num > 0.0 {
                    self.pmax * sumsq / num
                } else {
                    f64::INFINITY
                };
                let delta = 1e-9 + 1e3 * f64::EPSILON * cond;
                if delta > 0.25 {
                    // The Sturm counts of the assembled pencil are round-off at this
                    // conditioning: refuse rather than return an uncertified number.
                    return Err(self.fail(
                        it,
                        &format!("pencil too ill-conditioned to certify (cond ~ {cond:.1e})"),
                    ));
                }
                let s = rho * (1.0 - delta);
                if s <= lo || rho <= 0.0 {
                    return Ok(rho.max(0.0));
                }
                if self.factor(s) <= j {
                    return Ok(rho);
                }
                // Converged to a higher load: keep searching below s.
                hi = hi.min(s);
                rho_prev = f64::NAN;
                change_prev = f64::INFINITY;
                sigma = Self::mid(lo, hi);
                continue;
            }
            change_prev = if rho_prev.is_finite() {
                change
            } else {
                f64::INFINITY
            };
            rho_prev = rho;
            sigma = if rho > lo && rho < hi {
                rho
            } else if hi.is_finite() {
                Self::mid(lo, hi)
            } else {
                2.0 * rho.max(lo)
            };
        }
        Err(self.fail(MAX_ITER, &format!("last Rayleigh quotient {rho:.6e}")))
    }

    fn mid(lo: f64, hi: f64) -> f64 {
        if lo <= 0.0 {
            0.25 * hi
        } else if hi > 4.0 * lo {
            (lo * hi).sqrt()
        } else {
            0.5 * (lo + hi)
        }
    }

    fn fail(&self, iterations: usize, what: &str) -> Error {
        Error::NoConvergence {
            method: "banded",
            iterations,
            residual: f64::NAN,
            hint: format!(
                "shift-invert Rayleigh iteration on a chain of {} links: {what}",
                self.pen.m() + 1
            ),
        }
    }

    /// Zero-load mechanism modes: inverse iteration with a small negative shift (P + tau T is
    /// SPD), deflated against the modes found so far.
    fn mechanism_mode(&mut self, lengths: &[f64], j: usize, tau: f64) -> Result<()> {
        self.start_vector(lengths, j + 1);
        if !Self::deflate_normalise(&mut self.x, &self.found) {
            return Err(self.fail(0, "the start vector vanished"));
        }
        self.factor(-tau);
        let mut prev = self.x.clone();
        for it in 0..MAX_ITER {
            if !self.step() {
                return Err(self.fail(it, "the mechanism vector vanished"));
            }
            let diff = self
                .x
                .iter()
                .zip(&prev)
                .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()));
            if diff <= 1e-13 {
                return Ok(());
            }
            prev.copy_from_slice(&self.x);
        }
        Err(self.fail(MAX_ITER, "the mechanism mode did not settle"))
    }

    /// Records `self.x` as a found mode (T-normalised).
    fn push_found(&mut self) {
        let m = self.pen.m();
        let mut ty = vec![0.0; m];
        self.pen.t_mul(&self.x, &mut ty);
        let nrm: f64 = ty
            .iter()
            .zip(&self.x)
            .map(|(a, b)| a * b)
            .sum::<f64>()
            .sqrt();
        let y: Vec<f64> = self.x.iter().map(|v| v / nrm).collect();
        ty.iter_mut().for_each(|v| *v /= nrm);
        self.found.push((y, ty));
    }

    /// Critical force of the chain (validated input assumed), reusing this workspace.
    pub fn critical_force(&mut self, lengths: &[f64], stiffness: &[f64]) -> Result<f64> {
        if passive_count(stiffness) >= 2 {
            return Ok(0.0);
        }
        self.setup(lengths, stiffness);
        self.eig(lengths, stiffness, 0, 0.0, 0.0)
    }

    /// The lowest `count` modes.
    pub fn modes(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        count: usize,
    ) -> Result<Vec<(f64, Vec<f64>)>> {
        self.setup(lengths, stiffness);
        let m = self.pen.m();
        let count = count.min(m);
        let zeros = passive_count(stiffness).saturating_sub(1);
        let kpos = stiffness
            .iter()
            .filter(|&&k| k > 0.0)
            .fold(f64::INFINITY, |a, &k| a.min(k));
        let total: f64 = lengths.iter().sum();
        let tau = 1e-9 * kpos / total;
        let mut out = Vec::with_capacity(count);
        for j in 0..count {
            let load = if j < zeros {
                self.mechanism_mode(lengths, j, tau)?;
                0.0
            } else if j == 0 {
                self.eig(lengths, stiffness, 0, 0.0, 0.0)?
            } else {
                let prev: f64 = out.last().map(|(l, _): &(f64, Vec<f64>)| *l).unwrap_or(0.0);
                let (lo, s0) = if prev > 0.0 {
                    (prev * (1.0 - 1e-9), prev * 0.99)
                } else {
                    (0.0, -tau)
                };
                self.eig(lengths, stiffness, j, lo, s0)?
            };
            out.push((load, self.x.clone()));
            self.push_found();
        }
        Ok(out)
    }
}

/// Critical force by the banded solver (validated input assumed). O(n).
pub fn critical_force(lengths: &[f64], stiffness: &[f64]) -> Result<f64> {
    Banded::new().critical_force(lengths, stiffness)
}

/// The lowest `count` modes as a [`BucklingAnalysis`].
pub fn analysis(lengths: &[f64], stiffness: &[f64], count: usize) -> Result<BucklingAnalysis> {
    let n = lengths.len();
    let mut ws = Banded::new();
    let found = ws.modes(lengths, stiffness, count)?;
    let mut order: Vec<usize> = (0..found.len()).collect();
    order.sort_by(|&a, &b| found[a].0.total_cmp(&found[b].0));
    let mut q = vec![0.0; n];
    let modes: Vec<Mode> = order
        .iter()
        .enumerate()
        .map(|(rank, &i)| {
            let (load, ref y) = found[i];
            joint_angles(lengths, y, &mut q);
            make_mode(lengths, stiffness, q.clone(), None, load, rank == 0)
        })
        .collect();
    Ok(BucklingAnalysis {
        critical_force: modes.first().map(|m| m.load).unwrap_or(0.0),
        modes,
        eigenvalues: None,
        method: Method::Banded,
    })
}
