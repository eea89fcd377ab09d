//! The `global` force-deflection curve (docs/theory.md §4-5): the lowest-energy equilibrium
//! of the grid search at each sample (`n <= 6`), the samples in parallel.
//!
//! Where continuation from one sample does not reach the next, the global minimum has
//! switched branches between them: the switch is located where the energies of the two
//! continuous branches cross (Illinois on `E_new(d) - E_old(d)`, each branch followed by
//! continuation; a branch that ends counts as infinitely high), so the event does not depend
//! on the sampling. A straight chain's first bent sample is its `bifurcation`.

use nalgebra::Vector2;
use rayon::prelude::*;

use super::continuation::{trace, TRACE_HMAX, TRACE_HMIN};
use super::curve::{curve_stiffness, CurveOptions, Followed, Row, Sweep};
use super::events::{branch_events, branch_point, illinois_bracket, jump_kind, BranchPoint, Event};
use super::grid::{finish, resolve_grid, solve_equilibria};
use super::kernels::{Kernels, State};
use super::straight::{bifurcation_event, is_straight_chain, lowest_mode, STRAIGHT};
use super::target;
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::energy;
use crate::norms::max_abs_diff;
use crate::shape::equilibrium_label;

/// Continuation from one sample reaches the next sample's minimum when the angles agree to
/// this (radians): then the global minimum stayed on its branch.
const SAME_MINIMUM: f64 = 1e-6;

/// A branch switch is located to this (times `sum L`).
const SWITCH_TOL: f64 = 1e-12;

/// Runs `f` with the caller's cancellation token installed (tasks of a thread pool).
pub(crate) fn with_token<R>(token: &Option<crate::cancel::Token>, f: impl FnOnce() -> R) -> R {
    match token {
        Some(t) => crate::cancel::scope(t, f),
        None => f(),
    }
}

/// The branch through `(q, F)` at `d0`, followed by continuation to `d1` (fixed `dy`);
/// `None` where it cannot be followed (it ends at a fold before `d1`).
fn follow_to(
    kern: Kernels,
    chain: &Chain,
    (q, f): (&[f64], Vector2<f64>),
    d0: f64,
    d1: f64,
    dy: f64,
) -> Result<Option<State>> {
    let sum_l = chain.total_length();
    let (t0, t1) = (target(chain, d0, dy), target(chain, d1, dy));
    let (hmax, hmin) = (TRACE_HMAX * sum_l, TRACE_HMIN * sum_l);
    trace(kern, chain, q, f, None, t0, t1, hmax, hmin)
}

/// The tangent stiffness of the state `(q, F)` of a curve.
fn stiffness_of(
    kern: Kernels,
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
    label: &str,
) -> Result<f64> {
    let tangent = if label == STRAIGHT {
        None
    } else {
        kern.tangent(chain, q, f)?
    };
    Ok(curve_stiffness(label, tangent.as_ref()))
}

/// Where the global minimum switches from the branch of `p` (at `d0`) to the branch of `r`
/// (at `d1 > d0`): the root of `h(d) = E_r(d) - E_p(d)` (`h = +inf` where the new branch
/// does not exist yet, `h <= 0` where the old one has ended) by the Illinois method to
/// `SWITCH_TOL sum L`. `None` when the samples do not bracket a switch (then the event stays
/// at the sample).
#[allow(clippy::too_many_arguments)]
fn locate_switch(
    kern: Kernels,
    chain: &Chain,
    p: &Row,
    r: &Row,
    d0: f64,
    d1: f64,
    dy: f64,
    index: usize,
) -> Result<Option<Event>> {
    let old = |d: f64| follow_to(kern, chain, (&p.q, p.f), d0, d, dy);
    let new = |d: f64| follow_to(kern, chain, (&r.q, r.f), d1, d, dy);
    let h = |d: f64| -> Result<Option<f64>> {
        let Some(a) = old(d)? else {
            return Ok(None);
        };
        let Some(b) = new(d)? else {
            return Ok(Some(f64::INFINITY));
        };
        Ok(Some(energy(chain, &b.0) - energy(chain, &a.0)))
    };
    let Some(ha) = h(d0)? else {
        return Ok(None);
    };
    let hb = h(d1)?.unwrap_or(f64::NEG_INFINITY);
    if !(ha > 0.0 && hb <= 0.0) {
        return Ok(None);
    }
    let tol = SWITCH_TOL * chain.total_length();
    let (lo, hi) = illinois_bracket(&h, d0, d1, ha, hb, tol)?;
    let Some(before) = old(lo)? else {
        return Ok(None);
    };
    let Some(after) = new(hi)?.or(new(lo)?) else {
        return Ok(None);
    };
    let goes_on = old(hi)?.is_some();
    let lb = equilibrium_label(chain.lengths(), &before.0);
    let la = equilibrium_label(chain.lengths(), &after.0);
    Ok(Some(Event {
        kind: jump_kind(goes_on),
        index,
        dx: 0.5 * (lo + hi),
        axial_load: -before.1.x,
        stiffness_before: stiffness_of(kern, chain, &before.0, before.1, &lb)?,
        stiffness_after: stiffness_of(kern, chain, &after.0, after.1, &la)?,
        angles_before: before.0,
        angles_after: after.0,
        label_before: lb,
        label_after: la,
    }))
}

/// The global minimum at every sample (grid search, in parallel).
fn global_minima(chain: &Chain, dxs: &[f64], dy: f64, opts: &CurveOptions) -> Result<Vec<Row>> {
    let grid = resolve_grid(chain, &opts.grid)?;
    let token = crate::cancel::current();
    let found: Vec<Result<super::Equilibrium>> = dxs
        .par_iter()
        .map(|&d| {
            with_token(&token, || {
                crate::cancel::check()?;
                let t = target(chain, d, dy);
                let eqs = finish(chain, solve_equilibria(chain, t, grid.as_ref())?)?;
                eqs.into_iter().next().ok_or_else(|| {
                    Error::breakdown("grid search", format!("no equilibrium found at dx={d}"))
                })
            })
        })
        .collect();
    found
        .into_iter()
        .map(|e| {
            let e = e?;
            let stiffness = if e.label == STRAIGHT {
                f64::INFINITY
            } else {
                e.tip_stiffness[(0, 0)]
            };
            let stable = e.stable();
            Ok(Row {
                q: e.angles,
                f: e.force,
                label: e.label,
                stiffness,
                stable,
            })
        })
        .collect()
}

/// The event between the samples `i - 1` and `i` of the global curve, if any: the straight
/// chain's bifurcation, or a switch of the global minimum to another branch.
fn switch_between(
    kern: Kernels,
    chain: &Chain,
    rows: &[Row],
    dxs: &[f64],
    dy: f64,
    i: usize,
) -> Result<Option<Event>> {
    let (p, r) = (&rows[i - 1], &rows[i]);
    if p.label == STRAIGHT && r.label != STRAIGHT {
        if !is_straight_chain(chain) {
            return Ok(None);
        }
        let Some(m1) = lowest_mode(chain) else {
            return Ok(None);
        };
        let sg = if r.label.ends_with('-') { -1.0 } else { 1.0 };
        return Ok(Some(bifurcation_event(kern, chain, &m1, sg, i, &r.q)?));
    }
    if p.label == STRAIGHT {
        return Ok(None);
    }
    let (d0, d1) = (dxs[i - 1], dxs[i]);
    let reached = follow_to(kern, chain, (&p.q, p.f), d0, d1, dy)?;
    if let Some((q, _)) = &reached {
        if max_abs_diff(q, &r.q) < SAME_MINIMUM {
            return Ok(None);
        }
    }
    if let Some(ev) = locate_switch(kern, chain, p, r, d0, d1, dy, i)? {
        return Ok(Some(ev));
    }
    // not bracketed (a branch the grid missed at one sample): at the sample
    Ok(Some(Event {
        kind: jump_kind(reached.is_some()),
        index: i,
        dx: d1,
        axial_load: -p.f.x,
        stiffness_before: p.stiffness,
        stiffness_after: r.stiffness,
        angles_before: p.q.clone(),
        angles_after: r.q.clone(),
        label_before: p.label.clone(),
        label_after: r.label.clone(),
    }))
}

/// The `global` curve of the sweep: its rows and events (unsorted).
pub(crate) fn follow_global(kern: Kernels, chain: &Chain, sweep: Sweep<'_>) -> Followed {
    let Sweep { dxs, dy, opts, .. } = sweep;
    let rows = global_minima(chain, dxs, dy, opts)?;
    let token = crate::cancel::current();
    let jumps: Vec<Result<Option<Event>>> = (1..rows.len())
        .into_par_iter()
        .map(|i| {
            with_token(&token, || {
                crate::cancel::check()?;
                switch_between(kern, chain, &rows, dxs, dy, i)
            })
        })
        .collect();
    let mut events = Vec::new();
    for j in jumps {
        if let Some(e) = j? {
            events.push(e);
        }
    }
    // the stable stretches between events, for the limit points and knees
    let mut nodes = Vec::with_capacity(rows.len());
    let mut seg = 0;
    for (i, r) in rows.iter().enumerate() {
        if events.iter().any(|e| e.index == i) {
            seg += 1;
        }
        if r.stable {
            let state = (r.q.clone(), r.f);
            let p = if r.label == STRAIGHT {
                BranchPoint::straight(dxs[i], state, None)
            } else {
                branch_point(kern, chain, dxs[i], state, None, true)?
            };
            nodes.push((seg, p));
        } else {
            seg += 1;
        }
    }
    events.extend(branch_events(kern, chain, &nodes, sweep)?);
    Ok((rows, events))
}
