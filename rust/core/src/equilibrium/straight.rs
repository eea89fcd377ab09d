//! The lowest buckling mode of a straight chain, computed minimally from the limit of the KKT
//! system at `q = 0`: with the tip guided along x (`S0^T q = 0`, `S0_i = sum_{j>=i} L_j`), the
//! loads `P` solve `Z1^T K Z1 v = P Z1^T S Z1 v` with `S_ij = S0_{max(i,j)}` and `Z1` a basis of
//! the null space of `S0^T` (DESIGN §2; the buckling module has the full analysis).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::chain::Chain;

/// Lowest buckling mode: load `P`, angles and transverse reaction `fy`, with `(q, fy)` of unit
/// norm and the first significant angle positive.
#[derive(Debug, Clone)]
pub(crate) struct Mode1 {
    pub load: f64,
    pub q: Vec<f64>,
    pub fy: f64,
}

pub(crate) fn lowest_mode(chain: &Chain) -> Option<Mode1> {
    let n = chain.n();
    let l = chain.lengths();
    let k = chain.stiffness();
    let mut s0 = vec![0.0; n];
    let mut acc = 0.0;
    for i in (0..n).rev() {
        acc += l[i];
        s0[i] = acc;
    }
    let qr = DMatrix::from_column_slice(n, 1, &s0).qr();
    let mut qt = DMatrix::identity(n, n);
    qr.q_tr_mul(&mut qt);
    let z1 = qt.transpose().columns(1, n - 1).into_owned();
    let kk = DMatrix::from_diagonal(&DVector::from_column_slice(k));
    let s = DMatrix::from_fn(n, n, |i, j| s0[i.max(j)]);
    let a = z1.transpose() * &kk * &z1;
    let b = z1.transpose() * &s * &z1;
    let chol = b.cholesky()?;
    let lm = chol.l();
    let linv = lm.clone().try_inverse()?;
    let c = &linv * a * linv.transpose();
    let c = (&c + c.transpose()) * 0.5;
    let eig = SymmetricEigen::try_new(c, 1e-15, 10_000)?;
    let mut i0 = 0;
    for i in 0..eig.eigenvalues.len() {
        if eig.eigenvalues[i] < eig.eigenvalues[i0] {
            i0 = i;
        }
    }
    let load = eig.eigenvalues[i0].max(0.0);
    let y = linv.transpose() * eig.eigenvectors.column(i0);
    let q = &z1 * y;
    // fy from K q - P S q - fy S0 = 0 (least squares)
    let r = &kk * &q - (&s * &q) * load;
    let s0v = DVector::from_column_slice(&s0);
    let fy = s0v.dot(&r) / s0v.dot(&s0v);
    let mut v: Vec<f64> = q.iter().copied().collect();
    let nrm = (v.iter().map(|x| x * x).sum::<f64>() + fy * fy).sqrt();
    let mut fy = fy / nrm;
    v.iter_mut().for_each(|x| *x /= nrm);
    let m = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if let Some(first) = v.iter().find(|x| x.abs() > 1e-8 * m) {
        if *first < 0.0 {
            v.iter_mut().for_each(|x| *x = -*x);
            fy = -fy;
        }
    }
    Some(Mode1 { load, q: v, fy })
}
