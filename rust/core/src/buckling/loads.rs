//! The lowest buckling loads of many chains at once, with the shape class of the first mode.
//!
//! Row-major `(B, n)` lengths and stiffnesses; for each row `b` the `count` lowest loads
//! `P_1 <= ... <= P_count` of the pencil `P y = P T y` (ascending, zero for the mechanism
//! modes of a chain with two or more passive joints) and, when asked for, the first mode's
//! label (`U`, `Z`, `ZU`), joint sign pattern, half-wave count and joint angles.
//!
//! Each row is solved exactly as a single call of [`super::buckling_modes`] with the same
//! method and `count` would solve it (the banded solver's loads come from a per-thread
//! [`Banded`] workspace, whose `j`-th load does not depend on how many are asked for, and
//! the first mode from a per-thread [`FirstMode`] workspace at that load), so
//! the numbers do not depend on the number of threads nor on how the rows are split.
//!
//! Three policies for a bad row: fail with the first one (lowest index), write NaN for rows
//! whose *input* is invalid (a solver failure is still an error: never a silent NaN), or
//! write NaN for every failing row and return all their errors (a sweep that reports each
//! bad row and computes the rest).

use rayon::prelude::*;

use super::banded::{Banded, FirstMode};
use super::batch::{OnInvalid, RowError};
use super::{buckling_modes, Method, Mode, AUTO_CROSSOVER};
use crate::chain::{validate, Chain};
use crate::error::{Error, Result};

/// Rows handed to a rayon task at a time (also the cancellation granularity).
const ROWS_PER_TASK: usize = 256;

/// Code of a first-mode label in [`FirstModes::label`].
pub const LABEL_U: u8 = 0;
/// See [`LABEL_U`].
pub const LABEL_Z: u8 = 1;
/// See [`LABEL_U`].
pub const LABEL_ZU: u8 = 2;
/// A row without a result (NaN loads).
pub const LABEL_NONE: u8 = 255;

/// What a batch does with a bad row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// As [`OnInvalid`]: fail with the first bad row, or NaN for invalid input only.
    Batch(OnInvalid),
    /// NaN for every failing row (invalid input or solver failure); all errors returned.
    Collect,
}

/// Output buffers of the first mode of each row (`rows` rows of `n` joints).
#[derive(Debug)]
pub struct FirstModes<'a> {
    /// [`LABEL_U`], [`LABEL_Z`], [`LABEL_ZU`] or [`LABEL_NONE`]; `rows` values.
    pub label: &'a mut [u8],
    /// Half-waves of the first mode (0 for a row without a result); `rows` values.
    pub half_waves: &'a mut [u32],
    /// ASCII `+`, `-`, `0` per joint (NUL for a row without a result); `rows * n` bytes.
    pub signs: &'a mut [u8],
    /// Joint angles of the first mode (unit norm with `fy`, first non-zero angle > 0; NaN
    /// for a row without a result); `rows * n` values.
    pub angles: &'a mut [f64],
}

fn label_code(label: &str) -> u8 {
    match label {
        "U" => LABEL_U,
        "Z" => LABEL_Z,
        _ => LABEL_ZU,
    }
}

/// The solver [`super::buckling_modes`] uses for `method` with `Some(count)` on `n` links.
fn resolve(method: Method, n: usize) -> Method {
    match method {
        Method::Auto if n <= AUTO_CROSSOVER => Method::Dense,
        Method::Auto => Method::Banded,
        m => m,
    }
}

/// Per-thread workspaces of the banded path: loads, then the first mode from the first load.
#[derive(Debug, Default)]
struct Workspace {
    loads: Banded,
    first: FirstMode,
}

/// One row: `count` loads into `loads` and, when `want_mode`, the first mode.
fn solve_row(
    ws: &mut Workspace,
    method: Method,
    l: &[f64],
    k: &[f64],
    loads: &mut [f64],
    want_mode: bool,
) -> Result<Option<Mode>> {
    validate(l, k)?;
    let count = loads.len();
    let fill = |loads: &mut [f64], got: &[f64]| -> Result<()> {
        if got.len() != loads.len() {
            return Err(Error::NoConvergence {
                method: "banded",
                iterations: 0,
                residual: f64::NAN,
                hint: format!("{} of {} loads found", got.len(), loads.len()),
            });
        }
        loads.copy_from_slice(got);
        Ok(())
    };
    match resolve(method, l.len()) {
        Method::Banded => {
            let v = ws.loads.loads(l, k, count)?;
            fill(loads, &v)?;
            if want_mode {
                // The first mode of `analysis(.., count)` is computed from the first load
                // before any later one, and that load does not depend on `count`: the
                // shape from `loads[0]` is that of a single `buckling_modes` call.
                ws.first.mode(l, k, loads[0]).map(Some)
            } else {
                Ok(None)
            }
        }
        m => {
            let chain = Chain::new(l.to_vec(), k.to_vec(), None)?;
            let a = buckling_modes(&chain, m, Some(count))?;
            let v: Vec<f64> = a.modes.iter().map(|md| md.load).collect();
            fill(loads, &v)?;
            Ok(a.modes.into_iter().next())
        }
    }
}

/// The `count` lowest loads of each row of the row-major `(rows, n)` arrays into `loads`
/// (`rows * count` values, row-major) and, when `first` is given, the first mode of each row
/// (see [`FirstModes`]). `method` resolves as in [`super::buckling_modes`] with a `count`.
/// `first_row` is the index of the first row in the caller's numbering (error messages).
///
/// Returns the errors of the bad rows, lowest index first: empty on success; under
/// [`Policy::Collect`] every bad row; otherwise `Err` with the first one that fails the
/// batch.
#[allow(clippy::too_many_arguments)]
pub fn buckling_loads(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    count: usize,
    method: Method,
    loads: &mut [f64],
    first: Option<FirstModes<'_>>,
    policy: Policy,
    first_row: usize,
) -> std::result::Result<Vec<RowError>, RowError> {
    let whole = |error: Error| RowError { row: None, error };
    let rows = loads.len().checked_div(count).unwrap_or(0);
    if n < 2 {
        return Err(whole(Error::invalid(
            "lengths",
            None,
            format!("must have at least 2 links per row, got {n}"),
        )));
    }
    if count == 0 || count > n - 1 {
        return Err(whole(Error::invalid(
            "count",
            None,
            format!("must be between 1 and n - 1 = {}, got {count}", n - 1),
        )));
    }
    if loads.len() != rows * count || lengths.len() != rows * n || stiffness.len() != rows * n {
        return Err(whole(Error::invalid(
            "stiffness",
            None,
            format!(
                "must have the shape of lengths ({rows}, {n}), got {} values for {} lengths",
                stiffness.len(),
                lengths.len()
            ),
        )));
    }
    if let Some(f) = &first {
        if f.label.len() != rows
            || f.half_waves.len() != rows
            || f.signs.len() != rows * n
            || f.angles.len() != rows * n
        {
            return Err(whole(Error::invalid(
                "first",
                None,
                "mode buffers must have one entry per row (labels) or per joint (signs, angles)",
            )));
        }
    }
    if rows == 0 {
        return Ok(Vec::new());
    }

    // Disjoint per-task output slices, so each task writes its rows only.
    struct Task<'a> {
        start: usize,
        loads: &'a mut [f64],
        first: Option<FirstModes<'a>>,
    }
    let mut tasks: Vec<Task<'_>> = Vec::with_capacity(rows.div_ceil(ROWS_PER_TASK));
    let mut rest_loads = loads;
    let mut rest_first = first;
    let mut start = 0;
    while start < rows {
        let r = ROWS_PER_TASK.min(rows - start);
        let (a, b) = std::mem::take(&mut rest_loads).split_at_mut(r * count);
        rest_loads = b;
        let f = match rest_first.take() {
            Some(f) => {
                let (l0, l1) = f.label.split_at_mut(r);
                let (h0, h1) = f.half_waves.split_at_mut(r);
                let (s0, s1) = f.signs.split_at_mut(r * n);
                let (q0, q1) = f.angles.split_at_mut(r * n);
                rest_first = Some(FirstModes {
                    label: l1,
                    half_waves: h1,
                    signs: s1,
                    angles: q1,
                });
                Some(FirstModes {
                    label: l0,
                    half_waves: h0,
                    signs: s0,
                    angles: q0,
                })
            }
            None => None,
        };
        tasks.push(Task {
            start,
            loads: a,
            first: f,
        });
        start += r;
    }

    let token = crate::cancel::current();
    let results: Vec<std::result::Result<Vec<(usize, Error)>, Error>> = tasks
        .into_par_iter()
        .map_init(Workspace::default, |ws, mut t| {
            let run = |ws: &mut Workspace, t: &mut Task<'_>| -> Result<Vec<(usize, Error)>> {
                crate::cancel::check()?;
                let mut errs = Vec::new();
                let r = t.loads.len() / count;
                for i in 0..r {
                    let row = t.start + i;
                    let l = &lengths[row * n..(row + 1) * n];
                    let k = &stiffness[row * n..(row + 1) * n];
                    let out = &mut t.loads[i * count..(i + 1) * count];
                    match solve_row(ws, method, l, k, out, t.first.is_some()) {
                        Ok(mode) => {
                            if let (Some(f), Some(m)) = (t.first.as_mut(), mode) {
                                f.label[i] = label_code(m.label);
                                f.half_waves[i] = m.half_waves as u32;
                                f.signs[i * n..(i + 1) * n].copy_from_slice(m.signs.as_bytes());
                                f.angles[i * n..(i + 1) * n].copy_from_slice(&m.angles);
                            }
                        }
                        Err(e) => {
                            out.fill(f64::NAN);
                            if let Some(f) = t.first.as_mut() {
                                f.label[i] = LABEL_NONE;
                                f.half_waves[i] = 0;
                                f.signs[i * n..(i + 1) * n].fill(0);
                                f.angles[i * n..(i + 1) * n].fill(f64::NAN);
                            }
                            let invalid_input = matches!(e, Error::InvalidInput { .. });
                            let report = match policy {
                                Policy::Collect => true,
                                Policy::Batch(OnInvalid::Raise) => true,
                                // a solver failure on a valid row is never a silent NaN
                                Policy::Batch(OnInvalid::Nan) => !invalid_input,
                            };
                            if report {
                                errs.push((row, e));
                                if policy != Policy::Collect {
                                    break; // this task's first failure is all that counts
                                }
                            }
                        }
                    }
                }
                Ok(errs)
            };
            match &token {
                Some(tok) => crate::cancel::scope(tok, || run(ws, &mut t)),
                None => run(ws, &mut t),
            }
        })
        .collect();

    let mut errors = Vec::new();
    for r in results {
        match r {
            Ok(v) => errors.extend(v.into_iter().map(|(row, error)| RowError {
                row: Some(first_row + row),
                error,
            })),
            Err(e) => return Err(whole(e)),
        }
    }
    if policy != Policy::Collect {
        if let Some(e) = errors.into_iter().next() {
            return Err(e);
        }
        return Ok(Vec::new());
    }
    Ok(errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_like_rows_and_labels() {
        // two links, passive base: one load 2k/L; four uniform links: the paper's 0.924
        let l = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let k = [1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0];
        let mut loads = vec![0.0; 2 * 3];
        let mut label = vec![0u8; 2];
        let mut hw = vec![0u32; 2];
        let mut signs = vec![0u8; 8];
        let mut q = vec![0.0; 8];
        let first = FirstModes {
            label: &mut label,
            half_waves: &mut hw,
            signs: &mut signs,
            angles: &mut q,
        };
        let errs = buckling_loads(
            &l,
            &k,
            4,
            3,
            Method::Banded,
            &mut loads,
            Some(first),
            Policy::Batch(OnInvalid::Raise),
            0,
        )
        .unwrap();
        assert!(errs.is_empty());
        assert!((loads[0] - 0.924).abs() < 1e-3, "{loads:?}");
        assert!(loads[0] < loads[1] && loads[1] < loads[2]);
        assert_eq!(label, [LABEL_U, LABEL_U]);
        assert_eq!(&signs[..4], b"+---");
    }

    #[test]
    fn first_mode_workspace_gives_the_single_call_mode() {
        // rows of 2..=40 links reusing one workspace in both orders (growing and shrinking
        // buffers): elastic and passive base, a mechanism (two passive joints), spread data
        let mut rows: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        let mut s = 7u64;
        let mut r = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [2usize, 3, 4, 7, 40, 5, 3] {
            let l: Vec<f64> = (0..n).map(|_| 0.2 + 2.0 * r()).collect();
            let mut k: Vec<f64> = (0..n).map(|_| 10f64.powf(6.0 * r() - 3.0)).collect();
            rows.push((l.clone(), k.clone()));
            k[0] = 0.0;
            rows.push((l.clone(), k.clone()));
            if n >= 3 {
                k[n - 1] = 0.0;
                rows.push((l, k));
            }
        }
        let mut ws = Workspace::default();
        for (l, k) in rows.iter().chain(rows.iter().rev()) {
            let mut load = [0.0];
            let got = solve_row(&mut ws, Method::Banded, l, k, &mut load, true)
                .unwrap()
                .unwrap();
            let want = super::super::banded::analysis(l, k, 1).unwrap();
            assert_eq!(load[0], want.critical_force);
            assert_eq!(got, want.modes[0], "n = {}, k = {k:?}", l.len());
        }
    }

    #[test]
    fn bad_rows_are_named_by_their_global_index() {
        let l = [1.0, 1.0, 1.0, -1.0];
        let k = [1.0, 1.0, 1.0, 1.0];
        let mut loads = vec![0.0; 2];
        let e = buckling_loads(
            &l,
            &k,
            2,
            1,
            Method::Banded,
            &mut loads,
            None,
            Policy::Batch(OnInvalid::Raise),
            1000,
        )
        .unwrap_err();
        assert_eq!(e.row, Some(1001));
        let errs = buckling_loads(
            &l,
            &k,
            2,
            1,
            Method::Banded,
            &mut loads,
            None,
            Policy::Collect,
            0,
        )
        .unwrap();
        assert_eq!(errs.len(), 1);
        assert!(loads[0] > 0.0 && loads[1].is_nan());
    }
}
