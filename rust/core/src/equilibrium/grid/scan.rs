//! The scan of the energy method: the first `m = n - 2` angles on a regular grid around
//! `q0`, the last two from two-link inverse kinematics (eq. 9) on both elbow branches, and
//! the grid points near stationary points of the reduced energy `E(q_1..q_m)`: the corner of
//! least gradient in every cell where each gradient component takes both signs (minima,
//! saddles, maxima), and the strict local extrema against the axis neighbours.

use std::f64::consts::PI;

use nalgebra::Vector2;

use super::lattice::Lattice;
use crate::alloc::try_filled;
use crate::chain::Chain;
use crate::error::Result;

/// Grid points between two cancellation checks.
const SLAB: usize = 1 << 16;

/// `ref + ((q - ref + pi) mod 2 pi) - pi`: the representative of `q` nearest to `ref`.
pub(crate) fn wrap_near(q: f64, r: f64) -> f64 {
    r + (q - r + PI).rem_euclid(2.0 * PI) - PI
}

/// The precomputed grid of one chain: the position and absolute angle of node `n - 2` at each
/// grid point (independent of the target, so curves reuse it). A two-link chain has no
/// scanned angle: one point, the base.
pub(crate) struct Grid {
    lattice: Lattice,
    axes: Vec<Vec<f64>>,
    px: Vec<f64>,
    py: Vec<f64>,
    thm: Vec<f64>,
}

impl Grid {
    /// The grid of `g` points per angle over `q0_i + [-span, span]`.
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
        let lattice = Lattice::new(m, g);
        let total = lattice.len();
        let mut px = try_filled("the grid of node positions", n, total, 0.0)?;
        let mut py = try_filled("the grid of node positions", n, total, 0.0)?;
        let mut thm = try_filled("the grid of link angles", n, total, 0.0)?;
        for p in 0..total {
            if p % SLAB == 0 {
                crate::cancel::check()?;
            }
            let (mut th, mut x, mut y) = (0.0, 0.0, 0.0);
            for (a, axis) in axes.iter().enumerate() {
                th += axis[lattice.coord(p, a)];
                x += l[a] * th.cos();
                y += l[a] * th.sin();
            }
            px[p] = x;
            py[p] = y;
            thm[p] = th;
        }
        Ok(Grid {
            lattice,
            axes,
            px,
            py,
            thm,
        })
    }

    /// Points per scanned angle.
    pub(crate) fn g(&self) -> usize {
        self.lattice.g()
    }

    /// The full angles of grid point `p` on elbow branch `sgn`, or `None` if unreachable.
    fn full(&self, chain: &Chain, p: usize, sgn: f64, t: Vector2<f64>) -> Option<Vec<f64>> {
        let n = chain.n();
        let mut q = vec![0.0; n];
        for (a, axis) in self.axes.iter().enumerate() {
            q[a] = axis[self.lattice.coord(p, a)];
        }
        let (qn1, qn) = self.last_two(chain, p, sgn, t)?;
        q[n - 2] = qn1;
        q[n - 1] = qn;
        Some(q)
    }

    /// Eq. 9: the last two angles that put the tip at `t` from grid point `p`, on the elbow
    /// sheet `sign(sin q_n) = sgn`, each wrapped next to its `q0`.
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

    /// `1/2 sum_{i<=m} k_i (q_i - q0_i)^2` at every grid point (the scanned angles' share).
    fn scanned_energy(&self, chain: &Chain) -> Result<Vec<f64>> {
        let (k, q0) = (chain.stiffness(), chain.initial_angles());
        let mut e = try_filled("the grid energies", chain.n(), self.lattice.len(), 0.0)?;
        for (p, e) in e.iter_mut().enumerate() {
            *e = self
                .axes
                .iter()
                .enumerate()
                .map(|(a, axis)| {
                    let d = axis[self.lattice.coord(p, a)] - q0[a];
                    0.5 * k[a] * d * d
                })
                .sum();
        }
        Ok(e)
    }

    /// The reduced energy `E` on elbow branch `sgn` into `e` (NaN where unreachable).
    fn reduced_energy(
        &self,
        chain: &Chain,
        scanned: &[f64],
        sgn: f64,
        t: Vector2<f64>,
        e: &mut [f64],
    ) {
        let (k, q0, n) = (chain.stiffness(), chain.initial_angles(), chain.n());
        for (p, e) in e.iter_mut().enumerate() {
            *e = match self.last_two(chain, p, sgn, t) {
                Some((qn1, qn)) => {
                    let d1 = qn1 - q0[n - 2];
                    let d2 = qn - q0[n - 1];
                    scanned[p] + 0.5 * k[n - 2] * d1 * d1 + 0.5 * k[n - 1] * d2 * d2
                }
                None => f64::NAN,
            };
        }
    }

    /// `dE / dq_a` by central differences, one-sided where a neighbour is off the grid or
    /// unreachable, into `grads[a]`; `|grad E|^2` into `norm2`.
    fn gradients(&self, e: &[f64], grads: &mut [Vec<f64>], norm2: &mut [f64]) {
        let g = self.lattice.g();
        for (a, grad) in grads.iter_mut().enumerate() {
            let h = self.axes[a][1] - self.axes[a][0];
            let s = self.lattice.stride(a);
            for (p, gp) in grad.iter_mut().enumerate() {
                let i = self.lattice.coord(p, a);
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
                *gp = if cen.is_finite() {
                    cen
                } else if fwd.is_finite() {
                    fwd
                } else {
                    bwd
                };
            }
        }
        for (p, v) in norm2.iter_mut().enumerate() {
            *v = grads.iter().map(|gr| gr[p] * gr[p]).sum();
        }
    }

    /// The corner of least `|grad E|` of every cell over whose `2^m` corners each gradient
    /// component takes both signs (a cell that holds a stationary point).
    fn cell_points(&self, grads: &[Vec<f64>], norm2: &[f64]) -> Result<Vec<usize>> {
        let corners = self.lattice.corner_offsets();
        let mut out = Vec::new();
        for c in 0..self.lattice.cells() {
            if c % SLAB == 0 {
                crate::cancel::check()?;
            }
            let base = self.lattice.cell_base(c);
            let brackets_zero = |grad: &Vec<f64>| {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for &off in &corners {
                    let v = grad[base + off];
                    if !v.is_finite() {
                        return false;
                    }
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
                lo <= 0.0 && hi >= 0.0
            };
            if !grads.iter().all(brackets_zero) {
                continue;
            }
            let mut best = (f64::INFINITY, None);
            for &off in &corners {
                let v = norm2[base + off];
                if !v.is_finite() {
                    best.1 = None;
                    break;
                }
                if v < best.0 {
                    best = (v, Some(base + off));
                }
            }
            out.extend(best.1);
        }
        Ok(out)
    }

    /// The strict local minima and maxima of `E` against its axis neighbours (unreachable
    /// neighbours ignored, so extrema next to the reach boundary are kept).
    fn extremum_points(&self, e: &[f64]) -> Vec<usize> {
        (0..e.len())
            .filter(|&p| {
                let ep = e[p];
                if !ep.is_finite() {
                    return false;
                }
                let (mut is_min, mut is_max, mut any) = (true, true, false);
                for nb in self.lattice.neighbours(p) {
                    let en = e[nb];
                    if en.is_finite() {
                        any = true;
                        is_min &= ep < en;
                        is_max &= ep > en;
                    }
                }
                any && (is_min || is_max)
            })
            .collect()
    }

    /// Candidate starting points (full angles) for Newton at the target `t`, both elbow
    /// branches.
    pub(crate) fn candidates(&self, chain: &Chain, t: Vector2<f64>) -> Result<Vec<Vec<f64>>> {
        let (n, m, total) = (chain.n(), self.lattice.m(), self.lattice.len());
        let scanned = self.scanned_energy(chain)?;
        let mut e = try_filled("the grid energies", n, total, f64::NAN)?;
        let mut grads = Vec::with_capacity(m);
        for _ in 0..m {
            grads.push(try_filled("the grid energy gradients", n, total, f64::NAN)?);
        }
        let mut norm2 = try_filled("the grid energy gradients", n, total, f64::NAN)?;
        let mut out = Vec::new();
        for sgn in [1.0, -1.0] {
            self.reduced_energy(chain, &scanned, sgn, t, &mut e);
            self.gradients(&e, &mut grads, &mut norm2);
            let cells = self.cell_points(&grads, &norm2)?;
            crate::cancel::check()?;
            let extrema = self.extremum_points(&e);
            out.extend(
                cells
                    .into_iter()
                    .chain(extrema)
                    .filter_map(|p| self.full(chain, p, sgn, t)),
            );
        }
        Ok(out)
    }
}
