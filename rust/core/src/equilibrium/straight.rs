//! Straight chains (every relative angle after the first zero: `q0[1..] == 0`, the whole
//! chain possibly rotated by `alpha = q0[0]`) and their bifurcation (docs/theory.md §2, §5).
//!
//! Pushed along `-x`, a straight chain cannot shorten without bending: it leaves the straight
//! shape at dx = 0 along its lowest buckling mode `w` (the banded solver's), with the tip force
//! along the chain axis `e = (cos alpha, sin alpha)` of magnitude the critical force `P_c`
//! (the lateral tip motion `dx sin alpha` is second order in the mode amplitude, so the
//! guided-tip eigenproblem of the chain's own frame governs). The curve's `axial_load = -fx`
//! tends to `P_c cos alpha` as dx -> 0+.
//!
//! Side rule (both implementations): the curve leaves along `+w` (the first relative angle
//! grows, the `U+` side); the other side only where `+w` gives no stable state.
//!
//! Seeds: at amplitude `a` the end shortening along the axis is `a^2 S / 2` with
//! `S = sum_s L_s theta_s^2` (`theta` the absolute angles of `w`); the tip moves by
//! `dx cos alpha` along the axis, so `a = sqrt(2 dx cos alpha / S)`, `q = q0 + a w`,
//! `F = R(alpha) (-P_c, a fy_w)`.

use nalgebra::Vector2;

use super::continuation::{trace, SEED_ITERATIONS, TRACE_HMAX, TRACE_HMIN};
use super::events::{Event, EventKind};
use super::kernels::{Kernels, State, DESCENT_ITERATIONS};
use super::target;
use crate::buckling::{self, Method, Mode};
use crate::chain::Chain;
use crate::error::Result;
use crate::shape::equilibrium_label;

pub(crate) use crate::shape::STRAIGHT;

/// A state counts as the straight shape `q0` when every angle is within this of `q0` (rad).
const STRAIGHT_STATE_TOL: f64 = 1e-12;

/// Lowest buckling mode of the straight chain with `chain`'s lengths and stiffnesses: load,
/// angles and transverse reaction, `(angles, fy)` of unit norm, first angle positive.
pub(crate) fn lowest_mode(chain: &Chain) -> Option<Mode> {
    buckling::buckling_modes(chain, Method::Banded, Some(1))
        .ok()?
        .modes
        .into_iter()
        .next()
}

/// `q0[1..] == 0`: a straight chain, possibly rotated by `q0[0]`, with its tip on the
/// `+x` side of the base (`cos q0[0] > 0`, so that a push along `-x` shortens it).
pub(crate) fn is_straight_chain(chain: &Chain) -> bool {
    let q0 = chain.initial_angles();
    q0[1..].iter().all(|&v| v == 0.0) && q0[0].cos() > 0.0
}

/// Whether `q` is the chain's straight shape `q0` (to [`STRAIGHT_STATE_TOL`]).
pub(crate) fn is_straight_state(chain: &Chain, q: &[f64]) -> bool {
    let q0 = chain.initial_angles();
    q.iter()
        .zip(q0)
        .all(|(a, b)| (a - b).abs() <= STRAIGHT_STATE_TOL)
}

/// The axial load `-fx` at the bifurcation: `P_c cos alpha`.
pub(crate) fn bifurcation_load(chain: &Chain, m: &Mode) -> f64 {
    m.load * chain.initial_angles()[0].cos()
}

/// The post-buckling seed `(q, F)` on side `sg` (`±1`) at deflection `d >= 0`.
pub(crate) fn seed(chain: &Chain, m: &Mode, sg: f64, d: f64) -> (Vec<f64>, Vector2<f64>) {
    let alpha = chain.initial_angles()[0];
    let mut th = 0.0;
    let mut s2 = 0.0;
    for (l, w) in chain.lengths().iter().zip(&m.angles) {
        th += w;
        s2 += l * th * th;
    }
    let a = sg * (2.0 * (d * alpha.cos()).max(0.0) / s2.max(1e-300)).sqrt();
    let q: Vec<f64> = chain
        .initial_angles()
        .iter()
        .zip(&m.angles)
        .map(|(q, w)| q + a * w)
        .collect();
    let (c, s) = (alpha.cos(), alpha.sin());
    let (fa, fl) = (-m.load, a * m.transverse_reaction);
    (q, Vector2::new(c * fa - s * fl, s * fa + c * fl))
}

/// The post-buckling branch on side `sg` at the deflections `ds` (increasing, `> 0`, at fixed
/// `dy = 0`): Newton from the seed at the first, continuation to the others. `None` where
/// the branch cannot be reached.
pub(crate) fn branch_at(
    kern: Kernels,
    chain: &Chain,
    m: &Mode,
    sg: f64,
    ds: &[f64],
) -> Result<Option<Vec<State>>> {
    let sum_l = chain.total_length();
    let Some(&d0) = ds.first() else {
        return Ok(Some(Vec::new()));
    };
    let (qs, fs) = seed(chain, m, sg, d0);
    let Some(mut cur) = kern.newton(chain, target(chain, d0, 0.0), &qs, fs, SEED_ITERATIONS)?
    else {
        return Ok(None);
    };
    let mut out = vec![cur.clone()];
    let mut dprev = d0;
    for &d in &ds[1..] {
        let (t0, t1) = (target(chain, dprev, 0.0), target(chain, d, 0.0));
        let (hmax, hmin) = (TRACE_HMAX * sum_l, TRACE_HMIN * sum_l);
        let Some(next) = trace(kern, chain, &cur.0, cur.1, None, t0, t1, hmax, hmin)? else {
            return Ok(None);
        };
        cur = next;
        out.push(cur.clone());
        dprev = d;
    }
    Ok(Some(out))
}

/// Deflection of the first of the three post-buckling states of [`initial_slope`] (times
/// `sum L`).
const SLOPE_STEP: f64 = 2.5e-4;

/// The tangent stiffness `d axial_load / d dx` of the post-buckling branch on side `sg` as
/// dx -> 0+ (the initial post-buckling slope).
///
/// Unrotated (`alpha = 0`): the bifurcation is symmetric, the load is analytic in the
/// end shortening, and the limit is the Richardson extrapolation
/// `(8 k(h) - 6 k(2h) + k(4h)) / 3` of the KKT stiffness at `h = 2.5e-4 sum L` (error
/// `O(h^3)`). Two links `L, L` with `k = [0, k]`: `k / (3 L^2)`, from eq. 1-3.
/// Rotated (`alpha != 0`): the oblique push makes the bifurcation asymmetric, the load moves
/// like `sqrt(dx)` and the slope diverges: `±inf` by the sign of `P(h) - P_c cos alpha`.
pub(crate) fn initial_slope(kern: Kernels, chain: &Chain, m: &Mode, sg: f64) -> Result<f64> {
    let sum_l = chain.total_length();
    let h = SLOPE_STEP * sum_l;
    let Some(pts) = branch_at(kern, chain, m, sg, &[h, 2.0 * h, 4.0 * h])? else {
        return Ok(f64::NAN);
    };
    if chain.initial_angles()[0] != 0.0 {
        let p0 = bifurcation_load(chain, m);
        let dp = -pts[0].1.x - p0;
        return Ok(if dp > 0.0 {
            f64::INFINITY
        } else if dp < 0.0 {
            f64::NEG_INFINITY
        } else {
            f64::NAN
        });
    }
    let mut k = [0.0; 3];
    for (ki, (q, f)) in k.iter_mut().zip(&pts) {
        *ki = kern
            .tangent(chain, q, *f)?
            .map_or(f64::NAN, |t| t.stiffness());
    }
    Ok((8.0 * k[0] - 6.0 * k[1] + k[2]) / 3.0)
}

/// Leaves the straight shape at the deflection `d` (tip target `t`): on the `+` side of the
/// lowest mode `m` (the `-` side only where `+` gives no stable state), Newton from the seed
/// of [`seed`], accepted as a strict minimum, else the energy minimised on the constraint
/// from the seed (`d > 0`). At `d <= 0` the seed is the straight shape itself, so the state
/// stays straight. Returns the state and the side taken, `None` when neither side gives a
/// stable state.
pub(crate) fn leave(
    kern: Kernels,
    chain: &Chain,
    m: &Mode,
    d: f64,
    t: Vector2<f64>,
) -> Result<Option<(State, f64)>> {
    for sg in [1.0, -1.0] {
        let (qg, fg) = seed(chain, m, sg, d);
        let mut cand = kern.newton(chain, t, &qg, fg, SEED_ITERATIONS)?;
        if let Some((q, f)) = &cand {
            if !kern.is_min(chain, q, *f)? {
                cand = None;
            }
        }
        if cand.is_none() && d > 0.0 {
            cand = kern.constrained_min(chain, t, &qg, DESCENT_ITERATIONS)?;
        }
        if let Some(s) = cand {
            return Ok(Some((s, sg)));
        }
    }
    Ok(None)
}

/// The bifurcation event of a straight chain leaving its straight shape on side `sg` into
/// the state `after`, recorded at the curve point `index`: at dx = 0,
/// `axial_load = P_c cos alpha`, `stiffness_after` the initial post-buckling slope.
pub(crate) fn bifurcation_event(
    kern: Kernels,
    chain: &Chain,
    m: &Mode,
    sg: f64,
    index: usize,
    after: &[f64],
) -> Result<Event> {
    Ok(Event {
        kind: EventKind::Bifurcation,
        index,
        dx: 0.0,
        axial_load: bifurcation_load(chain, m),
        stiffness_before: f64::INFINITY,
        stiffness_after: initial_slope(kern, chain, m, sg)?,
        angles_before: chain.initial_angles().to_vec(),
        angles_after: after.to_vec(),
        label_before: STRAIGHT.into(),
        label_after: equilibrium_label(chain.lengths(), after),
    })
}
