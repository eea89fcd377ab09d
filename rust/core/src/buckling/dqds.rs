//! The differential quotient-difference algorithm with shifts (dqds): every eigenvalue of
//! `B^T B` for a square upper bidiagonal `B`, to high relative accuracy, in O(n^2).
//!
//! `B` is held as its *qd array*: `q_i = B_ii^2 > 0`, `e_i = B_{i,i+1}^2 > 0`. One transform
//! `(q, e) -> (q', e')` with `B'^T B' = B B^T - tau I` is
//!
//! ```text
//! d_1 = q_1 - tau;  for i < N:  q'_i = d_i + e_i,  t = q_{i+1} / q'_i,  e'_i = e_i t,
//!                               d_{i+1} = d_i t - tau;   q'_N = d_N
//! ```
//!
//! (Fernando and Parlett 1994). While `tau` is below the smallest eigenvalue every pivot
//! `d_i` is positive, so the new array is again positive and each entry is within a few ulps
//! of the exact one: the eigenvalues keep their relative accuracy however small they are.
//! The accumulated shift `S` is a sum of positive terms, and an eigenvalue is `S + q_N`
//! once the bottom `e_{N-1}` is negligible (`e_{N-1} <= tol^2 (S + q_N)`, `tol = 100 eps`),
//! or the two of the bottom 2 x 2 block once `e_{N-2}` is.
//!
//! # Shifts
//!
//! Convergence is cubic at the bottom when `tau` approaches the smallest eigenvalue from
//! below. The shift is chosen from the pivots of the last transform (`d_N`, `d_{N-1}`,
//! `d_{N-2}` and the minima `dmin`, `dmin1`, `dmin2` of the pivots up to the last, the
//! second-last and the third-last) and the bottom of the array, as in Parlett and Marques
//! (2000), "An implementation of the dqds algorithm (positive case)":
//!
//! - the smallest pivot at the bottom and the one above it separated from it: a Newton-like
//!   step from `d_N` that does not pass the eigenvalue, using the gap to the next one
//!   (`s = d_N - b1^2 / gap`);
//! - otherwise the Rayleigh-quotient residual bound `s = gamma (1 - sqrt(a)) / (1 + a)`, `a`
//!   the accumulated ratios `e_i / q_i` up the array, a lower bound on the eigenvalue
//!   nearest `gamma`;
//! - after one or two deflations, the same bounds on the pivots of the remaining array;
//! - with no usable information a fraction of `dmin` that grows on repeated use.
//!
//! A transform with a negative pivot is rejected and retried: from `tau + d_N` when only the
//! last pivot failed (the shift was excellent), else `tau / 4`, and finally `tau = 0`, which
//! cannot fail on a positive array. When the top of the array is much smaller than its
//! bottom the array is reversed (the same eigenvalues: `B` and `J B^T J` have the same
//! singular values), so that the small eigenvalues converge at the bottom.
//!
//! Why hand-written: neither faer nor nalgebra computes singular values to high relative
//! accuracy, and LAPACK's `dlasq` family is not available as pure Rust.

use crate::cancel;
use crate::error::Result;

const EPS: f64 = f64::EPSILON;
/// `(100 eps)^2`, the deflation tolerance.
const TOL2: f64 = (100.0 * EPS) * (100.0 * EPS);
/// Reverse the array when its bottom exceeds this multiple of its top.
const REVERSE_BIAS: f64 = 1.5;
/// The Rayleigh-quotient residual bound is used while the accumulated ratio is below this.
const RESIDUAL_LIMIT: f64 = 0.563;
/// Safety factor on the accumulated ratio.
const RATIO_SAFETY: f64 = 1.05;
/// Safety factor on the gap-corrected bound after a deflation.
const GAP_SAFETY: f64 = 1.01;

/// The pivots of one accepted transform.
#[derive(Debug, Clone, Copy)]
struct Pivots {
    /// Smallest pivot, and the same without the last and without the last two.
    dmin: f64,
    dmin1: f64,
    dmin2: f64,
    /// Last, second-last and third-last pivot.
    dn: f64,
    dn1: f64,
    dn2: f64,
}

/// Outcome of one transform of an array of length `>= 3`.
enum Transform {
    Accepted(Pivots),
    /// A pivot was negative (or NaN); `last` when only the last one, with its value.
    Rejected {
        last: bool,
        dn: f64,
    },
}

/// One dqds transform of `(q, e)` with shift `tau` into `(qh, eh)` (module notes).
fn transform(q: &[f64], e: &[f64], qh: &mut [f64], eh: &mut [f64], tau: f64) -> Transform {
    let n = q.len();
    let mut d = q[0] - tau;
    if d.is_nan() || d < 0.0 {
        return Transform::Rejected { last: false, dn: d };
    }
    let mut dmin = d;
    let (mut dmin1, mut dn1) = (d, d);
    let (mut dmin2, mut dn2) = (d, d);
    for i in 0..n - 1 {
        let qi = d + e[i];
        qh[i] = qi;
        let t = q[i + 1] / qi;
        eh[i] = e[i] * t;
        dmin2 = dmin1;
        dn2 = dn1;
        dmin1 = dmin;
        dn1 = d;
        d = d * t - tau;
        if d.is_nan() || d < 0.0 {
            return Transform::Rejected {
                last: i + 2 == n,
                dn: d,
            };
        }
        dmin = dmin.min(d);
    }
    qh[n - 1] = d;
    Transform::Accepted(Pivots {
        dmin,
        dmin1,
        dmin2,
        dn: d,
        dn1,
        dn2,
    })
}

/// The eigenvalues of `B^T B` and `B'^T B'`'s bottom 2 x 2 block `(q1, e, q2)`, larger
/// first: `tr = q1 + q2 + e`, `det = q1 q2`, the discriminant as a sum of positive terms and
/// the small eigenvalue as `det / large`, so both are relatively accurate.
fn two_by_two(q1: f64, e: f64, q2: f64) -> (f64, f64) {
    let dq = q1 - q2;
    let disc = dq * dq + e * (2.0 * (q1 + q2) + e);
    let big = 0.5 * ((q1 + q2 + e) + disc.sqrt());
    (big, (q1 * q2) / big)
}

/// Shift state carried between transforms (the "no information" fraction grows on reuse).
#[derive(Debug, Default)]
struct ShiftState {
    /// Consecutive uses of the no-information shift.
    blind: u32,
    g: f64,
}

/// Sum of the ratios `e_j / q_j` for `j = from, from - 1, .., 0` (0-based), starting from
/// `b2` and `a2`, stopping once the terms are negligible or the sum exceeds the residual
/// limit. `None` when a ratio exceeds one (the bound does not apply).
fn ratios_up(q: &[f64], e: &[f64], from: Option<usize>, mut b2: f64, mut a2: f64) -> Option<f64> {
    let Some(from) = from else {
        return Some(a2);
    };
    for j in (0..=from).rev() {
        if b2 == 0.0 {
            break;
        }
        let b1 = b2;
        if e[j] > q[j] {
            return None;
        }
        b2 *= e[j] / q[j];
        a2 += b2;
        if 100.0 * b2.max(b1) < a2 || RESIDUAL_LIMIT < a2 {
            break;
        }
    }
    Some(a2)
}

/// `(b1, b2)` partial sum of `e_j / q_j` going up from `from` for the gap-corrected bounds
/// after a deflation; `None` when a ratio exceeds one.
fn ratios_after_deflation(
    q: &[f64],
    e: &[f64],
    from: usize,
    mut b1: f64,
    two: bool,
) -> Option<f64> {
    let mut b2 = b1;
    if b2 == 0.0 {
        return Some(b2);
    }
    for j in (0..=from).rev() {
        let a2 = b1;
        if e[j] > q[j] {
            return None;
        }
        b1 *= e[j] / q[j];
        b2 += b1;
        let small = if two { b1 } else { b1.max(a2) };
        if 100.0 * small < b2 {
            break;
        }
    }
    Some(b2)
}

/// The shift for the next transform of the current array `(q, e)` of length `n >= 3`,
/// `(qp, ep)` the array before the last transform, `deflated` the number of eigenvalues
/// deflated since (module notes).
fn choose_shift(
    q: &[f64],
    e: &[f64],
    qp: &[f64],
    ep: &[f64],
    p: &Pivots,
    deflated: usize,
    st: &mut ShiftState,
) -> f64 {
    let n = q.len();
    // 1-based helpers as in the formulas: the last rows of the current array
    let qc = |i: usize| q[i - 1];
    let ec = |i: usize| e[i - 1];
    let qv = |i: usize| qp[i - 1];
    let ev = |i: usize| ep[i - 1];
    let below = |k: usize| n.checked_sub(k).and_then(|j| j.checked_sub(1));
    let (dmin, dn) = (p.dmin, p.dn);
    if deflated != 0 {
        st.blind = 0;
    }
    match deflated {
        0 => {
            if dmin == dn || dmin == p.dn1 {
                let b1 = qc(n).sqrt() * ec(n - 1).sqrt();
                let b2 = qc(n - 1).sqrt() * ec(n - 2).sqrt();
                let a2 = qc(n - 1) + ec(n - 1);
                if dmin == dn && p.dmin1 == p.dn1 {
                    // the smallest pivot at the bottom, separated from the one above
                    let gap2 = p.dmin2 - a2 - 0.25 * p.dmin2;
                    let gap1 = if gap2 > 0.0 && gap2 > b2 {
                        a2 - dn - (b2 / gap2) * b2
                    } else {
                        a2 - dn - (b1 + b2)
                    };
                    st.blind = 0;
                    if gap1 > 0.0 && gap1 > b1 {
                        (dn - (b1 / gap1) * b1).max(0.5 * dmin)
                    } else {
                        let mut s = 0.0f64;
                        if dn > b1 {
                            s = dn - b1;
                        }
                        if a2 > b1 + b2 {
                            s = s.min(a2 - (b1 + b2));
                        }
                        s.max(0.333 * dmin)
                    }
                } else {
                    // the Rayleigh-quotient residual bound
                    st.blind = 0;
                    let fallback = 0.25 * dmin;
                    let (gam, a2, b2, from) = if dmin == dn {
                        if ec(n - 1) > qc(n - 1) {
                            return fallback;
                        }
                        (dn, 0.0, ec(n - 1) / qc(n - 1), below(2))
                    } else {
                        if ev(n - 1) > qv(n) || ec(n - 2) > qc(n - 2) {
                            return fallback;
                        }
                        (p.dn1, ev(n - 1) / qv(n), ec(n - 2) / qc(n - 2), below(3))
                    };
                    match ratios_up(q, e, from, b2, a2 + b2) {
                        Some(a2) if RATIO_SAFETY * a2 < RESIDUAL_LIMIT => {
                            let a2 = RATIO_SAFETY * a2;
                            gam * (1.0 - a2.sqrt()) / (1.0 + a2)
                        }
                        _ => fallback,
                    }
                }
            } else if dmin == p.dn2 {
                // the smallest pivot third from the bottom
                st.blind = 0;
                let fallback = 0.25 * dmin;
                let (b1, b2) = (qv(n), qv(n - 1));
                if ev(n - 2) > b2 || ev(n - 1) > b1 {
                    return fallback;
                }
                let mut a2 = (ev(n - 2) / b2) * (1.0 + ev(n - 1) / b1);
                if n > 3 {
                    let b2 = ec(n - 3) / qc(n - 3);
                    match ratios_up(q, e, below(4), b2, a2 + b2) {
                        Some(v) => a2 = RATIO_SAFETY * v,
                        None => return fallback,
                    }
                }
                if a2 < RESIDUAL_LIMIT {
                    p.dn2 * (1.0 - a2.sqrt()) / (1.0 + a2)
                } else {
                    fallback
                }
            } else {
                // no information: a growing fraction of dmin
                st.g = if st.blind > 0 {
                    st.g + 0.333 * (1.0 - st.g)
                } else {
                    0.25
                };
                st.blind += 1;
                st.g * dmin
            }
        }
        1 => {
            // one eigenvalue just deflated: the pivots without the last
            if p.dmin1 == p.dn1 && p.dmin2 == p.dn2 {
                let mut s = 0.333 * p.dmin1;
                if ec(n - 1) > qc(n - 1) {
                    return s;
                }
                let Some(b2) = ratios_after_deflation(q, e, n - 3, ec(n - 1) / qc(n - 1), false)
                else {
                    return s;
                };
                let b2 = (RATIO_SAFETY * b2).sqrt();
                let a2 = p.dmin1 / (1.0 + b2 * b2);
                let gap2 = 0.5 * p.dmin2 - a2;
                s = if gap2 > 0.0 && gap2 > b2 * a2 {
                    s.max(a2 * (1.0 - GAP_SAFETY * a2 * (b2 / gap2) * b2))
                } else {
                    s.max(a2 * (1.0 - GAP_SAFETY * b2))
                };
                s
            } else if p.dmin1 == p.dn1 {
                0.5 * p.dmin1
            } else {
                0.25 * p.dmin1
            }
        }
        2 => {
            // two deflated: the pivots without the last two
            if p.dmin2 == p.dn2 && 2.0 * ec(n - 1) < qc(n - 1) {
                let s = 0.333 * p.dmin2;
                let Some(b2) = ratios_after_deflation(q, e, n - 3, ec(n - 1) / qc(n - 1), true)
                else {
                    return s;
                };
                let b2 = (RATIO_SAFETY * b2).sqrt();
                let a2 = p.dmin2 / (1.0 + b2 * b2);
                let gap2 = qc(n - 1) + ec(n - 2) - qc(n - 2).sqrt() * ec(n - 2).sqrt() - a2;
                if gap2 > 0.0 && gap2 > b2 * a2 {
                    s.max(a2 * (1.0 - GAP_SAFETY * a2 * (b2 / gap2) * b2))
                } else {
                    s.max(a2 * (1.0 - GAP_SAFETY * b2))
                }
            } else {
                0.25 * p.dmin2
            }
        }
        _ => 0.0,
    }
}

/// Appends the eigenvalues of `B^T B` for the positive qd array `(q, e)` (`e.len() + 1 ==
/// q.len()`) to `out`, in the order they converge (mostly ascending: the accumulated shift
/// only grows), handing each to `tap` as it converges. Returns `Ok(false)` past the
/// iteration cap or on a non-finite array, [`crate::Error::Interrupted`] when cancelled.
pub(crate) fn eigenvalues(
    mut q: Vec<f64>,
    mut e: Vec<f64>,
    out: &mut Vec<f64>,
    tap: &mut dyn FnMut(f64),
) -> Result<bool> {
    let len = q.len();
    if len == 0 {
        return Ok(true);
    }
    // exact power-of-two scaling to ~1
    let mx = q.iter().chain(&e).fold(0.0f64, |a, &v| a.max(v));
    if !(mx > 0.0 && mx.is_finite()) {
        return Ok(false);
    }
    let scale = 2f64.powi(-(mx.log2().round() as i32));
    q.iter_mut().chain(e.iter_mut()).for_each(|v| *v *= scale);
    e.push(0.0);
    let mut qp = vec![0.0; len];
    let mut ep = vec![0.0; len];
    let mut push = |out: &mut Vec<f64>, v: f64| {
        out.push(v / scale);
        tap(v / scale);
    };
    let mut n = len;
    let mut sigma = 0.0f64;
    let cap = 60 * len + 100;
    let mut passes = 0usize;
    let mut st = ShiftState::default();
    // the pivots of the last transform and the length it had (None: none usable)
    let mut last: Option<(Pivots, usize)> = None;
    loop {
        // deflation at the bottom
        loop {
            match n {
                0 => return Ok(true),
                1 => {
                    push(out, sigma + q[0]);
                    n = 0;
                }
                2 => {
                    let (a, b) = two_by_two(q[0], e[0], q[1]);
                    push(out, sigma + a);
                    push(out, sigma + b);
                    n = 0;
                }
                _ => {
                    let prev_ok = last.is_some();
                    if e[n - 2] <= TOL2 * (sigma + q[n - 1])
                        || (prev_ok && ep[n - 2] <= TOL2 * q[n - 2])
                    {
                        push(out, sigma + q[n - 1]);
                        n -= 1;
                    } else if e[n - 3] <= TOL2 * sigma || (prev_ok && ep[n - 3] <= TOL2 * q[n - 3])
                    {
                        let (a, b) = two_by_two(q[n - 2], e[n - 2], q[n - 1]);
                        push(out, sigma + a);
                        push(out, sigma + b);
                        n -= 2;
                    } else {
                        break;
                    }
                }
            }
        }
        e[n - 1] = 0.0;
        let deflated = last.map_or(0, |(_, m)| m - n);
        // reverse when the small end is at the top
        let mut reversed = false;
        if (last.is_none() || deflated > 0) && REVERSE_BIAS * q[0] < q[n - 1] {
            q[..n].reverse();
            e[..n - 1].reverse();
            reversed = true;
        }
        cancel::check()?;
        let mut tau = match last {
            Some((p, _)) if !reversed => choose_shift(
                &q[..n],
                &e[..n - 1],
                &qp[..n],
                &ep[..n - 1],
                &p,
                deflated,
                &mut st,
            )
            .max(0.0),
            _ => 0.0,
        };
        let mut fails = 0;
        loop {
            passes += 1;
            if passes > cap {
                return Ok(false);
            }
            match transform(&q[..n], &e[..n - 1], &mut qp[..n], &mut ep[..n - 1], tau) {
                Transform::Accepted(p) => {
                    sigma += tau;
                    std::mem::swap(&mut q, &mut qp);
                    std::mem::swap(&mut e, &mut ep);
                    last = Some((p, n));
                    break;
                }
                Transform::Rejected { last: at_end, dn } => {
                    if tau == 0.0 {
                        return Ok(false); // cannot happen on a positive array
                    }
                    fails += 1;
                    tau = if fails >= 2 || !dn.is_finite() {
                        0.0
                    } else if at_end {
                        ((tau + dn) * (1.0 - 2.0 * EPS)).max(0.0)
                    } else {
                        0.25 * tau
                    };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_closed_form() {
        // B with unit diagonal and super-diagonal: B^T B = tridiag(1, 2, 1) with (1,1) entry
        // 1, eigenvalues 4 cos^2(j pi / (2n + 1)) = 4 sin^2((2n + 1 - 2j) pi / (2 (2n + 1))),
        // each to O(n eps) relative
        for n in [3usize, 4, 7, 50, 300] {
            let mut out = Vec::new();
            assert!(eigenvalues(vec![1.0; n], vec![1.0; n - 1], &mut out, &mut |_| {}).unwrap());
            out.sort_by(|a, b| a.total_cmp(b));
            let mut want: Vec<f64> = (1..=n)
                .map(|j| {
                    let a = (2 * n + 1 - 2 * j) as f64 * std::f64::consts::PI;
                    let s = (a / (2 * (2 * n + 1)) as f64).sin();
                    4.0 * s * s
                })
                .collect();
            want.sort_by(|a, b| a.total_cmp(b));
            for (g, w) in out.iter().zip(&want) {
                assert!((g - w).abs() <= n as f64 * EPS * w, "n={n}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn graded_array_keeps_its_small_eigenvalues() {
        // q_i = 10^-2i: eigenvalues close to the q_i themselves, over 20 decades
        let n = 11;
        let q: Vec<f64> = (0..n).map(|i| 10f64.powi(-2 * i)).collect();
        let e: Vec<f64> = (0..n - 1).map(|i| 1e-3 * 10f64.powi(-2 * i - 2)).collect();
        let mut out = Vec::new();
        assert!(eigenvalues(q.clone(), e.clone(), &mut out, &mut |_| {}).unwrap());
        out.sort_by(|a, b| a.total_cmp(b));
        // det(B^T B) = prod q_i exactly
        let logdet: f64 = q.iter().map(|v| v.ln()).sum();
        let got: f64 = out.iter().map(|v| v.ln()).sum();
        assert!(
            (logdet - got).abs() < 1e-12 * logdet.abs(),
            "{logdet} {got}"
        );
        assert!(out[0] > 0.0 && (out[0] / 1e-20 - 1.0).abs() < 1e-2);
    }
}
