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
//! the first mode from that load in a per-thread [`FirstShape`] workspace), so
//! the numbers do not depend on the number of threads nor on how the rows are split.
//!
//! Three policies for a bad row: fail with the first one (lowest index), write NaN for rows
//! whose *input* is invalid (a solver failure is still an error: never a silent NaN), or
//! write NaN for every failing row and return all their errors (a sweep that reports each
//! bad row and computes the rest).

use super::tridiagonal::TridiagonalLu;
use rayon::prelude::*;

use super::banded::Banded;
use super::batch::{OnInvalid, RowError};
use super::lanes;
use super::pencil::{energy_factor, joint_angles, transverse_reaction};
use super::spectrum;
use super::tolerances::SHAPE_OF_LOAD;
use super::{buckling_modes, Method, Mode};
use crate::chain::{validate, Chain};
use crate::error::{Error, Result};
use crate::norms::max_abs;
use crate::shape;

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

/// The solver [`super::buckling_modes`] uses for `method`: `Auto` is the banded solver.
fn resolve(method: Method) -> Method {
    match method {
        Method::Auto => Method::Banded,
        m => m,
    }
}

/// Scales `x` to unit max-norm; false when it vanished or is not finite.
fn normalise(x: &mut [f64]) -> bool {
    let mx = max_abs(x);
    if !(mx > 0.0 && mx.is_finite()) {
        return false;
    }
    let s = 1.0 / mx;
    x.iter_mut().for_each(|v| *v *= s);
    true
}

/// Reusable workspace for the first mode of a chain from its certified lowest load `P > 0`,
/// allocation-free once sized. The banded solver's first shape step for step: node
/// displacements `y` from the tridiagonal form `(K' T - P I + kappa t e_1^T) y = 0`
/// (`K' = diag(k_2..k_n)`, `t = T^-1 e_1`, `kappa = k_1 / L_1^2`): with a passive base by
/// three steps of inverse iteration (tridiagonal LU with pivoting) from the same
/// deterministic start vector, with an elastic base as `y = (K' T - P I)^-1 t` (the null
/// vector, see [`FirstShape::compute`]); then `q = Dq y`, `(q, fy)` scaled to unit norm with the
/// first non-zero angle positive, and the Rayleigh-quotient check (eq. 39 within `1e-6` of
/// `P`). A row that fails any step (a zero load, a breakdown, the check) takes the general
/// path, [`spectrum::analysis`], which then does exactly what a single call does.
#[derive(Debug, Default)]
struct FirstShape {
    t0: Vec<f64>,
    t1: Vec<f64>,
    m_lu: TridiagonalLu,
    w: Vec<f64>,
    x: Vec<f64>,
    /// Joint angles of the mode (unit norm with `fy`).
    q: Vec<f64>,
    lateral: Vec<f64>,
    /// ASCII `+`, `-`, `0` per joint.
    signs: Vec<u8>,
    half_waves: usize,
    label: &'static str,
}

impl FirstShape {
    /// Three steps of inverse iteration with the factored `M = K' T - P I` (passive base)
    /// from the banded solver's start vector for mode 0, into `x` (max-norm 1, or not finite).
    fn inverse_iteration(&mut self, lengths: &[f64]) {
        let m = lengths.len() - 1;
        // a half-sine-like bump plus a small deterministic perturbation
        let total: f64 = lengths.iter().sum();
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut s = 0.0;
        self.x.clear();
        for &len in &lengths[..m] {
            s += len;
            let bump = s * (total - s) / (total * total);
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
            self.x.push(bump + 1e-3 * r);
        }
        for _ in 0..3 {
            if !normalise(&mut self.x) {
                return;
            }
            self.m_lu.solve(&mut self.x);
        }
    }

    /// The first mode at `load` into `q`, `signs`, `half_waves`, `label`; false when the
    /// general path must compute it.
    fn compute(&mut self, lengths: &[f64], stiffness: &[f64], load: f64) -> bool {
        let n = lengths.len();
        let m = n - 1;
        let positive = load > 0.0; // false for NaN too
        if !positive {
            return false;
        }
        // T = Dt^T diag(L) Dt: t0[i] = 1/L_i + 1/L_{i+1}, t1[i] = -1/L_{i+1}
        self.t0.clear();
        self.t1.clear();
        for i in 0..m {
            self.t0.push(1.0 / lengths[i] + 1.0 / lengths[i + 1]);
            if i + 1 < m {
                self.t1.push(-(1.0 / lengths[i + 1]));
            }
        }
        let (t0, t1, kp) = (&self.t0, &self.t1, &stiffness[1..]);
        if !self.m_lu.factor(
            m,
            |i| kp[i] * t0[i] - load,
            |i| kp[i + 1] * t1[i],
            |i| kp[i] * t1[i],
        ) {
            return false;
        }
        let kappa = stiffness[0] / (lengths[0] * lengths[0]);
        self.w.clear();
        self.w.resize(m, 0.0);
        if kappa > 0.0 {
            // t = T^-1 e_1 up to a positive factor: t_i ∝ L_{i+1} + .. + L_{n-1} (0-based
            // links; suffix sums, no solve)
            let mut suffix = 0.0;
            for i in (0..m).rev() {
                suffix += lengths[i + 1];
                self.w[i] = suffix;
            }
            self.m_lu.solve(&mut self.w);
        }
        if kappa > 0.0 {
            // At an eigenvalue of `M + kappa t e_1^T` (`M = K' T - P I`) its null vector is
            // `w = M^-1 t`: `(M + kappa t e_1^T) w = t (1 + kappa w_1)`, and the determinant
            // lemma makes `1 + kappa w_1` vanish there. (Inverse iteration with the
            // Sherman-Morrison correction divides by that vanishing number.)
            self.x.clear();
            self.x.extend_from_slice(&self.w);
            if !normalise(&mut self.x) {
                return false;
            }
        } else {
            self.inverse_iteration(lengths);
            if !normalise(&mut self.x) {
                return false;
            }
        }
        self.q.clear();
        self.q.resize(n, 0.0);
        joint_angles(lengths, &self.x, &mut self.q);
        // scaling and descriptors as for every mode (`make_mode`)
        let q = &mut self.q;
        let mut fy = transverse_reaction(lengths, stiffness, q, load);
        let norm = (q.iter().map(|v| v * v).sum::<f64>() + fy * fy).sqrt();
        let qmax = max_abs(q);
        let first = q
            .iter()
            .find(|v| v.abs() > 1e-8 * qmax)
            .copied()
            .unwrap_or(1.0);
        let sc = if first < 0.0 { -1.0 } else { 1.0 } / if norm > 0.0 { norm } else { 1.0 };
        q.iter_mut().for_each(|v| *v *= sc);
        fy *= sc;
        let _ = fy;
        let ef = energy_factor(lengths, stiffness, q);
        let matches = (ef - load).abs() <= SHAPE_OF_LOAD * load; // false for NaN too
        if !matches {
            return false;
        }
        let (mut theta, mut y) = (0.0, 0.0);
        self.lateral.clear();
        for j in 0..n - 1 {
            theta += q[j];
            y += lengths[j] * theta;
            self.lateral.push(y);
        }
        self.half_waves = shape::half_waves(&self.lateral);
        let qm = max_abs(q);
        self.signs.clear();
        self.signs.extend(q.iter().map(|&v| {
            if qm == 0.0 || v.abs() <= 1e-8 * qm {
                b'0'
            } else if v > 0.0 {
                b'+'
            } else {
                b'-'
            }
        }));
        let text = std::str::from_utf8(&self.signs).unwrap_or("");
        self.label = shape::label(self.half_waves, text);
        true
    }
}

/// Per-thread workspaces: the banded loads, then the first mode from the first load.
#[derive(Debug, Default)]
struct Workspace {
    loads: Banded,
    first: FirstShape,
    /// Rows of the current task that the batch kernel left to the row solver.
    pending: Vec<bool>,
}

/// The first mode of a row, written by [`write_first`].
enum First {
    None,
    /// In the workspace's [`FirstShape`].
    Fast,
    General(Mode),
}

/// The first mode of a validated row from its certified critical force `load`. The first
/// mode of `analysis(.., count)` is computed from the first load before any later one, and
/// that load does not depend on `count`.
fn first_at(ws: &mut Workspace, l: &[f64], k: &[f64], load: f64) -> Result<First> {
    if ws.first.compute(l, k, load) {
        return Ok(First::Fast);
    }
    // the general path is the single call's own (twisted factorisation, inverse iteration
    // as its fallback), so a row succeeds wherever `buckling_modes(.., count=1)` does
    let a = spectrum::analysis(l, k, Some(1))?;
    Ok(a.modes
        .into_iter()
        .next()
        .map_or(First::None, First::General))
}

/// One row: `count` loads into `loads` and, when `want_mode`, the first mode.
fn solve_row(
    ws: &mut Workspace,
    method: Method,
    l: &[f64],
    k: &[f64],
    loads: &mut [f64],
    want_mode: bool,
) -> Result<First> {
    validate(l, k)?;
    let count = loads.len();
    let fill = |loads: &mut [f64], got: &[f64]| -> Result<()> {
        if got.len() != loads.len() {
            return Err(Error::breakdown(
                "banded",
                format!("{} of {} loads found", got.len(), loads.len()),
            ));
        }
        loads.copy_from_slice(got);
        Ok(())
    };
    match resolve(method) {
        Method::Banded => {
            if count == 1 {
                // the first load of `loads(.., 1)`, without its vector
                loads[0] = ws.loads.critical_force(l, k)?;
            } else {
                let v = spectrum::lowest_loads(&mut ws.loads, l, k, count)?;
                fill(loads, &v)?;
            }
            if !want_mode {
                return Ok(First::None);
            }
            first_at(ws, l, k, loads[0])
        }
        m => {
            let chain = Chain::new(l.to_vec(), k.to_vec(), None)?;
            let a = buckling_modes(&chain, m, Some(count))?;
            let v: Vec<f64> = a.modes.iter().map(|md| md.load).collect();
            fill(loads, &v)?;
            Ok(a.modes
                .into_iter()
                .next()
                .map_or(First::None, First::General))
        }
    }
}

/// Row `i` of `f` from the row's first mode.
fn write_first(f: &mut FirstModes<'_>, i: usize, n: usize, ws: &FirstShape, first: First) {
    let (label, hw, signs, q): (&str, usize, &[u8], &[f64]) = match &first {
        First::None => return,
        First::Fast => (ws.label, ws.half_waves, &ws.signs, &ws.q),
        First::General(m) => (m.label, m.half_waves, m.signs.as_bytes(), &m.angles),
    };
    f.label[i] = label_code(label);
    f.half_waves[i] = hw as u32;
    f.signs[i * n..(i + 1) * n].copy_from_slice(signs);
    f.angles[i * n..(i + 1) * n].copy_from_slice(q);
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
                // the critical forces of short chains eight at a time by the batch kernel
                // (bit for bit the single-chain numbers); the rows it does not certify (and
                // bad rows, for their error) by the row solver below
                let lanes_rows =
                    count == 1 && resolve(method) == Method::Banded && lanes::supports(n);
                ws.pending.clear();
                ws.pending.resize(r, !lanes_rows);
                if lanes_rows {
                    let rows = t.start * n..(t.start + r) * n;
                    let pending = &mut ws.pending;
                    lanes::critical_forces(
                        &lengths[rows.clone()],
                        &stiffness[rows],
                        n,
                        t.loads,
                        &mut |i, slot| {
                            *slot = f64::NAN;
                            pending[i] = true;
                        },
                    );
                }
                for i in 0..r {
                    let row = t.start + i;
                    let l = &lengths[row * n..(row + 1) * n];
                    let k = &stiffness[row * n..(row + 1) * n];
                    let out = &mut t.loads[i * count..(i + 1) * count];
                    let solved = if ws.pending[i] {
                        solve_row(ws, method, l, k, out, t.first.is_some())
                    } else if t.first.is_some() {
                        first_at(ws, l, k, out[0])
                    } else {
                        Ok(First::None)
                    };
                    match solved {
                        Ok(first) => {
                            if let Some(f) = t.first.as_mut() {
                                write_first(f, i, n, &ws.first, first);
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
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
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
        let mut fast_rows = 0;
        for (l, k) in rows.iter().chain(rows.iter().rev()) {
            let mut load = [0.0];
            let n = l.len();
            let got = solve_row(&mut ws, Method::Banded, l, k, &mut load, true).unwrap();
            let fast = matches!(got, First::Fast);
            let (mut lab, mut hw, mut sg, mut q) = ([0u8], [0u32], vec![0u8; n], vec![0.0; n]);
            let mut f = FirstModes {
                label: &mut lab,
                half_waves: &mut hw,
                signs: &mut sg,
                angles: &mut q,
            };
            write_first(&mut f, 0, n, &ws.first, got);
            let want = crate::buckling::banded::analysis(l, k, 1).unwrap();
            let m = &want.modes[0];
            assert_eq!(load[0], want.critical_force);
            fast_rows += usize::from(fast);
            if !fast {
                // the general path is the single call's
                let single = spectrum::analysis(l, k, Some(1)).unwrap();
                assert_eq!(q, single.modes[0].angles, "n = {n}, k = {k:?}");
            } else if k[0] == 0.0 {
                // inverse iteration step for step
                assert_eq!(q, m.angles, "n = {n}, k = {k:?}");
            } else {
                // the null vector of the elastic-base form: the same unit vector to rounding
                let d = q
                    .iter()
                    .zip(&m.angles)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(d < 1e-10, "n = {n}, k = {k:?}: {d}");
            }
            assert_eq!(sg, m.signs.as_bytes());
            assert_eq!(
                (lab[0], hw[0] as usize),
                (label_code(m.label), m.half_waves)
            );
        }
        // most rows take the allocation-free path (not the mechanisms, nor a 2-link chain
        // with a passive base, whose tridiagonal form is exactly singular)
        assert!(fast_rows >= rows.len(), "{fast_rows} of {}", 2 * rows.len());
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
