//! Force-deflection curves: displacement sweeps `dx_0 < dx_1 < ...` at fixed `dy` (docs/theory.md §4-5).
//!
//! `Stable`: continuation from the unloaded shape (`q0`, `F = 0` at `dx = 0`), KKT-tangent
//! predictor and Newton corrector, substeps of at most `hmax * sum L`, halved down to
//! `hmin * sum L`. A substep is accepted when Newton converges close to the prediction and the
//! new state is a strict minimum (`Z^T H Z` positive definite). When no substep can be
//! accepted (a fold, or an eigenvalue crossing zero) the state jumps: from the last stable
//! state perturbed by `±0.02` along the critical direction `Z w` (and unperturbed), the energy
//! is minimised on the constraint; the lowest-energy stable result wins (symmetric twins: the
//! larger first angle), and a `buckling` or `snap` event is recorded. A straight chain
//! (`q0[1..] == 0`, rotated or not) leaves the straight shape along its lowest buckling mode
//! on the `+` side (`bifurcation`, see [`super::straight`]).
//!
//! `Global`: the lowest-energy equilibrium of the grid search at each `dx` (`n <= 6`). Where
//! continuation from one sample does not reach the next, the global minimum has switched
//! branches between them: the switch is located where the energies of the two continuous
//! branches cross (Illinois on `E_new(d) - E_old(d)`, each branch followed by continuation;
//! a branch that ends counts as infinitely high), so the event does not depend on the
//! sampling.

use nalgebra::Vector2;
use rayon::prelude::*;

use super::descent::constrained_min;
use super::events::{jump_kind, segment_events, BranchPoint, Event, EventKind};
use super::grid::{resolve_grid, solve_equilibria, GridOptions};
use super::straight::{
    bifurcation_load, initial_slope, is_straight_chain, is_straight_state, lowest_mode, seed,
};
use super::{check_finite, check_reach, kkt, reduced, target, Kind};
use crate::buckling::Mode;
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::{energy, tip};

use crate::shape::equilibrium_label;

/// Which equilibrium a curve follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Follow {
    Stable,
    Global,
}

impl Follow {
    /// Parses `"stable"` / `"global"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "stable" => Ok(Follow::Stable),
            "global" => Ok(Follow::Global),
            _ => Err(Error::invalid(
                "follow",
                None,
                format!("must be \"stable\" or \"global\", got {s:?}"),
            )),
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Follow::Stable => "stable",
            Follow::Global => "global",
        }
    }
}

/// Tunables of curves and their events (lengths relative to `sum L`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveOptions {
    /// Grid of the `Global` policy and of the last-resort search of a jump (`n <= 6`).
    pub grid: GridOptions,
    /// Quasi-buckling: the stiffness falls by at least this factor ...
    pub quasi_ratio: f64,
    /// ... within this dx window (times `sum L`).
    pub quasi_window: f64,
    /// Largest continuation substep (times `sum L`).
    pub hmax: f64,
    /// Smallest substep before a jump is declared (times `sum L`).
    pub hmin: f64,
}

impl Default for CurveOptions {
    fn default() -> Self {
        CurveOptions {
            grid: GridOptions::default(),
            quasi_ratio: 5.0,
            quasi_window: 0.05,
            hmax: 0.01,
            hmin: 1e-5,
        }
    }
}

/// One point of a curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub dx: f64,
    pub dy: f64,
    pub f: Vector2<f64>,
    pub energy: f64,
    pub q: Vec<f64>,
    pub stable: bool,
    pub label: String,
    /// Tangent stiffness `d axial_load / d dx` from the KKT sensitivities (`inf` for a
    /// straight state, NaN where the KKT matrix is singular).
    pub stiffness: f64,
}

/// A force-deflection curve and its events (sorted by index).
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub points: Vec<CurvePoint>,
    pub events: Vec<Event>,
    pub follow: Follow,
}

fn curve_stiffness(chain: &Chain, q: &[f64], f: Vector2<f64>, label: &str) -> Result<f64> {
    if label == "straight" {
        return Ok(f64::INFINITY);
    }
    Ok(kkt::kkt_stiffness(chain, q, f)?[(0, 0)])
}

#[derive(Clone)]
struct State {
    q: Vec<f64>,
    f: Vector2<f64>,
    d: f64,
}

struct Row {
    q: Vec<f64>,
    f: Vector2<f64>,
    label: String,
    stiffness: f64,
    stable: bool,
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// Lowest-energy state; ties (symmetric twins, `1e-9 max k`) go to the larger first angle.
fn pick_lowest(chain: &Chain, results: Vec<(Vec<f64>, Vector2<f64>)>) -> (Vec<f64>, Vector2<f64>) {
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
    // results is non-empty at every call site; emin is then attained
    best.unwrap_or_else(|| (chain.initial_angles().to_vec(), Vector2::zeros()))
}

struct Stable<'a> {
    chain: &'a Chain,
    opts: CurveOptions,
    st: State,
    cur_dy: f64,
    events: Vec<Event>,
    mode1: Option<Mode>,
    straight0: bool,
    /// States of the followed stable branches: `(segment, state)`; a jump or the bifurcation
    /// starts a new segment.
    nodes: Vec<(usize, BranchPoint)>,
    seg: usize,
}

fn branch_point(chain: &Chain, d: f64, q: &[f64], f: Vector2<f64>) -> Result<BranchPoint> {
    let label = equilibrium_label(chain.lengths(), q);
    Ok(BranchPoint {
        d,
        k: curve_stiffness(chain, q, f, &label)?,
        q: q.to_vec(),
        f,
        label,
    })
}

/// The bifurcation event of a straight chain: at dx = 0, `axial_load = P_c cos alpha`,
/// `stiffness_after` the initial post-buckling slope of the side `sg` taken.
fn bifurcation_event(
    chain: &Chain,
    m: &Mode,
    sg: f64,
    index: usize,
    after: &[f64],
) -> Result<Event> {
    Ok(Event {
        kind: EventKind::Bifurcation,
        index,
        dx: 0.0,
        axial_load: bifurcation_load(chain, m),
        stiffness_before: f64::INFINITY,
        stiffness_after: initial_slope(chain, m, sg)?,
        q_before: chain.initial_angles().to_vec(),
        q_after: after.to_vec(),
        label_before: "straight".into(),
        label_after: equilibrium_label(chain.lengths(), after),
    })
}

impl Stable<'_> {
    fn node(&mut self, s: &State) -> Result<()> {
        let p = branch_point(self.chain, s.d, &s.q, s.f)?;
        self.nodes.push((self.seg, p));
        Ok(())
    }

    fn is_straight(&self, s: &State) -> bool {
        self.straight0 && is_straight_state(self.chain, &s.q)
    }

    fn jump(&self, prev: &State, d: f64, ddy: f64) -> Result<Option<State>> {
        let c = self.chain;
        let tgt = target(c, d, ddy);
        let (_, _, v) = reduced::classify(c, &prev.q, prev.f)?;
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
        let mut results: Vec<(Vec<f64>, Vector2<f64>)> = Vec::new();
        for q in &starts {
            if let Some(r) = constrained_min(c, tgt, q, 400)? {
                results.push(r);
            }
        }
        if results.is_empty() && c.n() <= 6 {
            if let Ok(grid) = resolve_grid(c, &GridOptions::default()) {
                for (q, f) in solve_equilibria(c, tgt, grid.as_ref())? {
                    if reduced::classify(c, &q, f)?.0 == Kind::Min {
                        results.push((q, f));
                    }
                }
            }
        }
        if results.is_empty() {
            return Ok(None);
        }
        let (q, f) = pick_lowest(c, results);
        Ok(Some(State { q, f, d }))
    }

    /// Bisection on `[st.d, bad]` (fixed `dy`) for the end of the stable branch: the state
    /// moves to the last deflection where a KKT-tangent predictor and Newton corrector reach
    /// a strict minimum close to the prediction, to `1e-12 sum L`.
    fn bisect(&mut self, bad: f64, dy: f64) -> Result<()> {
        let c = self.chain;
        let n = c.n();
        let tol = 1e-12 * c.total_length();
        let mut hi = bad;
        for _ in 0..80 {
            crate::cancel::check()?;
            if hi - self.st.d <= tol {
                break;
            }
            let mid = 0.5 * (self.st.d + hi);
            let t0 = target(c, self.st.d, dy);
            let dt = target(c, mid, dy) - t0;
            let (qp, fp, tmax) = match kkt::sensitivities(c, &self.st.q, self.st.f)? {
                Some((dq, df)) => {
                    let tq = &dq * dt;
                    let qp: Vec<f64> = (0..n).map(|i| self.st.q[i] + tq[i]).collect();
                    let tmax = tq.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                    (qp, self.st.f + df * dt, tmax)
                }
                None => (self.st.q.clone(), self.st.f, 0.0),
            };
            let mut ok = None;
            if let Some((qn, fnew)) = kkt::newton(c, target(c, mid, dy), &qp, fp, 30)? {
                if max_abs_diff(&qn, &qp) <= 0.1 + 2.0 * tmax && reduced::is_min(c, &qn, fnew)? {
                    ok = Some((qn, fnew));
                }
            }
            match ok {
                Some((q, f)) => self.st = State { q, f, d: mid },
                None => hi = mid,
            }
        }
        Ok(())
    }

    fn no_conv(what: String) -> Error {
        Error::NoConvergence {
            method: "stable continuation",
            iterations: 0,
            residual: f64::NAN,
            hint: what,
        }
    }

    fn step_to(&mut self, d: f64, ddy: f64, index: usize) -> Result<()> {
        let c = self.chain;
        let n = c.n();
        let sum_l = c.total_length();
        let hmax = self.opts.hmax * sum_l;
        let hmin = self.opts.hmin * sum_l;
        let tol = reached_tol(sum_l, d, ddy);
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
                let dn = self.st.d + frac * h_full;
                let dyn_ = self.cur_dy + frac * hy;
                let tgt = target(c, dn, dyn_);
                if self.is_straight(&self.st) {
                    if self.mode1.is_none() {
                        self.mode1 = lowest_mode(c);
                    }
                    let m1 = self.mode1.clone().ok_or_else(|| {
                        Self::no_conv("no buckling mode of the straight chain".into())
                    })?;
                    // the + side of the lowest mode; the - side where + gives no stable state
                    let mut new = None;
                    let mut side = 1.0;
                    for sg in [1.0, -1.0] {
                        let (qg, fg) = seed(c, &m1, sg, dn);
                        let mut cand = kkt::newton(c, tgt, &qg, fg, 60)?;
                        if let Some((q, f)) = &cand {
                            if reduced::classify(c, q, *f)?.0 != Kind::Min {
                                cand = None;
                            }
                        }
                        if cand.is_none() && dn > 0.0 {
                            cand = constrained_min(c, tgt, &qg, 400)?;
                        }
                        if let Some((q, f)) = cand {
                            new = Some(State { q, f, d: dn });
                            side = sg;
                            break;
                        }
                    }
                    let new = new.ok_or_else(|| {
                        Self::no_conv(format!("could not leave the straight shape at dx={dn}"))
                    })?;
                    if !self.is_straight(&new) {
                        self.events
                            .push(bifurcation_event(c, &m1, side, index, &new.q)?);
                    }
                    let left = !self.is_straight(&new);
                    self.st = new;
                    self.cur_dy = dyn_;
                    if left {
                        self.seg += 1;
                    }
                    break;
                }
                // predictor from the KKT tangent
                let t0 = target(c, self.st.d, self.cur_dy);
                let dt = tgt - t0;
                let (qp, fp, tmax) = match kkt::sensitivities(c, &self.st.q, self.st.f)? {
                    Some((dq, df)) => {
                        let tq = &dq * dt;
                        let qp: Vec<f64> = (0..n).map(|i| self.st.q[i] + tq[i]).collect();
                        let tmax = tq.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                        (qp, self.st.f + df * dt, tmax)
                    }
                    None => (self.st.q.clone(), self.st.f, 0.0),
                };
                let mut good = None;
                let mut branch_continues = false;
                if let Some((qn, fnew)) = kkt::newton(c, tgt, &qp, fp, 30)? {
                    if max_abs_diff(&qn, &qp) <= 0.1 + 2.0 * tmax {
                        branch_continues = true;
                        if reduced::is_min(c, &qn, fnew)? {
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
                // stability lost (fold or bifurcation) within hmin: locate the critical point
                // on the branch by bisection (the last state that Newton reaches close to the
                // prediction and that is a strict minimum), then jump
                if hy == 0.0 {
                    self.bisect(dn, dyn_)?;
                }
                let dstar = self.st.d;
                let mut dj = if hy == 0.0 { (dstar + hmin).min(d) } else { dn };
                if dj <= dstar {
                    dj = dstar + hmin;
                }
                let lb = equilibrium_label(c.lengths(), &self.st.q);
                let sb = curve_stiffness(c, &self.st.q, self.st.f, &lb)?;
                let prev = self.st.clone();
                let new = self.jump(&prev, dj, dyn_)?.ok_or_else(|| {
                    Self::no_conv(format!("no stable equilibrium found near dx={dj}"))
                })?;
                self.node(&prev)?;
                self.seg += 1;
                let la = equilibrium_label(c.lengths(), &new.q);
                self.events.push(Event {
                    kind: jump_kind(branch_continues),
                    index,
                    dx: dstar,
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
                let st = self.st.clone();
                self.node(&st)?;
                break;
            }
        }
    }
}

fn follow_stable(
    chain: &Chain,
    dxs: &[f64],
    dy: f64,
    opts: &CurveOptions,
) -> Result<(Vec<Row>, Vec<Event>)> {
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
        straight0: is_straight_chain(chain),
        nodes: Vec::new(),
        seg: 0,
    };
    let mut rows = Vec::with_capacity(dxs.len());
    for (i, &d) in dxs.iter().enumerate() {
        s.step_to(d, dy, i)?;
        let st = s.st.clone();
        s.node(&st)?;
        let label = equilibrium_label(chain.lengths(), &s.st.q);
        let stiffness = curve_stiffness(chain, &s.st.q, s.st.f, &label)?;
        rows.push(Row {
            q: s.st.q.clone(),
            f: s.st.f,
            label,
            stiffness,
            stable: true,
        });
    }
    let mut events = s.events;
    events.extend(branch_events(chain, &s.nodes, dxs, dy, opts)?);
    Ok((rows, events))
}

/// The stable branch through `node`, evaluated at `d` (fixed `dy`) by continuation.
fn eval_branch(
    chain: &Chain,
    nodes: &[BranchPoint],
    d: f64,
    dy: f64,
    hmax: f64,
) -> Result<Option<BranchPoint>> {
    let Some(start) = nodes
        .iter()
        .min_by(|a, b| (a.d - d).abs().total_cmp(&(b.d - d).abs()))
    else {
        return Ok(None);
    };
    let t0 = target(chain, start.d, dy);
    let t1 = target(chain, d, dy);
    let hmin = 1e-9 * chain.total_length();
    let Some((q, f)) = kkt::trace(chain, &start.q, start.f, t0, t1, hmax, hmin)? else {
        return Ok(None);
    };
    if !reduced::is_min(chain, &q, f)? {
        return Ok(None);
    }
    Ok(Some(branch_point(chain, d, &q, f)?))
}

/// Limit points and quasi-buckling events of the followed stable branches `(segment,
/// state)` (straight states skipped), located on the continuous branches; `index` is the
/// first sample at or after the event.
fn branch_events(
    chain: &Chain,
    nodes: &[(usize, BranchPoint)],
    dxs: &[f64],
    dy: f64,
    opts: &CurveOptions,
) -> Result<Vec<Event>> {
    let sum_l = chain.total_length();
    let mut out = Vec::new();
    let mut i = 0;
    while i < nodes.len() {
        let seg = nodes[i].0;
        let mut j = i;
        while j < nodes.len() && nodes[j].0 == seg {
            j += 1;
        }
        let mut pts: Vec<BranchPoint> = nodes[i..j]
            .iter()
            .filter(|(_, p)| p.label != "straight" && p.k.is_finite())
            .map(|(_, p)| p.clone())
            .collect();
        pts.sort_by(|a, b| a.d.total_cmp(&b.d));
        pts.dedup_by(|a, b| (a.d - b.d).abs() <= 1e-15 * sum_l);
        i = j;
        if pts.len() < 2 {
            continue;
        }
        let hmax = opts.hmax * sum_l;
        let eval = |d: f64| eval_branch(chain, &pts, d, dy, hmax);
        let evs = segment_events(
            &pts,
            &eval,
            opts.quasi_window * sum_l,
            opts.quasi_ratio,
            1e-4 * sum_l,
            1e-10 * sum_l,
        )?;
        out.extend(evs);
    }
    for e in out.iter_mut() {
        e.index = dxs
            .iter()
            .position(|&d| d >= e.dx - 1e-12 * sum_l)
            .unwrap_or(dxs.len() - 1);
    }
    Ok(out)
}

/// The branch through `(q, F)` at `d0`, followed by continuation to `d1` (fixed `dy`);
/// `None` where it cannot be followed (it ends at a fold before `d1`).
fn follow_to(
    chain: &Chain,
    q: &[f64],
    f: Vector2<f64>,
    d0: f64,
    d1: f64,
    dy: f64,
) -> Result<Option<(Vec<f64>, Vector2<f64>)>> {
    let sum_l = chain.total_length();
    let (t0, t1) = (target(chain, d0, dy), target(chain, d1, dy));
    kkt::trace(chain, q, f, t0, t1, 0.01 * sum_l, 1e-9 * sum_l)
}

/// Runs `f` with the caller's cancellation token installed (tasks of a thread pool).
fn with_token<R>(token: &Option<crate::cancel::Token>, f: impl FnOnce() -> R) -> R {
    match token {
        Some(t) => crate::cancel::scope(t, f),
        None => f(),
    }
}

/// Where the global minimum switches from the branch of `p` (at `d0`) to the branch of `r`
/// (at `d1 > d0`): the root of `h(d) = E_r(d) - E_p(d)` (each branch followed by
/// continuation; `h = +inf` where the new branch does not exist yet, `h <= 0` where the old
/// one has ended) by the Illinois method to `1e-12 sum L`. `None` when the samples do not
/// bracket a switch (then the event stays at the sample).
fn locate_switch(
    chain: &Chain,
    p: &Row,
    r: &Row,
    d0: f64,
    d1: f64,
    dy: f64,
    index: usize,
) -> Result<Option<Event>> {
    let old = |d: f64| follow_to(chain, &p.q, p.f, d0, d, dy);
    let new = |d: f64| follow_to(chain, &r.q, r.f, d1, d, dy);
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
    let tol = 1e-12 * chain.total_length();
    let (lo, hi) = super::events::illinois_bracket(&h, d0, d1, ha, hb, tol)?;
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
        stiffness_before: curve_stiffness(chain, &before.0, before.1, &lb)?,
        stiffness_after: curve_stiffness(chain, &after.0, after.1, &la)?,
        q_before: before.0,
        q_after: after.0,
        label_before: lb,
        label_after: la,
    }))
}

fn follow_global(
    chain: &Chain,
    dxs: &[f64],
    dy: f64,
    opts: &CurveOptions,
) -> Result<(Vec<Row>, Vec<Event>)> {
    let grid = resolve_grid(chain, &opts.grid)?;
    let token = crate::cancel::current();
    let found: Vec<Result<super::Equilibrium>> = dxs
        .par_iter()
        .map(|&d| {
            with_token(&token, || {
                crate::cancel::check()?;
                let t = target(chain, d, dy);
                let eqs = super::grid::finish(chain, solve_equilibria(chain, t, grid.as_ref())?)?;
                eqs.into_iter().next().ok_or_else(|| Error::NoConvergence {
                    method: "grid search",
                    iterations: 0,
                    residual: f64::NAN,
                    hint: format!("no equilibrium found at dx={d}"),
                })
            })
        })
        .collect();
    let mut rows = Vec::with_capacity(dxs.len());
    for e in found {
        let e = e?;
        let stiffness = if e.label == "straight" {
            f64::INFINITY
        } else {
            e.tip_stiffness[(0, 0)]
        };
        let stable = e.stable();
        rows.push(Row {
            q: e.q,
            f: e.f,
            label: e.label,
            stiffness,
            stable,
        });
    }
    let mode1 = if is_straight_chain(chain) {
        lowest_mode(chain)
    } else {
        None
    };
    let jumps: Vec<Result<Option<Event>>> = (0..rows.len())
        .into_par_iter()
        .map(|i| {
            with_token(&token, || -> Result<Option<Event>> {
                crate::cancel::check()?;
                if i == 0 {
                    return Ok(None);
                }
                let (p, r) = (&rows[i - 1], &rows[i]);
                if p.label == "straight" && r.label != "straight" {
                    let Some(m1) = &mode1 else {
                        return Ok(None);
                    };
                    let sg = if r.label.ends_with('-') { -1.0 } else { 1.0 };
                    return Ok(Some(bifurcation_event(chain, m1, sg, i, &r.q)?));
                }
                if p.label == "straight" {
                    return Ok(None);
                }
                let (d0, d1) = (dxs[i - 1], dxs[i]);
                let reached = follow_to(chain, &p.q, p.f, d0, d1, dy)?;
                if let Some((q, _)) = &reached {
                    if max_abs_diff(q, &r.q) < 1e-6 {
                        return Ok(None);
                    }
                }
                if let Some(ev) = locate_switch(chain, p, r, d0, d1, dy, i)? {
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
                    q_before: p.q.clone(),
                    q_after: r.q.clone(),
                    label_before: p.label.clone(),
                    label_after: r.label.clone(),
                }))
            })
        })
        .collect();
    let mut events = Vec::new();
    for j in jumps {
        if let Some(e) = j? {
            events.push(e);
        }
    }
    let mut nodes = Vec::with_capacity(rows.len());
    let mut seg = 0;
    for (i, r) in rows.iter().enumerate() {
        if events.iter().any(|e| e.index == i) {
            seg += 1;
        }
        if r.stable {
            nodes.push((seg, branch_point(chain, dxs[i], &r.q, r.f)?));
        } else {
            seg += 1;
        }
    }
    let more = branch_events(chain, &nodes, dxs, dy, opts)?;
    events.extend(more);
    Ok((rows, events))
}

/// Validates a sweep: non-empty, finite, strictly increasing (errors name `dx_values` and the
/// index), every target within reach.
pub(crate) fn check_sweep(chain: &Chain, dxs: &[f64], dy: f64) -> Result<()> {
    check_dx_values(dxs)?;
    check_finite("dy", dy)?;
    for &d in dxs {
        check_reach(chain, target(chain, d, dy))?;
    }
    Ok(())
}

/// `dx_values`: non-empty, finite, strictly increasing.
pub(crate) fn check_dx_values(dxs: &[f64]) -> Result<()> {
    if dxs.is_empty() {
        return Err(Error::invalid("dx_values", None, "must not be empty"));
    }
    for (i, &d) in dxs.iter().enumerate() {
        if !d.is_finite() {
            return Err(Error::invalid(
                "dx_values",
                Some(i),
                format!("must be finite, got {d}"),
            ));
        }
        if i > 0 && d <= dxs[i - 1] {
            return Err(Error::invalid(
                "dx_values",
                Some(i),
                format!("must be strictly increasing, got {d} after {}", dxs[i - 1]),
            ));
        }
    }
    Ok(())
}

/// Smallest admissible `hmin` (times `sum L`): 1e-12 is about 4500 rounding steps of a dx
/// of the order of `sum L`.
pub const MIN_SUBSTEP: f64 = 1e-12;

/// Substeps end when the target is reached to `1e-15` of the chain's scale: relative, so that
/// a chain of any length unit (1e-20 .. 1e20) reaches each requested deflection.
pub(crate) fn reached_tol(sum_l: f64, d: f64, dy: f64) -> f64 {
    1e-15 * sum_l.max(d.abs()).max(dy.abs())
}

pub(crate) fn check_opts(opts: &CurveOptions) -> Result<()> {
    let pos = |name: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::invalid(
                name,
                None,
                format!("must be finite and > 0, got {v}"),
            ))
        }
    };
    pos("quasi_ratio", opts.quasi_ratio)?;
    if opts.quasi_ratio <= 1.0 {
        return Err(Error::invalid(
            "quasi_ratio",
            None,
            format!("must be > 1, got {}", opts.quasi_ratio),
        ));
    }
    pos("quasi_window", opts.quasi_window)?;
    pos("hmax", opts.hmax)?;
    pos("hmin", opts.hmin)?;
    // a substep must exceed the rounding step of dx (about 2.2e-16 sum L) with a margin, or
    // the continuation never advances
    if opts.hmin < MIN_SUBSTEP {
        return Err(Error::invalid(
            "hmin",
            None,
            format!(
                "must be >= {MIN_SUBSTEP:e} (substeps below the rounding step of dx never \
                 advance), got {}",
                opts.hmin
            ),
        ));
    }
    if opts.hmin > opts.hmax {
        return Err(Error::invalid(
            "hmin",
            None,
            format!("must be <= hmax ({}), got {}", opts.hmax, opts.hmin),
        ));
    }
    Ok(())
}

/// Force-deflection curve of the sweep `dx_values` at fixed `dy` (docs/theory.md §4-5): `Stable` by the
/// dense continuation (the O(n) one, [`super::follow_long`], is not public yet), `Global`
/// by the grid.
pub fn force_deflection(
    chain: &Chain,
    dx_values: &[f64],
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
) -> Result<Curve> {
    // The O(n) stable follow (`follow_long`) does not locate events between samples yet, so
    // every curve takes the dense path, which does.
    force_deflection_dense(chain, dx_values, follow, dy, opts)
}

/// The same curve with the dense kernels (O(n^3) per step; kept as the check of the O(n) path).
pub fn force_deflection_dense(
    chain: &Chain,
    dx_values: &[f64],
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
) -> Result<Curve> {
    check_opts(opts)?;
    check_sweep(chain, dx_values, dy)?;
    // the KKT matrix, its LU copy, the Hessian and the null basis: four (n + 2)^2 matrices,
    // probed at once so that a chain too long for them is an error, not an abort
    let m = chain.n() + 2;
    let cells = m.checked_mul(m).and_then(|c| c.checked_mul(4));
    drop(crate::alloc::try_with_capacity::<f64>(
        "the dense KKT matrices of the curve",
        chain.n(),
        cells.unwrap_or(usize::MAX / 8),
    )?);
    let (rows, mut events) = match follow {
        Follow::Stable => follow_stable(chain, dx_values, dy, opts)?,
        Follow::Global => follow_global(chain, dx_values, dy, opts)?,
    };
    let p0 = tip(chain, chain.initial_angles());
    let points: Vec<CurvePoint> = rows
        .into_iter()
        .map(|r| {
            let p = tip(chain, &r.q);
            CurvePoint {
                dx: p0.x - p.x,
                dy: p.y - p0.y,
                f: r.f,
                energy: energy(chain, &r.q),
                q: r.q,
                stable: r.stable,
                label: r.label,
                stiffness: r.stiffness,
            }
        })
        .collect();
    events.sort_by(|a, b| a.index.cmp(&b.index).then(a.dx.total_cmp(&b.dx)));
    Ok(Curve {
        points,
        events,
        follow,
    })
}
