//! Critical forces of many chains at once: row-major `(B, n)` lengths and stiffnesses, one
//! load per row, in parallel on the current rayon pool (the caller picks it with
//! `ThreadPool::install`).
//!
//! Each row is validated and solved independently by the banded solver (O(n), exact: the
//! same numbers as single calls) with a per-thread [`Banded`] workspace, so there is no
//! allocation per row and the results do not depend on the number of threads or on how rows
//! are split among them.
//!
//! The batch is cancellable: the token installed on the calling thread
//! ([`crate::cancel::current`]) is read before the fan-out and polled before every row, so a
//! cancelled batch returns [`Error::Interrupted`] within one row's work.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use rayon::prelude::*;

use super::banded::Banded;
use super::lanes;
use crate::cancel;
use crate::chain::validate;
use crate::error::Error;

crate::named_options! {
    /// What a batch does with a row that is not a valid chain (or whose solve fails).
    pub enum OnInvalid("on_invalid") {
        /// Fail with the error of the first bad row (lowest index).
        Raise = "raise",
        /// Write NaN for that row and go on.
        Nan = "nan",
    }
}

/// A batch failure: the error of row `row` (or of the whole input when `row` is `None`).
#[derive(Debug, Clone, PartialEq)]
pub struct RowError {
    pub row: Option<usize>,
    pub error: Error,
}

impl fmt::Display for RowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.row {
            Some(r) => write!(f, "row {r}: {}", self.error),
            None => write!(f, "{}", self.error),
        }
    }
}

impl std::error::Error for RowError {}

/// Rows handed to a rayon task at a time.
const ROWS_PER_TASK: usize = 512;

/// Critical force of each row of the row-major `(out.len(), n)` arrays `lengths` and
/// `stiffness` into `out` (force units; `0.0` for a mechanism). `first_row` is the index of
/// the first row in the caller's numbering (for error messages when the caller works in
/// chunks).
pub fn critical_forces(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: &mut [f64],
    on_invalid: OnInvalid,
    first_row: usize,
) -> Result<(), RowError> {
    critical_forces_counted(lengths, stiffness, n, out, on_invalid, first_row, None)
}

/// [`critical_forces`], adding to `done` the number of rows finished as the work proceeds
/// (every [`ROWS_PER_TASK`] rows; a progress bar reads it from another thread).
pub fn critical_forces_counted(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: &mut [f64],
    on_invalid: OnInvalid,
    first_row: usize,
    done: Option<&AtomicUsize>,
) -> Result<(), RowError> {
    let rows = out.len();
    // rows * n may overflow usize (a caller-given n): then no slice can have that shape
    let size = rows.checked_mul(n);
    if size != Some(lengths.len()) || size != Some(stiffness.len()) {
        return Err(RowError {
            row: None,
            error: Error::invalid(
                "stiffness",
                None,
                format!(
                    "must have the shape of lengths ({rows}, {n}), got {} values for {} lengths",
                    stiffness.len(),
                    lengths.len()
                ),
            ),
        });
    }
    if rows == 0 {
        return Ok(());
    }
    if n < 2 {
        return Err(RowError {
            row: None,
            error: Error::invalid(
                "lengths",
                None,
                format!("must have at least 2 links per row, got {n}"),
            ),
        });
    }
    let first_err: Mutex<Option<(usize, Error)>> = Mutex::new(None);
    let token = cancel::current();
    let interrupted = AtomicBool::new(false);
    out.par_chunks_mut(ROWS_PER_TASK)
        .enumerate()
        .for_each_init(Banded::new, |ws, (c, chunk)| {
            if token.as_ref().is_some_and(|t| t.is_cancelled()) {
                interrupted.store(true, Ordering::Relaxed);
                return;
            }
            let mut solve_row = |r: usize, slot: &mut f64| {
                let row = c * ROWS_PER_TASK + r;
                let l = &lengths[row * n..(row + 1) * n];
                let k = &stiffness[row * n..(row + 1) * n];
                let res = validate(l, k).and_then(|_| ws.critical_force(l, k));
                match res {
                    Ok(v) => *slot = v,
                    Err(e) => {
                        *slot = f64::NAN;
                        // `on_invalid` is about bad input; a solver failure on a valid row is
                        // always reported, never turned into a silent NaN.
                        let invalid_input = matches!(e, Error::InvalidInput { .. });
                        if on_invalid == OnInvalid::Raise || !invalid_input {
                            if let Ok(mut g) = first_err.lock() {
                                let earlier = match g.as_ref() {
                                    Some((r0, _)) => row < *r0,
                                    None => true,
                                };
                                if earlier {
                                    *g = Some((row, e));
                                }
                            }
                        }
                    }
                }
            };
            // short chains: eight at a time in SIMD lanes, the rows it cannot certify (and
            // bad rows, for their error) one by one as below
            if lanes::supports(n) {
                let rows = c * ROWS_PER_TASK * n..(c * ROWS_PER_TASK + chunk.len()) * n;
                let (l, k) = (&lengths[rows.clone()], &stiffness[rows]);
                lanes::critical_forces(l, k, n, chunk, &mut solve_row);
            } else {
                chunk
                    .iter_mut()
                    .enumerate()
                    .for_each(|(r, s)| solve_row(r, s));
            }
            if let Some(d) = done {
                d.fetch_add(chunk.len(), Ordering::Relaxed);
            }
        });
    if interrupted.into_inner() {
        return Err(RowError {
            row: None,
            error: Error::Interrupted,
        });
    }
    match first_err.into_inner() {
        Ok(Some((row, error))) => Err(RowError {
            row: Some(first_row + row),
            error,
        }),
        _ => Ok(()),
    }
}
