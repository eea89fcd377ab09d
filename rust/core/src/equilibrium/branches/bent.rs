//! Where the branches of a bent chain start: the unloaded shape, the grid search's equilibria
//! (`n <= 6`), the chord mirror and the equilibria near the buckling modes (longer chains).

use nalgebra::Vector2;

use super::builder::{Builder, SAME};
use super::system::{System, U};
use super::trace::{self, Rec, Window};
use super::BranchEnd;
use crate::buckling::{self, Method};
use crate::chain::Chain;
use crate::equilibrium::grid::{self, GridOptions};
use crate::equilibrium::straight;
use crate::error::{Error, Result};

impl Builder<'_> {
    pub(super) fn bent_chain(&mut self) -> Result<()> {
        let c = self.sys.chain;
        let n = c.n();
        let q0 = c.initial_angles().to_vec();
        let unloaded = self.sys.point(&q0, Vector2::zeros(), 0.0)?;
        let mut seeds = vec![unloaded.clone()];
        if n <= 6 {
            seeds.extend(self.grid_equilibria(self.win.dmin)?);
        } else {
            if let Some(m) = self.mirrored(&unloaded)? {
                seeds.push(m);
            }
            seeds.extend(self.mode_seeds()?);
        }
        for u in seeds {
            let u = if u.d < self.win.dmin || u.d > self.win.dmax {
                match self.carry_to_window(u)? {
                    Some(u) => u,
                    None => continue,
                }
            } else {
                u
            };
            if !self.covered(&u)? {
                self.seed(u)?;
                self.drain()?;
            }
        }
        Ok(())
    }

    /// Equilibria near the buckling modes of the straightened chain (the three lowest, both
    /// sides) in the middle of the window: `q0 ± a w` at the amplitude of that end shortening,
    /// by Newton there. On a nearly straight chain these are the branches of its imperfect
    /// bifurcations, the other side of each included (which the unloaded shape does not reach);
    /// on a strongly bent one they are whatever Newton finds (duplicates are dropped).
    pub(super) fn mode_seeds(&self) -> Result<Vec<U>> {
        let sys = &self.sys;
        let c = sys.chain;
        let d = 0.5 * (self.win.dmin + self.win.dmax);
        if d <= 0.0 {
            return Ok(Vec::new());
        }
        let modes = buckling::buckling_modes(c, Method::Banded, Some((c.n() - 1).min(3)))?.modes;
        let mut out = Vec::new();
        for m in &modes {
            for sg in [1.0, -1.0] {
                let (q, f) = straight::seed(c, m, sg, d);
                let guess = sys.point(&q, f, d)?;
                if let Some((u, _)) = sys.correct_at_d(&guess, 40)? {
                    if u.load().abs() <= self.win.pmax {
                        out.push(u);
                    }
                }
            }
        }
        Ok(out)
    }

    /// The branch on the other side: the unloaded shape mirrored across its chord
    /// (`theta -> 2 phi - theta`, `phi` the chord's angle) reaches the same tip; Newton from it
    /// (with the least-squares force of its torques), or where that fails a homotopy: the
    /// mirror is the unloaded equilibrium of the chain whose rest angles are its own, `q_m`,
    /// and the rest angles are moved from `q_m` to `q0` (`q0(tau) = q_m + tau (q0 - q_m)`, the tip held at
    /// `tip(q0)`, Newton in each step from a secant predictor, steps halved down to `1e-4`):
    /// at `tau = 1` an equilibrium of the chain at `d = 0`. `None` where the homotopy stops (a
    /// fold in `tau`) or the state is the unloaded one or beyond `load_max`.
    pub(super) fn mirrored(&self, unloaded: &U) -> Result<Option<U>> {
        let sys = &self.sys;
        let c = sys.chain;
        let n = c.n();
        let phi = sys.tip0.y.atan2(sys.tip0.x);
        let mut u = unloaded.clone();
        u.th.iter_mut().for_each(|t| *t = 2.0 * phi - *t);
        let qm = sys.q_of(&u.th)?;
        // Newton from the mirror image first, with the least-squares force of its torques
        let mut direct = u.clone();
        direct.f = lsq_force(c, &qm)?;
        if let Some((m, _)) = sys.correct_at_d(&direct, 60)? {
            if sys.metric.dist(&m, unloaded) > SAME && m.load().abs() <= self.win.pmax {
                return Ok(Some(m));
            }
        }
        let q0 = c.initial_angles();
        let (mut tau, mut step) = (0.0f64, 0.05f64);
        let mut prev: Option<(U, f64)> = None;
        while tau < 1.0 {
            crate::cancel::check()?;
            let next = (tau + step).min(1.0);
            let mut rest = super::system::buf(n)?;
            for j in 0..n {
                rest[j] = qm[j] + next * (q0[j] - qm[j]);
            }
            let ct = Chain::new(c.lengths().to_vec(), c.stiffness().to_vec(), Some(rest))?;
            let mut st = System::new(&ct, sys.metric.clone())?;
            st.tip0 = sys.tip0;
            let guess = match &prev {
                Some((p, tp)) if tau > *tp => u.axpy((next - tau) / (tau - tp), &u.sub(p)?)?,
                _ => u.clone(),
            };
            match st.correct_at_d(&guess, 30)? {
                Some((v, _)) if v.sub(&u)?.max_th() <= 0.3 => {
                    prev = Some((std::mem::replace(&mut u, v), tau));
                    tau = next;
                    step = (1.5 * step).min(0.1);
                }
                _ if step > 1e-4 => step *= 0.5,
                _ => return Ok(None),
            }
        }
        let Some((m, _)) = sys.correct_at_d(&u, 30)? else {
            return Ok(None);
        };
        let distinct = sys.metric.dist(&m, unloaded) > SAME;
        Ok((distinct && m.load().abs() <= self.win.pmax).then_some(m))
    }

    /// A state outside the window continued to its nearer edge (`None` if it does not get
    /// there).
    pub(super) fn carry_to_window(&self, u: U) -> Result<Option<U>> {
        let sys = &self.sys;
        let ev = sys.eval(&u)?;
        let m = sys.factor(&u, &ev)?;
        let Some(mut t) = sys.tangent(&m, None)? else {
            return Ok(None);
        };
        let (win, inside) = if u.d < self.win.dmin {
            (
                Window {
                    dmin: f64::NEG_INFINITY,
                    dmax: self.win.dmin,
                    pmax: self.win.pmax,
                },
                BranchEnd::DxMax,
            )
        } else {
            (
                Window {
                    dmin: self.win.dmax,
                    dmax: f64::INFINITY,
                    pmax: self.win.pmax,
                },
                BranchEnd::DxMin,
            )
        };
        if (inside == BranchEnd::DxMax) != (t.d > 0.0) {
            t.scale(-1.0);
        }
        let start = vec![Rec {
            u,
            index: sys.index(&m),
            stiffness: f64::NAN,
        }];
        let tr = trace::trace(sys, win, self.steps, start, t, None, &[])?;
        Ok((tr.end == inside)
            .then(|| tr.pts.last().map(|p| p.u.clone()))
            .flatten())
    }

    /// Equilibria the grid search finds at `d` (`n <= 6`), within the load window.
    pub(super) fn grid_equilibria(&self, d: f64) -> Result<Vec<U>> {
        let c = self.sys.chain;
        let eqs = match grid::equilibria(c, d, 0.0, &GridOptions::default()) {
            Ok(e) => e,
            Err(e @ (Error::Interrupted | Error::OutOfMemory { .. })) => return Err(e),
            Err(_) => return Ok(Vec::new()),
        };
        eqs.iter()
            .filter(|e| e.force.x.abs() <= self.win.pmax)
            .map(|e| self.sys.point(&e.angles, e.force, d))
            .collect()
    }
}

/// Least-squares tip force `argmin |k (q - q0) - J^T F|` (relative angles).
fn lsq_force(chain: &Chain, q: &[f64]) -> Result<Vector2<f64>> {
    let lk = crate::equilibrium::bordered::Links::new(chain.lengths(), q)?;
    let k = chain.stiffness();
    let q0 = chain.initial_angles();
    let (mut a, mut b, mut c, mut g0, mut g1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..q.len() {
        let (j0, j1) = (-lk.sy[i], lk.sx[i]);
        let t = k[i] * (q[i] - q0[i]);
        a += j0 * j0;
        b += j0 * j1;
        c += j1 * j1;
        g0 += j0 * t;
        g1 += j1 * t;
    }
    let m = nalgebra::Matrix2::new(a, b, b, c);
    Ok(m.try_inverse()
        .map(|mi| mi * Vector2::new(g0, g1))
        .filter(|f| f.x.is_finite() && f.y.is_finite())
        .unwrap_or_else(Vector2::zeros))
}
