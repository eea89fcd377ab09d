//! LU factorisation with partial pivoting of a tridiagonal matrix, `A = P L U` with `U`
//! upper triangular of bandwidth 2 (LAPACK's `dgttrf` / `dgttrs`), O(n) to factor and to
//! solve. The banded solver's inverse iteration solves with the shifted pencil
//! `K' - sigma T`, which is indefinite and nearly singular by design: partial pivoting keeps
//! those solves backward stable where an unpivoted (Thomas) elimination can lose every digit.
//! Hand-written because neither faer nor nalgebra has a banded LU.

/// LU factorisation with partial pivoting of a tridiagonal matrix (LAPACK `dgttrf`/`dgttrs`),
/// a reusable workspace: factoring again reuses the buffers (no allocation per chain once
/// sized).
#[derive(Debug, Clone, Default)]
pub(crate) struct TridiagonalLu {
    /// Multipliers.
    l: Vec<f64>,
    /// `U`'s diagonal and its two super-diagonals (the second from row interchanges).
    u0: Vec<f64>,
    u1: Vec<f64>,
    u2: Vec<f64>,
    /// The sub-diagonal being eliminated.
    low: Vec<f64>,
    /// Whether rows `i` and `i + 1` were interchanged.
    swap: Vec<bool>,
}

impl TridiagonalLu {
    /// The factorisation of the matrix with diagonals `sub`, `diag`, `sup`; `None` when a
    /// pivot or a multiplier overflows.
    pub(crate) fn new(sub: &[f64], diag: &[f64], sup: &[f64]) -> Option<Self> {
        let mut lu = TridiagonalLu::default();
        lu.factor(diag.len(), |i| diag[i], |i| sub[i], |i| sup[i])
            .then_some(lu)
    }

    /// Factors the `m x m` matrix with diagonal `diag(i)`, sub-diagonal `sub(i)` (row
    /// `i + 1`, column `i`) and super-diagonal `sup(i)`, `i < m - 1`. A zero pivot is
    /// replaced by `eps * max |entry|` (the usual perturbation of inverse iteration). False
    /// when a pivot or a multiplier is not finite.
    pub(crate) fn factor(
        &mut self,
        m: usize,
        diag: impl Fn(usize) -> f64,
        sub: impl Fn(usize) -> f64,
        sup: impl Fn(usize) -> f64,
    ) -> bool {
        let mut scale = 0.0f64;
        for i in 0..m {
            scale = scale.max(diag(i).abs());
        }
        for i in 0..m.saturating_sub(1) {
            scale = scale.max(sub(i).abs()).max(sup(i).abs());
        }
        self.factor_scaled(m, diag, sub, sup, scale)
    }

    /// [`TridiagonalLu::factor`] with the zero-pivot perturbation `eps * scale` given.
    pub(crate) fn factor_scaled(
        &mut self,
        m: usize,
        diag: impl Fn(usize) -> f64,
        sub: impl Fn(usize) -> f64,
        sup: impl Fn(usize) -> f64,
        scale: f64,
    ) -> bool {
        for v in [
            &mut self.l,
            &mut self.u0,
            &mut self.u1,
            &mut self.u2,
            &mut self.low,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        self.swap.clear();
        self.swap.resize(m, false);
        for i in 0..m {
            self.u0[i] = diag(i);
        }
        for i in 0..m.saturating_sub(1) {
            self.low[i] = sub(i);
            self.u1[i] = sup(i);
        }
        let tiny = f64::EPSILON * scale.max(f64::MIN_POSITIVE);
        let (l, u0, u1, u2, low) = (
            &mut self.l,
            &mut self.u0,
            &mut self.u1,
            &mut self.u2,
            &self.low,
        );
        for i in 0..m.saturating_sub(1) {
            // rows i (u0[i], u1[i], u2[i]) and i+1 (low[i], u0[i+1], u1[i+1])
            if low[i].abs() > u0[i].abs() {
                self.swap[i] = true;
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
        u0.iter()
            .chain(u1.iter())
            .chain(u2.iter())
            .all(|v| v.is_finite())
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
