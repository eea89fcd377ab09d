//! Energy minimisation on the constraint `tip(q) = target`: the branch switch of a stable
//! curve. Minimum-norm Gauss-Newton projection onto the constraint, then an eigenvalue-
//! modified reduced Newton method (negative curvature followed at near-stationary points) with
//! an Armijo line search on the strain energy, each trial point projected back; the result is
//! polished by KKT Newton and accepted only if it is a strict local minimum.

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector2};

use super::{kkt, reduced, tscale, Kind};
use crate::chain::Chain;
use crate::error::Result;
use crate::kinematics::{energy, LinkSums};
use crate::norms::max_abs;

/// Moves `q` onto `tip(q) = target` by minimum-norm Gauss-Newton steps (capped at 0.3 rad).
pub(crate) fn project(chain: &Chain, q: &[f64], t: Vector2<f64>, maxit: usize) -> Option<Vec<f64>> {
    let sum_l = chain.total_length();
    let n = chain.n();
    let mut q = q.to_vec();
    for _ in 0..maxit {
        let sums = LinkSums::new(chain.lengths(), &q);
        let e = Vector2::new(sums.sx[0] - t.x, sums.sy[0] - t.y);
        if e.norm() <= 1e-13 * sum_l {
            return Some(q);
        }
        let j = DMatrix::from_fn(2, n, |r, c| if r == 0 { -sums.sy[c] } else { sums.sx[c] });
        // nalgebra's SVD panics on a NaN singular value: an overflowed Jacobian is no step
        if !j.iter().all(|v| v.is_finite()) || !e.x.is_finite() || !e.y.is_finite() {
            return None;
        }
        let svd = j.try_svd(true, true, 1e-15, 200)?;
        let smax = svd.singular_values.max();
        let dq = svd
            .solve(
                &DVector::from_column_slice(e.as_slice()),
                1e-15 * smax.max(1e-300),
            )
            .ok()?;
        let big = max_abs(dq.as_slice());
        let s = if big > 0.3 { 0.3 / big } else { 1.0 };
        for i in 0..n {
            q[i] -= s * dq[i];
        }
        if !q.iter().all(|v| v.is_finite()) {
            return None;
        }
    }
    let p = crate::kinematics::tip(chain, &q);
    ((p - t).norm() <= 1e-11 * sum_l).then_some(q)
}

/// Minimises the strain energy on `tip(q) = target` from `q`; a stable equilibrium `(q, F)`
/// or `None`; `Err` when a dense matrix cannot be allocated (or on cancellation).
pub(crate) fn constrained_min(
    chain: &Chain,
    t: Vector2<f64>,
    q: &[f64],
    maxit: usize,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let n = chain.n();
    let sum_l = chain.total_length();
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    let Some(mut q) = project(chain, q, t, 40) else {
        return Ok(None);
    };
    for _ in 0..maxit {
        crate::cancel::check()?;
        let sums = LinkSums::new(chain.lengths(), &q);
        let f = kkt::lsq_force(chain, &sums, &q);
        let z = reduced::null_basis(&sums, sum_l)?;
        if z.ncols() == 0 {
            break;
        }
        let h = reduced::hessian_from(chain, &sums, f)?;
        let grad_full = DVector::from_iterator(n, (0..n).map(|i| k[i] * (q[i] - q0[i])));
        let g = z.transpose() * &grad_full;
        let hr = z.transpose() * (&h * &z);
        if !hr.iter().all(|v| v.is_finite()) {
            return Ok(None);
        }
        let Some(eig) = SymmetricEigen::try_new(hr, 1e-15, 10_000) else {
            return Ok(None);
        };
        let (w, v) = (&eig.eigenvalues, &eig.eigenvectors);
        let mut i0 = 0;
        for i in 0..w.len() {
            if w[i] < w[i0] {
                i0 = i;
            }
        }
        let ts = tscale(chain, f) + 1e-300;
        let tol = 1e-9 * ts;
        let gnorm = g.norm();
        if gnorm <= 1e-10 * ts && w[i0] > tol {
            break;
        }
        let vg = v.transpose() * &g;
        let scaled = DVector::from_iterator(
            w.len(),
            (0..w.len()).map(|i| vg[i] / w[i].abs().max(1e-6 * ts)),
        );
        let mut p = -(v * scaled);
        if gnorm <= 1e-8 * ts && w[i0] <= tol {
            let vm = v.column(i0).into_owned();
            p = if vm.dot(&g) <= 0.0 {
                vm * 0.05
            } else {
                vm * -0.05
            };
        }
        let mut dq = &z * p;
        let big = max_abs(dq.as_slice());
        if big > 0.3 {
            dq *= 0.3 / big;
        }
        let e0 = energy(chain, &q);
        let slope = grad_full.dot(&dq);
        let mut a = 1.0;
        let mut accepted = None;
        for _ in 0..40 {
            let trial: Vec<f64> = (0..n).map(|i| q[i] + a * dq[i]).collect();
            if let Some(qt) = project(chain, &trial, t, 40) {
                let et = energy(chain, &qt);
                if (et <= e0 + 1e-4 * a * slope.min(0.0) && et < e0)
                    || (et <= e0 && gnorm <= 1e-8 * ts)
                {
                    accepted = Some(qt);
                    break;
                }
            }
            a *= 0.5;
        }
        match accepted {
            Some(qt) => q = qt,
            None => break,
        }
    }
    let sums = LinkSums::new(chain.lengths(), &q);
    let f = kkt::lsq_force(chain, &sums, &q);
    let Some((qs, fs)) = kkt::newton(chain, t, &q, f, 60)? else {
        return Ok(None);
    };
    Ok((reduced::classify(chain, &qs, fs)?.0 == Kind::Min).then_some((qs, fs)))
}
