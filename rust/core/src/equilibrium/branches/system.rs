//! The equilibrium set as curves in `u = (theta, F, d)` and the linear algebra of the
//! pseudo-arclength continuation, O(n) per solve (docs/theory.md, "Bifurcation diagrams").
//!
//! Unknowns: the absolute link angles `theta` (`n`), the tip force `F` (2) and the deflection
//! `d = dx` (1). The `n + 2` equations
//!
//! ```text
//! G(u) = [ dE/dtheta - J^T F ; tip(theta) - tip(q0) + (d, 0) ] = 0
//! ```
//!
//! (`dE/dtheta_j = tau_j - tau_{j+1}`, `tau = k (q - q0)`, `J_j = (-L_j sin theta_j, L_j cos theta_j)`)
//! define curves in `R^{n+3}`. Their Jacobian is `G_u = [[T, -J^T, 0], [J, 0, e_x]]` with the
//! tridiagonal `T` of the bordered KKT kernel, so with `nu = -dF` every linear system of the
//! continuation is two solves with the bordered matrix `M = [[T, J^T], [J, 0]]` (block
//! elimination of the extra column `e_x`): `M v_1 = -G` (the Newton direction at fixed `d`) and
//! `M v_2 = [0; -e_x]` (the response to a unit `d`).
//!
//! Metric. Arclength is measured in
//! `|du|_W^2 = sum_j (L_j / sum L) (dtheta_j / pi)^2 + |dF|^2 / P^2 + dd^2 / D^2` (angles in
//! half-turns, `P` a load scale, `D` the width of the deflection window), so that a branch
//! crossing the window has a length of order one whatever `n` and the units.
// The kernels index several arrays of the same length in one loop, as the equations do.
#![allow(clippy::needless_range_loop)]

use nalgebra::Vector2;

use super::super::bordered::{Bordered, Links};
use super::super::kkt::KKT_TOL;
use super::super::tscale;
use crate::alloc;
use crate::chain::Chain;
use crate::error::Result;

const WHAT: &str = "a branch-continuation buffer";

/// `n` zeros, or [`crate::Error::OutOfMemory`].
pub(crate) fn buf(n: usize) -> Result<Vec<f64>> {
    alloc::try_filled(WHAT, n, n, 0.0)
}

/// A point, or a direction, of the extended space `(theta, F, d)`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct U {
    /// Absolute link angles `theta_j = q_1 + ... + q_j` (or their increments).
    pub th: Vec<f64>,
    /// Tip force (or its increment).
    pub f: Vector2<f64>,
    /// Deflection `dx` (or its increment).
    pub d: f64,
}

impl U {
    /// `self + a x`.
    pub fn axpy(&self, a: f64, x: &U) -> Result<U> {
        let mut th = buf(self.th.len())?;
        for j in 0..th.len() {
            th[j] = self.th[j] + a * x.th[j];
        }
        Ok(U {
            th,
            f: self.f + a * x.f,
            d: self.d + a * x.d,
        })
    }

    /// `self - o`.
    pub fn sub(&self, o: &U) -> Result<U> {
        o.axpy(-1.0, self).map(|mut v| {
            v.scale(-1.0);
            v
        })
    }

    /// `self *= a`.
    pub fn scale(&mut self, a: f64) {
        self.th.iter_mut().for_each(|v| *v *= a);
        self.f *= a;
        self.d *= a;
    }

    /// `self += a x` in place.
    pub fn add_scaled(&mut self, a: f64, x: &U) {
        for j in 0..self.th.len() {
            self.th[j] += a * x.th[j];
        }
        self.f += a * x.f;
        self.d += a * x.d;
    }

    /// Every entry finite.
    pub fn is_finite(&self) -> bool {
        self.th.iter().all(|v| v.is_finite())
            && self.f.x.is_finite()
            && self.f.y.is_finite()
            && self.d.is_finite()
    }

    /// Largest `|theta_j|` (of a direction: the largest angle change).
    pub fn max_th(&self) -> f64 {
        self.th.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// Axial load `-fx`.
    pub fn load(&self) -> f64 {
        -self.f.x
    }
}

/// The arclength metric `W` (see the module docs).
#[derive(Debug, Clone)]
pub(crate) struct Metric {
    /// `L_j / (pi^2 sum L)`.
    w: Vec<f64>,
    /// `1 / P^2`.
    wf: f64,
    /// `1 / D^2`.
    wd: f64,
}

impl Metric {
    pub fn new(chain: &Chain, load_scale: f64, width: f64) -> Result<Metric> {
        let sum_l = chain.total_length();
        let mut w = buf(chain.n())?;
        let half_turn2 = std::f64::consts::PI * std::f64::consts::PI;
        for (wj, l) in w.iter_mut().zip(chain.lengths()) {
            *wj = l / (sum_l * half_turn2);
        }
        Ok(Metric {
            w,
            wf: 1.0 / (load_scale * load_scale),
            wd: 1.0 / (width * width),
        })
    }

    /// `<a, b>_W`.
    pub fn dot(&self, a: &U, b: &U) -> f64 {
        let mut s = 0.0;
        for j in 0..self.w.len() {
            s += self.w[j] * a.th[j] * b.th[j];
        }
        s + self.wf * a.f.dot(&b.f) + self.wd * a.d * b.d
    }

    /// `|a|_W`.
    pub fn norm(&self, a: &U) -> f64 {
        self.dot(a, a).sqrt()
    }

    /// `|a - b|_W` without a temporary.
    pub fn dist(&self, a: &U, b: &U) -> f64 {
        let mut s = 0.0;
        for j in 0..self.w.len() {
            let t = a.th[j] - b.th[j];
            s += self.w[j] * t * t;
        }
        let df = a.f - b.f;
        let dd = a.d - b.d;
        (s + self.wf * df.dot(&df) + self.wd * dd * dd).sqrt()
    }

    /// A lower bound of [`Metric::seg_dist`] from the `(F, d)` components alone (O(1)).
    pub fn seg_dist_fd(&self, p: &U, a: &U, b: &U) -> f64 {
        let (mut pp, mut pb, mut bb) = (0.0, 0.0, 0.0);
        for (w, pa, ba) in [
            (self.wf, p.f.x - a.f.x, b.f.x - a.f.x),
            (self.wf, p.f.y - a.f.y, b.f.y - a.f.y),
            (self.wd, p.d - a.d, b.d - a.d),
        ] {
            pp += w * pa * pa;
            pb += w * pa * ba;
            bb += w * ba * ba;
        }
        let t = if bb > 0.0 {
            (pb / bb).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (pp - 2.0 * t * pb + t * t * bb).max(0.0).sqrt()
    }

    /// Distance from `p` to the segment `[a, b]`.
    pub fn seg_dist(&self, p: &U, a: &U, b: &U) -> f64 {
        // |p - a - t (b - a)|^2 = pp - 2 t pb + t^2 bb with pp = |p - a|^2, pb = <p - a, b - a>
        let (mut pp, mut pb, mut bb) = (0.0, 0.0, 0.0);
        let mut acc = |w: f64, pa: f64, ba: f64| {
            pp += w * pa * pa;
            pb += w * pa * ba;
            bb += w * ba * ba;
        };
        for j in 0..self.w.len() {
            acc(self.w[j], p.th[j] - a.th[j], b.th[j] - a.th[j]);
        }
        acc(self.wf, p.f.x - a.f.x, b.f.x - a.f.x);
        acc(self.wf, p.f.y - a.f.y, b.f.y - a.f.y);
        acc(self.wd, p.d - a.d, b.d - a.d);
        let t = if bb > 0.0 {
            (pb / bb).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (pp - 2.0 * t * pb + t * t * bb).max(0.0).sqrt()
    }
}

/// `G(u)` and what its solves need, at one point.
pub(crate) struct Eval {
    pub lk: Links,
    /// `dE/dtheta - J^T F`.
    pub r: Vec<f64>,
    /// `tip - tip(q0) + (d, 0)`.
    pub e: Vector2<f64>,
    /// `|G|` below the KKT tolerance (`1e-12` of the torque and length scales).
    pub converged: bool,
}

/// The continuation problem of one chain.
pub(crate) struct System<'a> {
    pub chain: &'a Chain,
    pub tip0: Vector2<f64>,
    pub metric: Metric,
}

/// The pair of bordered solves at a point: `v_1 = -M^-1 G` (the Newton direction at fixed
/// `d`, with `dd = 0`) and `v_2` (the response to `dd = 1`).
pub(crate) struct Pair {
    pub v1: U,
    pub v2: U,
}

impl<'a> System<'a> {
    pub fn new(chain: &'a Chain, metric: Metric) -> Result<System<'a>> {
        let lk = Links::new(chain.lengths(), chain.initial_angles())?;
        Ok(System {
            chain,
            tip0: lk.tip(),
            metric,
        })
    }

    pub fn n(&self) -> usize {
        self.chain.n()
    }

    /// `q` of `theta`: `q_j = theta_j - theta_{j-1}`.
    pub fn q_of(&self, th: &[f64]) -> Result<Vec<f64>> {
        let mut q = buf(th.len())?;
        let mut prev = 0.0;
        for (o, &t) in q.iter_mut().zip(th) {
            *o = t - prev;
            prev = t;
        }
        Ok(q)
    }

    /// `theta` of `q`: prefix sums.
    pub fn th_of(&self, q: &[f64]) -> Result<Vec<f64>> {
        let mut th = buf(q.len())?;
        let mut acc = 0.0;
        for (o, &v) in th.iter_mut().zip(q) {
            acc += v;
            *o = acc;
        }
        Ok(th)
    }

    /// The point `(q, F, d)`.
    pub fn point(&self, q: &[f64], f: Vector2<f64>, d: f64) -> Result<U> {
        Ok(U {
            th: self.th_of(q)?,
            f,
            d,
        })
    }

    /// `G(u)`, the relative-angle residual for the convergence test, and the link sums.
    pub fn eval(&self, u: &U) -> Result<Eval> {
        let c = self.chain;
        let n = c.n();
        let k = c.stiffness();
        let q0 = c.initial_angles();
        let q = self.q_of(&u.th)?;
        let lk = Links::new(c.lengths(), &q)?;
        let mut r = buf(n)?;
        let mut rq2 = 0.0;
        let mut tau_next = 0.0;
        for j in (0..n).rev() {
            let tau = k[j] * (q[j] - q0[j]);
            r[j] = tau - tau_next + lk.s[j] * u.f.x - lk.c[j] * u.f.y;
            tau_next = tau;
            // dL/dq_j = tau_j - (-Sy_j fx + Sx_j fy)
            let rq = tau + lk.sy[j] * u.f.x - lk.sx[j] * u.f.y;
            rq2 += rq * rq;
        }
        let e = lk.tip() - self.tip0 + Vector2::new(u.d, 0.0);
        let ts = tscale(c, u.f) + 1e-300;
        let converged = rq2.sqrt() <= KKT_TOL * ts
            && e.norm() <= KKT_TOL * c.total_length()
            && r.iter().all(|v| v.is_finite());
        Ok(Eval {
            lk,
            r,
            e,
            converged,
        })
    }

    /// The bordered factorization of `M` at `u` (shift 0).
    pub fn factor(&self, u: &U, ev: &Eval) -> Result<Bordered> {
        Bordered::new(self.chain, &ev.lk, u.f, 0.0)
    }

    /// `v_1` and `v_2`; `None` where `M` is singular (numerically).
    pub fn pair(&self, m: &Bordered, ev: &Eval) -> Result<Option<Pair>> {
        let n = self.n();
        let mut mr = buf(n)?;
        for j in 0..n {
            mr[j] = -ev.r[j];
        }
        let Some((a, alpha)) = m.solve(&mr, -ev.e)? else {
            return Ok(None);
        };
        let Some(v2) = self.response(m)? else {
            return Ok(None);
        };
        Ok(Some(Pair {
            v1: U {
                th: a,
                f: -alpha,
                d: 0.0,
            },
            v2,
        }))
    }

    /// `v_2 = (dtheta, dF, 1)` with `G_u v_2 = 0`: the branch direction where `M` is regular.
    pub fn response(&self, m: &Bordered) -> Result<Option<U>> {
        let z = buf(self.n())?;
        let Some((b, beta)) = m.solve(&z, Vector2::new(-1.0, 0.0))? else {
            return Ok(None);
        };
        Ok(Some(U {
            th: b,
            f: -beta,
            d: 1.0,
        }))
    }

    /// Unit tangent at a point (from `v_2`), oriented along `prev` when given.
    pub fn tangent(&self, m: &Bordered, prev: Option<&U>) -> Result<Option<U>> {
        let Some(mut t) = self.response(m)? else {
            return Ok(None);
        };
        let nt = self.metric.norm(&t);
        if !(nt.is_finite() && nt > 0.0) {
            return Ok(None);
        }
        t.scale(1.0 / nt);
        if let Some(p) = prev {
            if self.metric.dot(&t, p) < 0.0 {
                t.scale(-1.0);
            }
        }
        Ok(t.is_finite().then_some(t))
    }

    /// Stability index at a factored point: the number of negative eigenvalues of the reduced
    /// Hessian (Haynsworth on the pivots of `M`); `0` for two links (no free motion).
    pub fn index(&self, m: &Bordered) -> usize {
        if self.n() == 2 {
            0
        } else {
            m.reduced_negative()
        }
    }

    /// Pseudo-arclength corrector: Newton on `G(u) = 0`, `<t, u - pred>_W = 0` from `pred`
    /// (block elimination of the two borders, each step capped at 0.5 rad). `None` when it
    /// does not converge in `maxit` steps. Returns the point, its evaluation and the steps.
    pub fn correct(&self, pred: &U, t: &U, maxit: usize) -> Result<Option<(U, Eval, usize)>> {
        let mut u = pred.clone();
        let mut last: Option<Bordered> = None;
        for it in 0..=maxit {
            crate::cancel::check()?;
            let ev = self.eval(&u)?;
            if ev.converged {
                return Ok(Some(self.polish(
                    u,
                    ev,
                    it,
                    last.as_ref(),
                    Some((t, pred)),
                )?));
            }
            if it == maxit || !u.is_finite() {
                return Ok(None);
            }
            let m = last.insert(self.factor(&u, &ev)?);
            let Some(Pair { v1, v2 }) = self.pair(m, &ev)? else {
                return Ok(None);
            };
            let w = &self.metric;
            let nres = w.dot(t, &u.sub(pred)?);
            let den = w.dot(t, &v2);
            if !(den.abs() > 0.0 && den.is_finite()) {
                return Ok(None);
            }
            let dd = (-nres - w.dot(t, &v1)) / den;
            let mut du = v1;
            du.add_scaled(dd, &v2);
            let big = du.max_th();
            if big > 0.5 {
                du.scale(0.5 / big);
            }
            u.add_scaled(1.0, &du);
        }
        Ok(None)
    }

    /// One more Newton step from a converged point, down to round-off: the tangent stiffness
    /// and the test functions amplify what is left of `G` by the condition of `M`, which is
    /// large near folds and bifurcation points. With a hyperplane `(t, pred)` the step keeps
    /// `<t, u - pred>_W = 0` (regular at folds, where the step at fixed `d` is not: it would
    /// slide along the branch by the square root of the residual); without one (at fixed `d`)
    /// it is kept only when tiny. It uses the factorization of the last Newton step when there
    /// is one (a chord step: it reduces `G` by the size of that step). Kept only if the point
    /// stays converged.
    fn polish(
        &self,
        u: U,
        ev: Eval,
        it: usize,
        last: Option<&Bordered>,
        plane: Option<(&U, &U)>,
    ) -> Result<(U, Eval, usize)> {
        let fresh;
        let m = match last {
            Some(m) => m,
            None => {
                fresh = self.factor(&u, &ev)?;
                &fresh
            }
        };
        let Some(Pair { v1, v2 }) = self.pair(m, &ev)? else {
            return Ok((u, ev, it));
        };
        let mut du = v1;
        match plane {
            Some((t, pred)) => {
                let w = &self.metric;
                let den = w.dot(t, &v2);
                if !(den.abs() > 0.0 && den.is_finite()) {
                    return Ok((u, ev, it));
                }
                let dd = (-w.dot(t, &u.sub(pred)?) - w.dot(t, &du)) / den;
                du.add_scaled(dd, &v2);
            }
            None => {
                let scale = 1.0 + u.f.norm();
                if du.max_th() > 1e-8 || du.f.norm() > 1e-8 * scale {
                    return Ok((u, ev, it));
                }
            }
        }
        let mut v = u.clone();
        v.add_scaled(1.0, &du);
        let evv = self.eval(&v)?;
        if evv.converged && v.is_finite() {
            return Ok((v, evv, it));
        }
        Ok((u, ev, it))
    }

    /// Newton at fixed `d` (natural parameter) from `u`; `None` when it does not converge.
    pub fn correct_at_d(&self, u: &U, maxit: usize) -> Result<Option<(U, Eval)>> {
        let mut u = u.clone();
        let mut last: Option<Bordered> = None;
        for it in 0..=maxit {
            crate::cancel::check()?;
            let ev = self.eval(&u)?;
            if ev.converged {
                let (u, ev, _) = self.polish(u, ev, it, last.as_ref(), None)?;
                return Ok(Some((u, ev)));
            }
            if it == maxit || !u.is_finite() {
                return Ok(None);
            }
            let m = last.insert(self.factor(&u, &ev)?);
            let Some(Pair { mut v1, .. }) = self.pair(m, &ev)? else {
                return Ok(None);
            };
            let big = v1.max_th();
            if big > 0.5 {
                v1.scale(0.5 / big);
            }
            u.add_scaled(1.0, &v1);
        }
        Ok(None)
    }

    /// `T x` with `T = K_theta + diag(fx c + fy s)`.
    fn t_mul(&self, lk: &Links, f: Vector2<f64>, x: &[f64]) -> Result<Vec<f64>> {
        let k = self.chain.stiffness();
        let n = x.len();
        let mut y = buf(n)?;
        for j in 0..n {
            let kn = if j + 1 < n { k[j + 1] } else { 0.0 };
            let mut v = (k[j] + kn + f.x * lk.c[j] + f.y * lk.s[j]) * x[j];
            if j > 0 {
                v -= k[j] * x[j - 1];
            }
            if j + 1 < n {
                v -= kn * x[j + 1];
            }
            y[j] = v;
        }
        Ok(y)
    }

    /// `G x` with `G = D^T D` (the metric of the relative angles, `q = D theta`).
    fn g_mul(x: &[f64]) -> Result<Vec<f64>> {
        let n = x.len();
        let mut g = buf(n)?;
        for j in 0..n {
            let dj = if j + 1 < n { 2.0 } else { 1.0 };
            g[j] = dj * x[j]
                - if j > 0 { x[j - 1] } else { 0.0 }
                - if j + 1 < n { x[j + 1] } else { 0.0 };
        }
        Ok(g)
    }

    /// The eigenvalue of the reduced Hessian nearest zero and its eigenvector, by inverse
    /// iteration with shift 0 on the pencil `(Z^T T Z, Z^T G Z)` (solves with `M`, right-hand
    /// side `[G v; 0]`) and the Rayleigh quotient `v^T T v / v^T G v`. Returns `(mu, null)`
    /// with `null = (v, -nu, 0)` the matching direction of `u`, `v` of unit `G`-norm
    /// (`G_u null = (mu G v, 0)`: a null vector of `G_u` where `mu = 0`).
    pub fn near_zero(&self, u: &U, ev: &Eval, start: Option<&[f64]>) -> Result<Option<(f64, U)>> {
        let n = self.n();
        if n == 2 {
            return Ok(None);
        }
        let scale = tscale(self.chain, u.f) + 1e-300;
        // shift 0; where M is singular to working precision (at the root itself), a shift of
        // 1e-9 of the torque scale (the Rayleigh quotient does not depend on the shift)
        let mut m = self.factor(u, ev)?;
        let z = buf(n)?;
        if m.solve(&z, Vector2::new(1.0, 0.0))?.is_none() {
            m = Bordered::new(self.chain, &ev.lk, u.f, 1e-9 * scale)?;
        }
        let mut v = match start {
            Some(s) => s.to_vec(),
            None => {
                let mut v = buf(n)?;
                for (j, x) in v.iter_mut().enumerate() {
                    *x = 1.0 + 0.3 * ((j as f64) * 0.77 + 0.3).sin();
                }
                v
            }
        };
        let mut mu = f64::NAN;
        let mut nu_s = Vector2::zeros();
        for _ in 0..12 {
            let gv = Self::g_mul(&v)?;
            let Some((x, nu)) = m.solve(&gv, Vector2::zeros())? else {
                return Ok(None);
            };
            let gx = Self::g_mul(&x)?;
            let nrm = x.iter().zip(&gx).map(|(a, b)| a * b).sum::<f64>().sqrt();
            if !(nrm.is_finite() && nrm > 0.0) {
                return Ok(None);
            }
            v = x.iter().map(|t| t / nrm).collect();
            nu_s = nu / nrm;
            let tv = self.t_mul(&ev.lk, u.f, &v)?;
            let new = v.iter().zip(&tv).map(|(a, b)| a * b).sum::<f64>();
            let done = (new - mu).abs() <= 1e-14 * scale;
            mu = new;
            if done {
                break;
            }
        }
        Ok(Some((
            mu,
            U {
                th: v,
                f: -nu_s,
                d: 0.0,
            },
        )))
    }
}
