//! The paper's energy method (sections 2-3): scan the first `n - 2` angles on a grid, complete
//! each point by two-link inverse kinematics (eq. 9) on both elbow branches, keep grid points
//! near stationary points of the reduced energy (minima, maxima, saddle cells), polish each by
//! Newton on the KKT system, merge duplicates, sort by energy and classify. [`lattice`] is
//! the grid's index arithmetic, [`scan`] the scan and its candidates; this module seeds,
//! polishes, merges and classifies.

mod lattice;
mod scan;

use std::f64::consts::PI;

use nalgebra::Vector2;

use super::{check_finite, check_reach, kkt, reduced, target, Equilibrium};
use crate::buckling::{self, Method};
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::tip;
use crate::norms::{max_abs_diff, max_entry};
pub(crate) use scan::Grid;

/// Options of the grid search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridOptions {
    /// Points per scanned angle; `None` is [`default_grid`].
    pub grid: Option<usize>,
    /// Half-width of the scanned range `q0_i + linspace(-span, span, grid)` (radians).
    pub span: f64,
}

impl Default for GridOptions {
    fn default() -> Self {
        GridOptions {
            grid: None,
            span: PI,
        }
    }
}

/// Default grid: 361 (n = 3), 121 (n = 4), 41 (n = 5), 21 (n = 6); `None` otherwise.
pub fn default_grid(n: usize) -> Option<usize> {
    match n {
        2 => Some(1),
        3 => Some(361),
        4 => Some(121),
        5 => Some(41),
        6 => Some(21),
        _ => None,
    }
}

/// Duplicates: `max |q - q'| < MERGE_TOL`.
pub const MERGE_TOL: f64 = 1e-7;

/// Starting points from the buckling modes, for the small deflections that the grid cannot
/// resolve (all equilibria of a straight chain lie within `O(sqrt dx)` of the straight shape).
///
/// The end shortening of mode `i` at amplitude `a` is `dx ~ a^2 S_i / 2`,
/// `S_i = sum_s L_s theta_s^2` (`theta` the absolute angles of the mode shape), so mode `i`
/// seeds Newton at `q0 ± a w_i`, `F = (-P_i, ± a fy_i)` with `a = sqrt(2 dx / S_i)`. A
/// straight chain's `2(n - 1)` post-buckling branches are also followed from
/// `d_s = min(dx, 1e-4 sum L)` (where the seeds are accurate) to the target by continuation;
/// a bent chain's unloaded branch is followed from `(q0, F = 0)` at `dx = 0`.
fn mode_seeds(chain: &Chain, t: Vector2<f64>, dx: f64) -> Result<Vec<(Vec<f64>, Vector2<f64>)>> {
    let sum_l = chain.total_length();
    let q0 = chain.initial_angles();
    let t0 = target(chain, 0.0, 0.0);
    let mut out = Vec::new();
    let (hmax, hmin) = (0.01 * sum_l, 1e-7 * sum_l);
    if !chain.is_straight() {
        if let Some(s) = kkt::trace(chain, q0, Vector2::zeros(), t0, t, hmax, hmin)? {
            out.push(s);
        }
    }
    let Ok(analysis) = buckling::buckling_modes(chain, Method::Banded, Some(chain.n() - 1)) else {
        return Ok(out);
    };
    let amp = |d: f64, w: &[f64]| {
        let mut th = 0.0;
        let mut s2 = 0.0;
        for (l, qj) in chain.lengths().iter().zip(w) {
            th += qj;
            s2 += l * th * th;
        }
        (2.0 * d.max(0.0) / s2.max(1e-300)).sqrt()
    };
    let d_s = dx.min(1e-4 * sum_l);
    for m in &analysis.modes {
        crate::cancel::check()?;
        for sg in [1.0, -1.0] {
            // direct seed at the target's own amplitude
            let a = sg * amp(dx, &m.angles);
            let qs: Vec<f64> = q0.iter().zip(&m.angles).map(|(q, w)| q + a * w).collect();
            let fs = Vector2::new(-m.load, a * m.transverse_reaction);
            if let Some(s) = kkt::newton(chain, t, &qs, fs, 60)? {
                out.push(s);
            }
            // a straight chain's branch, from d_s to the target
            if chain.is_straight() && d_s > 0.0 && dx > d_s {
                let a = sg * amp(d_s, &m.angles);
                let ts = target(chain, d_s, 0.0);
                let qs: Vec<f64> = m.angles.iter().map(|w| a * w).collect();
                let fs = Vector2::new(-m.load, a * m.transverse_reaction);
                if let Some((q1, f1)) = kkt::newton(chain, ts, &qs, fs, 60)? {
                    if let Some(s) = kkt::trace(chain, &q1, f1, ts, t, hmax, hmin)? {
                        out.push(s);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Polished, merged equilibria `(q, F)` at `target`, in discovery order: the grid's candidates
/// (`grid` is `None` only for `n == 2`) and, for `n > 2`, the buckling-mode seeds of
/// [`mode_seeds`].
pub(crate) fn solve_equilibria(
    chain: &Chain,
    t: Vector2<f64>,
    grid: Option<&Grid>,
) -> Result<Vec<(Vec<f64>, Vector2<f64>)>> {
    let n = chain.n();
    let mut starts: Vec<Vec<f64>> = match grid {
        Some(gr) => gr.candidates(chain, t)?,
        // two links: no scanned angle, the grid of one point
        None => Grid::new(chain, 1, 0.0)?.candidates(chain, t)?,
    };
    let p0 = tip(chain, chain.initial_angles());
    if n > 2 && (p0 - t).norm() <= 1e-14 * chain.total_length() {
        starts.push(chain.initial_angles().to_vec());
    }
    let mut found: Vec<(Vec<f64>, Vector2<f64>)> = Vec::new();
    let push = |found: &mut Vec<(Vec<f64>, Vector2<f64>)>, qs: Vec<f64>, fs| {
        let dup = found
            .iter()
            .any(|(q2, _)| max_abs_diff(&qs, q2) < MERGE_TOL);
        if !dup {
            found.push((qs, fs));
        }
    };
    for q in starts {
        crate::cancel::check()?;
        if !q.iter().all(|v| v.is_finite()) {
            continue;
        }
        let sums = crate::kinematics::LinkSums::new(chain.lengths(), &q);
        let f = kkt::lsq_force(chain, &sums, &q);
        if let Some((qs, fs)) = kkt::newton(chain, t, &q, f, 60)? {
            push(&mut found, qs, fs);
        }
    }
    if n > 2 {
        // a seed far from its mode may converge to a shape wound by whole turns: only
        // shapes within 2 pi of q0 in every joint are kept (the grid's own range is q0 ± pi)
        let q0 = chain.initial_angles();
        for (qs, fs) in mode_seeds(chain, t, p0.x - t.x)? {
            if qs.iter().zip(q0).all(|(a, b)| (a - b).abs() <= 2.0 * PI) {
                push(&mut found, qs, fs);
            }
        }
    }
    Ok(found)
}

/// Builds, classifies and sorts: energy ascending; symmetric twins (equal energy within
/// `1e-9 max k`) ordered `+` before `-`, then by larger first angle.
pub(crate) fn finish(
    chain: &Chain,
    found: Vec<(Vec<f64>, Vector2<f64>)>,
) -> Result<Vec<Equilibrium>> {
    let mut eqs: Vec<Equilibrium> = found
        .into_iter()
        .map(|(q, f)| {
            let kind = reduced::classify(chain, &q, f)?.0;
            Equilibrium::build(chain, q, f, kind)
        })
        .collect::<Result<_>>()?;
    eqs.sort_by(|a, b| a.energy.total_cmp(&b.energy));
    let kmax = max_entry(chain.stiffness());
    let escale = (kmax * 1e-9).max(1e-300);
    let mut out: Vec<Equilibrium> = Vec::with_capacity(eqs.len());
    let mut group: Vec<Equilibrium> = Vec::new();
    let flush = |group: &mut Vec<Equilibrium>, out: &mut Vec<Equilibrium>| {
        group.sort_by(|a, b| {
            let ka = a.label.ends_with('-');
            let kb = b.label.ends_with('-');
            ka.cmp(&kb).then(b.angles[0].total_cmp(&a.angles[0]))
        });
        out.append(group);
    };
    for e in eqs {
        if let Some(first) = group.first() {
            if e.energy - first.energy > escale {
                flush(&mut group, &mut out);
            }
        }
        group.push(e);
    }
    flush(&mut group, &mut out);
    Ok(out)
}

/// Resolves the grid size for `n`, with the errors of the public API.
pub(crate) fn resolve_grid(chain: &Chain, opts: &GridOptions) -> Result<Option<Grid>> {
    let n = chain.n();
    if n > 6 {
        return Err(Error::invalid(
            "chain",
            None,
            format!(
                "has n={n} links: the grid search of equilibria serves n <= 6; \
                 use force_deflection(follow=\"stable\") instead"
            ),
        ));
    }
    if !(opts.span.is_finite() && opts.span > 0.0) {
        return Err(Error::invalid(
            "span",
            None,
            format!("must be finite and > 0, got {}", opts.span),
        ));
    }
    if n == 2 {
        return Ok(None);
    }
    let g = match opts.grid {
        Some(g) => g,
        None => default_grid(n).unwrap_or(3),
    };
    if g < 3 {
        return Err(Error::invalid(
            "grid",
            None,
            format!("must be >= 3, got {g}"),
        ));
    }
    let total = (g as f64).powi((n - 2) as i32);
    if total > 5e7 {
        return Err(Error::invalid(
            "grid",
            None,
            format!("gives {total:.3e} grid points for n={n}: at most 5e7 are allowed"),
        ));
    }
    Ok(Some(Grid::new(chain, g, opts.span)?))
}

/// All equilibria found at the tip displacement `(dx, dy)` (target `tip(q0) + (-dx, dy)`),
/// lowest energy first, classified by the inertia of `Z^T H Z`. `n <= 6`.
///
/// Never silently empty: [`Error::NoConvergence`] when no equilibrium is found (every
/// reachable target has at least the energy minimum), and, for a straight chain at `dx > 0`,
/// `dy = 0`, when fewer than its `2(n - 1)` post-buckling equilibria are found.
pub fn equilibria(chain: &Chain, dx: f64, dy: f64, opts: &GridOptions) -> Result<Vec<Equilibrium>> {
    check_finite("dx", dx)?;
    check_finite("dy", dy)?;
    let grid = resolve_grid(chain, opts)?;
    let t = target(chain, dx, dy);
    check_reach(chain, t)?;
    let eqs = finish(chain, solve_equilibria(chain, t, grid.as_ref())?)?;
    let n = chain.n();
    let g = grid.as_ref().map_or(1, |g| g.g());
    let want = if chain.is_straight() && dx > 0.0 && dy == 0.0 && n > 2 {
        2 * (n - 1)
    } else {
        1
    };
    if eqs.len() < want {
        return Err(Error::breakdown(
            "grid search",
            format!(
                "found {} of the at least {want} equilibria at dx={dx}, dy={dy}: the grid \
                 ({g} points per angle) cannot resolve this case; try a finer grid",
                eqs.len()
            ),
        ));
    }
    Ok(eqs)
}
