//! Bifurcation diagrams: every equilibrium branch of a chain in a deflection window, stable and
//! unstable, with its folds, limit points and bifurcation points (docs/theory.md,
//! "Bifurcation diagrams").
//!
//! Under displacement control (`dy = 0`) the equilibria `(q, F)` at the deflections `d` form
//! curves in `(theta, F, d)` ([`system`]), followed by pseudo-arclength continuation
//! ([`trace`]) so that they pass folds in `d` and in the load. Special points are located on the
//! branch by root finding on a test function ([`locate`]). The diagram is kept in [`builder`];
//! branches start ([`modes`], [`bent`], [`switch`]):
//!
//! - straight chain (every initial relative angle after the first within [`STRAIGHT_TOL`] of
//!   zero): the straight shape at `d = 0` under every load (one branch, `"straight"`,
//!   its index the number of buckling loads below the load), and at each of the `count` lowest
//!   buckling loads a pair of branches leaving along `±` the mode;
//! - bent chain: the unloaded shape, continued both ways; for `n <= 6` every equilibrium the
//!   grid search finds at `dx_min`, and at four deflections across the window every one not on
//!   a branch yet; for longer chains the shape mirrored across its chord and the equilibria
//!   near the three lowest buckling modes (both sides) in the middle of the window;
//! - at every simple bifurcation point found on a branch, the two halves of the branch that
//!   crosses it.

mod bent;
mod builder;
mod locate;
mod modes;
mod switch;
mod system;
mod trace;

use nalgebra::Vector2;

use self::builder::Builder;
use crate::chain::Chain;
use crate::error::{Error, Result};

/// Kind of a special point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecialKind {
    /// Simple branch point: two branches cross; the index changes by one along each.
    Bifurcation,
    /// Turning point in `dx`: the branch folds back; the index changes by one.
    Fold,
    /// Extremum of the load along the branch: the tangent stiffness passes zero.
    LimitPoint,
}

impl SpecialKind {
    /// `"bifurcation"`, `"fold"` or `"limit-point"`.
    pub fn as_str(self) -> &'static str {
        match self {
            SpecialKind::Bifurcation => "bifurcation",
            SpecialKind::Fold => "fold",
            SpecialKind::LimitPoint => "limit-point",
        }
    }
}

/// Why a branch ends where it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BranchEnd {
    /// At `dx = dx_max`.
    DxMax,
    /// At `dx = dx_min`.
    DxMin,
    /// At `|axial_load| = load_max`.
    LoadMax,
    /// Back at its first point: a closed curve.
    Closed,
    /// At a bifurcation point found before: what follows is traced from there.
    Joins,
    /// The point budget (`20 resolution`) was used up.
    MaxPoints,
    /// No continuation step converged down to the smallest step.
    Stalled,
    /// The straight branch, just above its last traced buckling load.
    LastMode,
}

impl BranchEnd {
    /// `"dx-max"`, `"dx-min"`, `"load-max"`, `"closed"`, `"joins"`, `"max-points"`,
    /// `"stalled"` or `"last-mode"`.
    pub fn as_str(self) -> &'static str {
        match self {
            BranchEnd::DxMax => "dx-max",
            BranchEnd::DxMin => "dx-min",
            BranchEnd::LoadMax => "load-max",
            BranchEnd::Closed => "closed",
            BranchEnd::Joins => "joins",
            BranchEnd::MaxPoints => "max-points",
            BranchEnd::Stalled => "stalled",
            BranchEnd::LastMode => "last-mode",
        }
    }
}

/// Options of [`branches`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BranchOptions {
    /// The deflection window `[dx_min, dx_max]` (`dx_min = 0` for a straight chain).
    pub dx_min: f64,
    pub dx_max: f64,
    /// Straight chains: the number of buckling modes whose branches are traced (`None`:
    /// `min(n - 1, 5)`). Must be `None` for a bent chain.
    pub count: Option<usize>,
    /// About this many points along a branch that crosses the window (step `1 / resolution`
    /// in the arclength metric; shorter at folds and bifurcations).
    pub resolution: usize,
    /// Branches end where `|axial_load|` reaches this (`None`: 10 load scales: the largest
    /// traced buckling load of a straight chain, the critical force of the straightened chain
    /// otherwise).
    pub load_max: Option<f64>,
}

impl BranchOptions {
    /// The window `[0, dx_max]` with the defaults.
    pub fn new(dx_max: f64) -> Self {
        BranchOptions {
            dx_min: 0.0,
            dx_max,
            count: None,
            resolution: 200,
            load_max: None,
        }
    }
}

/// One branch: per-point arrays in the order of continuation.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    pub dx: Vec<f64>,
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub energy: Vec<f64>,
    /// Tangent stiffness `d axial_load / d dx` along the branch (`inf` on the straight branch
    /// and at a fold, `0` at a limit point; at a bifurcation point where a branch is born, the
    /// limit along it).
    pub stiffness: Vec<f64>,
    /// Stability index: the number of unstable directions (`0`: stable).
    pub index: Vec<usize>,
    /// Joint angles, row-major `(points, n)`.
    pub angles: Vec<f64>,
    /// Shape label per point (`"U+"`, `"Z-"`, `"straight"`).
    pub labels: Vec<String>,
    /// The branch's shape: the label of most of its points that are not straight.
    pub label: String,
    pub end: BranchEnd,
}

impl Branch {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.dx.len()
    }
    pub fn is_empty(&self) -> bool {
        self.dx.is_empty()
    }
    /// `index == 0` per point.
    pub fn stable(&self) -> Vec<bool> {
        self.index.iter().map(|&i| i == 0).collect()
    }
}

/// A special point of the diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecialPoint {
    pub kind: SpecialKind,
    pub dx: f64,
    /// Tip force (axial load `-fx`).
    pub f: Vector2<f64>,
    pub angles: Vec<f64>,
    pub energy: f64,
    /// Indices (into [`Diagram::branches`]) of the branches through the point.
    pub branches: Vec<usize>,
}

impl SpecialPoint {
    /// `-fx`.
    pub fn load(&self) -> f64 {
        -self.f.x
    }
}

/// A bifurcation diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagram {
    pub branches: Vec<Branch>,
    /// Special points, by deflection then load.
    pub points: Vec<SpecialPoint>,
    pub dx_min: f64,
    pub dx_max: f64,
    pub load_max: f64,
}

/// The bifurcation diagram of `chain` in the window of `opts` (see the module docs).
///
/// Errors: [`Error::InvalidInput`] for a bad option, a mechanism (two or more passive
/// joints), a straight chain with `dx_min != 0`, `count` for a bent chain, or a window out of
/// reach; [`Error::NoConvergence`] when a branch cannot leave its buckling mode;
/// [`Error::Interrupted`], [`Error::OutOfMemory`].
pub fn branches(chain: &Chain, opts: &BranchOptions) -> Result<Diagram> {
    check(chain, opts)?;
    Builder::new(chain, opts)?.run()
}

fn check(chain: &Chain, opts: &BranchOptions) -> Result<()> {
    let n = chain.n();
    for (name, v) in [("dx_max", opts.dx_max), ("dx_min", opts.dx_min)] {
        if !v.is_finite() {
            return Err(Error::invalid(
                name,
                None,
                format!("must be finite, got {v}"),
            ));
        }
    }
    if opts.dx_max <= opts.dx_min {
        return Err(Error::invalid(
            "dx_max",
            None,
            format!(
                "must be greater than dx_min={}, got {}",
                opts.dx_min, opts.dx_max
            ),
        ));
    }
    if !(10..=100_000).contains(&opts.resolution) {
        return Err(Error::invalid(
            "resolution",
            None,
            format!("must be between 10 and 100000, got {}", opts.resolution),
        ));
    }
    if let Some(p) = opts.load_max {
        if !(p.is_finite() && p > 0.0) {
            return Err(Error::invalid(
                "load_max",
                None,
                format!("must be finite and > 0, got {p}"),
            ));
        }
    }
    let passive = chain.stiffness().iter().filter(|&&k| k == 0.0).count();
    if passive >= 2 {
        return Err(Error::invalid(
            "chain",
            None,
            format!(
                "is a mechanism ({passive} passive joints): its equilibria are not isolated, \
                 so it has no bifurcation diagram"
            ),
        ));
    }
    let straight = treated_straight(chain);
    if straight {
        if opts.dx_min != 0.0 {
            return Err(Error::invalid(
                "dx_min",
                None,
                format!(
                    "must be 0 for a straight chain (its branches are born at dx = 0 and it \
                     cannot stretch), got {}",
                    opts.dx_min
                ),
            ));
        }
        if let Some(c) = opts.count {
            if c == 0 || c > n - 1 {
                return Err(Error::invalid(
                    "count",
                    None,
                    format!(
                        "must be between 1 and n - 1 = {} (the number of buckling modes), got {c}",
                        n - 1
                    ),
                ));
            }
        }
    } else if let Some(c) = opts.count {
        return Err(Error::invalid(
            "count",
            None,
            format!(
                "applies to straight chains (the buckling modes whose branches are traced); \
                 a bent chain's diagram starts from its equilibria: pass count=None, got {c}"
            ),
        ));
    }
    for (name, d) in [("dx_min", opts.dx_min), ("dx_max", opts.dx_max)] {
        let t = super::target(chain, d, 0.0);
        if let Err(Error::Unreachable { reason, .. }) = super::check_reach(chain, t) {
            return Err(Error::invalid(
                name,
                None,
                format!("must keep the tip within reach, got {d}: {reason}"),
            ));
        }
    }
    Ok(())
}

/// Initial relative angles after the first below this (radians) make a chain straight here:
/// the imperfect bifurcation of a chain so nearly straight cannot be resolved in floating
/// point, and its diagram is the straight chain's to this precision.
pub const STRAIGHT_TOL: f64 = 1e-10;

/// Straight (`|q0[1..]| <= STRAIGHT_TOL`, a push along `-x` shortening it): its branches
/// start from the buckling modes.
pub(crate) fn treated_straight(chain: &Chain) -> bool {
    let q0 = chain.initial_angles();
    q0[1..].iter().all(|v| v.abs() <= STRAIGHT_TOL) && q0[0].cos() > 0.0
}
