//! LU factorisation with partial pivoting of a tridiagonal matrix, `A = P L U` with `U`
//! upper triangular of bandwidth 2 (LAPACK's `dgttrf` / `dgttrs`), O(n) to factor and to
//! solve. The banded solver's inverse iteration solves with the shifted pencil
//! `K' - sigma T`, which is indefinite and nearly singular by design: partial pivoting keeps
//! those solves backward stable where an unpivoted (Thomas) elimination can lose every digit.
//! Hand-written because neither faer nor nalgebra has a banded LU.

/// LU factorisation with partial pivoting of a tridiagonal matrix (LAPACK `dgttrf`/`dgttrs`):
/// `sub`, `diag`, `sup` are its three diagonals. Pivoting keeps the solve stable for the
/// indefinite, nearly singular matrices of inverse iteration. O(n).
pub(crate) struct TridiagonalLu {
    /// Multipliers.
    l: Vec<f64>,
    /// `U`'s diagonal and its two super-diagonals (the second from row interchanges).
    u0: Vec<f64>,
    u1: Vec<f64>,
    u2: Vec<f64>,
    /// Whether rows `i` and `i + 1` were interchanged.
    swap: Vec<bool>,
}

impl TridiagonalLu {
    /// Factorises; `None` when a pivot or multiplier overflows. A zero pivot is replaced by
    /// `eps * max |entry|` (the usual perturbation of inverse iteration).
    pub(crate) fn new(sub: &[f64], diag: &[f64], sup: &[f64]) -> Option<Self> {
        let m = diag.len();
        let mut u0 = diag.to_vec();
        let mut u1 = sup.to_vec();
        u1.push(0.0);
        let mut u2 = vec![0.0; m];
        let mut l = vec![0.0; m];
        let mut swap = vec![false; m];
        let mut low = sub.to_vec();
        low.push(0.0);
        let scale = diag
            .iter()
            .chain(sub)
            .chain(sup)
            .fold(0.0f64, |a, &v| a.max(v.abs()));
        let tiny = f64::EPSILON * scale.max(f64::MIN_POSITIVE);
        for i in 0..m.saturating_sub(1) {
            // rows i (u0[i], u1[i], u2[i]) and i+1 (low[i], u0[i+1], u1[i+1])
            if low[i].abs() > u0[i].abs() {
                swap[i] = true;
                let f = u0[i] / low[i];
                l[i] = f;
                let (a, b) = (u0[i + 1], u1[i + 1]);
                u0[i] = low[i];
                let (old1, old2) = (u1[i], u2[i]);
                u1[i] = a;
                u2[i] = b;
                u0[i + 1] = old1 - f * a;
                u1[i + 1] = old2 - f * b;
            } else {
                if u0[i] == 0.0 {
                    u0[i] = tiny;
                }
                let f = low[i] / u0[i];
                l[i] = f;
                u0[i + 1] -= f * u1[i];
                u1[i + 1] -= f * u2[i];
            }
        }
        if m > 0 && u0[m - 1] == 0.0 {
            u0[m - 1] = tiny;
        }
        if u0.iter().chain(&u1).chain(&u2).all(|v| v.is_finite()) {
            Some(TridiagonalLu {
                l,
                u0,
                u1,
                u2,
                swap,
            })
        } else {
            None
        }
    }

    /// Solves `A x = b` in place.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        let m = self.u0.len();
        for i in 0..m.saturating_sub(1) {
            if self.swap[i] {
                b.swap(i, i + 1);
            }
            b[i + 1] -= self.l[i] * b[i];
        }
        for i in (0..m).rev() {
            let mut v = b[i];
            if i + 1 < m {
                v -= self.u1[i] * b[i + 1];
            }
            if i + 2 < m {
                v -= self.u2[i] * b[i + 2];
            }
            b[i] = v / self.u0[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::TridiagonalLu;

    /// `A x` of the tridiagonal `(sub, diag, sup)`.
    fn apply(sub: &[f64], diag: &[f64], sup: &[f64], x: &[f64]) -> Vec<f64> {
        let m = diag.len();
        (0..m)
            .map(|i| {
                let mut v = diag[i] * x[i];
                if i > 0 {
                    v += sub[i - 1] * x[i - 1];
                }
                if i + 1 < m {
                    v += sup[i] * x[i + 1];
                }
                v
            })
            .collect()
    }

    #[test]
    fn solves_an_indefinite_system_that_needs_pivoting() {
        // a zero leading pivot and mixed signs: elimination without interchanges fails
        let (sub, diag, sup) = (
            vec![3.0, -1.0, 2.0, 0.5],
            vec![0.0, 1e-3, -4.0, 1.0, 2.0],
            vec![1.0, 2.0, 0.25, -3.0],
        );
        let x: Vec<f64> = (0..5).map(|i| (i as f64 * 0.7).sin() + 0.1).collect();
        let mut b = apply(&sub, &diag, &sup, &x);
        let lu = TridiagonalLu::new(&sub, &diag, &sup).expect("finite");
        lu.solve(&mut b);
        for (got, want) in b.iter().zip(&x) {
            assert!((got - want).abs() <= 1e-13, "{got} vs {want}");
        }
    }

    #[test]
    fn overflow_is_none() {
        assert!(TridiagonalLu::new(&[0.5], &[1.0, -f64::MAX], &[f64::MAX]).is_none());
    }
}
