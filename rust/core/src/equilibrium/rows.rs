//! Force-deflection curves of many chains given as row-major `(B, n)` arrays, each row with
//! its own sweep or all on one, in parallel, with a policy for bad rows.
//!
//! Every row is computed by [`force_deflection`] exactly as a single call, so the numbers do
//! not depend on the thread count. Unlike [`super::batch::force_deflection_curves`] (which
//! fails the whole batch on the first bad row), a bad row can be left out (`None`) under
//! [`Policy::Batch`]`(OnInvalid::Nan)` (invalid input only) or [`Policy::Collect`] (every
//! failure, all returned), and errors name the row in the caller's numbering (`first_row`).

use rayon::prelude::*;

use super::curve::{force_deflection, Curve, CurveOptions, Follow};
use super::sweep::check_opts;
use crate::buckling::loads::Policy;
use crate::buckling::{OnInvalid, RowError};
use crate::chain::Chain;
use crate::error::{Error, Result};

/// Curves of the rows of `lengths`, `stiffness` and `initial_angles` (row-major, `n` per
/// row; `None`: straight). `dx_values` holds one sweep of `m` values shared by every row, or
/// `rows * m` values (row-major) when `per_row` is set.
///
/// Returns one entry per row (`None` for a row left out under the policy) and the errors of
/// the rows left out (only under [`Policy::Collect`]), or the first failing row's error.
#[allow(clippy::too_many_arguments)]
pub fn force_deflection_rows(
    lengths: &[f64],
    stiffness: &[f64],
    initial_angles: Option<&[f64]>,
    n: usize,
    dx_values: &[f64],
    m: usize,
    per_row: bool,
    follow: Follow,
    dy: f64,
    opts: &CurveOptions,
    policy: Policy,
    first_row: usize,
) -> std::result::Result<(Vec<Option<Curve>>, Vec<RowError>), RowError> {
    let whole = |error: Error| RowError { row: None, error };
    check_opts(opts).map_err(whole)?;
    super::check_finite("dy", dy).map_err(whole)?;
    if n == 0 {
        return Err(whole(Error::invalid(
            "lengths",
            None,
            "must have at least 1 link per row",
        )));
    }
    let rows = lengths.len() / n;
    let shape_ok = lengths.len() == rows * n
        && stiffness.len() == rows * n
        && initial_angles.map_or(true, |q| q.len() == rows * n)
        && Some(dx_values.len())
            == if per_row {
                rows.checked_mul(m)
            } else {
                Some(m)
            };
    if !shape_ok {
        return Err(whole(Error::invalid(
            "stiffness",
            None,
            format!("lengths, stiffness, initial_angles and dx_values must have {rows} rows"),
        )));
    }
    let token = crate::cancel::current();
    let results: Vec<Result<Curve>> = (0..rows)
        .into_par_iter()
        .map(|r| {
            let run = || -> Result<Curve> {
                crate::cancel::check()?;
                let row = |a: &[f64]| a[r * n..(r + 1) * n].to_vec();
                let chain = Chain::new(row(lengths), row(stiffness), initial_angles.map(row))?;
                let dx = if per_row {
                    &dx_values[r * m..(r + 1) * m]
                } else {
                    dx_values
                };
                force_deflection(&chain, dx, follow, dy, opts)
            };
            match &token {
                Some(t) => crate::cancel::scope(t, run),
                None => run(),
            }
        })
        .collect();
    let mut curves = Vec::with_capacity(rows);
    let mut errors = Vec::new();
    for (r, res) in results.into_iter().enumerate() {
        match res {
            Ok(c) => curves.push(Some(c)),
            Err(e @ (Error::Interrupted | Error::OutOfMemory { .. })) => return Err(whole(e)),
            Err(error) => {
                let invalid_input = matches!(error, Error::InvalidInput { .. });
                let e = RowError {
                    row: Some(first_row + r),
                    error,
                };
                match policy {
                    Policy::Collect => errors.push(e),
                    Policy::Batch(OnInvalid::Nan) if invalid_input => {}
                    Policy::Batch(_) => return Err(e),
                }
                curves.push(None);
            }
        }
    }
    Ok((curves, errors))
}
