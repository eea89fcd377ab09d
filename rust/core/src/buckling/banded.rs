//! Banded solver: the lowest buckling loads in O(n) time and memory per load, to high
//! relative accuracy, with a Sturm-count certificate for each.
//!
//! # Method
//!
//! The loads are the squared singular values of a bidiagonal matrix `C` built from the chain
//! (passive base), or the roots of a rank-one-updated (bordered) version of it (elastic base);
//! see [`super::bidiagonal`]. One O(n) sweep over the Golub-Kahan form of `C` at a shift `s`
//! gives, at once and without any division on the data path,
//!
//! - the **Sturm count** `#loads < s` (pivot signs of `TGK - sqrt(s) I`, plus Haynsworth's
//!   inertia correction `[1 + kappa g(s) <= 0]` for an elastic base), which keeps the
//!   relative accuracy of the bidiagonal: every pivot is exact for entries perturbed by a few
//!   ulps, so the count is right for all loads but those within ~`n eps` relatively of `s`;
//! - the characteristic polynomial `F(s) ∝ det(P - s T)` and its first two derivatives.
//!
//! Each load is found by **Laguerre's iteration** on `F` inside a Sturm bracket. `F` has only
//! real roots (the loads), and for such polynomials Laguerre's step taken towards the side
//! that holds the wanted root never passes it and converges cubically (Li and Zeng, *SIAM J.
//! Matrix Anal. Appl.* 1994, used it for symmetric tridiagonals): from `s = 0` (count 0) the
//! rightward step goes monotonically to the lowest load, typically in 3 to 6 sweeps; loads
//! already found (and the zero loads of a mechanism) are deflated implicitly
//! (`F'/F - sum 1/(s - r)`). Whenever the step would leave the bracket, or the count shows
//! that the wanted load is not the neighbouring root, the step is a bisection of the bracket
//! instead (geometric when it spans decades), so convergence never depends on the start.
//! A converged value `v` is **certified** by counts at `v (1 -+ delta)` (`delta = 1e-13`, up
//! to `1e-11` at `n = 10^6`, widened eightfold after a failed certificate): exactly the
//! wanted number of loads lies below. After [`MAX_ITER`] sweeps for one load the answer is
//! [`Error::NoConvergence`], never a number.
//!
//! Why this and not shift-invert iteration on the assembled pentadiagonal
//! `P - sigma T`: that factorisation loses `eps * cond` (cond ~ `n^2 .. n^4`, worse with
//! spread data), both in the shift and in the Sturm count; the bidiagonal form loses nothing
//! but a few ulps per entry. Why Laguerre rather than bisection (~55 sweeps) or unshifted
//! inverse iteration (rate `lambda_1/lambda_2`, unbounded for close loads): a handful of
//! sweeps at every `n` and data spread, and the sweep computes the derivatives alongside the
//! count at almost no extra cost (they run in parallel with the count's dependency chain).
//!
//! Why hand-written: neither faer nor nalgebra has a banded, bidiagonal-bisection or
//! symmetric-definite generalized eigensolver, and LAPACK's banded driver `dsbgvx` reduces
//! the band to tridiagonal form first, O(n^2), which does not scale to `n = 10^6`.
//!
//! # Mode shapes
//!
//! The shape of each load (node displacements `y`, then `q = Dq y` and `fy`) comes from the
//! tridiagonal form `(K' T - lambda I + kappa t e_1^T) y = 0` (see `Shapes::tridiagonal_shape`):
//! three steps of inverse iteration at the certified load, T-orthogonal to the shapes already
//! found. Its entries are of the size of the loads, so the shapes stay accurate at any `n`
//! (the Euler column's half-sine to `1e-6` at `n = 10^6`), where inverse iteration on the
//! assembled pentadiagonal pencil (kept as the fallback) loses them past `n ~ 10^4`.
//! Zero-load mechanism modes are exact: motion in two passive joints that keeps the tip on the
//! axis. A shape whose Rayleigh quotient (eq. 39) misses the certified load by more than
//! `1e-6` is reported as [`Error::NoConvergence`], never returned; within that, the reported
//! energy factor is the certified load when the quotient differs from it by more than `1e-12`.
//!
//! Memory: three coefficients per link (24 MB at `n = 10^6`) for the loads; the shapes add the
//! pencil (eleven vectors) when requested. Results depend on the input only (deterministic).

use super::bidiagonal::{Eval, Tgk};
use super::pencil::{joint_angles, Pencil};
use super::tolerances::{certificate_width, RAYLEIGH_EXACT, SHAPE_OF_LOAD};
use super::tridiagonal::TridiagonalLu;
use super::{make_mode, passive_count, BucklingAnalysis, Method, Mode};
use crate::error::{Error, Result};
use crate::norms::max_abs;

/// Cap on sweeps per load.
pub const MAX_ITER: usize = 200;

/// Relative step below which Laguerre's iteration has converged.
const TOL: f64 = 4.0 * f64::EPSILON;

/// Reusable workspace of the banded solver (no allocation once sized).
#[derive(Debug, Clone, Default)]
pub struct Banded {
    tgk: Tgk,
    /// Loads found so far (deflated in Laguerre's iteration).
    found: Vec<f64>,
}

/// A step of the solver that broke down (no iteration cap was reached).
fn fail(n: usize, what: &str) -> Error {
    Error::breakdown("banded", format!("chain of {n} links: {what}"))
}

/// The iteration ran through its cap of `iterations` steps.
fn unconverged(n: usize, iterations: usize, what: &str) -> Error {
    Error::NoConvergence {
        method: "banded",
        iterations,
        residual: f64::NAN,
        hint: format!("chain of {n} links: {what}"),
    }
}

fn mid(lo: f64, hi: f64) -> f64 {
    if lo <= 0.0 {
        hi / 64.0
    } else if hi > 8.0 * lo {
        (lo * hi).sqrt()
    } else {
        0.5 * (lo + hi)
    }
}

/// Laguerre's step from `x` towards the right (`right`) or left neighbouring root, with the
/// roots `defl` and `zeros` roots at 0 deflated; `deg` roots remain.
fn laguerre(ev: &Eval, x: f64, deg: usize, defl: &[f64], zeros: usize, right: bool) -> f64 {
    let (mut g, mut h) = (ev.g, ev.h);
    if !g.is_finite() {
        return x; // F(x) == 0: x is a root
    }
    if zeros > 0 {
        let z = zeros as f64;
        g -= z / x;
        h -= z / (x * x);
    }
    for &r in defl {
        let d = 1.0 / (x - r);
        g -= d;
        h -= d * d;
    }
    if deg <= 1 {
        return x - 1.0 / g;
    }
    let d = deg as f64;
    let disc = ((d - 1.0) * (d * h - g * g)).max(0.0).sqrt();
    let den = if right { g - disc } else { g + disc };
    x - d / den
}

impl Banded {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    fn delta0(&self) -> f64 {
        certificate_width(self.tgk.m())
    }

    fn count(&self, s: f64) -> Result<usize> {
        self.tgk
            .count(s)
            .ok_or_else(|| fail(self.tgk.m() + 1, "overflow in the Sturm sweep"))
    }

    /// The `j`-th load (0-based) given a bracket `count(lo) <= j < count(hi)`, starting at
    /// `x0` in `[lo, hi]`. `zeros` loads at 0 and `self.found` are deflated. Returns the load
    /// and the certified bracket.
    fn root(
        &self,
        j: usize,
        mut lo: f64,
        mut hi: f64,
        x0: f64,
        zeros: usize,
    ) -> Result<(f64, f64, f64)> {
        let m = self.tgk.m();
        let n = m + 1;
        let deg = m.saturating_sub(zeros + self.found.len()).max(1);
        let mut delta = self.delta0();
        let mut x = if x0 > 0.0 || zeros == 0 {
            x0
        } else {
            mid(lo, hi)
        };
        for it in 0..MAX_ITER {
            if hi - lo <= 2.0 * delta * lo {
                return self.positive(j, zeros, (0.5 * (lo + hi), lo, hi));
            }
            let ev = self
                .tgk
                .eval(x)
                .ok_or_else(|| fail(n, &format!("overflow in the Sturm sweep (iteration {it})")))?;
            if ev.count <= j {
                lo = lo.max(x);
            } else {
                hi = hi.min(x);
            }
            let cand = if (ev.count == j || ev.count == j + 1) && (x > 0.0 || zeros == 0) {
                laguerre(&ev, x, deg, &self.found, zeros, ev.count == j)
            } else {
                f64::NAN
            };
            if !(cand >= lo && cand <= hi) {
                x = mid(lo, hi);
                continue;
            }
            if (cand - x).abs() > TOL * cand {
                x = cand;
                continue;
            }
            // Converged: certify with counts at cand (1 -+ delta).
            let (a, b) = (cand * (1.0 - delta), cand * (1.0 + delta));
            let mut ok = true;
            if lo < a {
                if self.count(a)? <= j {
                    lo = a;
                } else {
                    hi = hi.min(a);
                    ok = false;
                }
            }
            if ok && hi > b {
                if self.count(b)? > j {
                    hi = b;
                } else {
                    lo = lo.max(b);
                    ok = false;
                }
            }
            if ok {
                return self.positive(j, zeros, (cand, lo, hi));
            }
            delta *= 8.0;
            x = mid(lo, hi);
        }
        Err(unconverged(
            n,
            MAX_ITER,
            &format!("Laguerre/bisection for load {j} (bracket [{lo:.6e}, {hi:.6e}])"),
        ))
    }

    /// The root `r` of [`Banded::root`] unless it is a zero load where the chain has none
    /// (`j >= zeros`): a load far below the scale of the sweep's coefficients, which this
    /// iteration cannot resolve. That is an error, never a zero (a mechanism's value).
    fn positive(&self, j: usize, zeros: usize, r: (f64, f64, f64)) -> Result<(f64, f64, f64)> {
        if r.0 > 0.0 || j < zeros {
            return Ok(r);
        }
        Err(Error::breakdown(
            "banded",
            format!(
                "load {j} of a chain of {} links is below the resolution of the banded \
                 iteration (upper bound {:.3e}); buckling_modes computes it by dqds",
                self.tgk.m() + 1,
                self.tgk.upper
            ),
        ))
    }

    /// Critical force of the chain, reusing this workspace (the input is validated: an
    /// invalid chain is [`crate::Error::InvalidInput`]).
    pub fn critical_force(&mut self, lengths: &[f64], stiffness: &[f64]) -> Result<f64> {
        crate::chain::validate(lengths, stiffness)?;
        self.critical_force_valid(lengths, stiffness)
    }

    /// [`Banded::critical_force`] of a chain already validated (a [`crate::Chain`]): no
    /// second pass over the input.
    pub(crate) fn critical_force_valid(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
    ) -> Result<f64> {
        if passive_count(stiffness) >= 2 {
            return Ok(0.0);
        }
        // certified alike, faster: the lanes kernel's schedule or the lean sweep
        if let Some(v) = super::lean::lowest_load(lengths, stiffness)? {
            return Ok(v);
        }
        self.tgk.setup(lengths, stiffness);
        self.found.clear();
        let hi = self.tgk.upper;
        self.root(0, 0.0, hi, 0.0, 0).map(|r| r.0)
    }

    /// The `j`-th load (0-based, ascending), certified, on its own (no other load needed):
    /// Laguerre/bisection in the full Sturm bracket.
    pub fn load(&mut self, lengths: &[f64], stiffness: &[f64], j: usize) -> Result<f64> {
        crate::chain::validate(lengths, stiffness)?;
        self.tgk.setup(lengths, stiffness);
        self.found.clear();
        let zeros = passive_count(stiffness).saturating_sub(1);
        if j < zeros {
            return Ok(0.0);
        }
        let hi = self.tgk.upper;
        self.root(j, 0.0, hi, 0.0, zeros).map(|r| r.0)
    }

    /// Number of loads `< s` of the chain of the last [`Banded::critical_force`] or
    /// [`Banded::loads`] call (one Sturm sweep).
    pub fn count_below(&self, s: f64) -> Result<usize> {
        self.count(s)
    }

    /// The lowest `count` loads, ascending (zero for the mechanism modes of a mechanism).
    pub fn loads(&mut self, lengths: &[f64], stiffness: &[f64], count: usize) -> Result<Vec<f64>> {
        crate::chain::validate(lengths, stiffness)?;
        self.tgk.setup(lengths, stiffness);
        self.found.clear();
        let m = self.tgk.m();
        let count = count.min(m);
        let zeros = passive_count(stiffness).saturating_sub(1).min(m);
        let mut out = vec![0.0; count.min(zeros)];
        let (mut lo, mut hi_prev) = (0.0, 0.0);
        let upper = self.tgk.upper;
        for j in zeros..count {
            if j > zeros && self.count(hi_prev)? > j {
                // within the previous certified bracket
                let v = *out.last().unwrap_or(&0.0);
                out.push(v);
                self.found.push(v);
                continue;
            }
            let x0 = match self.found.last() {
                Some(&v) => (v * (1.0 + 1e-3)).min(upper).max(lo),
                None => 0.0,
            };
            let (v, _, hi) = self.root(j, lo, upper, x0, zeros)?;
            out.push(v);
            self.found.push(v);
            lo = hi;
            hi_prev = hi;
        }
        Ok(out)
    }
}

/// Critical force by the banded solver (validated input assumed). O(n).
pub fn critical_force(lengths: &[f64], stiffness: &[f64]) -> Result<f64> {
    Banded::new().critical_force(lengths, stiffness)
}

/// The lowest `count` modes as a [`BucklingAnalysis`]: certified loads, shapes by inverse
/// iteration (see the module notes).
pub fn analysis(lengths: &[f64], stiffness: &[f64], count: usize) -> Result<BucklingAnalysis> {
    crate::chain::validate(lengths, stiffness)?;
    let n = lengths.len();
    let mut loads = Banded::new().loads(lengths, stiffness, count)?;
    // the lowest load as `critical_force` gives it (the same certified number, bit for bit)
    if loads.first().is_some_and(|&v| v > 0.0) {
        if let Some(v) = super::lean::lowest_load(lengths, stiffness)? {
            loads[0] = v;
        }
    }
    let mut sh = Shapes::default();
    sh.setup(lengths, stiffness);
    let mut q = vec![0.0; n];
    let mut modes: Vec<Mode> = Vec::with_capacity(loads.len());
    for (j, &load) in loads.iter().enumerate() {
        let mut mode = if load == 0.0 {
            // the solver puts exactly (passive joints - 1) loads at zero, one per closed form
            if !sh.exact_mechanism_mode(lengths, stiffness, j) {
                return Err(fail(n, "a mechanism mode vanished"));
            }
            joint_angles(lengths, &sh.x, &mut q);
            make_mode(lengths, stiffness, q.clone(), None, load, j == 0)
        } else {
            // The tridiagonal form first (accurate at any n); the pentadiagonal inverse
            // iteration only where it fails (repeated loads). A shape whose Rayleigh quotient
            // misses the certified load by more than 1e-6 is an error, never a result.
            let mut best = None;
            for tridiagonal in [true, false] {
                let ok = if tridiagonal {
                    sh.tridiagonal_shape(lengths, stiffness, j, load)
                } else {
                    sh.shape(lengths, j, load).is_ok()
                };
                if !ok {
                    continue;
                }
                joint_angles(lengths, &sh.x, &mut q);
                let mode = make_mode(lengths, stiffness, q.clone(), None, load, j == 0);
                if (mode.energy_factor - load).abs() <= SHAPE_OF_LOAD * load {
                    best = Some(mode);
                    break;
                }
            }
            best.ok_or_else(|| unconverged(n, 4, "the mode shape"))?
        };
        if (mode.energy_factor - load).abs() > RAYLEIGH_EXACT * load
            || !mode.energy_factor.is_finite()
        {
            mode.energy_factor = load;
        }
        modes.push(mode);
        sh.push_found();
    }
    Ok(BucklingAnalysis {
        critical_force: loads.first().copied().unwrap_or(0.0),
        modes,
        eigenvalues: None,
        method: Method::Banded,
    })
}

/// Inverse-iteration shapes in node displacements `y` for what the twisted factorisation of
/// [`super::spectrum`] leaves: the closed-form mechanism modes and shapes inside clusters of
/// (nearly) equal loads.
pub(crate) struct ShapeSolver {
    sh: Shapes,
}

impl ShapeSolver {
    pub(crate) fn new(lengths: &[f64], stiffness: &[f64]) -> Self {
        let mut sh = Shapes::default();
        sh.setup(lengths, stiffness);
        ShapeSolver { sh }
    }

    /// `y` of the `j`-th zero-load mode, T-orthogonal to the previous ones.
    pub(crate) fn mechanism(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        j: usize,
    ) -> Option<Vec<f64>> {
        if !self.sh.exact_mechanism_mode(lengths, stiffness, j) {
            return None;
        }
        let y = self.sh.x.clone();
        self.sh.push_found();
        Some(y)
    }

    /// `y` of the shape at `load`, T-orthogonal to `found` (T-normalised pairs `(y, T y)`),
    /// whose Rayleigh quotient is within `1e-6` of `load`; `None` when none converges.
    pub(crate) fn shape(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        j: usize,
        load: f64,
        found: Vec<(Vec<f64>, Vec<f64>)>,
    ) -> Option<Vec<f64>> {
        let saved = std::mem::replace(&mut self.sh.found, found);
        let mut res = None;
        for tridiagonal in [true, false] {
            let ok = if tridiagonal {
                self.sh.tridiagonal_shape(lengths, stiffness, j, load)
            } else {
                self.sh.shape(lengths, j, load).is_ok()
            };
            if !ok {
                continue;
            }
            let (num, den) = super::pencil::rayleigh_parts(lengths, stiffness, &self.sh.x);
            if (num / den - load).abs() <= SHAPE_OF_LOAD * load {
                res = Some(self.sh.x.clone());
                break;
            }
        }
        self.sh.found = saved;
        res
    }
}

/// Deterministic pseudo-random numbers in `[-1, 1]` (a 64-bit LCG), so that start vectors
/// and results do not depend on anything but the input.
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// Inverse iteration on the assembled pencil, for the mode shapes only.
#[derive(Debug, Clone, Default)]
struct Shapes {
    pen: Pencil,
    d: Vec<f64>,
    l1: Vec<f64>,
    l2: Vec<f64>,
    x: Vec<f64>,
    w: Vec<f64>,
    pmax: f64,
    tmax: f64,
    /// Found shapes (T-normalised) and `T y` of each, for deflation.
    found: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Shapes {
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
        self.pmax = max_abs(&self.pen.p0);
        self.tmax = max_abs(&self.pen.t0);
        self.found.clear();
    }

    /// The shape of the load `load > 0` from the tridiagonal form of the problem (module
    /// notes): `P y = lambda T y` is `(M + kappa t e_1^T) y = 0` with `M = K' T - lambda I`
    /// (`K' = diag(k_2..k_n)`, tridiagonal), `t = T^-1 e_1` and `kappa = k_1 / L_1^2`. Three
    /// steps of inverse iteration, each one tridiagonal solve with partial pivoting plus the
    /// Sherman-Morrison correction of the rank-one term; T-orthogonal to the shapes found
    /// before. `M`'s entries are of the size of the loads, not of `P`'s (`~n^2` smaller for a
    /// fine chain), so the shape stays accurate where the pentadiagonal pencil does not.
    /// Returns false when a solve breaks down.
    fn tridiagonal_shape(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        j: usize,
        load: f64,
    ) -> bool {
        let m = self.pen.m();
        let (t0, t1) = (&self.pen.t0[..m], &self.pen.t1[..m.saturating_sub(1)]);
        let kp = &stiffness[1..];
        let diag: Vec<f64> = (0..m).map(|i| kp[i] * t0[i] - load).collect();
        let sub: Vec<f64> = (1..m).map(|i| kp[i] * t1[i - 1]).collect();
        let sup: Vec<f64> = (0..m.saturating_sub(1)).map(|i| kp[i] * t1[i]).collect();
        let Some(lu) = TridiagonalLu::new(&sub, &diag, &sup) else {
            return false;
        };
        let kappa = stiffness[0] / (lengths[0] * lengths[0]);
        // w = M^-1 t, with t = T^-1 e_1 (T is SPD: no pivoting needed, but the same solver)
        let w = if kappa > 0.0 {
            let Some(tt) = TridiagonalLu::new(t1, t0, t1) else {
                return false;
            };
            let mut w = vec![0.0; m];
            w[0] = 1.0;
            tt.solve(&mut w);
            lu.solve(&mut w);
            Some(w)
        } else {
            None
        };
        self.start_vector(lengths, j);
        if !Self::deflate_normalise(&mut self.x, &self.found) {
            return false;
        }
        for _ in 0..3 {
            lu.solve(&mut self.x);
            if let Some(w) = &w {
                // (M + kappa t e_1^T)^-1 b = u - kappa u_1 / (1 + kappa w_1) w, u = M^-1 b
                let c = kappa * self.x[0] / (1.0 + kappa * w[0]);
                self.x.iter_mut().zip(w).for_each(|(x, wi)| *x -= c * wi);
            }
            if !Self::deflate_normalise(&mut self.x, &self.found) {
                return false;
            }
        }
        true
    }

    /// Two (up to four, until the direction settles) inverse-iteration steps at the accurate
    /// load.
    fn shape(&mut self, lengths: &[f64], j: usize, load: f64) -> Result<()> {
        self.start_vector(lengths, j);
        if !Self::deflate_normalise(&mut self.x, &self.found) {
            return Err(fail(self.pen.m() + 1, "the start vector vanished"));
        }
        self.factor(load);
        let mut prev = self.x.clone();
        for it in 0..4 {
            if !self.step() {
                return Err(fail(
                    self.pen.m() + 1,
                    &format!("the shape iteration vanished (iteration {it})"),
                ));
            }
            let same = self
                .x
                .iter()
                .zip(&prev)
                .all(|(a, b)| (a - b).abs() <= 1e-10);
            let flip = self
                .x
                .iter()
                .zip(&prev)
                .all(|(a, b)| (a + b).abs() <= 1e-10);
            if it >= 1 && (same || flip) {
                break;
            }
            prev.copy_from_slice(&self.x);
        }
        Ok(())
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
        let mx = max_abs(x);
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
        for (i, &len) in lengths[..m].iter().enumerate() {
            s += len;
            let bump = if j == 0 {
                s * (total - s) / (total * total)
            } else {
                0.0
            };
            let r = lcg(&mut seed);
            self.x[i] = bump + if j == 0 { 1e-3 * r } else { r };
        }
    }

    /// The `j`-th zero-load mechanism mode in closed form: the chain moves only in its passive
    /// joints `a < b` (consecutive ones), `q_a = S0_b`, `q_b = -S0_a` (`S0_i` the length from
    /// joint `i` to the tip), which keeps the tip on the axis (`y_n = sum S0_i q_i = 0`);
    /// T-orthogonal to the shapes found before. Exact, so the modes deflated against it stay
    /// accurate. Returns false if the chain has fewer than `j + 2` passive joints.
    fn exact_mechanism_mode(&mut self, lengths: &[f64], stiffness: &[f64], j: usize) -> bool {
        let passive: Vec<usize> = (0..stiffness.len())
            .filter(|&i| stiffness[i] == 0.0)
            .collect();
        if passive.len() < j + 2 {
            return false;
        }
        let (a, b) = (passive[j], passive[j + 1]);
        let s0 = |i: usize| lengths[i..].iter().sum::<f64>();
        let (qa, qb) = (s0(b), -s0(a));
        let m = self.pen.m();
        let (mut theta, mut y) = (0.0, 0.0);
        for (i, (&len, xi)) in lengths[..m].iter().zip(self.x.iter_mut()).enumerate() {
            if i == a {
                theta += qa;
            }
            if i == b {
                theta += qb;
            }
            y += len * theta;
            *xi = y;
        }
        Self::deflate_normalise(&mut self.x, &self.found)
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
}
