//! Natural-parameter continuation of a branch of equilibria along a straight path of tip
//! targets (docs/theory.md §4): the KKT-tangent predictor, the Newton corrector and the test
//! that the corrector stayed on the predicted branch; [`trace`] strings them together.
//!
//! Predictor: from an equilibrium `(q, F)` at the target `t`, the tangent
//! `M [dq; dF] = [0; I]` gives `(q + dq dt, F + dF dt)` at `t + dt` (first order in `dt`).
//! Corrector: Newton on the KKT system from the prediction. The corrected state is on the
//! predicted branch when `max |q - q_pred| <= SAME_BRANCH_ABS + SAME_BRANCH_REL max |dq dt|`;
//! otherwise Newton has jumped to another branch and the step is refused.

use nalgebra::Vector2;

use super::kernels::{Kernels, State, Tangent};
use crate::chain::Chain;
use crate::error::Result;
use crate::norms::{max_abs, max_abs_diff};

/// Newton iterations of the corrector.
pub(crate) const CORRECTOR_ITERATIONS: usize = 30;

/// Newton iterations from a seed that is not a tangent prediction (a buckling mode, a
/// descent result).
pub(crate) const SEED_ITERATIONS: usize = 60;

/// Slack of the same-branch test, radians.
pub(crate) const SAME_BRANCH_ABS: f64 = 0.1;

/// Multiple of the predicted angle change allowed by the same-branch test.
pub(crate) const SAME_BRANCH_REL: f64 = 2.0;

/// Largest step of [`trace`] where the caller has no option of its own (times `sum L`).
pub(crate) const TRACE_HMAX: f64 = 0.01;

/// Smallest step of [`trace`] before the branch counts as ended (times `sum L`).
pub(crate) const TRACE_HMIN: f64 = 1e-9;

/// A predicted state and the largest predicted angle change `max |dq dt|`.
pub(crate) struct Prediction {
    pub q: Vec<f64>,
    pub f: Vector2<f64>,
    pub reach: f64,
}

impl Prediction {
    /// The same-branch test of a corrected state `q`.
    pub fn on_branch(&self, q: &[f64]) -> bool {
        max_abs_diff(q, &self.q) <= SAME_BRANCH_ABS + SAME_BRANCH_REL * self.reach
    }
}

/// The tangent predictor from `(q, F)` over the target step `dt`; without a tangent (a
/// singular KKT matrix) the state itself, with reach 0.
pub(crate) fn predict(
    tangent: Option<&Tangent>,
    q: &[f64],
    f: Vector2<f64>,
    dt: Vector2<f64>,
) -> Prediction {
    match tangent {
        Some(t) => {
            let step: Vec<f64> = t.dq[0]
                .iter()
                .zip(&t.dq[1])
                .map(|(a, b)| a * dt.x + b * dt.y)
                .collect();
            let reach = max_abs(&step);
            Prediction {
                q: q.iter().zip(&step).map(|(x, s)| x + s).collect(),
                f: f + t.df * dt,
                reach,
            }
        }
        None => Prediction {
            q: q.to_vec(),
            f,
            reach: 0.0,
        },
    }
}

/// The Newton corrector from the prediction `p` towards `target`; `None` when Newton does not
/// converge or converges off the predicted branch.
pub(crate) fn correct(
    kern: Kernels,
    chain: &Chain,
    target: Vector2<f64>,
    p: &Prediction,
) -> Result<Option<State>> {
    Ok(kern
        .newton(chain, target, &p.q, p.f, CORRECTOR_ITERATIONS)?
        .filter(|(q, _)| p.on_branch(q)))
}

/// One predictor-corrector step from `(q, F)` at `t0` (with its tangent, when known) to `t1`.
pub(crate) fn step(
    kern: Kernels,
    chain: &Chain,
    (q, f): (&[f64], Vector2<f64>),
    tangent: Option<&Tangent>,
    t0: Vector2<f64>,
    t1: Vector2<f64>,
) -> Result<Option<State>> {
    let p = predict(tangent, q, f, t1 - t0);
    correct(kern, chain, t1, &p)
}

/// Follows the equilibrium `(q, F)` at the target `t0` along the straight target path
/// `t0 -> t1`: predictor-corrector steps of at most `hmax` (tip distance), doubled after a
/// success and halved down to `hmin` where the corrector fails. `tangent`: the tangent at
/// `(q, F)` when the caller knows it. `None` when the branch cannot be followed (it ends at a
/// fold of the path, or leaves the corrector's reach).
#[allow(clippy::too_many_arguments)]
pub(crate) fn trace(
    kern: Kernels,
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
    tangent: Option<&Tangent>,
    t0: Vector2<f64>,
    t1: Vector2<f64>,
    hmax: f64,
    hmin: f64,
) -> Result<Option<State>> {
    let dist = (t1 - t0).norm();
    let full = if dist > 0.0 {
        (hmax / dist).min(1.0)
    } else {
        1.0
    };
    let smin = if dist > 0.0 { hmin / dist } else { 1.0 };
    let (mut s, mut h) = (0.0f64, full);
    let mut cur: State = (q.to_vec(), f);
    let mut tan = tangent.cloned();
    let mut known = tangent.is_some();
    while s < 1.0 {
        crate::cancel::check()?;
        let sn = (s + h).min(1.0);
        if !known {
            tan = kern.tangent(chain, &cur.0, cur.1)?;
            known = true;
        }
        let (ta, tb) = (t0 + (t1 - t0) * s, t0 + (t1 - t0) * sn);
        match step(kern, chain, (&cur.0, cur.1), tan.as_ref(), ta, tb)? {
            Some(next) => {
                cur = next;
                known = false;
                s = sn;
                h = (2.0 * h).min(full);
            }
            None if h > smin => h *= 0.5,
            None => return Ok(None),
        }
    }
    Ok(Some(cur))
}
