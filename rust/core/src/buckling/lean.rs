//! The lowest load of a long chain by a lean version of the banded solver's sweep, and the
//! dispatch of the critical force to the fastest certified path.
//!
//! The banded solver's sweep (see [`super::bidiagonal`]) is a serial recursion per link;
//! at `n = 10^6` its cost is the length of that dependency chain plus what sits on it. This
//! module evaluates the same recursion with nothing else on the critical path:
//!
//! - the coefficients `(ea, eb, t)` are computed by the same operations as
//!   [`super::bidiagonal::Tgk::setup`] (the total length, which `t` needs, is the last of the
//!   suffix sums plus `L_1`, so no pass sums the lengths first); the sweep at `s = 0` that
//!   starts the iteration runs in the same pass, on the unscaled coefficients (its `F'/F` and
//!   `(F'/F)'` are then multiplied by `sigma` and `sigma^2`: exact), and every later sweep
//!   divides the stored coefficients by the power of two `sigma` above every load (exact) as
//!   it reads them (three products, off the recursion's path, cost less than writing them
//!   back), so every coefficient is `<= 1` and the state grows at most threefold per link;
//! - hence the overflow check (and the power-of-two renormalisation) runs once every
//!   [`CHECK_EVERY`] links instead of on every link;
//! - no zero-pivot substitution: a pivot below `2^-600` in magnitude (after which a
//!   substituted or subnormal value could change a sign) sets a flag, and the whole
//!   computation is handed back to the banded solver;
//! - the Sturm count is read from sign bits (`(x ^ y) >> 63`), no compare-and-branch;
//! - the updates are ordered so that each recursion's loop-carried dependency is one product
//!   and two sums per link (the derivatives' included);
//! - once Laguerre's step is below [`NEAR`] relatively, the next sweep at `x` also computes
//!   the certificate's two counts at `x (1 -+ delta)` (three independent recursions in one
//!   pass); when they certify and the step from `x` lands between them, that candidate is
//!   returned: it is exact to rounding (the convergence is cubic) and certified, without a
//!   sweep that would only confirm it.
//!
//! The coefficients are the banded solver's up to exact powers of two (and the rounding of
//! the total length, summed in the other order), so the counts are the ones the banded
//! solver computes, and the answer is certified by its criterion
//! (`#loads < v (1 - delta) == 0 < #loads < v (1 + delta)`). Anything unusual (a count other
//! than 0 or 1 during the iteration, a step out of the bracket, a flag, too many steps)
//! returns `None` and the banded solver answers.

use super::lanes;
use super::tolerances::{certificate_width, UPPER_BOUND_SLACK};
use crate::alloc::try_with_capacity;
use crate::error::Result;

/// Shortest chain for the lean sweep (shorter ones go to [`lanes`]).
pub const MIN_LINKS: usize = lanes::MAX_LINKS + 1;

/// Links between overflow checks.
pub const CHECK_EVERY: usize = 8;

/// Relative Laguerre step below which the next sweep also runs the certificate's two counts
/// (the step after it is then far below the certificate's width: the iteration is cubic).
pub const NEAR: f64 = 2e-5;

/// Sweeps of Laguerre's iteration before giving up to the banded solver.
const MAX_STEPS: usize = 40;

const BIG: f64 = 2.037035976334486e90; // 2^300
const SMALL: f64 = 4.909093465297727e-91; // 2^-300
/// `2^-600`: smallest pivot magnitude accepted.
const TINY: f64 = 2.4147364481224816e-181;
/// 2^-100: a zero pivot of the first sweep becomes this relative size (as in the banded
/// solver; only the start of the iteration depends on it).
const TINY_REL: f64 = 7.888609052210118e-31;

/// `|x| < 2^-600` or NaN: a pivot too small to trust its sign without substitution.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn tiny(x: f64) -> bool {
    !(x.abs() >= TINY)
}

#[inline(always)]
fn pow2_inv(x: f64) -> f64 {
    // 2^-e with e the binary exponent of the positive normal number x
    let e = ((x.to_bits() >> 52) & 0x7ff) as i64 - 1023;
    f64::from_bits(((1023 - e) as u64) << 52)
}

#[inline(always)]
fn sign_differs(x: f64, y: f64) -> u64 {
    (x.to_bits() ^ y.to_bits()) >> 63
}

/// The lowest load (`> 0`) of a valid, non-mechanism chain by the fastest certified path:
/// the lanes kernel's schedule for `n <= lanes::MAX_LINKS`, the lean sweep from
/// [`MIN_LINKS`] on. `Ok(None)`: not certified this way; the banded solver must answer.
pub fn lowest_load(lengths: &[f64], stiffness: &[f64]) -> Result<Option<f64>> {
    if lanes::supports(lengths.len()) {
        Ok(lanes::critical_force(lengths, stiffness))
    } else {
        critical_force(lengths, stiffness)
    }
}

/// The chain's unscaled sweep coefficients `(ea, eb, suffix sum)`, the factors that scale
/// them (`1 / sigma`, `L_1 / total`) and `kappa` (`k_1 / L_1^2`).
struct Sweep {
    coef: Vec<[f64; 3]>,
    kappa: f64,
    inv_sigma: f64,
    scale: f64,
}

/// One evaluation: count, `F'/F` and `(F'/F)^2 - F''/F` at the scaled shift.
struct Eval {
    count: i64,
    g: f64,
    h: f64,
}

/// The lowest load of a valid chain of at least [`MIN_LINKS`] links that is not a mechanism,
/// by the lean sweep; `Ok(None)` where it does not certify (then the banded solver answers).
/// Errors: [`crate::Error::OutOfMemory`] for the coefficients (24 bytes per link).
pub fn critical_force(lengths: &[f64], stiffness: &[f64]) -> Result<Option<f64>> {
    let n = lengths.len();
    if n < MIN_LINKS || stiffness.len() != n {
        return Ok(None);
    }
    let m = n - 1;
    let mut coef: Vec<[f64; 3]> = try_with_capacity("the lean sweep's coefficients", n, m)?;
    // as `Tgk::setup`, with the suffix sums of the lengths stored in place of `t` (the first
    // sweep scales them once the total is known: the total is the last suffix sum plus
    // `L_1`, so no separate pass sums the lengths)
    let kappa = stiffness[0] / (lengths[0] * lengths[0]);
    let elastic = kappa > 0.0;
    let mut suffix = 0.0;
    let mut inv_next = 1.0 / lengths[n - 1];
    let (mut prev_ea, mut gmax) = (0.0f64, 0.0f64);
    // the s = 0 sweep rides along on the unscaled coefficients (with the suffix sums for
    // `t`: the factor `L_1 / total` is applied at the end); only the start of the iteration
    // depends on it. Zero pivots are substituted as in the banded solver, and the state is
    // renormalised on every link (unscaled coefficients may be far from 1).
    let (mut q, mut e, mut u) = (1.0f64, 1.0f64, 0.0f64);
    let (mut dq, mut de, mut du) = (0.0f64, 0.0f64, 0.0f64);
    let (mut d2q, mut d2e, mut d2u) = (0.0f64, 0.0f64, 0.0f64);
    for c in (0..n - 1).rev() {
        let k = stiffness[c + 1];
        let inv = 1.0 / lengths[c];
        let ea = k * inv_next;
        let eb = k * inv;
        suffix += lengths[c + 1];
        coef.push([ea, eb, suffix]);
        // one max on the loop-carried path (the same value as two in a row)
        gmax = gmax.max((ea + eb).max(ea + prev_ea));
        prev_ea = eb;
        inv_next = inv;
        let t = suffix;
        let mut en = -ea * e;
        if en == 0.0 {
            en = q * TINY_REL;
        }
        let mut qn = en - eb * q;
        if qn == 0.0 {
            qn = en * TINY_REL;
        }
        let den = q - ea * de;
        let dqn = den - eb * dq;
        let d2en = 2.0 * dq - ea * d2e;
        let d2qn = d2en - eb * d2q;
        u = t * q - ea * u;
        du = t * dq - ea * du;
        d2u = t * d2q - ea * d2u;
        (q, e, dq, de, d2q, d2e) = (qn, en, dqn, den, d2qn, d2en);
        let mx = q.abs().max(e.abs());
        if !(mx < BIG && mx > SMALL) {
            if !mx.is_finite() {
                return Ok(None);
            }
            let f = pow2_inv(mx);
            (q, e, dq, de, d2q, d2e) = (q * f, e * f, dq * f, de * f, d2q * f, d2e * f);
            (u, du, d2u) = (u * f, du * f, d2u * f);
        }
    }
    gmax = gmax.max(prev_ea);
    let total = if elastic { suffix + lengths[0] } else { 1.0 };
    let scale = if elastic { lengths[0] / total } else { 0.0 };
    // the suffix sum, not `total - L_1` (0 when the rest is below half an ulp of L_1)
    let t1 = if elastic { scale * suffix } else { 0.0 };
    let upper = (2.0 * gmax + kappa * t1) * (1.0 + UPPER_BOUND_SLACK) + f64::MIN_POSITIVE;
    if !upper.is_finite() {
        return Ok(None);
    }
    // sigma = 2^(e+1) > upper
    let ex = ((upper.to_bits() >> 52) & 0x7ff).clamp(1, 2045);
    let (sigma, inv_sigma) = (
        f64::from_bits((ex + 1) << 52),
        f64::from_bits((2045 - ex) << 52),
    );
    // F, F', F'' at 0 in the scaled shift x = s / sigma: F'/F and (F'/F)' scale by sigma
    // and sigma^2 (exact)
    let ev = {
        let kk = kappa * scale;
        let (f, f1, f2) = (q - kk * u, dq - kk * du, d2q - kk * d2u);
        let g = f1 / f;
        let h = g * g - f2 / f;
        let (g, h) = (g * sigma, h * (sigma * sigma));
        if !(g.is_finite() && h.is_finite()) {
            return Ok(None);
        }
        Eval { count: 0, g, h }
    };
    let sw = Sweep {
        coef,
        kappa,
        inv_sigma,
        scale,
    };
    let deg = m as f64;
    let laguerre = |ev: &Eval, x: f64, right: bool| -> f64 {
        if ev.g.is_infinite() {
            return x;
        }
        let disc = ((deg - 1.0) * (deg * ev.h - ev.g * ev.g)).max(0.0).sqrt();
        let den = if right { ev.g - disc } else { ev.g + disc };
        x - deg / den
    };
    let (mut lo, mut hi) = (0.0f64, upper * inv_sigma);
    let mut x = laguerre(&ev, 0.0, true);
    let delta = certificate_width(m);
    // the last relative step; once below NEAR the next sweep also counts at x (1 -+ delta)
    let mut step = 1.0f64;
    for _ in 0..MAX_STEPS {
        // (x may equal a bracket end: a converged step of zero)
        if !(x > 0.0 && x >= lo && x <= hi) {
            return Ok(None);
        }
        crate::cancel::check()?;
        let (a, b) = (x * (1.0 - delta), x * (1.0 + delta));
        let near = step <= NEAR;
        let (ev, counts) = if near {
            match sw.eval_count2(x, a, b) {
                Some((ev, ca, cb)) => (ev, Some((ca, cb))),
                None => return Ok(None),
            }
        } else {
            match sw.eval(x) {
                Some(ev) => (ev, None),
                None => return Ok(None),
            }
        };
        if ev.g.is_infinite() {
            // F(x) == 0: x is the load to rounding; certified by the counts, if they were
            // taken, else the banded solver answers
            return Ok(match counts {
                Some((0, cb)) if cb >= 1 => Some(x * sigma),
                _ => None,
            });
        }
        let right = match ev.count {
            0 => {
                lo = x;
                true
            }
            1 => {
                hi = x;
                false
            }
            _ => return Ok(None),
        };
        let cand = laguerre(&ev, x, right);
        if !(cand >= lo && cand <= hi) {
            return Ok(None);
        }
        step = (cand - x).abs() / cand;
        // certified: no load below a, one at least below b, and the converged value in
        // between (the step from x is then below delta, so cand is exact to rounding: the
        // iteration is cubic)
        if let Some((ca, cb)) = counts {
            if ca == 0 && cb >= 1 && cand >= a && cand <= b {
                return Ok(Some(cand * sigma));
            }
            if cand == x {
                // converged but not certified here: the banded solver answers
                return Ok(None);
            }
        }
        x = cand;
    }
    Ok(None)
}

impl Sweep {
    /// Count and logarithmic derivatives at the scaled shift `s` (lean; `None` on a flag).
    #[inline(always)]
    fn eval(&self, s: f64) -> Option<Eval> {
        self.sweep::<false>(s, 0.0, 0.0).map(|r| r.0)
    }

    /// [`Sweep::eval`] at `s` and the Sturm counts at `a` and `b`, in one pass (three
    /// independent recursions side by side).
    #[inline(always)]
    fn eval_count2(&self, s: f64, a: f64, b: f64) -> Option<(Eval, i64, i64)> {
        self.sweep::<true>(s, a, b)
    }

    /// The sweep at `s` (count, `F`, `F'`, `F''`) and, with `COUNTS`, the counts at `a` and
    /// `b`. The updates are ordered so that each recursion's own dependency is one product
    /// and two sums per link (`de' = (q - ea de) + s dq`, ...), the rest off its path.
    #[inline(always)]
    fn sweep<const COUNTS: bool>(&self, s: f64, a: f64, b: f64) -> Option<(Eval, i64, i64)> {
        let (inv_sigma, scale) = (self.inv_sigma, self.scale);
        let (mut q, mut e, mut u) = (1.0f64, 1.0f64, 0.0f64);
        let (mut dq, mut de, mut du) = (0.0f64, 0.0f64, 0.0f64);
        let (mut d2q, mut d2e, mut d2u) = (0.0f64, 0.0f64, 0.0f64);
        let (mut qa, mut ea_, mut ua) = (1.0f64, 1.0f64, 0.0f64);
        let (mut qb, mut eb_, mut ub) = (1.0f64, 1.0f64, 0.0f64);
        let mut diff = 0u64;
        let (mut da, mut db) = (0u64, 0u64);
        let mut small = false;
        for block in self.coef.chunks(CHECK_EVERY) {
            for c in block {
                // as `Tgk::setup` then over sigma: t = (L_1 / total) suffix / sigma (the
                // stored coefficients stay unscaled: scaling as they are read costs less than
                // writing them back)
                let (ea, eb, t) = (c[0] * inv_sigma, c[1] * inv_sigma, scale * c[2] * inv_sigma);
                let en = s * q - ea * e;
                let qn = en - eb * q;
                let den = (q - ea * de) + s * dq;
                let dqn = den - eb * dq;
                let d2en = (2.0 * dq - ea * d2e) + s * d2q;
                let d2qn = d2en - eb * d2q;
                u = t * q - ea * u;
                du = t * dq - ea * du;
                d2u = t * d2q - ea * d2u;
                diff += sign_differs(en, q) + sign_differs(qn, en);
                small |= tiny(en) | tiny(qn);
                (q, e, dq, de, d2q, d2e) = (qn, en, dqn, den, d2qn, d2en);
                if COUNTS {
                    let en = a * qa - ea * ea_;
                    let qn = en - eb * qa;
                    ua = t * qa - ea * ua;
                    let fn_ = b * qb - ea * eb_;
                    let gn = fn_ - eb * qb;
                    ub = t * qb - ea * ub;
                    da += sign_differs(en, qa) + sign_differs(qn, en);
                    db += sign_differs(fn_, qb) + sign_differs(gn, fn_);
                    small |= tiny(en) | tiny(qn) | tiny(fn_) | tiny(gn);
                    (qa, ea_, qb, eb_) = (qn, en, gn, fn_);
                }
            }
            let mx = q.abs().max(e.abs());
            if !(mx < BIG && mx > SMALL) {
                if !mx.is_finite() {
                    return None;
                }
                let f = pow2_inv(mx);
                (q, e, dq, de, d2q, d2e) = (q * f, e * f, dq * f, de * f, d2q * f, d2e * f);
                (u, du, d2u) = (u * f, du * f, d2u * f);
            }
            if COUNTS {
                let mx = qa.abs().max(ea_.abs());
                if !(mx < BIG && mx > SMALL) {
                    if !mx.is_finite() {
                        return None;
                    }
                    let f = pow2_inv(mx);
                    (qa, ea_, ua) = (qa * f, ea_ * f, ua * f);
                }
                let mx = qb.abs().max(eb_.abs());
                if !(mx < BIG && mx > SMALL) {
                    if !mx.is_finite() {
                        return None;
                    }
                    let f = pow2_inv(mx);
                    (qb, eb_, ub) = (qb * f, eb_ * f, ub * f);
                }
            }
        }
        if small {
            return None;
        }
        let k = self.kappa;
        let m = self.coef.len() as i64;
        let mut count = m - diff as i64;
        let (mut ca, mut cb) = (m - da as i64, m - db as i64);
        let (f, f1, f2) = (q - k * u, dq - k * du, d2q - k * d2u);
        if k > 0.0 {
            if !f.is_finite() {
                return None;
            }
            count -= sign_differs(f, q) as i64;
            if COUNTS {
                let (fa, fb) = (qa - k * ua, qb - k * ub);
                if fa == 0.0 || fb == 0.0 || !(fa.is_finite() && fb.is_finite()) {
                    return None;
                }
                ca -= sign_differs(fa, qa) as i64;
                cb -= sign_differs(fb, qb) as i64;
            }
        }
        if f == 0.0 {
            // s is a load to rounding (its count is ambiguous): `g` infinite says so
            let inf = f64::INFINITY;
            return Some((
                Eval {
                    count,
                    g: inf,
                    h: inf,
                },
                ca,
                cb,
            ));
        }
        let g = f1 / f;
        let h = g * g - f2 / f;
        (g.is_finite() && h.is_finite()).then_some((Eval { count, g, h }, ca, cb))
    }
}
