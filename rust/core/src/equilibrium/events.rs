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
    pub q_before: Vec<f64>,
    pub q_after: Vec<f64>,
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

/// A state of a stable branch: deflection, angles, force, tangent stiffness, label.
#[derive(Debug, Clone)]
pub(crate) struct BranchPoint {
    pub d: f64,
    pub q: Vec<f64>,
    pub f: nalgebra::Vector2<f64>,
    pub k: f64,
    pub label: String,
}

/// The continuous stable branch `d -> state` (`None` where it cannot be followed).
pub(crate) type BranchFn<'a> = dyn Fn(f64) -> crate::Result<Option<BranchPoint>> + 'a;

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

/// Maximum of `s` on `[a, b]` by golden-section search to `tol` in the abscissa.
fn golden_max(
    s: &dyn Fn(f64) -> crate::Result<f64>,
    mut a: f64,
    mut b: f64,
    tol: f64,
) -> crate::Result<f64> {
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (s(x1)?, s(x2)?);
    while (b - a).abs() > tol {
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
    Ok(0.5 * (a + b))
}

fn event_at(kind: EventKind, at: &BranchPoint, before: &BranchPoint, after: &BranchPoint) -> Event {
    Event {
        kind,
        index: 0,
        dx: at.d,
        axial_load: -at.f.x,
        stiffness_before: before.k,
        stiffness_after: after.k,
        q_before: before.q.clone(),
        q_after: after.q.clone(),
        label_before: before.label.clone(),
        label_after: after.label.clone(),
    }
}

/// Limit points and quasi-buckling events of one stable branch segment, located on the
/// continuous branch `eval` (`nodes`: its sampled states, `d` increasing, all on the branch).
/// `index` of the events is left 0 (set by the caller). `w` is the window `quasi_window *
/// sum L`, `h` the finite-difference step of the stiffness rate, `tol` the location tolerance.
///
/// - `limit-point`: the tangent stiffness `k_t = d axial_load / d dx` crosses zero from
///   above between two nodes; located by Illinois on `k_t(d)`. A force maximum under
///   displacement control: under force control the chain snaps there.
/// - `quasi-buckling`: a knee of the branch. The fall rate `s(d) = -k_t'(d)` (central
///   differences of `k_t` on the branch) has an interior local maximum `d*` (refined by
///   golden-section search between the neighbours of the sampled maximum), and across the
///   window `[d* - w/2, d* + w/2]` (clamped to the segment) the stiffness collapses by at
///   least `ratio` while staying positive: `k_t(d* - w/2) >= ratio k_t(d* + w/2) > 0`,
///   `k_t(d*) > 0`. Scale-free (a ratio of stiffnesses, a window relative to the chain
///   length); a fall through zero is a limit point, not a quasi-buckling.
pub(crate) fn segment_events(
    nodes: &[BranchPoint],
    eval: &BranchFn<'_>,
    w: f64,
    ratio: f64,
    h: f64,
    tol: f64,
) -> crate::Result<Vec<Event>> {
    let mut out = Vec::new();
    let m = nodes.len();
    if m < 2 {
        return Ok(out);
    }
    let (lo, hi) = (nodes[0].d, nodes[m - 1].d);
    let at = |d: f64| -> crate::Result<Option<BranchPoint>> { eval(d.clamp(lo, hi)) };
    let kof = |d: f64| -> crate::Result<Option<f64>> { Ok(at(d)?.map(|p| p.k)) };
    // limit points
    for i in 0..m - 1 {
        let (ka, kb) = (nodes[i].k, nodes[i + 1].k);
        if ka.is_finite() && kb.is_finite() && ka > 0.0 && kb <= 0.0 {
            let d = illinois(&kof, nodes[i].d, nodes[i + 1].d, ka, kb, tol)?;
            if let (Some(p), Some(b), Some(a)) = (at(d)?, at(d - 0.5 * w)?, at(d + 0.5 * w)?) {
                out.push(event_at(EventKind::LimitPoint, &p, &b, &a));
            }
        }
    }
    // knees: local maxima of the fall rate
    // central differences, one-sided within `h` of the segment's ends
    let rate = |d: f64| -> crate::Result<f64> {
        let (a, b) = ((d - h).max(lo), (d + h).min(hi));
        if b - a < h {
            return Ok(f64::NAN);
        }
        match (kof(b)?, kof(a)?) {
            (Some(kp), Some(km)) => Ok(-(kp - km) / (b - a)),
            _ => Ok(f64::NAN),
        }
    };
    let mut s = Vec::with_capacity(m);
    for p in nodes {
        crate::cancel::check()?;
        s.push(rate(p.d)?);
    }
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
        let rate_or_low = |x: f64| -> crate::Result<f64> {
            let v = rate(x)?;
            Ok(if v.is_finite() { v } else { f64::NEG_INFINITY })
        };
        let (ba, bb) = (nodes[i.saturating_sub(1)].d, nodes[(i + 1).min(m - 1)].d);
        let dstar = golden_max(&rate_or_low, ba, bb, tol)?;
        if dstar - lo <= 2.0 * h || hi - dstar <= 2.0 * h {
            continue;
        }
        if knees.iter().any(|&k| (k - dstar).abs() <= 1e3 * tol) {
            continue;
        }
        let (Some(p), Some(b), Some(a)) = (at(dstar)?, at(dstar - 0.5 * w)?, at(dstar + 0.5 * w)?)
        else {
            continue;
        };
        if p.k > 0.0 && a.k > 0.0 && b.k >= ratio * a.k {
            knees.push(dstar);
            out.push(event_at(EventKind::QuasiBuckling, &p, &b, &a));
        }
    }
    Ok(out)
}
