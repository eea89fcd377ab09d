//! Locating a special point on a step of the continuation by solving the augmented system
//! `G(u) = 0`, `phi(u) = 0` restricted to the branch.
//!
//! On the step from `u_0` (tangent `t_0`) the branch is parametrized by `s in [0, h]`: `u(s)`
//! is the solution of `G(u) = 0`, `<t_0, u - u_0 - s t_0>_W = 0` (the corrector from
//! `u_0 + s t_0`), smooth in `s` and regular also where `M` is singular. A test function `phi`
//! with opposite signs at `s = 0` and `s = h` has a root there; Illinois' regula falsi on
//! `phi(u(s))` finds it to `1e-13 h` in a handful of corrector solves (superlinear), so the
//! point does not depend on where the samples fell.
//!
//! Test functions (docs/theory.md): at a fold in `d` and at a branch point, the eigenvalue
//! `mu` of the reduced Hessian that crosses zero (its Rayleigh quotient,
//! [`super::system::System::near_zero`], is accurate to round-off where `M` is nearly singular;
//! the tangent's `t_d`, from a solve with `M`, is not); at a limit point `t_P` (`P = -fx`); at
//! the window's edges `d - dx_max`, `dx_min - d`, `|P| - load_max`.

use super::system::{Eval, System, U};
use crate::error::Result;

/// A test function of a point of the branch; `None` where it cannot be evaluated.
pub(crate) type Phi<'b> = dyn FnMut(&System<'_>, &U, &Eval) -> Result<Option<f64>> + 'b;

/// The point `u(s)` of the step from `u0` along `t0`.
pub(crate) fn at(sys: &System<'_>, u0: &U, t0: &U, s: f64) -> Result<Option<(U, Eval)>> {
    let pred = u0.axpy(s, t0)?;
    Ok(sys.correct(&pred, t0, 12)?.map(|(u, ev, _)| (u, ev)))
}

/// The root `s*` in `(a, b)` of `phi(u(s))` given its values `fa`, `fb` of opposite signs at
/// the ends, and the point `u(s*)`. `None` when a corrector or `phi` fails.
#[allow(clippy::too_many_arguments)]
pub(crate) fn root(
    sys: &System<'_>,
    u0: &U,
    t0: &U,
    (mut a, mut b): (f64, f64),
    (mut fa, mut fb): (f64, f64),
    h: f64,
    phi: &mut Phi<'_>,
) -> Result<Option<(f64, U, Eval)>> {
    if fa == 0.0 {
        return Ok(at(sys, u0, t0, a)?.map(|(u, e)| (a, u, e)));
    }
    if fb == 0.0 {
        return Ok(at(sys, u0, t0, b)?.map(|(u, e)| (b, u, e)));
    }
    if fa.signum() == fb.signum() || !(fa.is_finite() && fb.is_finite()) {
        return Ok(None);
    }
    let mut best: Option<(f64, U, Eval)> = None;
    let mut side = 0i8;
    let mut last = f64::NAN;
    for _ in 0..100 {
        let mut s = (a * fb - b * fa) / (fb - fa);
        if !(s > a && s < b) {
            s = 0.5 * (a + b);
        }
        // where the corrector or phi fails at s, the bracket's midpoints are tried instead
        let mut tried = None;
        for k in 0..4 {
            let sk = if k == 0 {
                s
            } else {
                a + (b - a) * [0.5, 0.25, 0.75][k - 1]
            };
            if let Some((us, evs)) = at(sys, u0, t0, sk)? {
                if let Some(fs) = phi(sys, &us, &evs)? {
                    tried = Some((sk, us, evs, fs));
                    break;
                }
            }
        }
        let Some((s, us, evs, fs)) = tried else {
            return Ok(best);
        };
        let done = fs == 0.0 || (s - last).abs() <= 1e-14 * h || (b - a) <= 1e-13 * h;
        last = s;
        best = Some((s, us, evs));
        if done {
            break;
        }
        if fs.signum() == fb.signum() {
            b = s;
            fb = fs;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = s;
            fa = fs;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
    }
    Ok(best)
}
