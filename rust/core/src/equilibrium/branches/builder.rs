//! The bookkeeping of a diagram: the branches traced so far and their special points, the
//! queue of bifurcation points to switch at, the check that an equilibrium already lies on a
//! traced branch, the tracing of a branch both ways through an equilibrium, and the assembly of
//! the result. Where branches start: [`super::modes`] (straight chains), [`super::bent`] (bent
//! chains), [`super::switch`] (bifurcation points).

use crate::shape::STRAIGHT;
use std::collections::VecDeque;

use super::system::{Metric, System, U};
use super::trace::{self, Found, Rec, Steps, Traced, Window};
use super::{Branch, BranchEnd, BranchOptions, Diagram, SpecialKind, SpecialPoint};
use crate::buckling::{self, Method};
use crate::chain::Chain;
use crate::equilibrium::straight;
use crate::error::Result;
use crate::kinematics::energy;
use crate::shape::equilibrium_label;

/// A traced branch before assembly.
pub(super) struct Raw {
    pub(super) pts: Vec<Rec>,
    pub(super) end: BranchEnd,
}

/// A special point before assembly.
pub(super) struct Spec {
    pub(super) kind: SpecialKind,
    pub(super) u: U,
    pub(super) branches: Vec<usize>,
}

/// A bifurcation point to switch at: the special point, the branch direction and the null
/// direction there.
pub(super) struct Switch {
    pub(super) sp: usize,
    pub(super) dir: U,
    pub(super) null: U,
}

/// Two states are the same point when `W`-closer than this.
pub(super) const SAME: f64 = 1e-6;

pub(crate) struct Builder<'a> {
    pub(super) sys: System<'a>,
    pub(super) win: Window,
    pub(super) steps: Steps,
    pub(super) straight: bool,
    pub(super) count: usize,
    /// Passive joints (`k = 0`).
    pub(super) passive: Vec<usize>,
    pub(super) raws: Vec<Raw>,
    pub(super) specs: Vec<Spec>,
    pub(super) queue: VecDeque<Switch>,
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

    pub(super) fn known(&self) -> Vec<(usize, &U)> {
        self.specs
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind == SpecialKind::Bifurcation)
            .map(|(i, s)| (i, &s.u))
            .collect()
    }

    pub(super) fn trace_from(&self, start: Vec<Rec>, t: U, birth: Option<usize>) -> Result<Traced> {
        let known = self.known();
        trace::trace(&self.sys, self.win, self.steps, start, t, birth, &known)
    }

    /// Registers a traced branch and its special points; queues the switches.
    pub(super) fn add(&mut self, tr: Traced, birth: Option<usize>) -> usize {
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

    pub(super) fn drain(&mut self) -> Result<()> {
        while let Some(sw) = self.queue.pop_front() {
            self.switch(sw)?;
        }
        Ok(())
    }

    /// `u` with the angle of each passive joint shifted by the multiple of `2 pi` that brings
    /// it nearest to `r`'s (a passive joint's angle matters only modulo `2 pi`); `None` when
    /// no shift is needed.
    pub(super) fn aligned(&self, u: &U, r: &U) -> Result<Option<U>> {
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
    pub(super) fn covered(&self, u: &U) -> Result<bool> {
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
    pub(super) fn seed(&mut self, u: U) -> Result<()> {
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

    pub(super) fn assemble(self) -> Result<Diagram> {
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
    for l in labels.iter().filter(|l| l.as_str() != STRAIGHT) {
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
    best.map_or_else(|| STRAIGHT.to_string(), |(l, _)| l.to_string())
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
