//! The lowest buckling mode of a straight chain, where a curve leaves the straight shape
//! (the `bifurcation` event): taken from the buckling module's banded solver (DESIGN §2).

use crate::buckling::{self, Method, Mode};
use crate::chain::Chain;

/// Lowest buckling mode of the straight chain with `chain`'s lengths and stiffnesses: load,
/// angles and transverse reaction, `(angles, fy)` of unit norm, first angle positive.
pub(crate) fn lowest_mode(chain: &Chain) -> Option<Mode> {
    buckling::buckling_modes(chain, Method::Banded, Some(1))
        .ok()?
        .modes
        .into_iter()
        .next()
}
