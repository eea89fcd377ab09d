//! Where branches start, and the bookkeeping of the diagram: the straight chain's branch and
//! its buckling modes, the equilibria of a bent chain, branch switching at bifurcation
//! points, and the assembly of the result.
//!
//! Modes. At mode `w` (relative angles, absolute `theta_w`) of load `P` the branch leaves the
//! straight shape with amplitude `a`: `q = q0 + a w`, end shortening
//! `d = a^2 sum_s L_s theta_w,s^2 / (2 cos alpha)` ([`crate::equilibrium::straight::seed`]).
//! The first point is at the amplitude of half a step, solved by Newton at that `d` and
//! accepted only on the mode (`|theta - theta_0 - a theta_w| <= a |theta_w| / 4`). An unrotated
//! straight chain is symmetric under `q -> -q`, `fy -> -fy`: the `-` branch of a mode is the
//! mirror of its `+` branch where that meets no bifurcation point.
//!
//! Switching. At a simple bifurcation point `u*` of a branch with direction `t`, `G_u` has a
//! two-dimensional null space: `t` and the null direction `phi = (v, -nu, 0)` of `M`. The
//! other branch leaves along a combination with a component `phi_2 = phi - <phi, t> t`
//! (normalized); its halves are the solutions of `G(u) = 0` on the hyperplanes
//! `<phi_2, u - u* -+ eps phi_2> = 0` (`eps` half a step), which the crossing branch meets at a
//! distance of order `eps` and the first branch only at order `sqrt(eps)` (checked).

use std::collections::VecDeque;

use nalgebra::Vector2;

use super::system::{Metric, System, U};
use super::trace::{self, Found, Rec, Steps, Traced, Window};
use super::{Branch, BranchEnd, BranchOptions, Diagram, SpecialKind, SpecialPoint};
use crate::buckling::{self, Method, Mode};
use crate::chain::Chain;
use crate::equilibrium::grid::{self, GridOptions};
use crate::equilibrium::straight;
use crate::error::{Error, Result};
use crate::kinematics::energy;
use crate::shape::equilibrium_label;

/// A traced branch before assembly.
struct Raw {
    pts: Vec<Rec>,
    end: BranchEnd,
}

/// A special point before assembly.
struct Spec {
    kind: SpecialKind,
    u: U,
    branches: Vec<usize>,
}

/// A bifurcation point to switch at: the special point, the branch direction and the null
/// direction there.
struct Switch {
    sp: usize,
    dir: U,
    null: U,
}

/// Two states are the same point when `W`-closer than this.
const SAME: f64 = 1e-6;

pub(crate) struct Builder<'a> {
    sys: System<'a>,
    win: Window,
    steps: Steps,
    straight: bool,
    count: usize,
    /// Passive joints (`k = 0`).
    passive: Vec<usize>,
    raws: Vec<Raw>,
    specs: Vec<Spec>,
    queue: VecDeque<Switch>,
}

fn kmax_scale(chain: &Chain) -> f64 {
    let kmax = chain.stiffness().iter().fold(0.0f64, |a, &b| a.max(b));
    (kmax * chain.n() as f64 / chain.total_length()).max(1e-300)
}

impl<'a> Builder<'a> {
    pub fn new(chain: &'a Chain, opts: &BranchOptions) -> Result<Builder<'a>> {
        let n = chain.n();
        let straight = super::treated_straight(chain);
        let count = if straight {
            opts.count.unwrap_or((n - 1).min(5))
        } else {
            0
        };
        // load scale: the largest traced buckling load, or the straightened chain's
        // critical force
        let scale = if straight {
            let a = buckling::buckling_modes(chain, Method::Banded, Some(count))?;
            a.modes
                .last()
                .map(|m| straight::bifurcation_load(chain, m))
                .unwrap_or(0.0)
        } else {
            buckling::critical_force(chain, Method::Banded).unwrap_or(0.0)
        };
        let scale = if scale.is_finite() && scale > 0.0 {
            scale
        } else {
            kmax_scale(chain)
        };
        let pmax = opts.load_max.unwrap_or(10.0 * scale);
        let metric = Metric::new(chain, scale, opts.dx_max - opts.dx_min)?;
        let h0 = 1.0 / opts.resolution as f64;
        Ok(Builder {
            sys: System::new(chain, metric)?,
            win: Window {
                dmin: opts.dx_min,
                dmax: opts.dx_max,
                pmax,
            },
            steps: Steps {
                h0,
                hmin: 1e-6 * h0,
                max_points: 20 * opts.resolution,
            },
            straight,
            count,
            passive: (0..n).filter(|&i| chain.stiffness()[i] == 0.0).collect(),
            raws: Vec::new(),
            specs: Vec::new(),
            queue: VecDeque::new(),
        })
    }

    pub fn run(mut self) -> Result<Diagram> {
        let n = self.sys.n();
        if self.straight {
            self.straight_chain()?;
        } else {
            self.bent_chain()?;
        }
        self.drain()?;
        // completeness of small chains: every equilibrium the grid finds across the window
        if n <= 6 && (!self.straight || self.count == n - 1) {
            for k in 1..=4 {
                let d = self.win.dmin + (self.win.dmax - self.win.dmin) * k as f64 / 4.0;
                for u in self.grid_equilibria(d)? {
                    if !self.covered(&u)? {
                        self.seed(u)?;
                        self.drain()?;
                    }
                }
            }
        }
        self.assemble()
    }

    fn known(&self) -> Vec<(usize, &U)> {
        self.specs
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind == SpecialKind::Bifurcation)
            .map(|(i, s)| (i, &s.u))
            .collect()
    }

    fn trace_from(&self, start: Vec<Rec>, t: U, birth: Option<usize>) -> Result<Traced> {
        let known = self.known();
        trace::trace(&self.sys, self.win, self.steps, start, t, birth, &known)
    }

    /// Registers a traced branch and its special points; queues the switches.
    fn add(&mut self, tr: Traced, birth: Option<usize>) -> usize {
        let id = self.raws.len();
        for Found {
            kind,
            pos,
            null,
            dir,
        } in tr.found
        {
            let u = tr.pts[pos].u.clone();
            if kind == SpecialKind::Bifurcation {
                let w = &self.sys.metric;
                if let Some(s) = self
                    .specs
                    .iter_mut()
                    .find(|s| s.kind == SpecialKind::Bifurcation && w.dist(&s.u, &u) <= SAME)
                {
                    s.branches.push(id);
                    continue;
                }
                let sp = self.specs.len();
                self.specs.push(Spec {
                    kind,
                    u,
                    branches: vec![id],
                });
                if let Some(null) = null {
                    self.queue.push_back(Switch { sp, dir, null });
                }
            } else {
                self.specs.push(Spec {
                    kind,
                    u,
                    branches: vec![id],
                });
            }
        }
        if let Some(sp) = tr.joins {
            self.specs[sp].branches.push(id);
        }
        if let Some(sp) = birth {
            self.specs[sp].branches.push(id);
        }
        self.raws.push(Raw {
            pts: tr.pts,
            end: tr.end,
        });
        id
    }

    fn drain(&mut self) -> Result<()> {
        while let Some(sw) = self.queue.pop_front() {
            self.switch(sw)?;
        }
        Ok(())
    }

    // ---------------------------------------------------------------- straight chains

    fn straight_chain(&mut self) -> Result<()> {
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
    fn mode_branch(&mut self, m: &Mode, sp: usize, sg: f64) -> Result<usize> {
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
    fn mirror(&mut self, id: usize, sp: usize) -> Result<usize> {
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
    fn born_stiffness(&mut self, id: usize, diverges: bool) {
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

    // ---------------------------------------------------------------- bent chains

    fn bent_chain(&mut self) -> Result<()> {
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
    fn mode_seeds(&self) -> Result<Vec<U>> {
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
    fn mirrored(&self, unloaded: &U) -> Result<Option<U>> {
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
    fn carry_to_window(&self, u: U) -> Result<Option<U>> {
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
    fn grid_equilibria(&self, d: f64) -> Result<Vec<U>> {
        let c = self.sys.chain;
        let eqs = match grid::equilibria(c, d, 0.0, &GridOptions::default()) {
            Ok(e) => e,
            Err(e @ (Error::Interrupted | Error::OutOfMemory { .. })) => return Err(e),
            Err(_) => return Ok(Vec::new()),
        };
        eqs.iter()
            .filter(|e| e.f.x.abs() <= self.win.pmax)
            .map(|e| self.sys.point(&e.q, e.f, d))
            .collect()
    }

    /// `u` with the angle of each passive joint shifted by the multiple of `2 pi` that brings
    /// it nearest to `r`'s (a passive joint's angle matters only modulo `2 pi`); `None` when
    /// no shift is needed.
    fn aligned(&self, u: &U, r: &U) -> Result<Option<U>> {
        let mut out: Option<U> = None;
        for &i in &self.passive {
            let q = |th: &[f64]| th[i] - if i > 0 { th[i - 1] } else { 0.0 };
            let cur = out.as_ref().map_or(q(&u.th), |o| q(&o.th));
            let m = ((q(&r.th) - cur) / std::f64::consts::TAU).round();
            if m != 0.0 {
                let v = out.get_or_insert_with(|| u.clone());
                for t in &mut v.th[i..] {
                    *t += m * std::f64::consts::TAU;
                }
            }
        }
        Ok(out)
    }

    /// Whether the equilibrium `u` lies on a traced branch: a segment whose deflections
    /// bracket `u.d`, `W`-near it, whose interpolant at `u.d` Newton takes to `u` (passive
    /// joints modulo `2 pi`).
    fn covered(&self, u: &U) -> Result<bool> {
        let sys = &self.sys;
        let w = &sys.metric;
        for raw in &self.raws {
            for p in &raw.pts {
                let shifted = self.aligned(u, &p.u)?;
                if w.dist(&p.u, shifted.as_ref().unwrap_or(u)) <= SAME {
                    return Ok(true);
                }
            }
            for ab in raw.pts.windows(2) {
                let (a, b) = (&ab[0].u, &ab[1].u);
                let shifted = self.aligned(u, a)?;
                let u = shifted.as_ref().unwrap_or(u);
                let (lo, hi) = (a.d.min(b.d), a.d.max(b.d));
                if u.d < lo || u.d > hi {
                    continue;
                }
                if w.seg_dist(u, a, b) > 0.25 * w.dist(a, b) + 1e-7 {
                    continue;
                }
                let s = if b.d != a.d {
                    (u.d - a.d) / (b.d - a.d)
                } else {
                    0.0
                };
                let mut lin = a.axpy(s, &b.sub(a)?)?;
                lin.d = u.d;
                if let Some((p, _)) = sys.correct_at_d(&lin, 30)? {
                    if w.dist(&p, u) <= SAME {
                        return Ok(true);
                    }
                }
            }
        }
        Ok(false)
    }

    /// Traces the branch through the equilibrium `u` both ways (only inwards on an edge of
    /// the window) as one branch.
    fn seed(&mut self, u: U) -> Result<()> {
        let sys = &self.sys;
        let ev = sys.eval(&u)?;
        let m = sys.factor(&u, &ev)?;
        let idx = sys.index(&m);
        let Some(mut t) = sys.tangent(&m, None)? else {
            return Ok(());
        };
        if t.d < 0.0 {
            t.scale(-1.0);
        }
        let rec = Rec {
            u: u.clone(),
            index: idx,
            stiffness: trace::stiffness_of(&t),
        };
        let on_min = u.d <= self.win.dmin;
        let on_max = u.d >= self.win.dmax;
        let back = if on_min {
            None
        } else {
            let mut tb = t.clone();
            tb.scale(-1.0);
            Some(self.trace_from(vec![rec.clone()], tb, None)?)
        };
        let whole = match &back {
            Some(b) => b.end == BranchEnd::Closed || on_max,
            None => false,
        };
        let tr = match back {
            Some(b) if whole => b,
            Some(b) => join(b, self.trace_from(vec![rec], t, None)?),
            None => self.trace_from(vec![rec], t, None)?,
        };
        self.add(tr, None);
        Ok(())
    }

    // ---------------------------------------------------------------- switching

    fn switch(&mut self, sw: Switch) -> Result<()> {
        let sys = &self.sys;
        let w = &sys.metric;
        let us = self.specs[sw.sp].u.clone();
        let mut phi = sw.null;
        let c = w.dot(&phi, &sw.dir);
        phi.add_scaled(-c, &sw.dir);
        let np = w.norm(&phi);
        if !(np.is_finite() && np > 1e-8) {
            return Ok(());
        }
        phi.scale(1.0 / np);
        for sg in [1.0, -1.0] {
            let mut eps = 0.5 * self.steps.h0;
            let mut got = None;
            for _ in 0..6 {
                let pred = us.axpy(sg * eps, &phi)?;
                if let Some((u, _, _)) = self.sys.correct(&pred, &phi, 12)? {
                    let r = self.sys.metric.dist(&u, &us);
                    if r >= 0.3 * eps && r <= 3.0 * eps {
                        got = Some(u);
                        break;
                    }
                }
                eps *= 0.5;
            }
            let Some(u1) = got else { continue };
            if self.covered(&u1)? {
                continue;
            }
            let sys = &self.sys;
            let ev = sys.eval(&u1)?;
            let m = sys.factor(&u1, &ev)?;
            let idx = sys.index(&m);
            let out = u1.sub(&us)?;
            let t = match sys.tangent(&m, Some(&out))? {
                Some(t) => t,
                None => continue,
            };
            let start = vec![
                Rec {
                    u: us.clone(),
                    index: idx,
                    stiffness: f64::NAN,
                },
                Rec {
                    u: u1,
                    index: idx,
                    stiffness: trace::stiffness_of(&t),
                },
            ];
            let tr = self.trace_from(start, t, Some(sw.sp))?;
            let id = self.add(tr, Some(sw.sp));
            self.born_stiffness(id, false);
        }
        Ok(())
    }

    // ---------------------------------------------------------------- assembly

    fn assemble(self) -> Result<Diagram> {
        let c = self.sys.chain;
        let n = c.n();
        let mut branches = Vec::with_capacity(self.raws.len());
        for raw in &self.raws {
            let m = raw.pts.len();
            let mut b = Branch {
                dx: Vec::with_capacity(m),
                fx: Vec::with_capacity(m),
                fy: Vec::with_capacity(m),
                energy: Vec::with_capacity(m),
                stiffness: Vec::with_capacity(m),
                index: Vec::with_capacity(m),
                angles: crate::alloc::try_with_capacity("the branch angles", n, m * n)?,
                labels: Vec::with_capacity(m),
                label: String::new(),
                end: raw.end,
            };
            for p in &raw.pts {
                let q = self.sys.q_of(&p.u.th)?;
                let label = equilibrium_label(c.lengths(), &q);
                b.dx.push(p.u.d);
                b.fx.push(p.u.f.x);
                b.fy.push(p.u.f.y);
                b.energy.push(energy(c, &q));
                b.stiffness.push(p.stiffness);
                b.index.push(p.index);
                b.angles.extend_from_slice(&q);
                b.labels.push(label);
            }
            b.label = main_label(&b.labels);
            branches.push(b);
        }
        let mut points = Vec::with_capacity(self.specs.len());
        for s in &self.specs {
            let q = self.sys.q_of(&s.u.th)?;
            let mut br = s.branches.clone();
            br.sort_unstable();
            br.dedup();
            points.push(SpecialPoint {
                kind: s.kind,
                dx: s.u.d,
                f: s.u.f,
                energy: energy(c, &q),
                angles: q,
                branches: br,
            });
        }
        points.sort_by(|a, b| a.dx.total_cmp(&b.dx).then(a.load().total_cmp(&b.load())));
        Ok(Diagram {
            branches,
            points,
            dx_min: self.win.dmin,
            dx_max: self.win.dmax,
            load_max: self.win.pmax,
        })
    }
}

/// The label of most points that are not straight (the first of equal counts), or
/// `"straight"`.
fn main_label(labels: &[String]) -> String {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for l in labels.iter().filter(|l| l.as_str() != "straight") {
        match counts.iter_mut().find(|(x, _)| *x == l.as_str()) {
            Some(c) => c.1 += 1,
            None => counts.push((l, 1)),
        }
    }
    let mut best: Option<(&str, usize)> = None;
    for &(l, c) in &counts {
        if best.map_or(true, |(_, bc)| c > bc) {
            best = Some((l, c));
        }
    }
    best.map_or_else(|| "straight".to_string(), |(l, _)| l.to_string())
}

/// `back` reversed, then `fwd` (which starts at `back`'s first point).
fn join(back: Traced, fwd: Traced) -> Traced {
    let nb = back.pts.len();
    let mut pts: Vec<Rec> = back.pts.into_iter().rev().collect();
    let mut found: Vec<Found> = back
        .found
        .into_iter()
        .map(|mut f| {
            f.pos = nb - 1 - f.pos;
            f
        })
        .collect();
    pts.extend(fwd.pts.into_iter().skip(1));
    found.extend(fwd.found.into_iter().map(|mut f| {
        f.pos = f.pos + nb - 1;
        f
    }));
    let joins = fwd.joins.or(back.joins);
    Traced {
        pts,
        found,
        end: fwd.end,
        joins,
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
