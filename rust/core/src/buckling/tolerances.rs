//! The relative tolerances of the buckling solvers, named once. (The reference solves the
//! pencil densely and needs none of them; the shape thresholds both share are in `shape.rs`
//! and `reference/shape.py`.)

/// Half-width, relative to the load, of the interval whose two Sturm counts certify a load
/// of a chain of `m + 1` links (and the Laguerre iteration's stopping step): `1e-13`, widened
/// like `sqrt(m)` beyond 10^4 links, where the rounding of the counting sweep grows so.
pub(crate) fn certificate_width(m: usize) -> f64 {
    1e-13 * (m as f64 / 1e4).sqrt().max(1.0)
}

/// Relative slack on the Sturm upper bound of the loads (Gershgorin plus the elastic-base
/// term), so that rounding in the bound itself never cuts off the largest load.
pub(crate) const UPPER_BOUND_SLACK: f64 = 1e-12;

/// A computed shape is the mode of its certified load when its Rayleigh quotient is within
/// this relative distance of the load (inverse iteration lands on the right eigenvector
/// long before the quotient agrees to rounding).
pub(crate) const SHAPE_OF_LOAD: f64 = 1e-6;

/// The same acceptance for the gradient's mode, whose derivatives need the shape to more
/// digits.
pub(crate) const GRADIENT_SHAPE_OF_LOAD: f64 = 1e-8;

/// A mode's Rayleigh quotient (eq. 39) agrees with its certified load to this relative
/// distance, else the shape is refined (or, failing that, reported as an error).
pub(crate) const RAYLEIGH_EXACT: f64 = 1e-12;
