//! Following one branch by pseudo-arclength continuation, with the detection and location of
//! its special points and of its end.
//!
//! Step: tangent predictor `u_0 + h t_0`, corrector [`System::correct`]. A step is accepted when
//! the corrector converges, lands within `0.3 h` of the prediction, turns the tangent by less
//! than `acos 0.95` (18 degrees), changes no angle by more than 0.3 rad and the stability index
//! by at most one; otherwise it is halved (down to `hmin`). Accepted steps grow by 1.5 up to
//! `h0`.
//!
//! Special points between `u_0` and `u_1` (docs/theory.md): the index changes and `t_d` flips
//! sign: a *fold*; the index changes and `t_d` keeps its sign: a *bifurcation* (the extended
//! Jacobian `[[G_u], [t^T]]` changes the sign of its determinant there, `det M` alone at folds
//! too); both are located as the root of the crossing eigenvalue of the reduced Hessian. `t_P`
//! flips sign: a *limit point* (the load is extremal, the tangent stiffness `t_P / t_d` passes
//! zero), located as the root of `t_P`. Each by [`super::locate::root`].
//!
//! End: leaving the window (`d` beyond `[dx_min, dx_max]`, `|P|` beyond `load_max`: the last
//! point is located on the edge), closing on the start point (an isola or a loop), reaching a
//! known bifurcation point that is not where the branch started (the parts beyond it are
//! branches already traced from it), the point budget, or a stall (no step down to `hmin`).

use super::locate::{self, Phi};
use super::system::{Eval, System, U};
use super::{BranchEnd, SpecialKind};
use crate::error::Result;

/// One point of a traced branch.
#[derive(Debug, Clone)]
pub(crate) struct Rec {
    pub u: U,
    /// Stability index (negative eigenvalues of the reduced Hessian).
    pub index: usize,
    /// `d axial_load / d dx` along the branch (`t_P / t_d`).
    pub stiffness: f64,
}

/// A special point found on the branch, at `pts[pos]`.
#[derive(Debug, Clone)]
pub(crate) struct Found {
    pub kind: SpecialKind,
    pub pos: usize,
    /// Bifurcation: the null direction `(v, -nu, 0)` of `G_u` besides the branch.
    pub null: Option<U>,
    /// The branch's unit direction there.
    pub dir: U,
}

/// A traced branch.
#[derive(Debug)]
pub(crate) struct Traced {
    pub pts: Vec<Rec>,
    pub found: Vec<Found>,
    pub end: BranchEnd,
    /// The known bifurcation point it ends on ([`BranchEnd::Joins`]).
    pub joins: Option<usize>,
}

/// The deflection and load window.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Window {
    pub dmin: f64,
    pub dmax: f64,
    pub pmax: f64,
}

/// Step sizes (in the metric) and the point budget.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Steps {
    pub h0: f64,
    pub hmin: f64,
    pub max_points: usize,
}

/// A known bifurcation point: its id and state.
pub(crate) type Known<'k> = (usize, &'k U);

fn sign_flip(a: f64, b: f64) -> bool {
    (a < 0.0 && b > 0.0) || (a > 0.0 && b < 0.0)
}

/// `t_P / t_d`.
pub(crate) fn stiffness_of(t: &U) -> f64 {
    let tp = t.load();
    if t.d == 0.0 {
        if tp == 0.0 {
            f64::NAN
        } else {
            tp.signum() * f64::INFINITY
        }
    } else {
        tp / t.d
    }
}

/// Tangent at a corrected point, oriented along `prev`; the fallback direction `alt` where
/// `M` is singular.
fn tangent_at(sys: &System<'_>, u: &U, ev: &Eval, prev: &U, alt: &U) -> Result<(U, usize)> {
    let m = sys.factor(u, ev)?;
    let idx = sys.index(&m);
    let t = match sys.tangent(&m, Some(prev))? {
        Some(t) => t,
        None => alt.clone(),
    };
    Ok((t, idx))
}

/// Unit `(b - a) / |b - a|_W`.
fn chord(sys: &System<'_>, a: &U, b: &U) -> Result<U> {
    let mut c = b.sub(a)?;
    let nc = sys.metric.norm(&c);
    if nc > 0.0 {
        c.scale(1.0 / nc);
    }
    Ok(c)
}

struct Event {
    s: f64,
    kind: SpecialKind,
    u: U,
    null: Option<U>,
}

/// The traced branch from `start` (its last point is where the continuation begins, with
/// the unit tangent `t_start`). `birth` is the bifurcation point the branch leaves, if any;
/// `known` are the bifurcation points found so far.
pub(crate) fn trace(
    sys: &System<'_>,
    win: Window,
    steps: Steps,
    start: Vec<Rec>,
    t_start: U,
    birth: Option<usize>,
    known: &[Known<'_>],
) -> Result<Traced> {
    let w = &sys.metric;
    let Some(first) = start.first().map(|r| r.u.clone()) else {
        return Ok(Traced {
            pts: start,
            found: Vec::new(),
            end: BranchEnd::Stalled,
            joins: None,
        });
    };
    let mut pts = start;
    let mut found: Vec<Found> = Vec::new();
    let last = pts.len() - 1;
    let mut u0 = pts[last].u.clone();
    let mut idx0 = pts[last].index;
    let mut t0 = t_start;
    let mut h = steps.h0;
    let mut away = false;
    let mut warm: Option<Vec<f64>> = None;
    loop {
        crate::cancel::check()?;
        if pts.len() >= steps.max_points {
            return Ok(Traced {
                pts,
                found,
                end: BranchEnd::MaxPoints,
                joins: None,
            });
        }
        let pred = u0.axpy(h, &t0)?;
        let corrected = sys.correct(&pred, &t0, 8)?;
        let Some((mut u1, mut ev1, iters)) = corrected else {
            if h > steps.hmin {
                h *= 0.5;
                continue;
            }
            return Ok(Traced {
                pts,
                found,
                end: BranchEnd::Stalled,
                joins: None,
            });
        };
        let sec = chord(sys, &u0, &u1)?;
        let (mut t1, mut idx1) = tangent_at(sys, &u1, &ev1, &t0, &sec)?;
        let small = h <= 4.0 * steps.hmin;
        let bad = w.dist(&u1, &pred) > 0.3 * h
            || w.dot(&t1, &t0) < 0.95
            || u1.sub(&u0)?.max_th() > 0.3
            || idx1.abs_diff(idx0) > 1;
        if bad && !small {
            h *= 0.5;
            continue;
        }
        // the window's edges: land the step on the first one crossed
        let mut exit: Option<BranchEnd> = None;
        let mut h_step = h;
        {
            let p1 = u1.load().abs();
            let edges: [(bool, BranchEnd); 3] = [
                (u1.d > win.dmax, BranchEnd::DxMax),
                (u1.d < win.dmin, BranchEnd::DxMin),
                (p1 > win.pmax, BranchEnd::LoadMax),
            ];
            let mut best: Option<(f64, U, Eval, BranchEnd)> = None;
            for (crossed, which) in edges {
                if !crossed {
                    continue;
                }
                let mut phi: Box<Phi<'_>> = match which {
                    BranchEnd::DxMax => {
                        Box::new(|_: &System<'_>, u: &U, _: &Eval| Ok(Some(u.d - win.dmax)))
                    }
                    BranchEnd::DxMin => {
                        Box::new(|_: &System<'_>, u: &U, _: &Eval| Ok(Some(win.dmin - u.d)))
                    }
                    _ => Box::new(|_: &System<'_>, u: &U, _: &Eval| {
                        Ok(Some(u.load().abs() - win.pmax))
                    }),
                };
                let f0 = phi(sys, &u0, &ev1)?.unwrap_or(f64::NAN);
                let fh = phi(sys, &u1, &ev1)?.unwrap_or(f64::NAN);
                if let Some((s, us, evs)) =
                    locate::root(sys, &u0, &t0, (0.0, h), (f0, fh), h, &mut *phi)?
                {
                    if best.as_ref().map_or(true, |b| s < b.0) {
                        best = Some((s, us, evs, which));
                    }
                }
            }
            if let Some((s, mut us, mut evs, which)) = best {
                // exactly on the edge: Newton at that deflection
                let edge = match which {
                    BranchEnd::DxMax => Some(win.dmax),
                    BranchEnd::DxMin => Some(win.dmin),
                    _ => None,
                };
                if let Some(d) = edge {
                    let mut v = us.clone();
                    v.d = d;
                    if let Some((v, e)) = sys.correct_at_d(&v, 8)? {
                        us = v;
                        evs = e;
                    }
                }
                let sec = chord(sys, &u0, &us)?;
                let (t, i) = tangent_at(sys, &us, &evs, &t0, &sec)?;
                u1 = us;
                ev1 = evs;
                t1 = t;
                idx1 = i;
                h_step = s;
                exit = Some(which);
            } else if u1.d > win.dmax || u1.d < win.dmin || p1 > win.pmax {
                // the edge could not be located: end at the last point inside
                return Ok(Traced {
                    pts,
                    found,
                    end: BranchEnd::Stalled,
                    joins: None,
                });
            }
        }
        let events = step_events(
            sys,
            (&u0, &t0, idx0),
            (&u1, &ev1, &t1, idx1),
            h_step,
            &mut warm,
        )?;
        let mut joined: Option<(usize, U)> = None;
        for ev in events {
            if ev.kind == SpecialKind::Bifurcation {
                if let Some(&(id, p)) = known
                    .iter()
                    .find(|(id, p)| Some(*id) != birth && w.dist(p, &ev.u) <= 1e-6)
                {
                    joined = Some((id, p.clone()));
                    break;
                }
            }
            let dir = chord(sys, &u0, &u1)?;
            let (k0, k1) = (stiffness_of(&t0), stiffness_of(&t1));
            let stiffness = match ev.kind {
                SpecialKind::LimitPoint => 0.0,
                // t_d = 0: infinite, with the sign met before the fold
                SpecialKind::Fold => k0.signum() * f64::INFINITY,
                // the branch is smooth through a bifurcation point
                SpecialKind::Bifurcation => k0 + (k1 - k0) * (ev.s / h_step),
            };
            pts.push(Rec {
                u: ev.u,
                index: idx0.min(idx1),
                stiffness,
            });
            found.push(Found {
                kind: ev.kind,
                pos: pts.len() - 1,
                null: ev.null,
                dir,
            });
        }
        if joined.is_none() {
            // a known bifurcation point passed between the samples (not seen by the index)
            let tol = 0.02 * w.dist(&u0, &u1) + 1e-9;
            for &(id, p) in known {
                let own = Some(id) == birth;
                if (own && !away)
                    || w.seg_dist_fd(p, &u0, &u1) > tol
                    || w.seg_dist(p, &u0, &u1) > tol
                {
                    continue;
                }
                joined = Some((id, p.clone()));
                break;
            }
        }
        if let Some((id, p)) = joined {
            pts.push(Rec {
                u: p,
                index: idx0.min(idx1),
                stiffness: stiffness_of(&t0),
            });
            return Ok(Traced {
                pts,
                found,
                end: BranchEnd::Joins,
                joins: Some(id),
            });
        }
        let tol = 0.02 * w.dist(&u0, &u1) + 1e-9;
        if away && w.seg_dist_fd(&first, &u0, &u1) <= tol && w.seg_dist(&first, &u0, &u1) <= tol {
            pts.push(Rec {
                u: first.clone(),
                index: pts[0].index,
                stiffness: pts[0].stiffness,
            });
            return Ok(Traced {
                pts,
                found,
                end: BranchEnd::Closed,
                joins: None,
            });
        }
        pts.push(Rec {
            u: u1.clone(),
            index: idx1,
            stiffness: stiffness_of(&t1),
        });
        if let Some(end) = exit {
            return Ok(Traced {
                pts,
                found,
                end,
                joins: None,
            });
        }
        if !away && w.dist(&u1, &first) > 3.0 * steps.h0 {
            away = true;
        }
        u0 = u1;
        t0 = t1;
        idx0 = idx1;
        if iters <= 3 && !bad {
            h = (1.5 * h).min(steps.h0);
        }
    }
}

/// The special points on the step `(u0, t0) -> (u1, t1)` of length `h`, sorted along it.
fn step_events(
    sys: &System<'_>,
    (u0, t0, idx0): (&U, &U, usize),
    (u1, ev1, t1, idx1): (&U, &Eval, &U, usize),
    h: f64,
    warm: &mut Option<Vec<f64>>,
) -> Result<Vec<Event>> {
    let mut out = Vec::new();
    let fold = sign_flip(t0.d, t1.d);
    let limit = sign_flip(t0.load(), t1.load());
    if idx0 != idx1 {
        // the eigenvalue that crosses zero: its Rayleigh quotient is accurate to round-off
        // where M is nearly singular (t_d, from a solve with M, is not)
        let kind = if fold {
            SpecialKind::Fold
        } else {
            SpecialKind::Bifurcation
        };
        if let Some(ev) = locate_singular(sys, u0, t0, idx0, (u1, ev1), h, kind, warm)? {
            out.push(ev);
        }
    } else if fold {
        let mut phi = |s: &System<'_>, u: &U, e: &Eval| -> Result<Option<f64>> {
            let m = s.factor(u, e)?;
            Ok(s.tangent(&m, Some(t0))?.map(|t| t.d))
        };
        if let Some((s, u, _)) = locate::root(sys, u0, t0, (0.0, h), (t0.d, t1.d), h, &mut phi)? {
            out.push(Event {
                s,
                kind: SpecialKind::Fold,
                u,
                null: None,
            });
        }
    }
    if limit {
        let mut phi = |s: &System<'_>, u: &U, e: &Eval| -> Result<Option<f64>> {
            let m = s.factor(u, e)?;
            Ok(s.tangent(&m, Some(t0))?.map(|t| t.load()))
        };
        if let Some((s, u, _)) =
            locate::root(sys, u0, t0, (0.0, h), (t0.load(), t1.load()), h, &mut phi)?
        {
            out.push(Event {
                s,
                kind: SpecialKind::LimitPoint,
                u,
                null: None,
            });
        }
    }
    out.sort_by(|a, b| a.s.total_cmp(&b.s));
    Ok(out)
}

/// The fold or bifurcation point where the index changes on the step: the root of the
/// eigenvalue nearest zero; where that eigenvalue does not change sign over the step (another
/// one is nearer zero at an end), the step is first narrowed by bisection on the index.
#[allow(clippy::too_many_arguments)]
fn locate_singular(
    sys: &System<'_>,
    u0: &U,
    t0: &U,
    idx0: usize,
    (u1, ev1): (&U, &Eval),
    h: f64,
    kind: SpecialKind,
    warm: &mut Option<Vec<f64>>,
) -> Result<Option<Event>> {
    let ev0 = sys.eval(u0)?;
    let (mut a, mut b) = (0.0, h);
    let (mut ua, mut eva) = (u0.clone(), ev0);
    let mut ub: Option<(U, Eval)> = None;
    let mut fa;
    let mut fb;
    let mut rounds = 0;
    loop {
        let Some((mua, va)) = sys.near_zero(&ua, &eva, warm.as_deref())? else {
            return Ok(None);
        };
        let (uu, ee) = match &ub {
            Some((u, e)) => (u, e),
            None => (u1, ev1),
        };
        let Some((mub, _)) = sys.near_zero(uu, ee, Some(&va.th))? else {
            return Ok(None);
        };
        *warm = Some(va.th.clone());
        fa = mua;
        fb = mub;
        if sign_flip(fa, fb) || fa == 0.0 || fb == 0.0 || rounds >= 40 {
            break;
        }
        // narrow: bisect on the index
        let m = 0.5 * (a + b);
        let Some((um, evm)) = locate::at(sys, u0, t0, m)? else {
            return Ok(None);
        };
        let im = sys.index(&sys.factor(&um, &evm)?);
        if im == idx0 {
            a = m;
            ua = um;
            eva = evm;
        } else {
            b = m;
            ub = Some((um, evm));
        }
        rounds += 1;
    }
    if !sign_flip(fa, fb) && fa != 0.0 && fb != 0.0 {
        return Ok(None);
    }
    let mut start = warm.clone();
    let mut phi = |s: &System<'_>, u: &U, e: &Eval| -> Result<Option<f64>> {
        let r = s.near_zero(u, e, start.as_deref())?;
        Ok(r.map(|(mu, v)| {
            start = Some(v.th);
            mu
        }))
    };
    let Some((s, u, e)) = locate::root(sys, u0, t0, (a, b), (fa, fb), h, &mut phi)? else {
        return Ok(None);
    };
    let null = if kind == SpecialKind::Bifurcation {
        sys.near_zero(&u, &e, warm.as_deref())?.map(|(_, v)| v)
    } else {
        None
    };
    Ok(Some(Event { s, kind, u, null }))
}
