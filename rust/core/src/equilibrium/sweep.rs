//! Validation of a curve's input: the sweep `dx_values` (non-empty, finite, strictly
//! increasing), `dy`, every target within the chain's reach, and the [`CurveOptions`].
//! Errors name the argument and the index.

use super::curve::CurveOptions;
use super::{check_finite, check_reach, target};
use crate::chain::Chain;
use crate::error::{Error, Result};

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
    let at = |i: usize, why: String| Err(Error::invalid("dx_values", Some(i), why));
    for (i, &d) in dxs.iter().enumerate() {
        if !d.is_finite() {
            return at(i, format!("must be finite, got {d}"));
        }
        if i > 0 && d <= dxs[i - 1] {
            return at(
                i,
                format!("must be strictly increasing, got {d} after {}", dxs[i - 1]),
            );
        }
    }
    Ok(())
}

/// Smallest admissible `hmin` (times `sum L`): 1e-12 is about 4500 rounding steps of a dx
/// of the order of `sum L`.
pub const MIN_SUBSTEP: f64 = 1e-12;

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
