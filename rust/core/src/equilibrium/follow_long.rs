//! The `stable` force-deflection curve in O(n) per step: the continuation of
//! [`super::curve`] (KKT-tangent predictor, Newton corrector, substeps of at most
//! `hmax * sum L` halved down to `hmin * sum L`, a jump from the last stable state along the
//! critical direction when stability is lost, the straight chain leaving along its lowest
//! buckling mode) with every linear-algebra kernel taken from [`super::bordered`]: Newton
//! steps, sensitivities, the inertia test and the critical direction cost O(n) each, so a
//! curve of `m` points costs O(m n) where the dense kernels cost O(m n^3).

use nalgebra::Vector2;

use super::bordered as bd;
use super::curve::{check_opts, check_sweep, Curve, CurveOptions, CurvePoint, Follow};
use super::events::{jump_kind, Event, EventKind};
use super::grid::{resolve_grid, solve_equilibria, GridOptions};
use super::straight::lowest_mode;
use super::{target, Kind};
use crate::buckling::Mode;
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::{energy, tip};
use crate::shape::equilibrium_label;

/// Tangent stiffness `d axial_load / d dx`: `inf` on a straight state, NaN where singular.
pub(crate) fn curve_stiffness(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
    label: &str,
) -> Result<f64> {
    if label == "straight" {
        return Ok(f64::INFINITY);
    }
    Ok(bd::kkt_stiffness(chain, q, f)?[(0, 0)])
}

#[derive(Clone)]
struct State {
    q: Vec<f64>,
    f: Vector2<f64>,
    d: f64,
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// Lowest-energy state; ties (symmetric twins, `1e-9 max k`) go to the larger first angle.
fn pick_lowest(
    chain: &Chain,
    results: Vec<(Vec<f64>, Vector2<f64>)>,
) -> Option<(Vec<f64>, Vector2<f64>)> {
    let en: Vec<f64> = results.iter().map(|(q, _)| energy(chain, q)).collect();
    let emin = en.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let kmax = chain.stiffness().iter().fold(0.0f64, |a, &b| a.max(b));
    let tie = emin + 1e-9 * kmax.max(1e-300);
    let mut best: Option<(Vec<f64>, Vector2<f64>)> = None;
    for (r, e) in results.into_iter().zip(en) {
        if e <= tie {
            match &best {
                Some(b) if b.0[0] >= r.0[0] => {}
                _ => best = Some(r),
            }
        }
    }
    best
}

fn no_conv(what: String) -> Error {
    Error::NoConvergence {
        method: "stable continuation",
        iterations: 0,
        residual: f64::NAN,
        hint: what,
    }
}

struct Stable<'a> {
    chain: &'a Chain,
    opts: CurveOptions,
    st: State,
    cur_dy: f64,
    events: Vec<Event>,
    mode1: Option<Mode>,
    straight0: bool,
}

impl Stable<'_> {
    fn is_straight(&self, s: &State) -> bool {
        self.straight0 && s.q.iter().all(|v| v.abs() <= 1e-12)
    }

    fn jump(&self, prev: &State, d: f64, ddy: f64) -> Result<Option<State>> {
        let c = self.chain;
        let tgt = target(c, d, ddy);
        let (_, _, v) = bd::classify(c, &prev.q, prev.f)?;
        let mut starts = Vec::new();
        if v.iter().any(|&x| x != 0.0) {
            for sg in [1.0, -1.0] {
                starts.push(
                    prev.q
                        .iter()
                        .zip(&v)
                        .map(|(q, w)| q + sg * 0.02 * w)
                        .collect::<Vec<f64>>(),
                );
            }
        }
        starts.push(prev.q.clone());
        let mut results = Vec::new();
        for s in &starts {
            if let Some(r) = bd::constrained_min(c, tgt, s, 400)? {
                results.push(r);
            }
        }
        if results.is_empty() && c.n() <= 6 {
            if let Ok(grid) = resolve_grid(c, &GridOptions::default()) {
                for (q, f) in solve_equilibria(c, tgt, grid.as_ref())? {
                    if bd::is_min(c, &q, f)? {
                        results.push((q, f));
                    }
                }
            }
        }
        Ok(pick_lowest(c, results).map(|(q, f)| State { q, f, d }))
    }

    /// Leaves (or stays on) the straight shape at `dn`: the lowest mode scaled to the
    /// end shortening `dn = 1/2 mu^2 sum L theta^2`, polished by Newton.
    fn straight_step(&mut self, dn: f64, dyn_: f64, index: usize, dx_at: f64) -> Result<()> {
        let c = self.chain;
        let tgt = target(c, dn, dyn_);
        if self.mode1.is_none() {
            self.mode1 = lowest_mode(c);
        }
        let m1 = self
            .mode1
            .clone()
            .ok_or_else(|| no_conv("no buckling mode of the straight chain".into()))?;
        let mut th = 0.0;
        let mut lth2 = 0.0;
        for (lj, qj) in c.lengths().iter().zip(&m1.angles) {
            th += qj;
            lth2 += lj * th * th;
        }
        let mu = if dn > 0.0 {
            (2.0 * dn.max(1e-300) / lth2).sqrt()
        } else {
            0.0
        };
        let qg: Vec<f64> = m1.angles.iter().map(|v| mu * v).collect();
        let fg = Vector2::new(-m1.load, mu * m1.transverse_reaction);
        let mut new = bd::newton(c, tgt, &qg, fg, 60)?.map(|(q, f)| State { q, f, d: dn });
        let bad = match &new {
            None => true,
            Some(s) => bd::classify(c, &s.q, s.f)?.0 != Kind::Min,
        };
        if bad {
            let start: Vec<f64> = if dn > 0.0 {
                qg.clone()
            } else {
                m1.angles.iter().map(|v| v * 1e-3).collect()
            };
            if let Some((q, f)) = bd::constrained_min(c, tgt, &start, 400)? {
                new = Some(State { q, f, d: dn });
            }
        }
        let new =
            new.ok_or_else(|| no_conv(format!("could not leave the straight shape at dx={dn}")))?;
        if !self.is_straight(&new) {
            let la = equilibrium_label(c.lengths(), &new.q);
            self.events.push(Event {
                kind: EventKind::Bifurcation,
                index,
                dx: dx_at,
                axial_load: m1.load,
                stiffness_before: f64::INFINITY,
                stiffness_after: curve_stiffness(c, &new.q, new.f, &la)?,
                q_before: self.st.q.clone(),
                q_after: new.q.clone(),
                label_before: "straight".into(),
                label_after: la,
            });
        }
        self.st = new;
        self.cur_dy = dyn_;
        Ok(())
    }

    fn step_to(&mut self, d: f64, ddy: f64, index: usize, dx_at: f64) -> Result<()> {
        let c = self.chain;
        let n = c.n();
        let sum_l = c.total_length();
        let hmax = self.opts.hmax * sum_l;
        let hmin = self.opts.hmin * sum_l;
        let tol = super::curve::reached_tol(sum_l, d, ddy);
        loop {
            crate::cancel::check()?;
            if (d - self.st.d).abs() <= tol && (ddy - self.cur_dy).abs() <= tol {
                return Ok(());
            }
            let h_full = d - self.st.d;
            let hy = ddy - self.cur_dy;
            let mut frac = 1.0;
            if h_full.abs() > hmax || hy.abs() > hmax {
                frac = hmax / h_full.abs().max(hy.abs());
            }
            loop {
                crate::cancel::check()?;
                let dn = self.st.d + frac * h_full;
                let dyn_ = self.cur_dy + frac * hy;
                let tgt = target(c, dn, dyn_);
                if self.is_straight(&self.st) {
                    self.straight_step(dn, dyn_, index, dx_at)?;
                    break;
                }
                let t0 = target(c, self.st.d, self.cur_dy);
                let dt = tgt - t0;
                let (qp, fp, tmax) = match bd::sensitivities(c, &self.st.q, self.st.f)? {
                    Some((dq, df)) => {
                        let mut qp = self.st.q.clone();
                        let mut tmax = 0.0f64;
                        for i in 0..n {
                            let t = dq[0][i] * dt.x + dq[1][i] * dt.y;
                            qp[i] += t;
                            tmax = tmax.max(t.abs());
                        }
                        (qp, self.st.f + df * dt, tmax)
                    }
                    None => (self.st.q.clone(), self.st.f, 0.0),
                };
                let mut good = None;
                let mut branch_continues = false;
                if let Some((qn, fnew)) = bd::newton(c, tgt, &qp, fp, 30)? {
                    if max_abs_diff(&qn, &qp) <= 0.1 + 2.0 * tmax {
                        branch_continues = true;
                        if bd::is_min(c, &qn, fnew)? {
                            good = Some((qn, fnew));
                        }
                    }
                }
                if let Some((q, f)) = good {
                    self.st = State { q, f, d: dn };
                    self.cur_dy = dyn_;
                    break;
                }
                if (frac * h_full).abs() > hmin || (frac * hy).abs() > hmin {
                    frac *= 0.5;
                    continue;
                }
                let lb = equilibrium_label(c.lengths(), &self.st.q);
                let sb = curve_stiffness(c, &self.st.q, self.st.f, &lb)?;
                let prev = self.st.clone();
                let new = self
                    .jump(&prev, dn, dyn_)?
                    .ok_or_else(|| no_conv(format!("no stable equilibrium found near dx={dn}")))?;
                let la = equilibrium_label(c.lengths(), &new.q);
                self.events.push(Event {
                    kind: jump_kind(branch_continues),
                    index,
                    dx: dn,
                    axial_load: -prev.f.x,
                    stiffness_before: sb,
                    stiffness_after: curve_stiffness(c, &new.q, new.f, &la)?,
                    q_before: prev.q.clone(),
                    q_after: new.q.clone(),
                    label_before: lb,
                    label_after: la,
                });
                self.st = new;
                self.cur_dy = dyn_;
                break;
            }
        }
    }
}

/// The `stable` curve of the sweep `dx_values` at fixed `dy`, O(n) per continuation step;
/// the same points, events and options as [`super::curve::force_deflection`] with
/// `Follow::Stable`.
pub fn force_deflection_stable(
    chain: &Chain,
    dx_values: &[f64],
    dy: f64,
    opts: &CurveOptions,
) -> Result<Curve> {
    check_opts(opts)?;
    check_sweep(chain, dx_values, dy)?;
    let mut s = Stable {
        chain,
        opts: *opts,
        st: State {
            q: chain.initial_angles().to_vec(),
            f: Vector2::zeros(),
            d: 0.0,
        },
        cur_dy: 0.0,
        events: Vec::new(),
        mode1: None,
        straight0: chain.is_straight(),
    };
    let p0 = tip(chain, chain.initial_angles());
    let mut points = Vec::with_capacity(dx_values.len());
    for (i, &d) in dx_values.iter().enumerate() {
        s.step_to(d, dy, i, d)?;
        let label = equilibrium_label(chain.lengths(), &s.st.q);
        let stiffness = curve_stiffness(chain, &s.st.q, s.st.f, &label)?;
        let p = tip(chain, &s.st.q);
        points.push(CurvePoint {
            dx: p0.x - p.x,
            dy: p.y - p0.y,
            f: s.st.f,
            energy: energy(chain, &s.st.q),
            q: s.st.q.clone(),
            stable: true,
            label,
            stiffness,
        });
    }
    // Knees and limit points are not located on this path yet (see `curve::force_deflection`,
    // which therefore still uses the dense path for stable curves).
    let mut events = s.events;
    events.sort_by(|a, b| a.index.cmp(&b.index).then(a.dx.total_cmp(&b.dx)));
    Ok(Curve {
        points,
        events,
        follow: Follow::Stable,
    })
}
