//! The branches of a straight chain: its straight branch, and a pair per buckling mode.
//!
//! At mode `w` (relative angles, absolute `theta_w`) of load `P` the branch leaves the
//! straight shape with amplitude `a`: `q = q0 + a w`, end shortening
//! `d = a^2 sum_s L_s theta_w,s^2 / (2 cos alpha)` ([`crate::equilibrium::straight::seed`]).
//! The first point is at the amplitude of half a step, solved by Newton at that `d` and
//! accepted only on the mode (`|theta - theta_0 - a theta_w| <= a |theta_w| / 4`). An unrotated
//! straight chain is symmetric under `q -> -q`, `fy -> -fy`: the `-` branch of a mode is the
//! mirror of its `+` branch where that meets no bifurcation point.

use nalgebra::Vector2;

use super::builder::{Builder, Raw, Spec};
use super::system::U;
use super::trace::{self, Rec};
use super::{BranchEnd, SpecialKind};
use crate::buckling::{self, Method, Mode};
use crate::equilibrium::straight;
use crate::error::{Error, Result};

impl Builder<'_> {
    pub(super) fn straight_chain(&mut self) -> Result<()> {
        let c = self.sys.chain;
        let n = c.n();
        let extra = (self.count + 1).min(n - 1);
        let modes = buckling::buckling_modes(c, Method::Banded, Some(extra))?.modes;
        let alpha = c.initial_angles()[0];
        let e = Vector2::new(alpha.cos(), alpha.sin());
        let th0 = self.sys.th_of(c.initial_angles())?;
        let loads: Vec<f64> = modes.iter().map(|m| m.load).collect();
        // modes within the load window
        let traced: Vec<usize> = (0..self.count.min(modes.len()))
            .filter(|&i| straight::bifurcation_load(c, &modes[i]) <= self.win.pmax)
            .collect();
        let top = match traced.last() {
            Some(&i) if i + 1 < loads.len() => loads[i] + 0.5 * (loads[i + 1] - loads[i]),
            Some(&i) => 1.1 * loads[i],
            None => self.win.pmax / e.x.max(1e-300),
        }
        .min(self.win.pmax / e.x.max(1e-300));
        // (+ 0.0: no negative zeros)
        let state = |p: f64| U {
            th: th0.clone(),
            f: Vector2::new(-p * e.x + 0.0, -p * e.y + 0.0),
            d: 0.0,
        };
        let mut pts = vec![Rec {
            u: state(0.0),
            index: 0,
            stiffness: f64::INFINITY,
        }];
        for &i in &traced {
            pts.push(Rec {
                u: state(loads[i]),
                index: i,
                stiffness: f64::INFINITY,
            });
        }
        let below_top = loads.iter().filter(|&&p| p < top).count();
        pts.push(Rec {
            u: state(top),
            index: below_top,
            stiffness: f64::INFINITY,
        });
        self.raws.push(Raw {
            pts,
            end: BranchEnd::LastMode,
        });
        let mut bps = Vec::new();
        for &i in &traced {
            bps.push(self.specs.len());
            self.specs.push(Spec {
                kind: SpecialKind::Bifurcation,
                u: state(loads[i]),
                branches: vec![0],
            });
        }
        let symmetric = c.initial_angles().iter().all(|&v| v == 0.0);
        for (k, &i) in traced.iter().enumerate() {
            let sp = bps[k];
            let plus = self.mode_branch(&modes[i], sp, 1.0)?;
            let mirrored = symmetric
                && self.raws[plus].end != BranchEnd::Joins
                && !self.specs.iter().enumerate().any(|(j, s)| {
                    j != sp && s.kind == SpecialKind::Bifurcation && s.branches.contains(&plus)
                });
            if mirrored {
                self.mirror(plus, sp)?;
            } else {
                self.mode_branch(&modes[i], sp, -1.0)?;
            }
            self.drain()?;
        }
        Ok(())
    }

    /// The branch leaving the straight shape along `sg` times mode `m`.
    pub(super) fn mode_branch(&mut self, m: &Mode, sp: usize, sg: f64) -> Result<usize> {
        let sys = &self.sys;
        let c = sys.chain;
        let w = &sys.metric;
        let alpha = c.initial_angles()[0];
        let thw = sys.th_of(&m.angles)?;
        let wmode = U {
            th: thw.clone(),
            f: Vector2::zeros(),
            d: 0.0,
        };
        let rms = w.norm(&wmode);
        let s2: f64 = c.lengths().iter().zip(&thw).map(|(l, t)| l * t * t).sum();
        let wmax = thw.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let bp = self.specs[sp].u.clone();
        let mut a = 0.5 * self.steps.h0 / rms.max(1e-300);
        let mut start = None;
        for _ in 0..6 {
            let d0 = a * a * s2 / (2.0 * alpha.cos());
            let (q, f) = straight::seed(c, m, sg, d0);
            let guess = sys.point(&q, f, d0)?;
            if let Some((u, _)) = sys.correct_at_d(&guess, 40)? {
                let dev =
                    u.th.iter()
                        .zip(&bp.th)
                        .zip(&thw)
                        .fold(0.0f64, |mx, ((t, t0), tw)| {
                            mx.max((t - t0 - sg * a * tw).abs())
                        });
                if dev <= 0.25 * a * wmax {
                    start = Some(u);
                    break;
                }
            }
            a *= 0.25;
        }
        let u1 = start.ok_or_else(|| Error::NoConvergence {
            method: "branch continuation",
            iterations: 6,
            residual: f64::NAN,
            hint: format!(
                "the branch of the buckling mode at load {} could not leave the straight shape",
                m.load
            ),
        })?;
        let ev = sys.eval(&u1)?;
        let mm = sys.factor(&u1, &ev)?;
        let idx = sys.index(&mm);
        let out = u1.sub(&bp)?;
        let t = match sys.tangent(&mm, Some(&out))? {
            Some(t) => t,
            None => {
                let mut o = out.clone();
                o.scale(1.0 / w.norm(&out).max(1e-300));
                o
            }
        };
        let k1 = trace::stiffness_of(&t);
        let start = vec![
            Rec {
                u: bp,
                index: idx,
                stiffness: f64::NAN,
            },
            Rec {
                u: u1,
                index: idx,
                stiffness: k1,
            },
        ];
        let tr = self.trace_from(start, t, Some(sp))?;
        let id = self.add(tr, Some(sp));
        self.born_stiffness(id, alpha != 0.0);
        Ok(id)
    }

    /// The mirror image `q -> -q`, `fy -> -fy` of branch `id` (an unrotated straight chain).
    pub(super) fn mirror(&mut self, id: usize, sp: usize) -> Result<usize> {
        let new = self.raws.len();
        let mut pts = Vec::with_capacity(self.raws[id].pts.len());
        for r in &self.raws[id].pts {
            let mut u = r.u.clone();
            u.th.iter_mut().for_each(|v| *v = -*v);
            u.f.y = -u.f.y;
            pts.push(Rec {
                u,
                index: r.index,
                stiffness: r.stiffness,
            });
        }
        let mut extra = Vec::new();
        for s in &self.specs {
            if s.kind != SpecialKind::Bifurcation && s.branches == [id] {
                let mut u = s.u.clone();
                u.th.iter_mut().for_each(|v| *v = -*v);
                u.f.y = -u.f.y;
                extra.push(Spec {
                    kind: s.kind,
                    u,
                    branches: vec![new],
                });
            }
        }
        self.specs.extend(extra);
        self.specs[sp].branches.push(new);
        let end = self.raws[id].end;
        self.raws.push(Raw { pts, end });
        Ok(new)
    }

    /// The stiffness at the first point of a branch born at a bifurcation point: the limit of
    /// the tangent stiffness, extrapolated (cubic in the deflection: the load is analytic in
    /// `dx - dx*` along a branch born at a pitchfork or a transcritical point) from the next
    /// four points; `±inf` where it diverges (an oblique push on a straight chain, whose load
    /// moves like `sqrt(dx)`).
    pub(super) fn born_stiffness(&mut self, id: usize, diverges: bool) {
        let pts = &self.raws[id].pts;
        let k = if diverges {
            match pts.get(1) {
                Some(p) => {
                    let dp = p.u.load() - pts[0].u.load();
                    if dp == 0.0 {
                        f64::NAN
                    } else {
                        dp.signum() * f64::INFINITY
                    }
                }
                None => f64::NAN,
            }
        } else {
            let d0 = pts[0].u.d;
            let xs: Vec<(f64, f64)> = pts
                .iter()
                .skip(1)
                .take(4)
                .map(|p| (p.u.d - d0, p.stiffness))
                .collect();
            let distinct = xs
                .iter()
                .enumerate()
                .all(|(i, a)| a.0 != 0.0 && xs[..i].iter().all(|b| b.0 != a.0));
            if xs.len() < 4 || !distinct || xs.iter().any(|(_, k)| !k.is_finite()) {
                f64::NAN
            } else {
                // Lagrange interpolation at dx*
                let mut v = 0.0;
                for (i, &(si, ki)) in xs.iter().enumerate() {
                    let mut l = 1.0;
                    for (j, &(sj, _)) in xs.iter().enumerate() {
                        if i != j {
                            l *= sj / (sj - si);
                        }
                    }
                    v += ki * l;
                }
                v
            }
        };
        self.raws[id].pts[0].stiffness = k;
    }
}
