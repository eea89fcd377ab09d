//! Direct kinematics, Jacobian, second derivatives, strain energy and the tip force of a
//! configuration (docs/theory.md §1, paper eqs. 8, 21-23).
//!
//! Angles `q` are relative joint angles (radians); `theta_j = q_1 + ... + q_j` is the absolute
//! angle of link `j`. Lengths in length units, forces in force units.
//!
//! Two layers: the `try_*` functions (and [`LinkSums::try_new`]) check their input (one
//! finite angle per joint, a finite force) and allocate through [`crate::alloc`], so they
//! return a typed [`Error`] for anything a caller can pass; the unchecked ones are the
//! solvers' inner kernels, which call them with angles they have already checked, and
//! require `q.len() >= chain.n()` (they index `q` per joint).

use nalgebra::{DMatrix, Matrix2, Matrix2xX, Vector2};

use crate::alloc::{try_filled, try_zeros_2d};
use crate::chain::Chain;
use crate::error::{Error, Result};

/// `Err` unless `f` is finite (`name` is `"fx"` or `"fy"`).
fn check_force(f: Vector2<f64>) -> Result<()> {
    for (name, v) in [("fx", f.x), ("fy", f.y)] {
        if !v.is_finite() {
            return Err(Error::invalid(
                name,
                None,
                format!("must be finite, got {v}"),
            ));
        }
    }
    Ok(())
}

/// Suffix sums `Sx_i = sum_{j>=i} L_j cos theta_j` and `Sy_i = sum_{j>=i} L_j sin theta_j`.
///
/// They are the building blocks of the tip, the Jacobian and its derivatives: `Sx_0, Sy_0`
/// is the tip, `J[0,i] = -Sy_i`, `J[1,i] = Sx_i` (eq. 23).
#[derive(Debug, Clone)]
pub struct LinkSums {
    pub sx: Vec<f64>,
    pub sy: Vec<f64>,
}

impl LinkSums {
    /// Computes the suffix sums of `chain` at `q` (length `n`), O(n).
    pub fn new(lengths: &[f64], q: &[f64]) -> Self {
        let n = lengths.len();
        let mut cx = vec![0.0; n];
        let mut cy = vec![0.0; n];
        let mut theta = 0.0;
        for j in 0..n {
            theta += q[j];
            cx[j] = lengths[j] * theta.cos();
            cy[j] = lengths[j] * theta.sin();
        }
        for j in (0..n.saturating_sub(1)).rev() {
            cx[j] += cx[j + 1];
            cy[j] += cy[j + 1];
        }
        LinkSums { sx: cx, sy: cy }
    }

    /// [`LinkSums::new`] with its input checked: `q` must have one finite angle per link
    /// ([`Error::InvalidInput`] naming `q` and the index otherwise); the two sums are
    /// allocated through [`crate::alloc`] ([`Error::OutOfMemory`]).
    pub fn try_new(lengths: &[f64], q: &[f64]) -> Result<Self> {
        let n = lengths.len();
        check_len("q", n, q)?;
        let mut cx = try_filled("the link sums", n, n, 0.0)?;
        let mut cy = try_filled("the link sums", n, n, 0.0)?;
        let mut theta = 0.0;
        for ((&l, &qj), (x, y)) in lengths.iter().zip(q).zip(cx.iter_mut().zip(cy.iter_mut())) {
            theta += qj;
            *x = l * theta.cos();
            *y = l * theta.sin();
        }
        for j in (0..n.saturating_sub(1)).rev() {
            cx[j] += cx[j + 1];
            cy[j] += cy[j + 1];
        }
        Ok(LinkSums { sx: cx, sy: cy })
    }

    /// Tip position `(x, y)` (eq. 21).
    pub fn tip(&self) -> Vector2<f64> {
        Vector2::new(self.sx[0], self.sy[0])
    }

    /// Jacobian `d(x, y)/dq`, 2 x n (eq. 23).
    pub fn jacobian(&self) -> Matrix2xX<f64> {
        let n = self.sx.len();
        Matrix2xX::from_fn(n, |r, c| if r == 0 { -self.sy[c] } else { self.sx[c] })
    }

    /// `sum_i F . d2(tip)/dq dq`: the load part of the Lagrangian Hessian,
    /// `fx d2x/dq2 + fy d2y/dq2` with `d2x/dq_i dq_j = -Sx_{max(i,j)}` and
    /// `d2y/dq_i dq_j = -Sy_{max(i,j)}`.
    pub fn load_hessian(&self, f: Vector2<f64>) -> DMatrix<f64> {
        let n = self.sx.len();
        DMatrix::from_fn(n, n, |i, j| {
            let m = i.max(j);
            -(f.x * self.sx[m] + f.y * self.sy[m])
        })
    }
}

/// `q` has `n` finite entries, or the [`Error::InvalidInput`] naming `name` and the index.
fn check_len(name: &'static str, n: usize, q: &[f64]) -> Result<()> {
    if q.len() != n {
        return Err(Error::invalid(
            name,
            None,
            format!("must have one angle per joint ({n}), got {}", q.len()),
        ));
    }
    match q.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(Error::invalid(
            name,
            Some(i),
            format!("must be finite, got {}", q[i]),
        )),
        None => Ok(()),
    }
}

/// Tip position of `chain` at `q` (checked: see [`LinkSums::try_new`]).
pub fn try_tip(chain: &Chain, q: &[f64]) -> Result<Vector2<f64>> {
    Ok(LinkSums::try_new(chain.lengths(), q)?.tip())
}

/// Jacobian of the tip at `q` (eq. 23), checked.
pub fn try_jacobian(chain: &Chain, q: &[f64]) -> Result<Matrix2xX<f64>> {
    let sums = LinkSums::try_new(chain.lengths(), q)?;
    let n = chain.n();
    let mut data = try_zeros_2d("the Jacobian", n, 2, n)?;
    for (c, col) in data.chunks_exact_mut(2).enumerate() {
        col[0] = -sums.sy[c];
        col[1] = sums.sx[c];
    }
    Ok(Matrix2xX::from_vec(data))
}

/// Strain energy `E = 1/2 sum k_i (q_i - q0_i)^2`, checked.
pub fn try_energy(chain: &Chain, q: &[f64]) -> Result<f64> {
    chain.check_angles("q", q)?;
    Ok(energy(chain, q))
}

/// Spring torques `tau = k (q - q0)`, checked.
pub fn try_torques(chain: &Chain, q: &[f64]) -> Result<Vec<f64>> {
    chain.check_angles("q", q)?;
    let n = chain.n();
    let mut t = crate::alloc::try_with_capacity("the spring torques", n, n)?;
    t.extend(
        chain
            .stiffness()
            .iter()
            .zip(q.iter().zip(chain.initial_angles()))
            .map(|(&k, (&qi, &q0))| k * (qi - q0)),
    );
    Ok(t)
}

/// Lagrangian Hessian `H = K - fx d2x/dq2 - fy d2y/dq2` (docs/theory.md §3), checked: the `n x n`
/// matrix is allocated through [`crate::alloc`], so `n = 10^5` (80 GB) is
/// [`Error::OutOfMemory`], not an abort.
pub fn try_lagrangian_hessian(chain: &Chain, q: &[f64], f: Vector2<f64>) -> Result<DMatrix<f64>> {
    check_force(f)?;
    let sums = LinkSums::try_new(chain.lengths(), q)?;
    let n = chain.n();
    let mut data = try_zeros_2d("the Lagrangian Hessian", n, n, n)?;
    // column-major: entry (i, j) at j * n + i; -(f . d2tip) = f . S_{max(i,j)}
    for (j, col) in data.chunks_exact_mut(n.max(1)).enumerate() {
        for (i, h) in col.iter_mut().enumerate() {
            let m = i.max(j);
            *h = f.x * sums.sx[m] + f.y * sums.sy[m];
        }
        col[j] += chain.stiffness()[j];
    }
    Ok(DMatrix::from_vec(n, n, data))
}

/// Tip force of an equilibrium configuration ([`tip_force`]), checked: `Ok(None)` where
/// `J J^T` is singular.
pub fn try_tip_force(chain: &Chain, q: &[f64]) -> Result<Option<Vector2<f64>>> {
    chain.check_angles("q", q)?;
    let sums = LinkSums::try_new(chain.lengths(), q)?;
    // the 2 x 2 normal equations J J^T F = J tau, accumulated without the 2 x n Jacobian
    let (mut a, mut b, mut c, mut g0, mut g1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, (&k, (&qi, &q0))) in chain
        .stiffness()
        .iter()
        .zip(q.iter().zip(chain.initial_angles()))
        .enumerate()
    {
        let (j0, j1, t) = (-sums.sy[i], sums.sx[i], k * (qi - q0));
        a += j0 * j0;
        b += j0 * j1;
        c += j1 * j1;
        g0 += j0 * t;
        g1 += j1 * t;
    }
    Ok(solve_normal(Matrix2::new(a, b, b, c), Vector2::new(g0, g1)))
}

/// `(J J^T)^-1 J tau` from the normal equations, `None` when `J J^T` is (numerically)
/// singular: `|det| <= 1e-14 max|entry|^2`.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn solve_normal(jjt: Matrix2<f64>, jtau: Vector2<f64>) -> Option<Vector2<f64>> {
    let scale = jjt.abs().max();
    if !(scale > 0.0) || !(jjt.determinant().abs() > 1e-14 * scale * scale) {
        return None;
    }
    let f = jjt.try_inverse().map(|inv| inv * jtau)?;
    (f.x.is_finite() && f.y.is_finite()).then_some(f)
}

/// Tip position of `chain` at `q`.
pub fn tip(chain: &Chain, q: &[f64]) -> Vector2<f64> {
    LinkSums::new(chain.lengths(), q).tip()
}

/// Jacobian of the tip at `q` (eq. 23).
pub fn jacobian(chain: &Chain, q: &[f64]) -> Matrix2xX<f64> {
    LinkSums::new(chain.lengths(), q).jacobian()
}

/// Strain energy `E = 1/2 sum k_i (q_i - q0_i)^2` (energy units).
pub fn energy(chain: &Chain, q: &[f64]) -> f64 {
    chain
        .stiffness()
        .iter()
        .zip(q.iter().zip(chain.initial_angles()))
        .map(|(&k, (&qi, &q0))| 0.5 * k * (qi - q0) * (qi - q0))
        .sum()
}

/// Spring torques `tau = k (q - q0)`.
pub fn torques(chain: &Chain, q: &[f64]) -> Vec<f64> {
    chain
        .stiffness()
        .iter()
        .zip(q.iter().zip(chain.initial_angles()))
        .map(|(&k, (&qi, &q0))| k * (qi - q0))
        .collect()
}

/// Lagrangian Hessian `H = K - fx d2x/dq2 - fy d2y/dq2` at `q` under the tip force `f`
/// (docs/theory.md §3).
pub fn lagrangian_hessian(chain: &Chain, q: &[f64], f: Vector2<f64>) -> DMatrix<f64> {
    let mut h = -LinkSums::new(chain.lengths(), q).load_hessian(f);
    for (i, &k) in chain.stiffness().iter().enumerate() {
        h[(i, i)] += k;
    }
    h
}

/// Tip force of an equilibrium configuration (eq. 8 in this library's signs): the least
/// squares solution `F` of `k (q - q0) = J^T F`, i.e. `F = (J J^T)^-1 J tau`.
///
/// Returns `None` when `J J^T` is singular (a straight chain, where the force is not
/// determined by the shape alone).
pub fn tip_force(chain: &Chain, q: &[f64]) -> Option<Vector2<f64>> {
    let j = jacobian(chain, q);
    let tau = nalgebra::DVector::from_vec(torques(chain, q));
    solve_normal(&j * j.transpose(), &j * tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain3() -> Chain {
        Chain::new(
            vec![1.0, 2.0, 0.5],
            vec![1.0, 2.0, 3.0],
            Some(vec![0.1, -0.4, 0.7]),
        )
        .unwrap()
    }

    #[test]
    fn tip_of_a_right_angle() {
        let c = Chain::uniform(2, 1.0, 1.0, false).unwrap();
        let t = tip(&c, &[0.0, std::f64::consts::FRAC_PI_2]);
        assert!((t.x - 1.0).abs() < 1e-15 && (t.y - 1.0).abs() < 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = chain3();
        let q = [0.3, -0.2, 0.9];
        let j = jacobian(&c, &q);
        let h = 1e-6;
        for i in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let d = (tip(&c, &qp) - tip(&c, &qm)) / (2.0 * h);
            assert!((d.x - j[(0, i)]).abs() < 1e-8);
            assert!((d.y - j[(1, i)]).abs() < 1e-8);
        }
    }

    #[test]
    fn load_hessian_matches_finite_differences_of_jacobian() {
        let c = chain3();
        let q = [0.3, -0.2, 0.9];
        let f = Vector2::new(-0.7, 0.4);
        let hl = LinkSums::new(c.lengths(), &q).load_hessian(f);
        let h = 1e-6;
        for i in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let d = (jacobian(&c, &qp) - jacobian(&c, &qm)) / (2.0 * h);
            for j in 0..3 {
                let fd = f.x * d[(0, j)] + f.y * d[(1, j)];
                assert!((fd - hl[(i, j)]).abs() < 1e-8, "{i} {j}");
            }
        }
    }

    #[test]
    fn tip_force_recovers_the_applied_force() {
        // Build an equilibrium by choosing q and F, then defining q0 from k (q - q0) = J^T F.
        let q = [0.3, -0.2, 0.9];
        let f = Vector2::new(-0.7, 0.4);
        let base = chain3();
        let jt_f = jacobian(&base, &q).transpose() * f;
        let k = [1.0, 2.0, 3.0];
        let q0: Vec<f64> = (0..3).map(|i| q[i] - jt_f[i] / k[i]).collect();
        let c = Chain::new(vec![1.0, 2.0, 0.5], k.to_vec(), Some(q0)).unwrap();
        let got = tip_force(&c, &q).unwrap();
        assert!((got - f).norm() < 1e-12);
        assert!(tip_force(&Chain::uniform(3, 1.0, 1.0, false).unwrap(), &[0.0; 3]).is_none());
    }

    #[test]
    fn checked_versions_agree_and_reject_bad_angles() {
        let c = chain3();
        let q = [0.3, -0.2, 0.9];
        let f = Vector2::new(-0.7, 0.4);
        assert_eq!(try_tip(&c, &q).unwrap(), tip(&c, &q));
        assert_eq!(try_jacobian(&c, &q).unwrap(), jacobian(&c, &q));
        assert_eq!(try_energy(&c, &q).unwrap(), energy(&c, &q));
        assert_eq!(try_torques(&c, &q).unwrap(), torques(&c, &q));
        assert_eq!(
            try_lagrangian_hessian(&c, &q, f).unwrap(),
            lagrangian_hessian(&c, &q, f)
        );
        let (a, b) = (
            try_tip_force(&c, &q).unwrap().unwrap(),
            tip_force(&c, &q).unwrap(),
        );
        assert!((a - b).norm() <= 1e-14 * b.norm());
        let e = try_tip(&c, &[0.0; 2]).unwrap_err();
        assert_eq!(e.to_string(), "q must have one angle per joint (3), got 2");
        let e = try_lagrangian_hessian(&c, &[0.0, f64::NAN, 0.0], f).unwrap_err();
        assert_eq!(e.to_string(), "q[1] must be finite, got NaN");
        let e = try_lagrangian_hessian(&c, &q, Vector2::new(0.0, f64::INFINITY)).unwrap_err();
        assert_eq!(e.to_string(), "fy must be finite, got inf");
        assert!(try_energy(&c, &[]).is_err() && try_torques(&c, &[0.0; 4]).is_err());
        assert_eq!(
            try_tip_force(&Chain::uniform(3, 1.0, 1.0, false).unwrap(), &[0.0; 3]),
            Ok(None)
        );
    }

    #[test]
    fn energy_is_half_k_dq_squared() {
        let c = chain3();
        let e = energy(&c, &[0.1, -0.4, 0.7]);
        assert_eq!(e, 0.0);
        let e = energy(&c, &[0.2, -0.4, 0.7]);
        assert!((e - 0.5 * 0.01).abs() < 1e-15);
    }
}
