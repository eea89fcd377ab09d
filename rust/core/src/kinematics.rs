//! Direct kinematics, Jacobian, second derivatives, strain energy and the tip force of a
//! configuration (DESIGN §1, paper eqs. 8, 21-23).
//!
//! Angles `q` are relative joint angles (radians); `theta_j = q_1 + ... + q_j` is the absolute
//! angle of link `j`. Lengths in length units, forces in force units.

use nalgebra::{DMatrix, Matrix2, Matrix2xX, Vector2};

use crate::chain::Chain;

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
/// (DESIGN §3).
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
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn tip_force(chain: &Chain, q: &[f64]) -> Option<Vector2<f64>> {
    let j = jacobian(chain, q);
    let tau = nalgebra::DVector::from_vec(torques(chain, q));
    let jjt: Matrix2<f64> = &j * j.transpose();
    let scale = jjt.abs().max();
    if !(scale > 0.0) || jjt.determinant().abs() <= 1e-14 * scale * scale {
        return None;
    }
    jjt.try_inverse().map(|inv| inv * (&j * tau))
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
    fn energy_is_half_k_dq_squared() {
        let c = chain3();
        let e = energy(&c, &[0.1, -0.4, 0.7]);
        assert_eq!(e, 0.0);
        let e = energy(&c, &[0.2, -0.4, 0.7]);
        assert!((e - 0.5 * 0.01).abs() < 1e-15);
    }
}
