//! Force-deflection curves: displacement sweeps `dx_0 < dx_1 < ...` at fixed `dy`
//! (docs/theory.md §4-5), their points and events.
//!
//! - `Stable`: continuation of the stable branch from the unloaded shape, with branch
//!   switching where it loses stability ([`super::follow_stable`]).
//! - `Global`: the lowest-energy equilibrium of the grid search at each sample (`n <= 6`,
//!   [`super::follow_global`]).
//!
//! [`force_deflection`] runs them on the O(n) bordered KKT kernels
//! ([`super::kernels::Bordered`]); [`force_deflection_dense`] runs the same followers on the
//! dense kernels ([`super::kernels::Dense`], O(n^3) per step), the check of the O(n) path.
//! The input is validated by [`super::sweep`].

use nalgebra::Vector2;

use super::events::Event;
use super::follow_global::follow_global;
use super::follow_stable::follow_stable;
use super::grid::GridOptions;
use super::kernels::{Kernels, Tangent};
use super::straight::STRAIGHT;
use super::sweep::{check_opts, check_sweep};
use crate::chain::Chain;
use crate::error::Result;
use crate::kinematics::{energy, tip};

pub use super::sweep::MIN_SUBSTEP;

crate::named_options! {
    /// Which equilibrium a curve follows.
    pub enum Follow("follow") {
        /// The stable branch from the unloaded shape, by continuation (any `n`).
        Stable = "stable",
        /// The lowest-energy equilibrium of the grid search at each point (`n <= 6`).
        Global = "global",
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
    /// Tip force `F = (fx, fy)`.
    pub force: Vector2<f64>,
    pub energy: f64,
    /// Joint angles `q`.
    pub angles: Vec<f64>,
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

/// The tangent stiffness `d axial_load / d dx` of a curve point: `inf` on the straight shape,
/// else from the KKT tangent (NaN without one: a singular KKT matrix).
pub(crate) fn curve_stiffness(label: &str, tangent: Option<&Tangent>) -> f64 {
    if label == STRAIGHT {
        return f64::INFINITY;
    }
    tangent.map_or(f64::NAN, Tangent::stiffness)
}

/// A validated sweep: the deflections `dxs` (strictly increasing), the fixed `dy` and the
/// options.
#[derive(Clone, Copy)]
pub(crate) struct Sweep<'a> {
    pub dxs: &'a [f64],
    pub dy: f64,
    pub opts: &'a CurveOptions,
    /// The unloaded tip `tip(q0)`.
    pub tip0: Vector2<f64>,
}

impl Sweep<'_> {
    /// The tip target `tip(q0) + (-d, dy)` of the deflection `(d, dy)` (docs/theory.md §1).
    pub fn target(&self, d: f64, dy: f64) -> Vector2<f64> {
        self.tip0 + Vector2::new(-d, dy)
    }
}

/// What a follower returns: the followed states and the events (unsorted).
pub(crate) type Followed = Result<(Vec<Row>, Vec<Event>)>;

/// A followed state of a curve, before it is measured into a [`CurvePoint`].
pub(crate) struct Row {
    pub q: Vec<f64>,
    pub f: Vector2<f64>,
    pub label: String,
    pub stiffness: f64,
    pub stable: bool,
}

/// The curve of the validated sweep with the kernels `kern`.
fn curve_with(
    kern: Kernels,
    chain: &Chain,
    dx_values: &[f64],
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
) -> Result<Curve> {
    // the O(n) buffers of the steps are reused within the curve
    let _buffers = super::pool::scope();
    let p0 = tip(chain, chain.initial_angles());
    let sweep = Sweep {
        dxs: dx_values,
        dy,
        opts,
        tip0: p0,
    };
    let (rows, mut events) = match follow {
        Follow::Stable => follow_stable(kern, chain, sweep)?,
        Follow::Global => follow_global(kern, chain, sweep)?,
    };
    let points: Vec<CurvePoint> = rows
        .into_iter()
        .map(|r| -> Result<CurvePoint> {
            let (x, y) = super::sincos::tip(chain.lengths(), &r.q)?;
            Ok(CurvePoint {
                dx: p0.x - x,
                dy: y - p0.y,
                force: r.f,
                energy: energy(chain, &r.q),
                angles: r.q,
                stable: r.stable,
                label: r.label,
                stiffness: r.stiffness,
            })
        })
        .collect::<Result<_>>()?;
    events.sort_by(|a, b| a.index.cmp(&b.index).then(a.dx.total_cmp(&b.dx)));
    Ok(Curve {
        points,
        events,
        follow,
    })
}

/// Force-deflection curve of the sweep `dx_values` at fixed `dy` (docs/theory.md §4-5), on
/// the O(n) bordered KKT kernels: a curve of `m` points costs O(m n).
pub fn force_deflection(
    chain: &Chain,
    dx_values: &[f64],
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
) -> Result<Curve> {
    check_opts(opts)?;
    check_sweep(chain, dx_values, dy)?;
    curve_with(Kernels::Bordered, chain, dx_values, follow, dy, opts)
}

/// The same curve on the dense kernels (O(n^3) per step; the check of the O(n) path).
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
    curve_with(Kernels::Dense, chain, dx_values, follow, dy, opts)
}
