//! The paper's energy method (sections 2-3): scan the first `n - 2` angles on a grid, complete
//! each point by two-link inverse kinematics (eq. 9) on both elbow branches, keep grid points
//! near stationary points of the reduced energy (minima, maxima, saddle cells), polish each by
//! Newton on the KKT system, merge duplicates, sort by energy and classify.

use std::f64::consts::PI;

use nalgebra::Vector2;

use super::{check_finite, check_reach, kkt, reduced, target, Equilibrium};
use crate::alloc::try_filled;
use crate::buckling::{self, Method};
use crate::chain::Chain;
use crate::error::{Error, Result};
use crate::kinematics::tip;

/// Grid points between two cancellation checks.
const SLAB: usize = 1 << 16;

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

/// `ref + ((q - ref + pi) mod 2 pi) - pi`: the representative of `q` nearest to `ref`.
fn wrap_near(q: f64, r: f64) -> f64 {
    r + (q - r + PI).rem_euclid(2.0 * PI) - PI
}

/// The precomputed grid of one chain: the position and absolute angle of node `n - 2` at each
/// grid point (independent of the target, so curves reuse it).
pub(crate) struct Grid {
    m: usize,
    g: usize,
    axes: Vec<Vec<f64>>,
    px: Vec<f64>,
    py: Vec<f64>,
    thm: Vec<f64>,
}

impl Grid {
    pub(crate) fn new(chain: &Chain, g: usize, span: f64) -> Result<Self> {
        let n = chain.n();
        let m = n - 2;
        let q0 = chain.initial_angles();
        let l = chain.lengths();
        let axes: Vec<Vec<f64>> = (0..m)
            .map(|i| {
                (0..g)
                    .map(|j| {
                        let t = if g > 1 {
                            -span + 2.0 * span * (j as f64) / ((g - 1) as f64)
                        } else {
                            0.0
                        };
                        q0[i] + t
                    })
                    .collect()
            })
            .collect();
        let total = g.pow(m as u32);
        let mut px = try_filled("the grid of node positions", n, total, 0.0)?;
        let mut py = try_filled("the grid of node positions", n, total, 0.0)?;
        let mut thm = try_filled("the grid of link angles", n, total, 0.0)?;
        let mut idx = vec![0usize; m];
        for p in 0..total {
            if p % SLAB == 0 {
                crate::cancel::check()?;
            }
            let (mut th, mut x, mut y) = (0.0, 0.0, 0.0);
            for a in 0..m {
                th += axes[a][idx[a]];
                x += l[a] * th.cos();
                y += l[a] * th.sin();
            }
            px[p] = x;
            py[p] = y;
            thm[p] = th;
            // next multi-index, C order (last axis fastest)
            for a in (0..m).rev() {
                idx[a] += 1;
                if idx[a] < g {
                    break;
                }
                idx[a] = 0;
            }
        }
        Ok(Grid {
            m,
            g,
            axes,
            px,
            py,
            thm,
        })
    }

    /// The full angles of grid point `p` on elbow branch `sgn`, or `None` if unreachable.
    fn full(&self, chain: &Chain, p: usize, sgn: f64, t: Vector2<f64>) -> Option<Vec<f64>> {
        let n = chain.n();
        let (m, g) = (self.m, self.g);
        let mut q = vec![0.0; n];
        let mut rest = p;
        for a in (0..m).rev() {
            q[a] = self.axes[a][rest % g];
            rest /= g;
        }
        let (qn1, qn) = self.last_two(chain, p, sgn, t)?;
        q[n - 2] = qn1;
        q[n - 1] = qn;
        Some(q)
    }

    #[inline]
    fn last_two(&self, chain: &Chain, p: usize, sgn: f64, t: Vector2<f64>) -> Option<(f64, f64)> {
        let n = chain.n();
        let l = chain.lengths();
        let q0 = chain.initial_angles();
        let (a, b) = (l[n - 2], l[n - 1]);
        let ddx = t.x - self.px[p];
        let ddy = t.y - self.py[p];
        let c2 = (ddx * ddx + ddy * ddy - a * a - b * b) / (2.0 * a * b);
        if c2.is_nan() || c2.abs() > 1.0 {
            return None;
        }
        let s2 = sgn * (1.0 - c2 * c2).sqrt();
        let qn = s2.atan2(c2);
        let th1 = ddy.atan2(ddx) - (b * s2).atan2(a + b * c2);
        let qn1 = th1 - self.thm[p];
        Some((wrap_near(qn1, q0[n - 2]), wrap_near(qn, q0[n - 1])))
    }

    /// Candidate starting points (full angles) for Newton, both elbow branches.
    pub(crate) fn candidates(&self, chain: &Chain, t: Vector2<f64>) -> Result<Vec<Vec<f64>>> {
        let (m, g) = (self.m, self.g);
        let total = self.px.len();
        let k = chain.stiffness();
        let q0 = chain.initial_angles();
        let n = chain.n();
        let mut stride = vec![1usize; m];
        for a in (0..m.saturating_sub(1)).rev() {
            stride[a] = stride[a + 1] * g;
        }
        // partial energy of the scanned angles
        let mut epart = try_filled("the grid energies", n, total, 0.0)?;
        {
            let mut idx = vec![0usize; m];
            for e in epart.iter_mut() {
                let mut s = 0.0;
                for a in 0..m {
                    let d = self.axes[a][idx[a]] - q0[a];
                    s += 0.5 * k[a] * d * d;
                }
                *e = s;
                for a in (0..m).rev() {
                    idx[a] += 1;
                    if idx[a] < g {
                        break;
                    }
                    idx[a] = 0;
                }
            }
        }
        let coord = |p: usize, a: usize| (p / stride[a]) % g;
        let mut out = Vec::new();
        let mut e = try_filled("the grid energies", n, total, f64::NAN)?;
        let mut grads = Vec::with_capacity(m);
        for _ in 0..m {
            grads.push(try_filled("the grid energy gradients", n, total, f64::NAN)?);
        }
        let mut gn = try_filled("the grid energy gradients", n, total, f64::NAN)?;
        for sgn in [1.0, -1.0] {
            for p in 0..total {
                e[p] = match self.last_two(chain, p, sgn, t) {
                    Some((qn1, qn)) => {
                        let d1 = qn1 - q0[n - 2];
                        let d2 = qn - q0[n - 1];
                        epart[p] + 0.5 * k[n - 2] * d1 * d1 + 0.5 * k[n - 1] * d2 * d2
                    }
                    None => f64::NAN,
                };
            }
            for a in 0..m {
                let h = self.axes[a][1] - self.axes[a][0];
                let s = stride[a];
                for p in 0..total {
                    let i = coord(p, a);
                    let fwd = if i + 1 < g {
                        (e[p + s] - e[p]) / h
                    } else {
                        f64::NAN
                    };
                    let bwd = if i > 0 {
                        (e[p] - e[p - s]) / h
                    } else {
                        f64::NAN
                    };
                    let cen = 0.5 * (fwd + bwd);
                    grads[a][p] = if cen.is_finite() {
                        cen
                    } else if fwd.is_finite() {
                        fwd
                    } else {
                        bwd
                    };
                }
            }
            for p in 0..total {
                gn[p] = (0..m).map(|a| grads[a][p] * grads[a][p]).sum();
            }
            // cells: every gradient component takes both signs over the 2^m corners
            let ncorner = 1usize << m;
            let corner_off: Vec<usize> = (0..ncorner)
                .map(|bits| {
                    (0..m)
                        .map(|a| ((bits >> (m - 1 - a)) & 1) * stride[a])
                        .sum()
                })
                .collect();
            let ncell = (g - 1).pow(m as u32);
            for c in 0..ncell {
                if c % SLAB == 0 {
                    crate::cancel::check()?;
                }
                // lower corner of cell c (C order over (g-1)^m)
                let mut rest = c;
                let mut base = 0;
                for a in (0..m).rev() {
                    base += (rest % (g - 1)) * stride[a];
                    rest /= g - 1;
                }
                let mut ok = true;
                for grad in grads.iter() {
                    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                    for &off in &corner_off {
                        let v = grad[base + off];
                        if !v.is_finite() {
                            ok = false;
                            break;
                        }
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                    if !(ok && lo <= 0.0 && hi >= 0.0) {
                        ok = false;
                        break;
                    }
                }
                if !ok {
                    continue;
                }
                let mut best = f64::INFINITY;
                let mut bp = None;
                for &off in &corner_off {
                    let v = gn[base + off];
                    if !v.is_finite() {
                        bp = None;
                        break;
                    }
                    if v < best {
                        best = v;
                        bp = Some(base + off);
                    }
                }
                if let Some(p) = bp {
                    if let Some(q) = self.full(chain, p, sgn, t) {
                        out.push(q);
                    }
                }
            }
            // strict local extrema against the axis neighbours (unreachable ones ignored)
            crate::cancel::check()?;
            for p in 0..total {
                let ep = e[p];
                if !ep.is_finite() {
                    continue;
                }
                let (mut is_min, mut is_max, mut any) = (true, true, false);
                for (a, &s) in stride.iter().enumerate() {
                    let i = coord(p, a);
                    for nb in [i.checked_sub(1).map(|_| p - s), (i + 1 < g).then(|| p + s)]
                        .into_iter()
                        .flatten()
                    {
                        let en = e[nb];
                        if en.is_finite() {
                            any = true;
                            is_min &= ep < en;
                            is_max &= ep > en;
                        }
                    }
                }
                if any && (is_min || is_max) {
                    if let Some(q) = self.full(chain, p, sgn, t) {
                        out.push(q);
                    }
                }
            }
        }
        Ok(out)
    }
}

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
        None => {
            let gr = Grid {
                m: 0,
                g: 1,
                axes: vec![],
                px: vec![0.0],
                py: vec![0.0],
                thm: vec![0.0],
            };
            [1.0, -1.0]
                .iter()
                .filter_map(|&s| gr.full(chain, 0, s, t))
                .collect()
        }
    };
    let p0 = tip(chain, chain.initial_angles());
    if n > 2 && (p0 - t).norm() <= 1e-14 * chain.total_length() {
        starts.push(chain.initial_angles().to_vec());
    }
    let mut found: Vec<(Vec<f64>, Vector2<f64>)> = Vec::new();
    let push = |found: &mut Vec<(Vec<f64>, Vector2<f64>)>, qs: Vec<f64>, fs| {
        let dup = found.iter().any(|(q2, _)| {
            qs.iter()
                .zip(q2)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
                < MERGE_TOL
        });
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
    let kmax = chain.stiffness().iter().fold(0.0f64, |a, &b| a.max(b));
    let escale = (kmax * 1e-9).max(1e-300);
    let mut out: Vec<Equilibrium> = Vec::with_capacity(eqs.len());
    let mut group: Vec<Equilibrium> = Vec::new();
    let flush = |group: &mut Vec<Equilibrium>, out: &mut Vec<Equilibrium>| {
        group.sort_by(|a, b| {
            let ka = a.label.ends_with('-');
            let kb = b.label.ends_with('-');
            ka.cmp(&kb).then(b.q[0].total_cmp(&a.q[0]))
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
    let g = grid.as_ref().map_or(1, |g| g.g);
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
