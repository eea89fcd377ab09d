//! Events on force-deflection curves (docs/theory.md §4-5) and their detection rules.
//!
//! - `bifurcation`: a straight chain (`q0[1..] == 0`, rotated or not) leaves the straight
//!   shape (at `dx = 0`, `axial_load` = the critical force times `cos q0[0]`, `stiffness_after`
//!   the initial post-buckling slope; recorded at the first point with `dx > 0`; see
//!   [`super::straight`]).
//! - `buckling` / `snap`: the followed branch stops being stable and the state moves to another
//!   stable branch; located by bisection on the branch. `buckling` when the branch goes on as
//!   an unstable equilibrium (an eigenvalue of `Z^T H Z` crosses zero at a bifurcation: the
//!   3-link Z shape of the paper, which then turns into a U shape), `snap` when it ends at a
//!   fold in the deflection (snap-through). Under `follow = "global"` the jump is where the
//!   energies of the two branches cross (root of their difference on the continuous branches).
//! - `limit-point`: the tangent stiffness of a stable branch falls through zero (a force
//!   maximum under displacement control; under force control the chain snaps there).
//! - `quasi-buckling`: a knee of a stable branch (see [`segment_events`] for the criterion).

use super::continuation::trace;
use super::curve::Sweep;
use super::kernels::{Kernels, Tangent};
use crate::chain::Chain;
use crate::shape::equilibrium_label;

/// Kind of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    Bifurcation,
    Buckling,
    Snap,
    QuasiBuckling,
    LimitPoint,
}

impl EventKind {
    /// `"bifurcation"`, `"buckling"`, `"snap"`, `"quasi-buckling"`, `"limit-point"`.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Bifurcation => "bifurcation",
            EventKind::Buckling => "buckling",
            EventKind::Snap => "snap",
            EventKind::QuasiBuckling => "quasi-buckling",
            EventKind::LimitPoint => "limit-point",
        }
    }
}

/// An event on a curve; `index` is the curve point at which it is recorded (the first point
/// after it).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub kind: EventKind,
    pub index: usize,
    pub dx: f64,
    pub axial_load: f64,
    pub stiffness_before: f64,
    pub stiffness_after: f64,
    pub angles_before: Vec<f64>,
    pub angles_after: Vec<f64>,
    pub label_before: String,
    pub label_after: String,
}

/// The letters of a label without its side (`"ZU+" -> "ZU"`).
pub fn letters(label: &str) -> &str {
    label.trim_end_matches(['+', '-'])
}

/// Kind of a loss of stability by the topology of the followed branch: `buckling` when it goes
/// on past the critical point as an unstable equilibrium (a bifurcation: another branch takes
/// over, as in the 3-link Z case), `snap` when it ends there (a fold in the deflection:
/// snap-through).
pub fn jump_kind(branch_continues: bool) -> EventKind {
    if branch_continues {
        EventKind::Buckling
    } else {
        EventKind::Snap
    }
}

/// A state of a stable branch: deflection, angles, force, its tangent (`None` where the KKT
/// matrix is singular), tangent stiffness `k_t` (`inf` on the straight shape, NaN where
/// singular) and the fall rate `s = -d k_t / d dx` (NaN where not needed or singular).
#[derive(Debug, Clone)]
pub(crate) struct BranchPoint {
    pub d: f64,
    pub q: Vec<f64>,
    pub f: nalgebra::Vector2<f64>,
    pub k: f64,
    pub s: f64,
    pub tangent: Option<Tangent>,
}

impl BranchPoint {
    /// The straight shape at `d`: infinite stiffness, no rate.
    pub fn straight(
        d: f64,
        (q, f): (Vec<f64>, nalgebra::Vector2<f64>),
        tangent: Option<Tangent>,
    ) -> Self {
        BranchPoint {
            d,
            q,
            f,
            k: f64::INFINITY,
            s: f64::NAN,
            tangent,
        }
    }
}

/// The continuous stable branch `(d, with_rate) -> state` (`None` where it cannot be
/// followed); the fall rate is computed only `with_rate`.
pub(crate) type BranchFn<'a> = dyn Fn(f64, bool) -> crate::Result<Option<BranchPoint>> + 'a;

/// Step of the central difference of the fall rate whose root is a knee, and of the
/// difference quotient of the stiffness that brackets it where the samples do not (times
/// `sum L`): small against a knee's width (`quasi_window`), so the root is the rate's
/// maximum to `RATE_STEP^2 / quasi_window`, and large enough that rounding in the rate moves
/// it by less than [`LOCATE_TOL`].
pub(crate) const RATE_STEP: f64 = 1e-4;

/// A maximum of the fall rate within this of a segment's end (times `sum L`) is no knee.
pub(crate) const KNEE_END_MARGIN: f64 = 2e-4;

/// Location tolerance of limit points and knees (times `sum L`).
pub(crate) const LOCATE_TOL: f64 = 1e-12;

/// Two knees closer than this many location tolerances (`1e-7 sum L`) are one.
const KNEE_MERGE: f64 = 1e5;

/// Nodes of a segment closer than this (times `sum L`) are one.
const NODE_MERGE: f64 = 1e-15;

/// An event at `dx` is recorded at the first sample `>= dx - INDEX_SLACK sum L`.
pub(crate) const INDEX_SLACK: f64 = 1e-12;

/// Root of `g` on `[a, b]` (`g(a) > 0 >= g(b)`) by the Illinois variant of regula falsi,
/// to `tol` in the abscissa; `g` returning `None` counts as `<= 0`.
fn illinois(
    g: &dyn Fn(f64) -> crate::Result<Option<f64>>,
    a: f64,
    b: f64,
    ga: f64,
    gb: f64,
    tol: f64,
) -> crate::Result<f64> {
    let (a, b) = illinois_bracket(g, a, b, ga, gb, tol)?;
    Ok(0.5 * (a + b))
}

/// The final bracket `[a, b]` (`g(a) > 0 >= g(b)`, `b - a <= tol`) of [`illinois`]; an
/// infinite `g` falls back to bisection.
pub(crate) fn illinois_bracket(
    g: &dyn Fn(f64) -> crate::Result<Option<f64>>,
    mut a: f64,
    mut b: f64,
    mut ga: f64,
    mut gb: f64,
    tol: f64,
) -> crate::Result<(f64, f64)> {
    let mut side = 0i32;
    for _ in 0..200 {
        crate::cancel::check()?;
        if (b - a).abs() <= tol {
            break;
        }
        let mut c = if ga.is_finite() && gb.is_finite() && ga != gb {
            (a * gb - b * ga) / (gb - ga)
        } else {
            0.5 * (a + b)
        };
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let gc = g(c)?.unwrap_or(f64::NEG_INFINITY);
        if gc > 0.0 {
            a = c;
            ga = gc;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        } else {
            b = c;
            gb = if gc.is_finite() { gc } else { -ga.abs() };
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        }
    }
    Ok((a, b))
}

/// Maximum of `s` on `[a, b]` by golden-section search: the final bracket, of width `<= tol`,
/// or the first that lies outside `inside` (below `inside.0` or above `inside.1`).
fn golden_max(
    s: &dyn Fn(f64) -> crate::Result<f64>,
    (mut a, mut b): (f64, f64),
    inside: (f64, f64),
    tol: f64,
) -> crate::Result<(f64, f64)> {
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (s(x1)?, s(x2)?);
    while (b - a).abs() > tol && b > inside.0 && a < inside.1 {
        crate::cancel::check()?;
        if f1 >= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            f1 = s(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            f2 = s(x2)?;
        }
    }
    Ok((a, b))
}

/// The maximum of the fall rate `s` near its sampled maximum `m` (neighbours `a <= m <= b`):
/// the root of the central difference `g(d) = s(d + h) - s(d - h)` (`g > 0` on the rising
/// side) by Illinois, to `tol`. Well conditioned: `g` crosses zero with slope `2 h s''`, so
/// an error `e` in `s` moves the root by about `e / (h s'')`, where a search on `s` itself
/// moves by `sqrt(e / s'')`.
///
/// The root is bracketed by `[a, m]` or `[m, b]` when `g` changes sign there. Otherwise (a
/// maximum between an end node and its neighbour, or none, or a rate not defined
/// everywhere) golden-section search on the difference quotient `fd` of the stiffness finds
/// the maximum, and the root of `g` is bracketed around it by widening from `h`; where `g`
/// changes sign nowhere near it (`s` monotone up to an end, or the branch not followed
/// there), the search's result stands. The search ends as soon as its bracket lies outside
/// `ends` (within the margin of a segment's end: no knee, as the caller then decides).
fn rate_peak(
    s: &dyn Fn(f64) -> crate::Result<f64>,
    fd: &dyn Fn(f64) -> crate::Result<f64>,
    (a, m, b): (f64, f64, f64),
    ends: (f64, f64),
    h: f64,
    tol: f64,
) -> crate::Result<f64> {
    let g = |d: f64| -> crate::Result<Option<f64>> {
        let v = s(d + h)? - s(d - h)?;
        Ok((!v.is_nan()).then_some(v))
    };
    let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
    let root = |lo: f64, hi: f64| -> crate::Result<Option<f64>> {
        match (finite(g(lo)?), finite(g(hi)?)) {
            (Some(x), Some(y)) if x > 0.0 && y <= 0.0 => Ok(Some(illinois(&g, lo, hi, x, y, tol)?)),
            _ => Ok(None),
        }
    };
    for (lo, hi) in [(a, m), (m, b)] {
        if lo < hi {
            if let Some(d) = root(lo, hi)? {
                return Ok(d);
            }
        }
    }
    let (ga, gb) = golden_max(fd, (a, b), ends, tol)?;
    let dg = 0.5 * (ga + gb);
    if gb <= ends.0 || ga >= ends.1 {
        // within the margin of a segment's end: no knee
        return Ok(dg);
    }
    let mut w = h;
    while w <= b - a {
        if let Some(d) = root((dg - w).max(a), (dg + w).min(b))? {
            return Ok(d);
        }
        w *= 2.0;
    }
    Ok(dg)
}

fn event_at(
    lengths: &[f64],
    kind: EventKind,
    at: &BranchPoint,
    before: &BranchPoint,
    after: &BranchPoint,
) -> Event {
    Event {
        kind,
        index: 0,
        dx: at.d,
        axial_load: -at.f.x,
        stiffness_before: before.k,
        stiffness_after: after.k,
        angles_before: before.q.clone(),
        angles_after: after.q.clone(),
        label_before: equilibrium_label(lengths, &before.q),
        label_after: equilibrium_label(lengths, &after.q),
    }
}

/// Limit points and quasi-buckling events of one stable branch segment, located on the
/// continuous branch `eval` (`nodes`: its sampled states, `d` increasing, all on the branch).
/// `index` of the events is left 0 (set by the caller). `w` is the window `quasi_window *
/// sum L`, `h` the step of the differences that locate a knee ([`rate_peak`]), `margin` the
/// distance from the segment's ends within which a maximum is no knee, `tol` the location
/// tolerance.
///
/// - `limit-point`: the tangent stiffness `k_t = d axial_load / d dx` crosses zero from
///   above between two nodes; located by Illinois on `k_t(d)`. A force maximum under
///   displacement control: under force control the chain snaps there.
/// - `quasi-buckling`: a knee of the branch. The fall rate `s(d) = -k_t'(d)` (the
///   second-order sensitivity of the branch, [`BranchPoint::s`]) has an interior local
///   maximum `d*` (the root of `s(d + h) - s(d - h)` between the neighbours of the sampled
///   maximum, [`rate_peak`]), and across the
///   window `[d* - w/2, d* + w/2]` (clamped to the segment) the stiffness collapses by at
///   least `ratio` while staying positive: `k_t(d* - w/2) >= ratio k_t(d* + w/2) > 0`,
///   `k_t(d*) > 0`. Scale-free (a ratio of stiffnesses, a window relative to the chain
///   length); a fall through zero is a limit point, not a quasi-buckling.
pub(crate) fn segment_events(
    lengths: &[f64],
    nodes: &[&BranchPoint],
    eval: &BranchFn<'_>,
    w: f64,
    ratio: f64,
    (h, margin): (f64, f64),
    tol: f64,
) -> crate::Result<Vec<Event>> {
    let mut out = Vec::new();
    let m = nodes.len();
    if m < 2 {
        return Ok(out);
    }
    let (lo, hi) = (nodes[0].d, nodes[m - 1].d);
    let at = |d: f64| -> crate::Result<Option<BranchPoint>> { eval(d.clamp(lo, hi), false) };
    // the searches revisit deflections (the ends of brackets): `(k, s)` once each (NaN rate:
    // not computed), `None` where the branch is not followed
    let seen = std::cell::RefCell::new(std::collections::HashMap::new());
    let numbers = |d: f64, rate: bool| -> crate::Result<Option<(f64, f64)>> {
        let d = d.clamp(lo, hi);
        if let Some(&(v, with)) = seen.borrow().get(&d.to_bits()) {
            if with || !rate {
                return Ok(v);
            }
        }
        let v = eval(d, rate)?.map(|p| (p.k, p.s));
        seen.borrow_mut().insert(d.to_bits(), (v, rate));
        Ok(v)
    };
    let kof = |d: f64| -> crate::Result<Option<f64>> { Ok(numbers(d, false)?.map(|v| v.0)) };
    // limit points
    for i in 0..m - 1 {
        let (ka, kb) = (nodes[i].k, nodes[i + 1].k);
        if ka.is_finite() && kb.is_finite() && ka > 0.0 && kb <= 0.0 {
            let d = illinois(&kof, nodes[i].d, nodes[i + 1].d, ka, kb, tol)?;
            if let (Some(p), Some(b), Some(a)) = (at(d)?, at(d - 0.5 * w)?, at(d + 0.5 * w)?) {
                out.push(event_at(lengths, EventKind::LimitPoint, &p, &b, &a));
            }
        }
    }
    // knees: local maxima of the fall rate (from the second-order sensitivity)
    let rate = |d: f64| -> crate::Result<f64> { Ok(numbers(d, true)?.map_or(f64::NAN, |v| v.1)) };
    // its difference quotient on the branch, one-sided within `h` of the segment's ends
    let quotient = |d: f64| -> crate::Result<f64> {
        let (a, b) = ((d - h).max(lo), (d + h).min(hi));
        if b - a < h {
            return Ok(f64::NAN);
        }
        match (kof(b)?, kof(a)?) {
            (Some(kp), Some(km)) => Ok(-(kp - km) / (b - a)),
            _ => Ok(f64::NAN),
        }
    };
    let s: Vec<f64> = nodes.iter().map(|p| p.s).collect();
    let mut knees: Vec<f64> = Vec::new();
    for i in 0..m {
        let si = s[i];
        let sl = if i > 0 { s[i - 1] } else { f64::NEG_INFINITY };
        let sr = if i + 1 < m {
            s[i + 1]
        } else {
            f64::NEG_INFINITY
        };
        if !si.is_finite() || si <= 0.0 || sl.is_nan() || sr.is_nan() {
            continue;
        }
        // a sampled maximum of the rate (at an end node: the true maximum may lie between
        // it and its neighbour; a maximum at the segment's end itself is no knee)
        if !(si >= sl && si > sr) {
            continue;
        }
        // cheap prefilter at the sample (the located knee is within a sample spacing)
        let d = nodes[i].d;
        let (Some(kb), Some(ka)) = (kof(d - 0.5 * w)?, kof(d + 0.5 * w)?) else {
            continue;
        };
        if kb.is_nan() || ka.is_nan() || kb < 0.5 * ratio * ka {
            continue;
        }
        let or_low = |v: f64| if v.is_finite() { v } else { f64::NEG_INFINITY };
        let rate_or_low = |x: f64| -> crate::Result<f64> { Ok(or_low(rate(x)?)) };
        let quotient_or_low = |x: f64| -> crate::Result<f64> { Ok(or_low(quotient(x)?)) };
        let (ba, bb) = (nodes[i.saturating_sub(1)].d, nodes[(i + 1).min(m - 1)].d);
        let ends = (lo + margin, hi - margin);
        let dstar = rate_peak(&rate_or_low, &quotient_or_low, (ba, d, bb), ends, h, tol)?;
        if dstar - lo <= margin || hi - dstar <= margin {
            continue;
        }
        if knees.iter().any(|&k| (k - dstar).abs() <= KNEE_MERGE * tol) {
            continue;
        }
        let (Some(p), Some(b), Some(a)) = (at(dstar)?, at(dstar - 0.5 * w)?, at(dstar + 0.5 * w)?)
        else {
            continue;
        };
        if p.k > 0.0 && a.k > 0.0 && b.k >= ratio * a.k {
            knees.push(dstar);
            out.push(event_at(lengths, EventKind::QuasiBuckling, &p, &b, &a));
        }
    }
    Ok(out)
}

/// The state `(q, F)` at `d` as a branch point: its tangent (computed unless `known`), the
/// tangent stiffness and, `with_rate`, the fall rate (with the tangent's factorization where
/// both are computed here).
pub(crate) fn branch_point(
    kern: Kernels,
    chain: &Chain,
    d: f64,
    (q, f): (Vec<f64>, nalgebra::Vector2<f64>),
    known: Option<Option<Tangent>>,
    with_rate: bool,
) -> crate::Result<BranchPoint> {
    let (tangent, s) = match known {
        None if with_rate => match kern.tangent_and_rate(chain, &q, f)? {
            Some((t, s)) => (Some(t), s),
            None => (None, f64::NAN),
        },
        None => (kern.tangent(chain, &q, f)?, f64::NAN),
        Some(t) => {
            let s = match (&t, with_rate) {
                (Some(t), true) => kern.fall_rate(chain, &q, f, t)?,
                _ => f64::NAN,
            };
            (t, s)
        }
    };
    Ok(BranchPoint {
        d,
        k: tangent.as_ref().map_or(f64::NAN, Tangent::stiffness),
        s,
        q,
        f,
        tangent,
    })
}

/// The tangents of the nodes that continuations on a segment started from, by node.
type StartTangents = std::cell::RefCell<std::collections::HashMap<usize, Option<Tangent>>>;

/// The stable branch through the sampled `nodes` (non-straight), evaluated at `d` (fixed
/// `dy`) by continuation from the nearest node; `None` where it cannot be followed or is not
/// a strict minimum there.
fn eval_branch(
    kern: Kernels,
    chain: &Chain,
    (nodes, tangents): (&[&BranchPoint], &StartTangents),
    d: f64,
    sweep: Sweep<'_>,
    with_rate: bool,
) -> crate::Result<Option<BranchPoint>> {
    let Some((at, start)) = nodes
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1.d - d).abs().total_cmp(&(b.1.d - d).abs()))
    else {
        return Ok(None);
    };
    let cached = tangents.borrow().get(&at).cloned();
    let known = match (cached, &start.tangent) {
        (Some(t), _) => t,
        (None, Some(t)) => Some(t.clone()),
        (None, None) => {
            let t = kern.tangent(chain, &start.q, start.f)?;
            tangents.borrow_mut().insert(at, t.clone());
            t
        }
    };
    let (t0, t1) = (sweep.target(start.d, sweep.dy), sweep.target(d, sweep.dy));
    let sum_l = chain.total_length();
    let (hmax, hmin) = (
        sweep.opts.hmax * sum_l,
        super::continuation::TRACE_HMIN * sum_l,
    );
    let tangent = known.as_ref();
    let Some((q, f)) = trace(kern, chain, &start.q, start.f, tangent, t0, t1, hmax, hmin)? else {
        return Ok(None);
    };
    if !kern.is_min(chain, &q, f)? {
        return Ok(None);
    }
    Ok(Some(branch_point(kern, chain, d, (q, f), None, with_rate)?))
}

/// Limit points and quasi-buckling events of the followed stable branches, given as
/// `(segment, state)` in order (a jump or the bifurcation starts a new segment; straight
/// states, whose stiffness is infinite, are skipped), located on the continuous branches by
/// [`segment_events`]; `index` is the first sample of `dxs` at or after the event.
pub(crate) fn branch_events(
    kern: Kernels,
    chain: &Chain,
    nodes: &[(usize, BranchPoint)],
    sweep: Sweep<'_>,
) -> crate::Result<Vec<Event>> {
    let Sweep { dxs, opts, .. } = sweep;
    let sum_l = chain.total_length();
    let mut out = Vec::new();
    for seg in nodes.chunk_by(|a, b| a.0 == b.0) {
        let mut pts: Vec<&BranchPoint> = seg
            .iter()
            .filter(|(_, p)| p.k.is_finite())
            .map(|(_, p)| p)
            .collect();
        pts.sort_by(|a, b| a.d.total_cmp(&b.d));
        pts.dedup_by(|a, b| (a.d - b.d).abs() <= NODE_MERGE * sum_l);
        if pts.len() < 2 {
            continue;
        }
        let tangents = StartTangents::default();
        let eval = |d: f64, rate: bool| eval_branch(kern, chain, (&pts, &tangents), d, sweep, rate);
        out.extend(segment_events(
            chain.lengths(),
            &pts,
            &eval,
            opts.quasi_window * sum_l,
            opts.quasi_ratio,
            (RATE_STEP * sum_l, KNEE_END_MARGIN * sum_l),
            LOCATE_TOL * sum_l,
        )?);
    }
    for e in out.iter_mut() {
        e.index = dxs
            .iter()
            .position(|&d| d >= e.dx - INDEX_SLACK * sum_l)
            .unwrap_or(dxs.len() - 1);
    }
    Ok(out)
}
