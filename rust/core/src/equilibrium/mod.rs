//! Equilibria, force-deflection curves and their events (docs/theory.md §3-5).
//!
//! - [`kkt`]: Newton on the KKT system `k (q - q0) = J^T F`, `tip(q) = target` in `(q, F)` and
//!   its sensitivities (tangent predictor, tip stiffness `dF/d tip`).
//! - [`reduced`]: null space of the Jacobian, reduced Hessian `Z^T H Z`, inertia.
//! - [`grid`]: the paper's energy method (grid over the first `n - 2` angles, two-link inverse
//!   kinematics for the last two, eq. 9), polished by KKT Newton.
//! - [`force`]: force control (`k (q - q0) = J^T F` with `F` given).
//! - [`descent`]: energy minimisation on the constraint `tip(q) = target` (branch switching).
//! - [`bordered`]: the same KKT system in absolute angles, a tridiagonal matrix bordered by
//!   the tip Jacobian: Newton, sensitivities and inertia in O(n).
//! - [`kernels`]: the KKT operations a curve needs, dense or bordered, behind one enum.
//! - [`continuation`]: the KKT-tangent predictor, the Newton corrector, branch tracing.
//! - [`straight`]: straight chains, their lowest buckling mode and how curves leave it.
//! - [`curve`]: displacement sweeps, their points and events; [`follow_stable`] (continuation
//!   with branch switching) and [`follow_global`] (the grid's global minimum);
//!   [`sweep`]: their input.
//! - [`events`]: the event rules and their location on the continuous branch.
//! - [`batch`], [`rows`]: many curves in parallel.
//! - [`branches`]: bifurcation diagrams (every branch, its folds and bifurcation points).
//!
//! The pure-NumPy twin `chainstiff.reference` follows the same rules and tolerances.

pub mod batch;
pub mod bordered;
pub mod branches;
pub mod continuation;
pub mod curve;
pub mod descent;
pub mod events;
pub mod follow_global;
pub mod follow_stable;
pub mod force;
pub mod grid;
pub mod kernels;
pub mod kkt;
mod pool;
pub mod reduced;
pub mod rows;
mod sincos;
pub mod straight;
pub mod sweep;

use nalgebra::{Matrix2, Vector2};

use crate::chain::Chain;
use crate::kinematics::{energy, tip};
use crate::norms::max_entry;
use crate::shape::equilibrium_label;

pub use batch::force_deflection_curves;
pub use curve::{force_deflection, CurveOptions, Follow};
pub use force::equilibrium_under_force;
pub use grid::{default_grid, equilibria, GridOptions};
pub use kkt::tip_stiffness;

/// Kind of a stationary point: of the strain energy on the constraint (displacement control)
/// or of the potential energy (force control).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Min,
    Saddle,
    Max,
}

impl Kind {
    /// `"min"`, `"saddle"` or `"max"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Min => "min",
            Kind::Saddle => "saddle",
            Kind::Max => "max",
        }
    }
}

/// An equilibrium of a loaded chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Equilibrium {
    /// Joint angles `q` (radians).
    pub angles: Vec<f64>,
    /// Tip force `F = (fx, fy)` in the base frame (compression: `fx < 0`).
    pub force: Vector2<f64>,
    /// Strain energy `1/2 sum k (q - q0)^2`.
    pub energy: f64,
    pub kind: Kind,
    /// Shape label (`"U+"`, `"Z-"`, `"straight"`, ...).
    pub label: String,
    /// Tip deflection `x0 - x`, `y - y0`.
    pub dx: f64,
    pub dy: f64,
    /// `dF / d tip` (rows fx, fy; columns x, y); NaN where the KKT matrix is singular.
    pub tip_stiffness: Matrix2<f64>,
}

impl Equilibrium {
    /// `kind == Min`.
    pub fn stable(&self) -> bool {
        self.kind == Kind::Min
    }
    /// `-fx`.
    pub fn axial_load(&self) -> f64 {
        -self.force.x
    }

    pub(crate) fn build(
        chain: &Chain,
        q: Vec<f64>,
        f: Vector2<f64>,
        kind: Kind,
    ) -> crate::Result<Self> {
        let p = tip(chain, &q);
        let p0 = tip(chain, chain.initial_angles());
        let ks = kkt::kkt_stiffness(chain, &q, f)?;
        Ok(Equilibrium {
            energy: energy(chain, &q),
            label: equilibrium_label(chain.lengths(), &q),
            dx: p0.x - p.x,
            dy: p.y - p0.y,
            tip_stiffness: ks,
            angles: q,
            force: f,
            kind,
        })
    }
}

/// Target tip `tip(q0) + (-dx, +dy)` (docs/theory.md §1).
pub(crate) fn target(chain: &Chain, dx: f64, dy: f64) -> Vector2<f64> {
    tip(chain, chain.initial_angles()) + Vector2::new(-dx, dy)
}

/// Torque scale of the tolerances: `max k + |F| sum L`.
pub(crate) fn tscale(chain: &Chain, f: Vector2<f64>) -> f64 {
    let kmax = max_entry(chain.stiffness());
    kmax + f.norm() * chain.total_length()
}

/// Checks that `target` is within the chain's reach: `|target| <= sum L` and
/// `>= max(0, 2 max L - sum L)` (small relative slack for round-off).
pub(crate) fn check_reach(chain: &Chain, t: Vector2<f64>) -> crate::Result<()> {
    let sum_l = chain.total_length();
    let lmax = max_entry(chain.lengths());
    let rmin = (2.0 * lmax - sum_l).max(0.0);
    let r = t.norm();
    let slack = 1e-12 * sum_l;
    if r > sum_l + slack {
        return Err(crate::Error::Unreachable {
            x: t.x,
            y: t.y,
            reason: format!(
                "its distance from the base {r:.6} exceeds the chain length {sum_l:.6}"
            ),
        });
    }
    if r + slack < rmin {
        return Err(crate::Error::Unreachable {
            x: t.x,
            y: t.y,
            reason: format!(
                "its distance from the base {r:.6} is below the minimum reach {rmin:.6} (2 max L - sum L)"
            ),
        });
    }
    Ok(())
}

pub(crate) fn check_finite(name: &'static str, v: f64) -> crate::Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(crate::Error::invalid(
            name,
            None,
            format!("must be finite, got {v}"),
        ))
    }
}
