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

use super::{kkt, target};
use crate::buckling::{self, Method, Mode};
use crate::chain::Chain;
use crate::error::Result;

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

/// Whether `q` is the chain's straight shape `q0` (to `1e-12` rad).
pub(crate) fn is_straight_state(chain: &Chain, q: &[f64]) -> bool {
    let q0 = chain.initial_angles();
    q.iter().zip(q0).all(|(a, b)| (a - b).abs() <= 1e-12)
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

/// An equilibrium `(q, F)`.
pub(crate) type State = (Vec<f64>, Vector2<f64>);

/// The post-buckling branch on side `sg` at the deflections `ds` (increasing, `> 0`, at fixed
/// `dy = 0`): Newton from the seed at the first, continuation to the others. `None` where
/// the branch cannot be reached.
pub(crate) fn branch_at(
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
    let Some(mut cur) = kkt::newton(chain, target(chain, d0, 0.0), &qs, fs, 60)? else {
        return Ok(None);
    };
    let mut out = vec![cur.clone()];
    let mut dprev = d0;
    for &d in &ds[1..] {
        let (t0, t1) = (target(chain, dprev, 0.0), target(chain, d, 0.0));
        let Some(next) = kkt::trace(chain, &cur.0, cur.1, t0, t1, 0.01 * sum_l, 1e-9 * sum_l)?
        else {
            return Ok(None);
        };
        cur = next;
        out.push(cur.clone());
        dprev = d;
    }
    Ok(Some(out))
}

/// The tangent stiffness `d axial_load / d dx` of the post-buckling branch on side `sg` as
/// dx -> 0+ (the initial post-buckling slope).
///
/// Unrotated (`alpha = 0`): the bifurcation is symmetric, the load is analytic in the
/// end shortening, and the limit is the Richardson extrapolation
/// `(8 k(h) - 6 k(2h) + k(4h)) / 3` of the KKT stiffness at `h = 2.5e-4 sum L` (error
/// `O(h^3)`). Two links `L, L` with `k = [0, k]`: `k / (3 L^2)`, from eq. 1-3.
/// Rotated (`alpha != 0`): the oblique push makes the bifurcation asymmetric, the load moves
/// like `sqrt(dx)` and the slope diverges: `±inf` by the sign of `P(h) - P_c cos alpha`.
pub(crate) fn initial_slope(chain: &Chain, m: &Mode, sg: f64) -> Result<f64> {
    let sum_l = chain.total_length();
    let h = 2.5e-4 * sum_l;
    let Some(pts) = branch_at(chain, m, sg, &[h, 2.0 * h, 4.0 * h])? else {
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
        *ki = kkt::kkt_stiffness(chain, q, *f)?[(0, 0)];
    }
    Ok((8.0 * k[0] - 6.0 * k[1] + k[2]) / 3.0)
}
