//! The `stable` force-deflection curve (docs/theory.md §4-5): continuation of the stable
//! branch from the unloaded shape (`q0`, `F = 0` at `dx = 0`), written once for any
//! [`Kernels`] (O(n) per step with [`super::kernels::Bordered`]).
//!
//! - **Following.** KKT-tangent predictor and Newton corrector ([`super::continuation`]),
//!   substeps of at most `hmax * sum L`, halved down to `hmin * sum L`. A substep is accepted
//!   when the corrector stays on the predicted branch and the new state is a strict minimum
//!   (every eigenvalue of `Z^T H Z` above `INERTIA_TOL * tscale`).
//! - **Losing stability.** When no substep down to `hmin` is accepted, the branch ends (a
//!   fold: `snap`) or goes on unstable (an eigenvalue crosses zero: `buckling`; the corrector
//!   converged on the branch but not to a minimum). At fixed `dy` the end of the stable branch
//!   is located by bisection to [`BISECT_TOL`]` sum L` with the same acceptance test, and the
//!   state jumps: from the last stable state perturbed by `±JUMP_KICK` along the critical
//!   direction (and unperturbed) the energy is minimised on the constraint at the next
//!   deflection; the lowest-energy stable result wins (symmetric twins: the larger first
//!   angle).
//! - **Leaving the straight shape.** A straight chain leaves along its lowest buckling mode
//!   (`bifurcation`, [`super::straight::leave`]).
//! - **Limit points and knees** of the followed segments are located afterwards on the
//!   continuous branches ([`super::events::branch_events`]).

use nalgebra::Vector2;

use super::continuation::{predict, Prediction};
use super::curve::{CurveOptions, Followed, Row, Sweep};
use super::events::{branch_events, branch_point, jump_kind, BranchPoint, Event};
use super::grid::{resolve_grid, solve_equilibria, GridOptions};
use super::kernels::{Kernels, Settled, State, Tangent, DESCENT_ITERATIONS};
use super::straight::{
    bifurcation_event, is_straight_chain, is_straight_state, leave, lowest_mode, STRAIGHT,
};
use crate::buckling::Mode;
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::energy;
use crate::norms::max_entry;
use crate::shape::equilibrium_label;

/// The end of a stable branch is located to this (times `sum L`).
pub(crate) const BISECT_TOL: f64 = 1e-12;

/// Most bisection steps (far more than `log2(hmin / BISECT_TOL)`).
const BISECT_STEPS: usize = 80;

/// Size of the kick along the critical direction from which a jump starts (radians, on a
/// unit direction).
const JUMP_KICK: f64 = 0.02;

/// Energies within this of the lowest (times `max k`) are ties between symmetric twins.
const TWIN_TIE: f64 = 1e-9;

/// Largest chain whose jumps fall back on the grid search when no descent finds a minimum.
const GRID_FALLBACK_MAX_N: usize = 6;

/// Substeps end when the target is reached to `1e-15` of the chain's scale: relative, so that
/// a chain of any length unit (1e-20 .. 1e20) reaches each requested deflection.
fn reached_tol(sum_l: f64, d: f64, dy: f64) -> f64 {
    1e-15 * sum_l.max(d.abs()).max(dy.abs())
}

/// The continuation lost the stable branch (no step size or jump target worked).
fn no_conv(what: String) -> Error {
    Error::breakdown("stable continuation", what)
}

/// A state of the followed branch at `(d, dy)`, with its tangent once it has been asked for.
#[derive(Clone)]
struct Here {
    q: Vec<f64>,
    f: Vector2<f64>,
    d: f64,
    dy: f64,
    tangent: Option<Option<Tangent>>,
    /// The fall rate, where it came with the tangent.
    rate: Option<f64>,
}

impl Here {
    fn new((q, f): State, d: f64, dy: f64) -> Self {
        Here {
            q,
            f,
            d,
            dy,
            tangent: None,
            rate: None,
        }
    }

    fn tangent(&mut self, kern: Kernels, chain: &Chain) -> Result<Option<&Tangent>> {
        if self.tangent.is_none() {
            self.tangent = Some(kern.tangent(chain, &self.q, self.f)?);
        }
        Ok(self.tangent.as_ref().and_then(Option::as_ref))
    }

    /// The tangent prediction over the target step `dt`.
    fn predict(&mut self, kern: Kernels, chain: &Chain, dt: Vector2<f64>) -> Result<Prediction> {
        self.tangent(kern, chain)?;
        let tangent = self.tangent.as_ref().and_then(Option::as_ref);
        Ok(predict(tangent, &self.q, self.f, dt))
    }

    /// Label and tangent stiffness, and the state as a branch point (without its tangent: a
    /// curve keeps every branch point until its events are located, and the few searches
    /// that start from one recompute it).
    fn examine(&mut self, kern: Kernels, chain: &Chain) -> Result<(String, BranchPoint)> {
        let label = equilibrium_label(chain.lengths(), &self.q);
        let state = (self.q.clone(), self.f);
        if label == STRAIGHT {
            return Ok((label, BranchPoint::straight(self.d, state, None)));
        }
        let mut p = match (&self.tangent, self.rate) {
            (Some(t), Some(s)) => BranchPoint {
                d: self.d,
                k: t.as_ref().map_or(f64::NAN, Tangent::stiffness),
                s,
                q: state.0,
                f: state.1,
                tangent: None,
            },
            _ => {
                let known = self.tangent.take();
                let p = branch_point(kern, chain, self.d, state, known, true)?;
                self.rate = Some(p.s);
                self.tangent = Some(p.tangent.clone());
                p
            }
        };
        p.tangent = None;
        Ok((label, p))
    }
}

/// Lowest-energy state; ties (symmetric twins, `TWIN_TIE max k`) go to the larger first
/// angle.
fn pick_lowest(chain: &Chain, results: Vec<State>) -> Option<State> {
    let en: Vec<f64> = results.iter().map(|(q, _)| energy(chain, q)).collect();
    let emin = en.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let kmax = max_entry(chain.stiffness());
    let tie = emin + TWIN_TIE * kmax.max(1e-300);
    let mut best: Option<State> = None;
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

struct Stable<'a> {
    kern: Kernels,
    chain: &'a Chain,
    opts: CurveOptions,
    /// The unloaded tip.
    tip0: Vector2<f64>,
    st: Here,
    events: Vec<Event>,
    mode1: Option<Mode>,
    straight0: bool,
    /// States of the followed stable branches: `(segment, state)`; a jump or the bifurcation
    /// starts a new segment.
    nodes: Vec<(usize, BranchPoint)>,
    seg: usize,
}

impl Stable<'_> {
    /// The tip target of the deflection `(d, dy)`.
    fn target(&self, d: f64, dy: f64) -> Vector2<f64> {
        self.tip0 + Vector2::new(-d, dy)
    }

    fn is_straight(&self, s: &Here) -> bool {
        self.straight0 && is_straight_state(self.chain, &s.q)
    }

    /// One predictor-corrector substep to `(d, dy)`: `Ok(true)` when accepted (the state
    /// moves), `Ok(false)` otherwise; `on_branch` tells whether the corrector stayed on the
    /// branch (so that a refusal means the branch goes on unstable).
    fn advance(&mut self, d: f64, dy: f64, on_branch: &mut bool) -> Result<bool> {
        let (kern, c) = (self.kern, self.chain);
        let (t0, t1) = (self.target(self.st.d, self.st.dy), self.target(d, dy));
        let p = self.st.predict(kern, c, t1 - t0)?;
        let from = self.st.tangent.as_ref().and_then(Option::as_ref);
        match kern.settle(c, t1, (&p, from))? {
            Settled::Lost => {
                *on_branch = false;
                Ok(false)
            }
            Settled::Unstable => {
                *on_branch = true;
                Ok(false)
            }
            Settled::Stable(state, tangent) => {
                *on_branch = true;
                let mut st = Here::new(state, d, dy);
                st.rate = Some(tangent.as_ref().map_or(f64::NAN, |t| t.1));
                st.tangent = Some(tangent.map(|t| t.0));
                self.st = st;
                Ok(true)
            }
        }
    }

    /// Bisection on `[st.d, bad]` (fixed `dy`) for the end of the stable branch: the state
    /// moves to the last deflection an accepted substep reaches, to `BISECT_TOL sum L`.
    fn bisect(&mut self, bad: f64, dy: f64) -> Result<()> {
        let tol = BISECT_TOL * self.chain.total_length();
        let mut hi = bad;
        let mut on_branch = false;
        for _ in 0..BISECT_STEPS {
            crate::cancel::check()?;
            if hi - self.st.d <= tol {
                break;
            }
            let mid = 0.5 * (self.st.d + hi);
            if !self.advance(mid, dy, &mut on_branch)? {
                hi = mid;
            }
        }
        Ok(())
    }

    /// The stable state at `(d, dy)` the chain jumps to from `prev` (see the module
    /// documentation); `None` when none is found.
    fn jump(&self, prev: &Here, d: f64, dy: f64) -> Result<Option<Here>> {
        let (kern, c) = (self.kern, self.chain);
        let tgt = self.target(d, dy);
        let (_, _, v) = kern.classify(c, &prev.q, prev.f)?;
        let mut starts = Vec::new();
        if v.iter().any(|&x| x != 0.0) {
            for sg in [1.0, -1.0] {
                starts.push(
                    prev.q
                        .iter()
                        .zip(&v)
                        .map(|(q, w)| q + sg * JUMP_KICK * w)
                        .collect::<Vec<f64>>(),
                );
            }
        }
        starts.push(prev.q.clone());
        let mut results = Vec::new();
        for q in &starts {
            if let Some(r) = kern.constrained_min(c, tgt, q, DESCENT_ITERATIONS)? {
                results.push(r);
            }
        }
        if results.is_empty() && c.n() <= GRID_FALLBACK_MAX_N {
            if let Ok(grid) = resolve_grid(c, &GridOptions::default()) {
                for (q, f) in solve_equilibria(c, tgt, grid.as_ref())? {
                    if kern.is_min(c, &q, f)? {
                        results.push((q, f));
                    }
                }
            }
        }
        Ok(pick_lowest(c, results).map(|s| Here::new(s, d, dy)))
    }

    /// The straight state leaves (or keeps) the straight shape at `(d, dy)`.
    fn leave_straight(&mut self, d: f64, dy: f64, index: usize) -> Result<()> {
        let (kern, c) = (self.kern, self.chain);
        if self.mode1.is_none() {
            self.mode1 = lowest_mode(c);
        }
        let m1 = self
            .mode1
            .as_ref()
            .ok_or_else(|| no_conv("no buckling mode of the straight chain".into()))?;
        let (new, side) = leave(kern, c, m1, d, self.target(d, dy))?
            .ok_or_else(|| no_conv(format!("could not leave the straight shape at dx={d}")))?;
        let new = Here::new(new, d, dy);
        if !self.is_straight(&new) {
            let ev = bifurcation_event(kern, c, m1, side, index, &new.q)?;
            self.events.push(ev);
            self.seg += 1;
        }
        self.st = new;
        Ok(())
    }

    /// No substep towards `(dn, dy_n)` down to `hmin` was accepted: locate the end of the
    /// stable branch (at fixed `dy`), jump to another stable branch just past it (not past
    /// the requested `d`), record `buckling` or `snap` and start a new segment.
    fn lose_stability(
        &mut self,
        d: f64,
        dn: f64,
        dy_n: f64,
        on_branch: bool,
        index: usize,
    ) -> Result<()> {
        let (kern, c) = (self.kern, self.chain);
        let hmin = self.opts.hmin * c.total_length();
        let fixed_dy = dy_n == self.st.dy;
        if fixed_dy {
            self.bisect(dn, dy_n)?;
        }
        let dstar = self.st.d;
        let mut dj = if fixed_dy { (dstar + hmin).min(d) } else { dn };
        if dj <= dstar {
            dj = dstar + hmin;
        }
        let mut prev = self.st.clone();
        let (lb, before) = prev.examine(kern, c)?;
        let new = self
            .jump(&prev, dj, dy_n)?
            .ok_or_else(|| no_conv(format!("no stable equilibrium found near dx={dj}")))?;
        self.st = new;
        let (la, after) = self.st.examine(kern, c)?;
        self.events.push(Event {
            kind: jump_kind(on_branch),
            index,
            dx: dstar,
            axial_load: -prev.f.x,
            stiffness_before: before.k,
            stiffness_after: after.k,
            angles_before: prev.q,
            angles_after: self.st.q.clone(),
            label_before: lb,
            label_after: la,
        });
        self.nodes.push((self.seg, before));
        self.seg += 1;
        self.nodes.push((self.seg, after));
        Ok(())
    }

    /// Follows the stable branch to `(d, dy)`, the curve point `index`.
    fn step_to(&mut self, d: f64, dy: f64, index: usize) -> Result<()> {
        let sum_l = self.chain.total_length();
        let hmax = self.opts.hmax * sum_l;
        let hmin = self.opts.hmin * sum_l;
        let tol = reached_tol(sum_l, d, dy);
        loop {
            crate::cancel::check()?;
            if (d - self.st.d).abs() <= tol && (dy - self.st.dy).abs() <= tol {
                return Ok(());
            }
            let (hx, hy) = (d - self.st.d, dy - self.st.dy);
            let mut frac = 1.0;
            if hx.abs() > hmax || hy.abs() > hmax {
                frac = hmax / hx.abs().max(hy.abs());
            }
            loop {
                crate::cancel::check()?;
                let (dn, dy_n) = (self.st.d + frac * hx, self.st.dy + frac * hy);
                if self.is_straight(&self.st) {
                    self.leave_straight(dn, dy_n, index)?;
                    break;
                }
                let mut on_branch = false;
                if self.advance(dn, dy_n, &mut on_branch)? {
                    break;
                }
                if (frac * hx).abs() > hmin || (frac * hy).abs() > hmin {
                    frac *= 0.5;
                    continue;
                }
                self.lose_stability(d, dn, dy_n, on_branch, index)?;
                break;
            }
        }
    }
}

/// The `stable` curve of the sweep: its rows and events (unsorted).
pub(crate) fn follow_stable(kern: Kernels, chain: &Chain, sweep: Sweep<'_>) -> Followed {
    let Sweep { dxs, dy, opts, .. } = sweep;
    let mut s = Stable {
        kern,
        chain,
        opts: *opts,
        tip0: sweep.tip0,
        st: Here::new(
            (chain.initial_angles().to_vec(), Vector2::zeros()),
            0.0,
            0.0,
        ),
        events: Vec::new(),
        mode1: None,
        straight0: is_straight_chain(chain),
        nodes: Vec::new(),
        seg: 0,
    };
    // the rows are the branch points at the samples: their angles move to the rows once the
    // events are located
    let mut rows = Vec::with_capacity(dxs.len());
    for (i, &d) in dxs.iter().enumerate() {
        s.step_to(d, dy, i)?;
        let (label, node) = s.st.examine(kern, chain)?;
        rows.push((s.nodes.len(), label, node.k));
        s.nodes.push((s.seg, node));
    }
    let mut events = s.events;
    events.extend(branch_events(kern, chain, &s.nodes, sweep)?);
    let rows = rows
        .into_iter()
        .map(|(at, label, stiffness)| {
            let p = &mut s.nodes[at].1;
            Row {
                q: std::mem::take(&mut p.q),
                f: p.f,
                label,
                stiffness,
                stable: true,
            }
        })
        .collect();
    Ok((rows, events))
}
