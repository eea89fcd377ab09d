//! Force control: the tip is free and the force `F` is given; solve `k (q - q0) = J(q)^T F`
//! (the gradient of the potential `E - F . tip`) by damped Newton with a line search on the
//! residual. Stable when `H` itself is positive definite (docs/theory.md §3).

use nalgebra::{DMatrix, SymmetricEigen, Vector2};

use super::{check_finite, kkt, reduced::hessian_from, tscale, Equilibrium, Kind};
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::LinkSums;
use crate::norms::max_abs;

const MAXIT: usize = 100;

fn residual(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Vec<f64> {
    let sums = LinkSums::new(chain.lengths(), q);
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    (0..chain.n())
        .map(|i| k[i] * (q[i] - q0[i]) - (-sums.sy[i] * f.x + sums.sx[i] * f.y))
        .collect()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Equilibrium of `chain` under the tip force `(fx, fy)` (force control), from `start`
/// (default `q0`), by the O(n) tridiagonal Newton of [`super::bordered`].
pub fn equilibrium_under_force(
    chain: &Chain,
    fx: f64,
    fy: f64,
    start: Option<&[f64]>,
) -> Result<Equilibrium> {
    super::bordered::equilibrium_under_force(chain, fx, fy, start)
}

/// The same with dense Newton on `H` in relative angles (O(n^3) per step; the check of the
/// O(n) path). `kind` from the eigenvalues of `H` (tolerance `1e-9 tscale`).
/// [`Error::NoConvergence`] when no equilibrium is found within 100 iterations.
pub fn equilibrium_under_force_dense(
    chain: &Chain,
    fx: f64,
    fy: f64,
    start: Option<&[f64]>,
) -> Result<Equilibrium> {
    check_finite("fx", fx)?;
    check_finite("fy", fy)?;
    let f = Vector2::new(fx, fy);
    let n = chain.n();
    let mut q = match start {
        Some(s) => {
            chain.check_angles("start", s)?;
            s.to_vec()
        }
        None => chain.initial_angles().to_vec(),
    };
    let ts = tscale(chain, f) + 1e-300;
    let mut r = residual(chain, &q, f);
    let mut converged = false;
    for _ in 0..MAXIT {
        crate::cancel::check()?;
        let nr = norm(&r);
        if nr <= kkt::KKT_TOL * ts {
            converged = true;
            break;
        }
        let sums = LinkSums::new(chain.lengths(), &q);
        let h = hessian_from(chain, &sums, f)?;
        let rhs = DMatrix::from_iterator(n, 1, r.iter().map(|v| -v));
        let Some(step) = kkt::solve(&h, &rhs) else {
            break;
        };
        let mut dq: Vec<f64> = step.iter().copied().collect();
        let big = max_abs(&dq);
        if big > 1.0 {
            dq.iter_mut().for_each(|v| *v /= big);
        }
        let mut a = 1.0;
        let mut qt = q.clone();
        let mut rt = r.clone();
        for _ in 0..30 {
            qt = q.iter().zip(&dq).map(|(x, d)| x + a * d).collect();
            rt = residual(chain, &qt, f);
            if norm(&rt) < (1.0 - 1e-4 * a) * nr {
                break;
            }
            a *= 0.5;
        }
        q = qt;
        r = rt;
    }
    if !converged && norm(&r) <= kkt::KKT_TOL * ts {
        converged = true;
    }
    if !converged || !q.iter().all(|v| v.is_finite()) {
        return Err(Error::NoConvergence {
            method: "force-controlled Newton",
            iterations: MAXIT,
            residual: norm(&r) / ts,
            hint: format!(
                "no equilibrium found under F=({fx}, {fy}); try another start, or a smaller force"
            ),
        });
    }
    let sums = LinkSums::new(chain.lengths(), &q);
    let h = hessian_from(chain, &sums, f)?;
    let tol = 1e-9 * ts;
    let kind = match SymmetricEigen::try_new(h, 1e-15, 10_000) {
        Some(e) if e.eigenvalues.iter().all(|&v| v > tol) => Kind::Min,
        Some(e) if e.eigenvalues.iter().all(|&v| v < -tol) => Kind::Max,
        _ => Kind::Saddle,
    };
    Equilibrium::build(chain, q, f, kind)
}
