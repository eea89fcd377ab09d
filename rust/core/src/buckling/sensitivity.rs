//! Exact first derivatives of the critical force with respect to the link lengths and the
//! joint stiffnesses, from the lowest mode (first-order eigenvalue perturbation of the pencil).
//!
//! # Equations
//!
//! The critical force is the lowest eigenvalue of `P(k, L) y = lambda T(L) y` (see
//! [`super::pencil`]). For a simple eigenvalue with eigenvector `y`, the Hellmann-Feynman
//! (envelope) formula `d lambda = y^T (dP - lambda dT) y / y^T T y` is the derivative of the
//! Rayleigh quotient `R(y) = sum_i k_i q_i^2 / sum_j L_j theta_j^2` at fixed node
//! displacements `y`, with `theta_j = (y_j - y_{j-1}) / L_j` and `q_i = theta_i - theta_{i-1}`.
//! With `D = sum_j L_j theta_j^2`:
//!
//! - `dF/dk_i = q_i^2 / D` (`>= 0`; for a passive joint, the one-sided derivative at
//!   `k_i = 0+`, the formula being analytic in `k_i` through 0);
//! - `dF/dL_j = -(lambda theta_j^2 + 2 f_y theta_j) / D`, where `f_y = k_1 theta_1 / S`
//!   (`S` the total length) is the guide's transverse reaction of the mode. This follows from
//!   `dR/dL_j = [lambda theta_j^2 - 2 (theta_j / L_j)(m_j - m_{j+1})] / D` and the mode's joint
//!   moments `m_i = k_i q_i = S0_i f_y - lambda Y_i` (linearised equilibrium,
//!   `S0_i = sum_{j >= i} L_j`, `Y_i` the lateral displacement of joint i), so that
//!   `m_j - m_{j+1} = L_j (f_y + lambda theta_j)`: no difference of large moments is formed.
//!
//! Each `q_i` is taken from whichever of `theta_i - theta_{i-1}` and `m_i / k_i` has the
//! smaller rounding bound, so the stiffness derivatives of very stiff joints (tiny `q_i`) keep
//! their relative accuracy. `F` is homogeneous of degree 1 in `k` and of degree -1 in `L`, so
//! `k . dF/dk = F` and `L . dF/dL = -F` (Euler), which the tests check.
//!
//! # The mode
//!
//! The load is the banded solver's certified value. The shape `y` comes from the tridiagonal
//! form of the pencil, `(K' T - lambda I + kappa t e_1^T) y = 0` (`K' = diag(k_2..k_n)`,
//! `kappa = k_1 / L_1^2`, `t = T^-1 e_1`), by two steps of inverse iteration with partial
//! pivoting (LAPACK `dgttrf`-style, rewritten here over a reusable workspace so that a batch
//! row allocates nothing) and Sherman-Morrison for the rank-one term. Its entries are of the
//! size of the loads, so the shape is accurate at any `n`; a shape whose Rayleigh quotient
//! misses the certified load by more than `1e-8` is an error, never a gradient.
//!
//! # Where the derivative does not exist
//!
//! If the lowest load is (numerically) double, i.e. a Sturm count finds a second load within
//! [`DOUBLE_TOL`] of it, `F` is not differentiable there: [`Gradient::degenerate`] is set and
//! the value returned is the derivative along the computed vector of the lowest eigenspace.
//! `F` is concave in `k` (a minimum of functions linear in `k`), so that vector gives a
//! supergradient in `k`: `F(k') <= F(k) + dF/dk . (k' - k)` for every `k' >= 0`. A mechanism
//! (`F = 0`, two or more passive joints) has the closed-form mechanism mode: with exactly two
//! passive joints `a < b` the load is simple and its derivatives are those of the mode
//! `q_a = S0_b`, `q_b = -S0_a` (only `dF/dk_a`, `dF/dk_b` are non-zero); with three or more the
//! zero load is multiple, every one-sided partial derivative is 0 and `degenerate` is set.

use super::tridiagonal::TridiagonalLu;
use rayon::prelude::*;

use super::banded::Banded;
use super::batch::{OnInvalid, RowError};
use super::bidiagonal::Tgk;
use super::lanes;
use super::passive_count;
use super::tolerances::GRADIENT_SHAPE_OF_LOAD;
use crate::cancel;
use crate::chain::validate;
use crate::error::{Error, Result};
use crate::norms::max_abs;

/// Relative gap below which the lowest load counts as double: a second load in
/// `[F, F (1 + DOUBLE_TOL)]`. The computed shape then mixes the two modes (its error grows
/// like `eps / gap`), and the derivative does not exist.
pub const DOUBLE_TOL: f64 = 1e-8;

/// Critical force and its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradient {
    /// Critical force (force units).
    pub force: f64,
    /// `dF/dL_j` (force / length).
    pub d_lengths: Vec<f64>,
    /// `dF/dk_i` (1 / length^2 * radian: force per unit stiffness).
    pub d_stiffness: Vec<f64>,
    /// True where the lowest load is (numerically) double: the values are then a one-sided /
    /// supergradient (see the module notes).
    pub degenerate: bool,
}

fn fail(n: usize, what: &str) -> Error {
    Error::breakdown("banded", format!("chain of {n} links: {what}"))
}

/// Reusable workspace of the gradient (no allocation once sized).
#[derive(Debug, Clone, Default)]
pub struct Sensitivity {
    banded: Banded,
    /// The Sturm sweep of the chain (the degeneracy count).
    tgk: Tgk,
    /// The tridiagonal LU of `M = K' T - lambda I` (module notes).
    lu: TridiagonalLu,
    /// Shape and the Sherman-Morrison vector.
    x: Vec<f64>,
    w: Vec<f64>,
}

impl Sensitivity {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Critical force of `(lengths, stiffness)` (validated input assumed) and its derivatives
    /// into `d_lengths` and `d_stiffness` (length n each). Returns `(force, degenerate)`.
    pub fn gradient_into(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        d_lengths: &mut [f64],
        d_stiffness: &mut [f64],
    ) -> Result<(f64, bool)> {
        d_lengths.iter_mut().for_each(|v| *v = 0.0);
        d_stiffness.iter_mut().for_each(|v| *v = 0.0);
        let passive = passive_count(stiffness);
        if passive >= 2 {
            if passive == 2 {
                mechanism_gradient(lengths, stiffness, d_stiffness);
            }
            return Ok((0.0, passive > 2));
        }
        let load = self.banded.critical_force(lengths, stiffness)?;
        self.gradient_at(lengths, stiffness, load, d_lengths, d_stiffness)
    }

    /// [`Sensitivity::gradient_into`] for a chain that is not a mechanism, given its
    /// certified critical force `load > 0` (as the banded solver or the batch kernel gives it).
    fn gradient_at(
        &mut self,
        lengths: &[f64],
        stiffness: &[f64],
        load: f64,
        d_lengths: &mut [f64],
        d_stiffness: &mut [f64],
    ) -> Result<(f64, bool)> {
        let n = lengths.len();
        if lanes::supports(n) {
            let mut b = ShortBlock::<1>::new();
            for i in 0..n {
                b.l[i][0] = lengths[i];
                b.k[i][0] = stiffness[i];
            }
            b.load[0] = load;
            short_block(&mut b, n);
            if b.status[0] != OK {
                return Err(short_error(b.status[0], n));
            }
            for i in 0..n {
                d_lengths[i] = b.dl[i][0];
                d_stiffness[i] = b.dk[i][0];
            }
            return Ok((load, b.degenerate[0]));
        }
        let degenerate = n > 2 && {
            self.tgk.setup(lengths, stiffness);
            let c = self
                .tgk
                .count(load * (1.0 + DOUBLE_TOL))
                .ok_or_else(|| fail(n, "overflow in the Sturm sweep"))?;
            c >= 2
        };
        if !self.shape(lengths, stiffness, load) {
            return Err(fail(n, "the mode shape vanished"));
        }
        mode_gradient(lengths, stiffness, &self.x, load, d_lengths, d_stiffness)
            .ok_or_else(|| fail(n, "the mode shape misses the certified load"))?;
        Ok((load, degenerate))
    }

    /// Inverse iteration for the shape at `load > 0` into `self.x` (module notes).
    fn shape(&mut self, lengths: &[f64], stiffness: &[f64], load: f64) -> bool {
        let n = lengths.len();
        let m = n - 1;
        self.x.clear();
        self.x.resize(m, 0.0);
        // M[i][i] = k_{i+1} (a_i + a_{i+1}) - load, M[i][i+1] = -k_{i+1} a_{i+1},
        // M[i+1][i] = -k_{i+2} a_{i+1}, a_j = 1 / L_j (0-based links and joints).
        let diag = |i: usize| stiffness[i + 1] * (1.0 / lengths[i] + 1.0 / lengths[i + 1]) - load;
        let sup = |i: usize| -stiffness[i + 1] * (1.0 / lengths[i + 1]);
        let sub = |i: usize| -stiffness[i + 2] * (1.0 / lengths[i + 1]);
        let mut scale = 0.0f64;
        for i in 0..m {
            let kp = stiffness[i + 1];
            let (a, b) = (1.0 / lengths[i], 1.0 / lengths[i + 1]);
            let (up, low) = if i + 1 < m {
                (-kp * b, -stiffness[i + 2] * b)
            } else {
                (0.0, 0.0)
            };
            scale = scale
                .max(kp * (a + b))
                .max(load)
                .max(up.abs())
                .max(low.abs());
        }
        if !self.lu.factor_scaled(m, diag, sub, sup, scale) {
            return false;
        }
        let kappa = stiffness[0] / (lengths[0] * lengths[0]);
        let total: f64 = lengths.iter().sum();
        if kappa > 0.0 {
            // w = M^-1 t, t_i = L_1 (L_{i+2} + .. + L_n) / S (0-based i)
            self.w.clear();
            self.w.resize(m, 0.0);
            let mut suffix = 0.0;
            for i in (0..m).rev() {
                suffix += lengths[i + 1];
                self.w[i] = lengths[0] * suffix / total;
            }
            let mut w = std::mem::take(&mut self.w);
            self.lu.solve(&mut w);
            self.w = w;
        }
        // start: the half-sine-like bump s (S - s) over the nodes
        let mut s = 0.0;
        for (xi, &len) in self.x.iter_mut().zip(&lengths[..m]) {
            s += len;
            *xi = s * (total - s) / (total * total);
        }
        for _ in 0..2 {
            let mut x = std::mem::take(&mut self.x);
            self.lu.solve(&mut x);
            if kappa > 0.0 {
                // (M + kappa t e_1^T)^-1 b = u - kappa u_1 / (1 + kappa w_1) w, u = M^-1 b,
                // scaled by d = 1 + kappa w_1 (which vanishes at the eigenvalue) so that
                // nothing is divided: x = d u - kappa u_1 w.
                let (d, c) = (1.0 + kappa * self.w[0], kappa * x[0]);
                x.iter_mut()
                    .zip(&self.w)
                    .for_each(|(xi, wi)| *xi = d * *xi - c * wi);
            }
            let mx = max_abs(&x);
            if !(mx > 0.0 && mx.is_finite()) {
                self.x = x;
                return false;
            }
            x.iter_mut().for_each(|v| *v /= mx);
            self.x = x;
        }
        true
    }
}

/// Derivatives of the Rayleigh quotient of the node displacements `y` at the load `load`
/// (module notes). `None` when the quotient misses `load` by more than `1e-8` relatively.
fn mode_gradient(
    lengths: &[f64],
    stiffness: &[f64],
    y: &[f64],
    load: f64,
    d_lengths: &mut [f64],
    d_stiffness: &mut [f64],
) -> Option<()> {
    let n = lengths.len();
    let total: f64 = lengths.iter().sum();
    let node = |i: usize| if i == 0 || i == n { 0.0 } else { y[i - 1] };
    let theta = |j: usize| (node(j + 1) - node(j)) / lengths[j];
    let den: f64 = (0..n)
        .map(|j| {
            let t = theta(j);
            lengths[j] * t * t
        })
        .sum();
    if !(den > 0.0 && den.is_finite()) {
        return None;
    }
    let fy = stiffness[0] * theta(0) / total;
    let (mut num, mut s0, mut prev) = (0.0, total, 0.0);
    for i in 0..n {
        let t = theta(i);
        let diff = t - prev;
        let k = stiffness[i];
        // joint i sits at node i: m_i = S0_i fy - load Y_i
        let q = if k > 0.0 {
            let a = s0 * fy;
            let b = load * node(i);
            let err_moment = (a.abs() + b.abs()) / k;
            let err_diff = t.abs() + prev.abs();
            if err_moment < err_diff {
                (a - b) / k
            } else {
                diff
            }
        } else {
            diff
        };
        num += k * q * q;
        d_stiffness[i] = q * q / den;
        d_lengths[i] = -(load * t * t + 2.0 * fy * t) / den;
        s0 -= lengths[i];
        prev = t;
    }
    let r = num / den;
    ((r - load).abs() <= GRADIENT_SHAPE_OF_LOAD * load).then_some(())
}

/// Stiffness derivatives of a mechanism with exactly two passive joints `a < b`: the zero
/// load is simple, its mode is `q_a = S0_b`, `q_b = -S0_a` (tip stays on the axis), and
/// `dF/dk_a = q_a^2 / D`, `dF/dk_b = q_b^2 / D` (one-sided, at `k = 0+`).
fn mechanism_gradient(lengths: &[f64], stiffness: &[f64], d_stiffness: &mut [f64]) {
    let mut it = (0..stiffness.len()).filter(|&i| stiffness[i] == 0.0);
    let (Some(a), Some(b)) = (it.next(), it.next()) else {
        return;
    };
    let s0 = |i: usize| lengths[i..].iter().sum::<f64>();
    let (qa, qb) = (s0(b), -s0(a));
    let (mut theta, mut den) = (0.0, 0.0);
    for (j, &l) in lengths.iter().enumerate() {
        if j == a {
            theta += qa;
        }
        if j == b {
            theta += qb;
        }
        den += l * theta * theta;
    }
    d_stiffness[a] = qa * qa / den;
    d_stiffness[b] = qb * qb / den;
}

// --- short chains: the same computation in lanes --------------------------------------------

/// Rows per block of the short-chain kernel.
const SHORT_LANES: usize = 8;
const MAXN: usize = lanes::MAX_LINKS;
const MAXM: usize = MAXN - 1;
/// As in the Sturm sweep of [`Tgk`]: a zero pivot becomes this relative size, and the
/// projective state is renormalised by exact powers of two outside `[2^-300, 2^300]`.
const TINY_REL: f64 = 7.888609052210118e-31; // 2^-100
const BIG: f64 = 2.037035976334486e90; // 2^300
const SMALL: f64 = 4.909093465297727e-91; // 2^-300

/// Per-lane outcome of [`short_block`].
const OK: u8 = 0;
const NO_SHAPE: u8 = 1;
const MISSES_LOAD: u8 = 2;
const OVERFLOW: u8 = 3;

/// Inputs and outputs of one block of `W` chains of `n <= lanes::MAX_LINKS` links that are
/// not mechanisms, laid out `[link][lane]`, with their certified critical forces.
struct ShortBlock<const W: usize> {
    l: [[f64; W]; MAXN],
    k: [[f64; W]; MAXN],
    load: [f64; W],
    dl: [[f64; W]; MAXN],
    dk: [[f64; W]; MAXN],
    degenerate: [bool; W],
    status: [u8; W],
}

impl<const W: usize> ShortBlock<W> {
    fn new() -> Self {
        Self {
            l: [[1.0; W]; MAXN],
            k: [[1.0; W]; MAXN],
            load: [1.0; W],
            dl: [[0.0; W]; MAXN],
            dk: [[0.0; W]; MAXN],
            degenerate: [false; W],
            status: [OK; W],
        }
    }
}

#[inline(always)]
fn pow2_inv(x: f64) -> f64 {
    let e = ((x.to_bits() >> 52) & 0x7ff) as i64 - 1023;
    f64::from_bits(((1023 - e).clamp(1, 2046) as u64) << 52)
}

/// [`Sensitivity::gradient_at`] for `W` short chains at once, lane by lane the same
/// arithmetic whatever `W` (so a batch row and a single call agree bit for bit): the
/// degeneracy count by the Sturm sweep of [`Tgk`], the shape by inverse iteration with
/// partial pivoting (the row interchanges as per-lane selects), the derivatives of
/// [`mode_gradient`].
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane loops, indexed like the kernel's arrays
fn short_block<const W: usize>(b: &mut ShortBlock<W>, n: usize) {
    let m = n - 1;
    let (l, k, load) = (&b.l, &b.k, &b.load);
    let mut status = [OK; W];
    // --- degeneracy: #loads < load (1 + DOUBLE_TOL) >= 2 ---
    let mut kappa = [0.0; W];
    let mut total = [0.0; W];
    for j in 0..W {
        kappa[j] = k[0][j] / (l[0][j] * l[0][j]);
        let mut s = 0.0;
        for row in l.iter().take(n) {
            s += row[j];
        }
        total[j] = s;
    }
    if n > 2 {
        let mut q = [1.0f64; W];
        let mut e = [1.0f64; W];
        let mut u = [0.0f64; W];
        let mut neg = [1u32; W];
        let mut suffix = [0.0f64; W];
        let mut inv_next = [0.0f64; W];
        let mut bad = [false; W];
        let mut s = [0.0; W];
        for j in 0..W {
            inv_next[j] = 1.0 / l[n - 1][j];
            s[j] = load[j] * (1.0 + DOUBLE_TOL);
        }
        for c in (0..m).rev() {
            for j in 0..W {
                let elastic = kappa[j] > 0.0;
                let scale = if elastic { l[0][j] / total[j] } else { l[0][j] };
                let kk = k[c + 1][j];
                let inv = 1.0 / l[c][j];
                let (ea, eb) = (kk * inv_next[j], kk * inv);
                suffix[j] += l[c + 1][j];
                let t = if elastic { scale * suffix[j] } else { 0.0 };
                inv_next[j] = inv;
                let mut en = s[j] * q[j] - ea * e[j];
                if en == 0.0 {
                    en = q[j] * TINY_REL;
                }
                let mut qn = en - eb * q[j];
                if qn == 0.0 {
                    qn = en * TINY_REL;
                }
                let un = if elastic { t * q[j] - ea * u[j] } else { u[j] };
                neg[j] += ((en > 0.0) == (q[j] > 0.0)) as u32 + ((qn > 0.0) == (en > 0.0)) as u32;
                let mx = qn.abs().max(en.abs());
                let renorm = !(mx < BIG && mx > SMALL);
                bad[j] |= !mx.is_finite();
                let f = if renorm { pow2_inv(mx) } else { 1.0 };
                q[j] = qn * f;
                e[j] = en * f;
                u[j] = un * f;
            }
        }
        for j in 0..W {
            let nu0 = neg[j] as i64 - n as i64;
            let f = q[j] - kappa[j] * u[j];
            let elastic = kappa[j] > 0.0;
            let drop = elastic && ((f > 0.0) != (q[j] > 0.0) || f == 0.0);
            if bad[j] || nu0 < 0 || (elastic && !f.is_finite()) {
                status[j] = OVERFLOW;
            }
            b.degenerate[j] = nu0 - drop as i64 >= 2;
        }
    } else {
        b.degenerate = [false; W];
    }
    // --- the tridiagonal M = K' T - load I, LU with partial pivoting ---
    let mut lo = [[0.0f64; W]; MAXM];
    let mut u0 = [[0.0f64; W]; MAXM];
    let mut u1 = [[0.0f64; W]; MAXM];
    let mut u2 = [[0.0f64; W]; MAXM];
    let mut swap = [[false; W]; MAXM];
    let mut scale = [0.0f64; W];
    for i in 0..m {
        for j in 0..W {
            let kp = k[i + 1][j];
            let (a, bb) = (1.0 / l[i][j], 1.0 / l[i + 1][j]);
            u0[i][j] = kp * (a + bb) - load[j];
            if i + 1 < m {
                u1[i][j] = -kp * bb;
                lo[i][j] = -k[i + 2][j] * bb;
            }
            scale[j] = scale[j]
                .max(kp * (a + bb))
                .max(load[j])
                .max(u1[i][j].abs())
                .max(lo[i][j].abs());
        }
    }
    let mut tiny = [0.0; W];
    for j in 0..W {
        tiny[j] = f64::EPSILON * scale[j].max(f64::MIN_POSITIVE);
    }
    for i in 0..m.saturating_sub(1) {
        for j in 0..W {
            let sw = lo[i][j].abs() > u0[i][j].abs();
            swap[i][j] = sw;
            let (a, bb) = (u0[i + 1][j], u1[i + 1][j]);
            let (o0, o1, o2, oi) = (u0[i][j], u1[i][j], u2[i][j], lo[i][j]);
            // interchange: rows i and i + 1 swapped, then eliminated
            let fs = o0 / oi;
            // no interchange (a zero pivot replaced by tiny)
            let p = if o0 == 0.0 { tiny[j] } else { o0 };
            let fn_ = oi / p;
            if sw {
                u0[i][j] = oi;
                u1[i][j] = a;
                u2[i][j] = bb;
                u0[i + 1][j] = o1 - fs * a;
                u1[i + 1][j] = o2 - fs * bb;
                lo[i][j] = fs;
            } else {
                u0[i][j] = p;
                u0[i + 1][j] = a - fn_ * o1;
                u1[i + 1][j] = bb - fn_ * o2;
                lo[i][j] = fn_;
            }
        }
    }
    for j in 0..W {
        if u0[m - 1][j] == 0.0 {
            u0[m - 1][j] = tiny[j];
        }
    }
    let mut finite = [true; W];
    for i in 0..m {
        for j in 0..W {
            finite[j] &= u0[i][j].is_finite() && u1[i][j].is_finite() && u2[i][j].is_finite();
        }
    }
    // reciprocal pivots: the back substitutions multiply (no division on their serial chain)
    let mut r0 = [[0.0f64; W]; MAXM];
    for i in 0..m {
        for j in 0..W {
            r0[i][j] = 1.0 / u0[i][j];
        }
    }
    let fac = Tridiag {
        lo: &lo,
        u0: &r0,
        u1: &u1,
        u2: &u2,
        swap: &swap,
        m,
    };
    // Sherman-Morrison vector w = M^-1 t (elastic base)
    let mut w = [[0.0f64; W]; MAXM];
    let mut suffix = [0.0f64; W];
    for i in (0..m).rev() {
        for j in 0..W {
            suffix[j] += l[i + 1][j];
            w[i][j] = l[0][j] * suffix[j] / total[j];
        }
    }
    fac.solve(&mut w);
    // start: with an elastic base the mode itself, w = M^-1 t (`(M + kappa t e_1^T) y = 0`
    // gives `y ∝ M^-1 t`), refined by inverse iteration; with a passive base the bump
    // s (S - s). A lane's steps never depend on the other lanes.
    let mut x = [[0.0f64; W]; MAXM];
    let mut s = [0.0f64; W];
    let mut wmax = [0.0f64; W];
    for row in w.iter().take(m) {
        for j in 0..W {
            wmax[j] = wmax[j].max(row[j].abs());
        }
    }
    let mut elastic = [false; W];
    for j in 0..W {
        elastic[j] = kappa[j] > 0.0;
        if elastic[j] && !(wmax[j] > 0.0 && wmax[j].is_finite()) {
            finite[j] = false;
        }
    }
    for i in 0..m {
        for j in 0..W {
            s[j] += l[i][j];
            let bump = s[j] * (total[j] - s[j]) / (total[j] * total[j]);
            x[i][j] = if elastic[j] { w[i][j] / wmax[j] } else { bump };
        }
    }
    // one refining step where every joint is elastic, two from the bump's start otherwise
    // (a passive interior joint makes M^-1 t less accurate)
    let mut one_step = elastic;
    for row in k.iter().take(n).skip(1) {
        for j in 0..W {
            one_step[j] &= row[j] > 0.0;
        }
    }
    let any_passive = one_step.iter().any(|&e| !e);
    for pass in 0..2 {
        if pass == 1 && !any_passive {
            break;
        }
        let mut y = x;
        fac.solve(&mut y);
        let mut d = [0.0; W];
        let mut c = [0.0; W];
        for j in 0..W {
            d[j] = 1.0 + kappa[j] * w[0][j];
            c[j] = kappa[j] * y[0][j];
        }
        let mut mx = [0.0f64; W];
        for i in 0..m {
            for j in 0..W {
                let v = if elastic[j] {
                    d[j] * y[i][j] - c[j] * w[i][j]
                } else {
                    y[i][j]
                };
                y[i][j] = v;
                mx[j] = mx[j].max(v.abs());
            }
        }
        let mut take = [false; W];
        for j in 0..W {
            take[j] = pass == 0 || !one_step[j];
            if take[j] && !(mx[j] > 0.0 && mx[j].is_finite()) {
                finite[j] = false;
            }
            if !(mx[j] > 0.0 && mx[j].is_finite()) {
                mx[j] = 1.0;
            }
        }
        for i in 0..m {
            for j in 0..W {
                let v = y[i][j] / mx[j];
                x[i][j] = if take[j] { v } else { x[i][j] };
            }
        }
    }
    for j in 0..W {
        if !finite[j] && status[j] == OK {
            status[j] = NO_SHAPE;
        }
    }
    // --- derivatives of the Rayleigh quotient (see `mode_gradient`) ---
    let mut y = [[0.0f64; W]; MAXN + 1]; // node displacements, y_0 = y_n = 0
    y[1..=m].copy_from_slice(&x[..m]);
    let mut theta = [[0.0f64; W]; MAXN];
    let mut den = [0.0f64; W];
    for i in 0..n {
        for j in 0..W {
            let t = (y[i + 1][j] - y[i][j]) / l[i][j];
            theta[i][j] = t;
            den[j] += l[i][j] * t * t;
        }
    }
    let mut fy = [0.0; W];
    let mut s0 = [0.0; W];
    let mut prev = [0.0; W];
    let mut num = [0.0; W];
    let mut rden = [0.0; W];
    for j in 0..W {
        rden[j] = 1.0 / den[j];
        fy[j] = k[0][j] * theta[0][j] / total[j];
        s0[j] = total[j];
    }
    for i in 0..n {
        for j in 0..W {
            let t = theta[i][j];
            let diff = t - prev[j];
            let kk = k[i][j];
            let a = s0[j] * fy[j];
            let bb = load[j] * y[i][j];
            let err_moment = (a.abs() + bb.abs()) / kk;
            let err_diff = t.abs() + prev[j].abs();
            let q = if kk > 0.0 && err_moment < err_diff {
                (a - bb) / kk
            } else {
                diff
            };
            num[j] += kk * q * q;
            b.dk[i][j] = q * q * rden[j];
            b.dl[i][j] = -(load[j] * t * t + 2.0 * fy[j] * t) * rden[j];
            s0[j] -= l[i][j];
            prev[j] = t;
        }
    }
    for j in 0..W {
        let ok = den[j] > 0.0
            && den[j].is_finite()
            && (num[j] / den[j] - load[j]).abs() <= GRADIENT_SHAPE_OF_LOAD * load[j];
        if !ok && status[j] == OK {
            status[j] = MISSES_LOAD;
        }
    }
    b.status = status;
}

/// The LU factors of [`short_block`]'s tridiagonal, lane by lane (`u0` holds the reciprocal
/// pivots).
struct Tridiag<'a, const W: usize> {
    lo: &'a [[f64; W]; MAXM],
    u0: &'a [[f64; W]; MAXM],
    u1: &'a [[f64; W]; MAXM],
    u2: &'a [[f64; W]; MAXM],
    swap: &'a [[bool; W]; MAXM],
    m: usize,
}

impl<const W: usize> Tridiag<'_, W> {
    /// Solves `M x = b` in place (as [`Sensitivity::solve`], per lane).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane loops, indexed like the kernel's arrays
    fn solve(&self, x: &mut [[f64; W]; MAXM]) {
        let m = self.m;
        for i in 0..m.saturating_sub(1) {
            for j in 0..W {
                let (a, bb) = (x[i][j], x[i + 1][j]);
                let sw = self.swap[i][j];
                let (a, bb) = (if sw { bb } else { a }, if sw { a } else { bb });
                x[i][j] = a;
                x[i + 1][j] = bb - self.lo[i][j] * a;
            }
        }
        for i in (0..m).rev() {
            for j in 0..W {
                let mut v = x[i][j];
                if i + 1 < m {
                    v -= self.u1[i][j] * x[i + 1][j];
                }
                if i + 2 < m {
                    v -= self.u2[i][j] * x[i + 2][j];
                }
                x[i][j] = v * self.u0[i][j];
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn short_block_avx2(b: &mut ShortBlock<SHORT_LANES>, n: usize) {
    short_block(b, n)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn short_block_avx512(b: &mut ShortBlock<SHORT_LANES>, n: usize) {
    short_block(b, n)
}

fn short_block_dispatch(b: &mut ShortBlock<SHORT_LANES>, n: usize) {
    match lanes::isa() {
        // SAFETY: `lanes::isa()` returns only instruction sets this CPU has.
        #[cfg(target_arch = "x86_64")]
        lanes::Isa::Avx512 => unsafe { short_block_avx512(b, n) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        lanes::Isa::Avx2 => unsafe { short_block_avx2(b, n) },
        _ => short_block(b, n),
    }
}

fn short_error(status: u8, n: usize) -> Error {
    match status {
        NO_SHAPE => fail(n, "the mode shape vanished"),
        OVERFLOW => fail(n, "overflow in the Sturm sweep"),
        _ => fail(n, "the mode shape misses the certified load"),
    }
}

/// Critical force and its derivatives for one chain (validated input assumed). O(n).
pub fn critical_force_gradient(lengths: &[f64], stiffness: &[f64]) -> Result<Gradient> {
    let n = lengths.len();
    let mut g = Gradient {
        force: 0.0,
        d_lengths: crate::alloc::try_filled("the length derivatives", n, n, 0.0)?,
        d_stiffness: crate::alloc::try_filled("the stiffness derivatives", n, n, 0.0)?,
        degenerate: false,
    };
    let (f, deg) = Sensitivity::new().gradient_into(
        lengths,
        stiffness,
        &mut g.d_lengths,
        &mut g.d_stiffness,
    )?;
    g.force = f;
    g.degenerate = deg;
    Ok(g)
}

/// Rows handed to a rayon task at a time.
const ROWS_PER_TASK: usize = 512;

/// Output buffers of [`critical_force_gradients`]: `force (B,)`, `d_lengths (B, n)`,
/// `d_stiffness (B, n)` row-major, `degenerate (B,)`.
pub struct GradientsOut<'a> {
    pub force: &'a mut [f64],
    pub d_lengths: &'a mut [f64],
    pub d_stiffness: &'a mut [f64],
    pub degenerate: &'a mut [bool],
    /// Counts the rows finished as the work proceeds (a progress bar reads it).
    pub done: Option<&'a std::sync::atomic::AtomicUsize>,
}

/// Critical forces and their derivatives for each row of the row-major `(B, n)` arrays, in
/// parallel on the current rayon pool (per-thread workspace, results independent of the
/// thread count). Bad rows follow `on_invalid` as in [`super::batch::critical_forces`]
/// (NaN in every output of that row); `first_row` numbers the rows in error messages.
pub fn critical_force_gradients(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: GradientsOut<'_>,
    on_invalid: OnInvalid,
    first_row: usize,
) -> std::result::Result<(), RowError> {
    let rows = out.force.len();
    let whole = |error| RowError { row: None, error };
    if lengths.len() != rows * n
        || stiffness.len() != rows * n
        || out.d_lengths.len() != rows * n
        || out.d_stiffness.len() != rows * n
        || out.degenerate.len() != rows
    {
        return Err(whole(Error::invalid(
            "stiffness",
            None,
            format!("must have the shape of lengths ({rows}, {n})"),
        )));
    }
    if rows == 0 {
        return Ok(());
    }
    if n < 2 {
        return Err(whole(Error::invalid(
            "lengths",
            None,
            format!("must have at least 2 links per row, got {n}"),
        )));
    }
    let token = cancel::current();
    let counter = out.done;
    let first_err: std::sync::Mutex<Option<(usize, Error)>> = std::sync::Mutex::new(None);
    let record = |row: usize, e: Error| {
        if let Ok(mut g) = first_err.lock() {
            if g.as_ref().map_or(true, |(r0, _)| row < *r0) {
                *g = Some((row, e));
            }
        }
    };
    out.force
        .par_chunks_mut(ROWS_PER_TASK)
        .zip(out.d_lengths.par_chunks_mut(ROWS_PER_TASK * n))
        .zip(out.d_stiffness.par_chunks_mut(ROWS_PER_TASK * n))
        .zip(out.degenerate.par_chunks_mut(ROWS_PER_TASK))
        .enumerate()
        .for_each_init(
            || {
                let blk = Box::new(ShortBlock::<SHORT_LANES>::new());
                (Sensitivity::new(), Vec::new(), Vec::new(), blk)
            },
            |(ws, pending, done, blk), (c, (((f, dl), dk), dg))| {
                if let Some(t) = &token {
                    if t.is_cancelled() {
                        record(c * ROWS_PER_TASK, Error::Interrupted);
                        return;
                    }
                }
                let first = c * ROWS_PER_TASK;
                // short chains: the forces eight at a time by the batch kernel (bit for bit
                // the single-chain numbers), then each row's mode and derivatives at its load;
                // the rows it does not certify (and bad rows, for their error) as below
                pending.clear();
                pending.resize(f.len(), !lanes::supports(n));
                done.clear();
                done.resize(f.len(), false);
                if lanes::supports(n) {
                    let rows = first * n..(first + f.len()) * n;
                    let (l, k) = (&lengths[rows.clone()], &stiffness[rows]);
                    lanes::critical_forces(l, k, n, f, &mut |r, slot| {
                        *slot = f64::NAN;
                        pending[r] = true;
                    });
                    // the certified rows that are not mechanisms, SHORT_LANES at a time
                    let mut next = 0;
                    loop {
                        let mut ids = [usize::MAX; SHORT_LANES];
                        let mut cnt = 0;
                        while cnt < SHORT_LANES && next < f.len() {
                            if !pending[next] && f[next] > 0.0 {
                                ids[cnt] = next;
                                cnt += 1;
                            }
                            next += 1;
                        }
                        if cnt == 0 {
                            break;
                        }
                        for (j, &r) in ids.iter().enumerate() {
                            let r = if j < cnt { r } else { ids[0] }; // padding: a copy of lane 0
                            let row = first + r;
                            for i in 0..n {
                                blk.l[i][j] = lengths[row * n + i];
                                blk.k[i][j] = stiffness[row * n + i];
                            }
                            blk.load[j] = f[r];
                        }
                        short_block_dispatch(blk, n);
                        for (j, &r) in ids.iter().take(cnt).enumerate() {
                            if blk.status[j] != OK {
                                pending[r] = true; // reported by the row-by-row path below
                                continue;
                            }
                            for i in 0..n {
                                dl[r * n + i] = blk.dl[i][j];
                                dk[r * n + i] = blk.dk[i][j];
                            }
                            dg[r] = blk.degenerate[j];
                            done[r] = true;
                        }
                    }
                }
                for r in 0..f.len() {
                    if done[r] {
                        continue;
                    }
                    let row = first + r;
                    let l = &lengths[row * n..(row + 1) * n];
                    let k = &stiffness[row * n..(row + 1) * n];
                    let (gl, gk) = (&mut dl[r * n..(r + 1) * n], &mut dk[r * n..(r + 1) * n]);
                    let res = if !pending[r] && f[r] > 0.0 {
                        ws.gradient_at(l, k, f[r], gl, gk)
                    } else {
                        validate(l, k).and_then(|_| ws.gradient_into(l, k, gl, gk))
                    };
                    match res {
                        Ok((v, d)) => {
                            f[r] = v;
                            dg[r] = d;
                        }
                        Err(e) => {
                            f[r] = f64::NAN;
                            gl.iter_mut().for_each(|v| *v = f64::NAN);
                            gk.iter_mut().for_each(|v| *v = f64::NAN);
                            dg[r] = false;
                            let invalid_input = matches!(e, Error::InvalidInput { .. });
                            if on_invalid == OnInvalid::Raise || !invalid_input {
                                record(row, e);
                            }
                        }
                    }
                }
                if let Some(d) = counter {
                    d.fetch_add(f.len(), std::sync::atomic::Ordering::Relaxed);
                }
            },
        );
    match first_err.into_inner() {
        Ok(Some((row, error))) => Err(RowError {
            row: (error != Error::Interrupted).then_some(first_row + row),
            error,
        }),
        _ => Ok(()),
    }
}

/// Lower-triangle generator of the stiffness-allocation barrier's matrix
/// `W(x) = diag(x_2..x_n) + x_1 u u^T - G` (`G_ij = s_j (S - s_i) / S` for `i >= j`, the string's
/// Green's function over the node positions `s`, `u_i = (S - s_i) / S`): `W_ij = u_i v_j` for
/// `i >= j` with `v = x_1 u - s`, plus `x_{j+1}` on the diagonal (a diagonal plus rank-one
/// semiseparable matrix). Its Cholesky factor is `L_jj = l_j`, `L_ij = u_i h_j` (`i > j`),
/// `l_j^2 = W_jj - u_j^2 sigma_j`, `h_j = (v_j - u_j sigma_j) / l_j`, `sigma_{j+1} = sigma_j + h_j^2`:
/// the pivots of the dense factorisation, with the same rounding bounds (`sigma` is a sum of
/// squares). Fills `l`, `h` and `u` (length `n - 1` each) and returns `log det W`, or `None`
/// when `W` is not (numerically) positive definite.
pub fn barrier_factor(
    lengths: &[f64],
    x: &[f64],
    l: &mut [f64],
    h: &mut [f64],
    u: &mut [f64],
) -> Option<f64> {
    let n = lengths.len();
    let m = n.checked_sub(1)?;
    if x.len() != n || l.len() != m || h.len() != m || u.len() != m {
        return None;
    }
    let total: f64 = lengths.iter().sum();
    let (mut s, mut sig, mut logdet) = (0.0, 0.0, 0.0);
    for j in 0..m {
        s += lengths[j];
        let uj = (total - s) / total;
        let r = (x[0] * uj - s) - uj * sig;
        let p = x[j + 1] + uj * r;
        if !(p > 0.0 && p.is_finite()) {
            return None;
        }
        let lj = p.sqrt();
        let hj = r / lj;
        l[j] = lj;
        h[j] = hj;
        u[j] = uj;
        sig += hj * hj;
        logdet += p.ln();
    }
    Some(logdet)
}

/// `log det W(x)` of [`barrier_factor`] (`None` outside the feasible set), O(n).
pub fn barrier_logdet(lengths: &[f64], x: &[f64]) -> Result<Option<f64>> {
    let m = lengths.len().saturating_sub(1);
    let mut l = crate::alloc::try_filled("the barrier factor", m + 1, m, 0.0)?;
    let mut h = crate::alloc::try_filled("the barrier factor", m + 1, m, 0.0)?;
    let mut u = crate::alloc::try_filled("the barrier factor", m + 1, m, 0.0)?;
    Ok(barrier_factor(lengths, x, &mut l, &mut h, &mut u))
}

/// The matrix `M` (row-major `n x n`) of the barrier's derivatives at a feasible `x`:
/// `M = B^T W^-1 B` with `B = [u, I]`, so that the gradient of `-log det W` is `-diag M` and its
/// Hessian is `M o M` (elementwise). `W^-1` from the factor of [`barrier_factor`] in O(n^2):
/// `L Z = I` by forward substitution (`sum_{j<i} L_ij z_j = u_i sigma_i`, `sigma` accumulating
/// `h_j z_j`), then `L^T X = Z` backwards (`tau` accumulating `u_i x_i`). Returns
/// `(log det W, M)`, `None` outside the feasible set.
pub fn barrier_matrix(lengths: &[f64], x: &[f64]) -> Result<Option<(f64, Vec<f64>)>> {
    let n = lengths.len();
    let m = n.saturating_sub(1);
    let mut l = crate::alloc::try_filled("the barrier factor", n, m, 0.0)?;
    let mut h = crate::alloc::try_filled("the barrier factor", n, m, 0.0)?;
    let mut u = crate::alloc::try_filled("the barrier factor", n, m, 0.0)?;
    let Some(logdet) = barrier_factor(lengths, x, &mut l, &mut h, &mut u) else {
        return Ok(None);
    };
    // Z = L^-1 (row-major, lower triangle), then overwritten by X = L^-T Z = W^-1 from the bottom
    let mut z = crate::alloc::try_zeros_2d("the barrier inverse", n, m, m)?;
    let mut acc = crate::alloc::try_filled("the barrier inverse", n, m, 0.0)?;
    for i in 0..m {
        let row = &mut z[i * m..i * m + i + 1];
        let (ui, li, hi) = (u[i], l[i], h[i]);
        for (zj, &sj) in row.iter_mut().zip(&acc[..=i]) {
            *zj = -ui * sj;
        }
        row[i] += 1.0;
        for (zj, sj) in row.iter_mut().zip(acc[..=i].iter_mut()) {
            *zj /= li;
            *sj += hi * *zj;
        }
    }
    acc.iter_mut().for_each(|v| *v = 0.0);
    for j in (0..m).rev() {
        let row = &mut z[j * m..(j + 1) * m];
        let (uj, lj, hj) = (u[j], l[j], h[j]);
        for (xv, tv) in row.iter_mut().zip(acc.iter_mut()) {
            *xv = (*xv - hj * *tv) / lj;
            *tv += uj * *xv;
        }
    }
    let mut out = crate::alloc::try_zeros_2d("the barrier matrix", n, n, n)?;
    let mut wu0 = 0.0;
    // (X is symmetric up to rounding; it is used as computed, row by row)
    for i in 0..m {
        let mut wu = 0.0;
        let dst = &mut out[(i + 1) * n + 1..(i + 2) * n];
        for ((d, &v), &uj) in dst.iter_mut().zip(&z[i * m..(i + 1) * m]).zip(&u) {
            *d = v;
            wu += v * uj;
        }
        out[(i + 1) * n] = wu;
        out[i + 1] = wu;
        wu0 += wu * u[i];
    }
    out[0] = wu0;
    Ok(Some((logdet, out)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_links_closed_form() {
        // F = k2 (1/L1 + 1/L2) with a passive base
        let (l, k) = ([2.0, 0.5], [0.0, 3.0]);
        let g = critical_force_gradient(&l, &k).unwrap();
        assert!((g.force - 7.5).abs() < 1e-13);
        assert!((g.d_stiffness[1] - 2.5).abs() < 1e-13, "{g:?}");
        assert!((g.d_lengths[0] + 3.0 / 4.0).abs() < 1e-13, "{g:?}");
        assert!((g.d_lengths[1] + 3.0 / 0.25).abs() < 1e-12, "{g:?}");
        assert!(g.d_stiffness[0] > 0.0 && !g.degenerate);
    }

    #[test]
    fn euler_identities() {
        let l = [1.0, 0.3, 2.0, 0.7, 1.1];
        let k = [2.0, 0.5, 1.0, 3.0, 0.2];
        let g = critical_force_gradient(&l, &k).unwrap();
        let kd: f64 = k.iter().zip(&g.d_stiffness).map(|(a, b)| a * b).sum();
        let ld: f64 = l.iter().zip(&g.d_lengths).map(|(a, b)| a * b).sum();
        assert!((kd - g.force).abs() < 1e-12 * g.force);
        assert!((ld + g.force).abs() < 1e-12 * g.force);
    }

    #[test]
    fn short_lanes_agree_with_one_lane_bit_for_bit() {
        // eight different chains in one block against each alone
        let n = 6;
        let mut blk = ShortBlock::<SHORT_LANES>::new();
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            10f64.powf(((seed >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0)
        };
        let mut rows = vec![];
        for j in 0..SHORT_LANES {
            let l: Vec<f64> = (0..n).map(|_| rnd()).collect();
            let mut k: Vec<f64> = (0..n).map(|_| rnd()).collect();
            if j % 3 == 0 {
                k[0] = 0.0; // passive base
            }
            let f = Banded::new().critical_force(&l, &k).unwrap();
            for i in 0..n {
                blk.l[i][j] = l[i];
                blk.k[i][j] = k[i];
            }
            blk.load[j] = f;
            rows.push((l, k, f));
        }
        short_block_dispatch(&mut blk, n);
        for (j, (l, k, f)) in rows.iter().enumerate() {
            let g = critical_force_gradient(l, k).unwrap();
            assert_eq!(g.force, *f);
            assert_eq!(blk.status[j], OK);
            assert_eq!(g.degenerate, blk.degenerate[j]);
            for i in 0..n {
                assert_eq!(
                    g.d_stiffness[i].to_bits(),
                    blk.dk[i][j].to_bits(),
                    "lane {j} joint {i}"
                );
                assert_eq!(
                    g.d_lengths[i].to_bits(),
                    blk.dl[i][j].to_bits(),
                    "lane {j} link {i}"
                );
            }
            // Euler's identities
            let kd: f64 = k.iter().zip(&g.d_stiffness).map(|(a, b)| a * b).sum();
            assert!((kd - f).abs() < 1e-12 * f);
        }
    }

    #[test]
    fn barrier_matrix_inverts_w() {
        // W(x) assembled densely against the semiseparable factor and inverse
        let l = [1.0, 0.5, 2.0, 1.5, 0.7];
        let x = [9.0, 7.0, 8.0, 6.5, 5.0];
        let (n, m) = (5, 4);
        let total: f64 = l.iter().sum();
        let s: Vec<f64> = (0..m).map(|j| l[..=j].iter().sum()).collect();
        let u: Vec<f64> = s.iter().map(|&v| (total - v) / total).collect();
        let w = |i: usize, j: usize| {
            let (a, b) = (i.max(j), i.min(j));
            let g = s[b] * (total - s[a]) / total;
            x[0] * u[i] * u[j] - g + if i == j { x[i + 1] } else { 0.0 }
        };
        let (logdet, mm) = barrier_matrix(&l, &x).unwrap().unwrap();
        // W * W^-1 = I
        for i in 0..m {
            for j in 0..m {
                let v: f64 = (0..m).map(|k| w(i, k) * mm[(k + 1) * n + j + 1]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12, "{i} {j} {v}");
            }
        }
        // B^T W^-1 B: the joint-1 entries use u
        let wu: Vec<f64> = (0..m).map(|j| mm[(j + 1) * n]).collect();
        let m00: f64 = wu.iter().zip(&u).map(|(a, b)| a * b).sum();
        assert!((mm[0] - m00).abs() < 1e-12);
        // log det against a dense Cholesky
        let mut a: Vec<f64> = (0..m * m).map(|k| w(k / m, k % m)).collect();
        let mut ld = 0.0;
        for j in 0..m {
            let mut d = a[j * m + j];
            for k in 0..j {
                d -= a[j * m + k] * a[j * m + k];
            }
            let dj = d.sqrt();
            ld += d.ln();
            a[j * m + j] = dj;
            for i in j + 1..m {
                let mut v = a[i * m + j];
                for k in 0..j {
                    v -= a[i * m + k] * a[j * m + k];
                }
                a[i * m + j] = v / dj;
            }
        }
        assert!((ld - logdet).abs() < 1e-12);
        assert_eq!(barrier_logdet(&l, &x).unwrap(), Some(logdet));
        // outside the feasible set
        assert_eq!(barrier_logdet(&l, &[0.1; 5]).unwrap(), None);
    }

    #[test]
    fn mechanisms() {
        let g = critical_force_gradient(&[1.0; 4], &[0.0, 1.0, 0.0, 1.0]).unwrap();
        assert_eq!(g.force, 0.0);
        assert!(g.d_stiffness[0] > 0.0 && g.d_stiffness[2] > 0.0 && !g.degenerate);
        assert_eq!(g.d_stiffness[1], 0.0);
        let g = critical_force_gradient(&[1.0; 4], &[0.0, 0.0, 0.0, 1.0]).unwrap();
        assert!(g.degenerate && g.d_stiffness.iter().all(|&v| v == 0.0));
    }
}
