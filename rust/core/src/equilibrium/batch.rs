//! Many curves at once: one chain per row of `(B, n)` arrays, in parallel with rayon. Each
//! row is computed exactly as a single call, so the numbers do not depend on the thread count.
//! Cancellable: the caller's token ([`crate::cancel::current`]) is checked before each curve
//! and installed in each task, so the curve loops' own checks see it.

use rayon::prelude::*;

use super::curve::{force_deflection, Curve, CurveOptions, Follow};
use crate::cancel;
use crate::chain::Chain;
use crate::error::{Error, Result};

/// Prefixes an error of row `row` so the message names it; keeps the variant.
fn at_row(e: Error, row: usize) -> Error {
    match e {
        Error::InvalidInput {
            name,
            index,
            reason,
        } => {
            let entry = index.map(|i| format!(", entry {i}")).unwrap_or_default();
            Error::InvalidInput {
                name,
                index: Some(row),
                reason: format!("(row {row}{entry}) {reason}"),
            }
        }
        Error::NoConvergence {
            method,
            iterations,
            residual,
            hint,
        } => Error::NoConvergence {
            method,
            iterations,
            residual,
            hint: format!("row {row}: {hint}"),
        },
        Error::Breakdown { method, what } => Error::Breakdown {
            method,
            what: format!("row {row}: {what}"),
        },
        Error::Unreachable { x, y, reason } => Error::Unreachable {
            x,
            y,
            reason: format!("row {row}: {reason}"),
        },
        e @ (Error::OutOfMemory { .. } | Error::Interrupted) => e,
    }
}

/// Curves of `B` chains: `lengths[b]`, `stiffness[b]`, `initial_angles[b]` (None: straight),
/// all on the same sweep. Errors name the first bad row (lowest index).
pub fn force_deflection_curves(
    lengths: &[Vec<f64>],
    stiffness: &[Vec<f64>],
    initial_angles: Option<&[Vec<f64>]>,
    dx_values: &[f64],
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
) -> Result<Vec<Curve>> {
    let b = lengths.len();
    super::sweep::check_opts(opts)?;
    super::sweep::check_dx_values(dx_values)?;
    super::check_finite("dy", dy)?;
    if stiffness.len() != b {
        return Err(Error::invalid(
            "stiffness",
            None,
            format!(
                "must have as many rows as lengths ({b}), got {}",
                stiffness.len()
            ),
        ));
    }
    if let Some(q0) = initial_angles {
        if q0.len() != b {
            return Err(Error::invalid(
                "initial_angles",
                None,
                format!("must have as many rows as lengths ({b}), got {}", q0.len()),
            ));
        }
    }
    let chains: Vec<Chain> = (0..b)
        .map(|r| {
            cancel::check()?;
            Chain::new(
                lengths[r].clone(),
                stiffness[r].clone(),
                initial_angles.map(|q| q[r].clone()),
            )
            .map_err(|e| at_row(e, r))
        })
        .collect::<Result<_>>()?;
    // The caller's cancellation token, handed to every task (it is a thread-local).
    let token = cancel::current();
    let out: Vec<Result<Curve>> = chains
        .par_iter()
        .enumerate()
        .map(|(r, c)| {
            let curve = || force_deflection(c, dx_values, follow, dy, opts);
            match &token {
                Some(t) => {
                    t.check()?;
                    cancel::scope(t, curve)
                }
                None => curve(),
            }
            .map_err(|e| at_row(e, r))
        })
        .collect();
    out.into_iter().collect()
}
