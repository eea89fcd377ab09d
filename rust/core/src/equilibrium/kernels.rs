//! The linear algebra a force-deflection curve needs at one state `(q, F)` of the KKT system
//! `k (q - q0) = J^T F`, `tip(q) = target` (docs/theory.md §3), behind one interface so that
//! the curve followers are written once:
//!
//! - [`Kernels::Bordered`]: O(n) per call. In absolute link angles the KKT matrix is a
//!   tridiagonal matrix bordered by the two rows of the tip Jacobian; Newton steps and
//!   sensitivities are two tridiagonal solves and a 2 x 2 Schur complement, the inertia of the
//!   reduced Hessian follows from the pivot signs (Sylvester, Haynsworth). See
//!   [`super::bordered`].
//! - [`Kernels::Dense`]: O(n^3) per call: LU of the `(n + 2)^2` KKT matrix,
//!   eigen-decomposition and Cholesky of the reduced Hessian `Z^T H Z` on an orthonormal null
//!   basis `Z` of `J` ([`super::kkt`], [`super::reduced`], [`super::descent`]). Kept as the
//!   independent check of the O(n) kernels.
//!
//! Both answer the same questions with the same tolerances ([`super::kkt::KKT_TOL`] for
//! converged residuals, [`super::reduced::INERTIA_TOL`] for the inertia), so a curve followed
//! with either agrees to rounding.

use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};

use super::continuation::{Prediction, CORRECTOR_ITERATIONS};
use super::{bordered as bd, descent, kkt, reduced, Kind};
use crate::chain::Chain;
use crate::error::Result;

/// Iterations of the constrained energy minimisation (a branch switch).
pub(crate) const DESCENT_ITERATIONS: usize = 400;

/// An equilibrium `(q, F)`.
pub(crate) type State = (Vec<f64>, Vector2<f64>);

/// The tangent of a branch of equilibria: `dq / d target` (one column per tip coordinate)
/// and `dF / d target` (rows fx, fy; columns x, y), from `M [dq; dF] = [0; I]`.
#[derive(Clone)]
pub(crate) struct Tangent {
    pub dq: [Vec<f64>; 2],
    pub df: Matrix2<f64>,
    /// The bordered factor of the KKT matrix it was solved with, where the bordered kernels
    /// made it: the next corrector's first step reuses it.
    pub factor: Option<Arc<bd::Bordered>>,
}

impl Drop for Tangent {
    fn drop(&mut self) {
        for v in &mut self.dq {
            super::pool::give(std::mem::take(v));
        }
    }
}

impl std::fmt::Debug for Tangent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tangent")
            .field("dq", &self.dq)
            .field("df", &self.df)
            .field("factor", &self.factor.is_some())
            .finish()
    }
}

impl Tangent {
    /// The tangent stiffness `d axial_load / d dx = d fx / d x` (axial load `-fx`,
    /// `dx = x0 - x`).
    pub fn stiffness(&self) -> f64 {
        self.df[(0, 0)]
    }
}

/// A corrected continuation step ([`Kernels::settle`]).
pub(crate) enum Settled {
    /// Newton did not converge, or converged off the predicted branch.
    Lost,
    /// On the branch, not a strict minimum.
    Unstable,
    /// On the branch and a strict minimum, with its tangent and fall rate (`None`: a singular
    /// KKT matrix).
    Stable(State, Option<(Tangent, f64)>),
}

/// The KKT kernels of the curve followers (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// O(n) per call: the bordered-tridiagonal system in absolute angles.
    Bordered,
    /// O(n^3) per call: LU of the KKT matrix, eigen-decomposition of `Z^T H Z` (the check).
    Dense,
}

impl Kernels {
    /// Newton on the KKT system from `(q, F)` towards `target`, at most `maxit` iterations;
    /// `None` unless both residuals fall below [`kkt::KKT_TOL`] (relative).
    pub(crate) fn newton(
        self,
        chain: &Chain,
        target: Vector2<f64>,
        q: &[f64],
        f: Vector2<f64>,
        maxit: usize,
    ) -> Result<Option<State>> {
        match self {
            Kernels::Bordered => bd::newton(chain, target, q, f, maxit),
            Kernels::Dense => kkt::newton(chain, target, q, f, maxit),
        }
    }

    /// The tangent at `(q, F)`; `None` where the KKT matrix is singular.
    pub(crate) fn tangent(
        self,
        chain: &Chain,
        q: &[f64],
        f: Vector2<f64>,
    ) -> Result<Option<Tangent>> {
        let sens = match self {
            Kernels::Bordered => bd::sensitivities(chain, q, f)?,
            Kernels::Dense => kkt::sensitivities(chain, q, f)?,
        };
        Ok(sens.map(|(dq, df)| Tangent {
            dq,
            df,
            factor: None,
        }))
    }

    /// Strict minimum under displacement control: every eigenvalue of the reduced Hessian
    /// above `INERTIA_TOL * tscale`.
    pub(crate) fn is_min(self, chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<bool> {
        match self {
            Kernels::Bordered => bd::is_min(chain, q, f),
            Kernels::Dense => reduced::is_min(chain, q, f),
        }
    }

    /// Kind, lowest eigenvalue of the reduced Hessian and the unit direction (relative
    /// angles) of its eigenvector (zeros when there is no free motion).
    pub(crate) fn classify(
        self,
        chain: &Chain,
        q: &[f64],
        f: Vector2<f64>,
    ) -> Result<(Kind, f64, Vec<f64>)> {
        match self {
            Kernels::Bordered => bd::classify(chain, q, f),
            Kernels::Dense => reduced::classify(chain, q, f),
        }
    }

    /// The strain energy minimised on `tip(q) = target` from `q`: a strict minimum or `None`.
    pub(crate) fn constrained_min(
        self,
        chain: &Chain,
        t: Vector2<f64>,
        q: &[f64],
        maxit: usize,
    ) -> Result<Option<State>> {
        match self {
            Kernels::Bordered => bd::constrained_min(chain, t, q, maxit),
            Kernels::Dense => descent::constrained_min(chain, t, q, maxit),
        }
    }

    /// The corrector of a continuation step and what the follower asks of its result: Newton
    /// from the prediction `p` towards `target` ([`continuation::correct`]), whether the state
    /// is a strict minimum, and then its tangent and fall rate. The bordered kernels share the
    /// link projections of the converged state between the three, and take the first Newton
    /// step with the factor of the tangent `from` predicted with (see [`bd::newton_links`]).
    pub(crate) fn settle(
        self,
        chain: &Chain,
        target: Vector2<f64>,
        (p, from): (&Prediction, Option<&Tangent>),
    ) -> Result<Settled> {
        let maxit = CORRECTOR_ITERATIONS;
        let first = from.and_then(|t| t.factor.as_deref());
        let found = match self {
            Kernels::Bordered => bd::newton_links(chain, target, (&p.q, p.f), maxit, first)?
                .map(|(q, f, lk)| ((q, f), Some(lk))),
            Kernels::Dense => self
                .newton(chain, target, &p.q, p.f, maxit)?
                .map(|s| (s, None)),
        };
        let Some(((q, f), lk)) = found.filter(|((q, _), _)| p.on_branch(q)) else {
            return Ok(Settled::Lost);
        };
        let min = match &lk {
            Some(lk) => bd::is_min_at(chain, lk, f)?,
            None => self.is_min(chain, &q, f)?,
        };
        if !min {
            return Ok(Settled::Unstable);
        }
        let tangent = match &lk {
            Some(lk) => {
                bd::sensitivities_and_rate_at(chain, lk, &q, f)?.map(|(dq, df, rate, m)| {
                    let factor = Some(Arc::new(m));
                    (Tangent { dq, df, factor }, rate)
                })
            }
            None => self.tangent_and_rate(chain, &q, f)?,
        };
        Ok(Settled::Stable((q, f), tangent))
    }

    /// The tangent at `(q, F)` and the fall rate of its stiffness ([`Kernels::fall_rate`]),
    /// with one factorization where the kernels allow.
    pub(crate) fn tangent_and_rate(
        self,
        chain: &Chain,
        q: &[f64],
        f: Vector2<f64>,
    ) -> Result<Option<(Tangent, f64)>> {
        match self {
            Kernels::Bordered => Ok(bd::sensitivities_and_rate(chain, q, f)?.map(
                |(dq, df, rate)| {
                    let factor = None;
                    (Tangent { dq, df, factor }, rate)
                },
            )),
            Kernels::Dense => {
                let Some(t) = self.tangent(chain, q, f)? else {
                    return Ok(None);
                };
                let rate = self.fall_rate(chain, q, f, &t)?;
                Ok(Some((t, rate)))
            }
        }
    }

    /// The fall rate of the tangent stiffness along the branch at fixed `dy`,
    /// `s = -d k_t / d dx = d^2 fx / d x^2`, from the second-order sensitivity
    /// `M u'' = -D^2 R[u', u']` ([`kkt::second_variation`]) with `u' = (dq, dF) / d x` the
    /// tangent's first column. NaN where `M` is singular.
    pub(crate) fn fall_rate(
        self,
        chain: &Chain,
        q: &[f64],
        f: Vector2<f64>,
        t: &Tangent,
    ) -> Result<f64> {
        let b = Vector2::new(t.df[(0, 0)], t.df[(1, 0)]);
        let (w, wt) = kkt::second_variation(chain, (q, f), (&t.dq[0], b))?;
        let d2 = match self {
            Kernels::Bordered => bd::kkt_solve(chain, (q, f), (&w, wt))?,
            Kernels::Dense => kkt::kkt_solve(chain, (q, f), (&w, wt))?,
        };
        Ok(d2.map_or(f64::NAN, |(_, d2f)| -d2f.x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::equilibrium::target;
    use crate::kinematics::{jacobian, tip, torques};
    use crate::norms::{max_abs, max_abs_diff};

    /// Deterministic numbers in [0, 1): the fractional part of a scaled sine of a counter.
    struct Rng(f64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 += 1.0;
            ((self.0 * 12.9898).sin() * 43758.5453).fract().abs()
        }
    }

    fn random_chain(r: &mut Rng, n: usize) -> Chain {
        let l: Vec<f64> = (0..n).map(|_| 0.5 + r.next()).collect();
        let mut k: Vec<f64> = (0..n).map(|_| 0.3 + 2.0 * r.next()).collect();
        if n % 3 == 0 {
            k[0] = 0.0;
        }
        let q0 = (0..n).map(|_| 0.8 * (r.next() - 0.5)).collect();
        Chain::new(l, k, Some(q0)).unwrap()
    }

    /// The KKT residual from the kinematics module (no shared code with the second
    /// variation): `[k (q - q0) - J^T F ; tip(q)]`.
    fn residual(c: &Chain, q: &[f64], f: Vector2<f64>) -> Vec<f64> {
        let jt_f = jacobian(c, q).transpose() * f;
        let mut r: Vec<f64> = torques(c, q)
            .iter()
            .zip(jt_f.iter())
            .map(|(t, j)| t - j)
            .collect();
        let p = tip(c, q);
        r.extend([p.x, p.y]);
        r
    }

    #[test]
    fn second_variation_equals_second_differences_of_the_residual() {
        let mut r = Rng(0.5);
        for t in 0..40 {
            let n = 2 + t % 9;
            let c = random_chain(&mut r, n);
            let q: Vec<f64> = (0..n).map(|_| 2.0 * (r.next() - 0.5)).collect();
            let f = Vector2::new(-2.0 * r.next(), r.next() - 0.5);
            let a: Vec<f64> = (0..n).map(|_| r.next() - 0.5).collect();
            let b = Vector2::new(r.next() - 0.5, r.next() - 0.5);
            let (w, wt) = kkt::second_variation(&c, (&q, f), (&a, b)).unwrap();
            let e = 1e-4;
            let at = |s: f64| {
                let qs: Vec<f64> = q.iter().zip(&a).map(|(x, y)| x + s * y).collect();
                residual(&c, &qs, f + s * b)
            };
            let (rp, r0, rm) = (at(e), at(0.0), at(-e));
            let fd: Vec<f64> = (0..n + 2)
                .map(|i| (rp[i] - 2.0 * r0[i] + rm[i]) / (e * e))
                .collect();
            let got: Vec<f64> = w.iter().copied().chain([wt.x, wt.y]).collect();
            let scale = 1.0 + max_abs(&got);
            assert!(
                max_abs_diff(&fd, &got) <= 1e-5 * scale,
                "case {t}: {fd:?} vs {got:?}"
            );
        }
    }

    /// The fall rate `s = -d k_t / d dx` from the second-order sensitivity, on both kernels,
    /// against differences of the KKT stiffness of the branch (Richardson, error `O(h^4)`).
    #[test]
    fn fall_rate_equals_differences_of_the_stiffness_along_the_branch() {
        let mut r = Rng(7.25);
        let mut checked = 0;
        for t in 0..30 {
            let n = 3 + t % 8;
            let c = random_chain(&mut r, n);
            let d = 0.3 * r.next() * c.total_length();
            let t0 = target(&c, 0.0, 0.0);
            let t1 = target(&c, d, 0.0);
            let sum_l = c.total_length();
            let q0 = c.initial_angles().to_vec();
            let Some((q, f)) = super::super::continuation::trace(
                Kernels::Dense,
                &c,
                &q0,
                Vector2::zeros(),
                None,
                t0,
                t1,
                0.01 * sum_l,
                1e-9 * sum_l,
            )
            .unwrap() else {
                continue;
            };
            let Some(tan) = Kernels::Dense.tangent(&c, &q, f).unwrap() else {
                continue;
            };
            let sd = Kernels::Dense.fall_rate(&c, &q, f, &tan).unwrap();
            let tb = Kernels::Bordered.tangent(&c, &q, f).unwrap().unwrap();
            let sb = Kernels::Bordered.fall_rate(&c, &q, f, &tb).unwrap();
            assert!(
                (sd - sb).abs() <= 1e-9 * (1.0 + sd.abs()),
                "case {t}: {sd} vs {sb}"
            );
            let h = 1e-4 * sum_l;
            let k_at = |dd: f64| {
                let (qn, fnew) = Kernels::Dense
                    .newton(&c, target(&c, dd, 0.0), &q, f, 60)
                    .unwrap()
                    .unwrap();
                Kernels::Dense
                    .tangent(&c, &qn, fnew)
                    .unwrap()
                    .unwrap()
                    .stiffness()
            };
            // Richardson on central differences at h and 2h: error O(h^4)
            let cd = |h: f64| -(k_at(d + h) - k_at(d - h)) / (2.0 * h);
            let fd = (4.0 * cd(h) - cd(2.0 * h)) / 3.0;
            assert!(
                (fd - sd).abs() <= 1e-6 * (1.0 + sd.abs()),
                "case {t}: {fd} vs {sd}"
            );
            checked += 1;
        }
        assert!(checked >= 20, "{checked}");
    }
}
