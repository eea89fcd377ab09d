//! The buckling loads as squared singular values of a bidiagonal matrix: relatively accurate
//! Sturm counts and the characteristic polynomial of the chain from the Golub-Kahan (TGK)
//! form, O(n) per evaluation, no cancellation-prone pentadiagonal factorisation.
//!
//! # Structure (notation of docs/theory.md §2.2, `m = n - 1` unknowns)
//!
//! `T y = -(q_2, .., q_n)`, hence `P = T K' T + kappa e_1 e_1^T` with `K' = diag(k_2..k_n)` and
//! `kappa = k_1 / L_1^2`. With a passive base (`kappa = 0`) `P y = lambda T y` is equivalent to
//! `K' T y = lambda y`, whose eigenvalues are those of `A = C^T C`, `C = diag(sqrt L) Dt K'^1/2`
//! the `n x (n-1)` lower bidiagonal with `C[i,i] = sqrt(k_{i+1}/L_i)`,
//! `C[i+1,i] = -sqrt(k_{i+1}/L_{i+1})`: the loads are the squared singular values of `C`,
//! which its entries determine to high *relative* accuracy (Demmel-Kahan).
//!
//! With an elastic base, Haynsworth's inertia formula on the bordered matrix
//! `[[P0 - s T, e_1], [e_1^T, -1/kappa]]` gives `#loads < s = nu0(s) - [1 + kappa g(s) <= 0]`,
//! `g(s) = e_1^T (P0 - s T)^-1 e_1`, and the matrix determinant lemma gives the characteristic
//! polynomial `det(P - sT) ∝ det(A - sI) (1 + kappa g(s))`.
//!
//! # The sweep
//!
//! The Golub-Kahan matrix `TGK` (order `2n - 1`, zero diagonal, off-diagonals
//! `C11, C21, C22, C32, ..`) has eigenvalues `±sigma_i` and `0`. Its `L D L^T` at shift
//! `sqrt(s)` is eliminated **from the bottom** two rows (one column of `C`) at a time, in
//! projective form: with `Pi_p = det` of the trailing block from row `p`,
//! `Pi_odd = -sqrt(s) Q`, `Pi_even = E` and the pair `(ea, eb) = (C[i+1,i]^2, C[i,i]^2)`,
//!
//! ```text
//! E' = s Q - ea E,   Q' = E' - eb Q,   U' = t_i Q - ea U      (t = T^-1 e_1)
//! ```
//!
//! a linear recurrence in polynomials of `s` (no division, so no pivot can blow up; the
//! common scale is renormalised by exact powers of two). The pivot signs are the signs of
//! `E' Q` and `Q' E'` (count of `TGK - sqrt(s) I`'s negative pivots, minus `n`, is
//! `nu0(s)`), and at the end `g = -U/Q` (the `a_1` component of the bordered solve; `U`
//! carries `sqrt(L_1) x`-scaled right-hand side `K'^-1/2 t` with the `sqrt(k)` factors
//! cancelled, so passive interior joints need no special case), and
//! `F(s) = Q - kappa U ∝ det(P - sT)`. The arithmetic mirrors the ratio form
//! `r' = 1 - c / r` of the TGK Sturm sequence term by term, so each evaluated pivot is exact
//! for entries perturbed by a few ulps: the counts keep the relative accuracy of the
//! bidiagonal. Derivatives `F'`, `F''` come from the differentiated recurrence in the same
//! pass (Laguerre's iteration, see [`super::banded`]).
//!
//! `t = T^-1 e_1` has the closed form `t_i = L_1 (L_{i+1} + .. + L_n) / (L_1 + .. + L_n)`
//! (suffix sums, positive arithmetic).

use super::tolerances::UPPER_BOUND_SLACK;

/// One evaluation of the sweep at a shift `s`.
#[derive(Debug, Clone, Copy)]
pub struct Eval {
    /// Number of loads `< s`.
    pub count: usize,
    /// `F'/F` of the characteristic polynomial `F(s) ∝ det(P - s T)`.
    pub g: f64,
    /// `-(F'/F)' = (F'/F)^2 - F''/F`.
    pub h: f64,
}

const BIG: f64 = 2.037035976334486e90; // 2^300
const SMALL: f64 = 4.909093465297727e-91; // 2^-300
const TINY_REL: f64 = 7.888609052210118e-31; // 2^-100: a zero pivot becomes this relative size

#[inline(always)]
fn pow2_inv(x: f64) -> f64 {
    // 2^-e with e the binary exponent of the positive normal number x.
    let e = ((x.to_bits() >> 52) & 0x7ff) as i64 - 1023;
    f64::from_bits(((1023 - e) as u64) << 52)
}

/// Coefficients of the sweep for one chain, in sweep order (tip to base).
#[derive(Debug, Clone, Default)]
pub struct Tgk {
    /// `(ea, eb, t)` per column of `C`, from the last column to the first.
    coef: Vec<[f64; 3]>,
    /// `k_1 / L_1^2`.
    pub kappa: f64,
    /// Upper bound on every load.
    pub upper: f64,
}

impl Tgk {
    /// Fills the coefficients of the chain (validated input: `L > 0`, `k >= 0`), reusing the
    /// buffer (no allocation once sized).
    /// A shape no chain has (fewer than 2 links, or `stiffness` of another size) leaves an
    /// empty sweep (no load).
    pub fn setup(&mut self, lengths: &[f64], stiffness: &[f64]) {
        let n = lengths.len();
        self.coef.clear();
        if n < 2 || stiffness.len() != n {
            self.kappa = 0.0;
            self.upper = 0.0;
            return;
        }
        self.kappa = stiffness[0] / (lengths[0] * lengths[0]);
        let elastic = self.kappa > 0.0;
        let total: f64 = if elastic { lengths.iter().sum() } else { 1.0 };
        let scale = lengths[0] / total;
        let mut suffix = 0.0;
        let mut inv_next = 1.0 / lengths[n - 1];
        let (mut prev_ea, mut gmax) = (0.0f64, 0.0f64);
        for c in (0..n - 1).rev() {
            let k = stiffness[c + 1];
            let inv = 1.0 / lengths[c];
            let ea = k * inv_next;
            let eb = k * inv;
            suffix += lengths[c + 1];
            let t = if elastic { scale * suffix } else { 0.0 };
            self.coef.push([ea, eb, t]);
            // Gershgorin on TGK: row x_c has (ea, eb), row a_{c+1} has (ea, eb of c+1).
            gmax = gmax.max(ea + eb).max(ea + prev_ea);
            prev_ea = eb;
            inv_next = inv;
        }
        gmax = gmax.max(prev_ea);
        // t_1 = L_1 (L_2 + .. + L_n) / (L_1 + .. + L_n): the suffix sum, not `total - L_1`
        // (which is 0 when L_2 + .. is below half an ulp of L_1)
        let t1 = if elastic { scale * suffix } else { 0.0 };
        // sigma_max^2 <= max_row (|e_l| + |e_r|)^2 <= 2 max_row (e_l^2 + e_r^2)
        self.upper = (2.0 * gmax + self.kappa * t1) * (1.0 + UPPER_BOUND_SLACK) + f64::MIN_POSITIVE;
    }

    /// `(ea, eb, t)` per column of `C`, in sweep order (for the multi-shift sweep of
    /// [`super::multishift`]).
    pub fn coefficients(&self) -> &[[f64; 3]] {
        &self.coef
    }

    /// Number of unknowns `m = n - 1` (number of loads).
    pub fn m(&self) -> usize {
        self.coef.len()
    }

    /// Number of loads `< s` (`s > 0`).
    pub fn count(&self, s: f64) -> Option<usize> {
        let (mut q, mut e, mut u) = (1.0f64, 1.0f64, 0.0f64);
        let mut neg = 1usize;
        let elastic = self.kappa > 0.0;
        for &[ea, eb, t] in &self.coef {
            let mut en = s * q - ea * e;
            if en == 0.0 {
                en = q * TINY_REL;
            }
            let mut qn = en - eb * q;
            if qn == 0.0 {
                qn = en * TINY_REL;
            }
            if elastic {
                u = t * q - ea * u;
            }
            neg += ((en > 0.0) == (q > 0.0)) as usize + ((qn > 0.0) == (en > 0.0)) as usize;
            q = qn;
            e = en;
            let mx = q.abs().max(e.abs());
            if !(mx < BIG && mx > SMALL) {
                if !mx.is_finite() {
                    return None;
                }
                let f = pow2_inv(mx);
                q *= f;
                e *= f;
                u *= f;
            }
        }
        let n = self.m() + 1;
        let nu0 = neg.checked_sub(n)?;
        if elastic {
            let f = q - self.kappa * u;
            if !f.is_finite() {
                return None;
            }
            Some(nu0 - ((f > 0.0) != (q > 0.0) || f == 0.0) as usize)
        } else {
            Some(nu0)
        }
    }

    /// Count and the logarithmic derivatives of the characteristic polynomial at `s`.
    /// `None` on overflow (absurd input).
    pub fn eval(&self, s: f64) -> Option<Eval> {
        if self.kappa > 0.0 {
            self.eval_impl::<true>(s)
        } else {
            self.eval_impl::<false>(s)
        }
    }

    #[inline(always)]
    fn eval_impl<const ELASTIC: bool>(&self, s: f64) -> Option<Eval> {
        let (mut q, mut e, mut u) = (1.0f64, 1.0f64, 0.0f64);
        let (mut dq, mut de, mut du) = (0.0f64, 0.0f64, 0.0f64);
        let (mut d2q, mut d2e, mut d2u) = (0.0f64, 0.0f64, 0.0f64);
        let mut neg = 1usize;
        for &[ea, eb, t] in &self.coef {
            let mut en = s * q - ea * e;
            if en == 0.0 {
                en = q * TINY_REL;
            }
            let mut qn = en - eb * q;
            if qn == 0.0 {
                qn = en * TINY_REL;
            }
            let den = q + s * dq - ea * de;
            let dqn = den - eb * dq;
            let d2en = 2.0 * dq + s * d2q - ea * d2e;
            let d2qn = d2en - eb * d2q;
            if ELASTIC {
                u = t * q - ea * u;
                du = t * dq - ea * du;
                d2u = t * d2q - ea * d2u;
            }
            neg += ((en > 0.0) == (q > 0.0)) as usize + ((qn > 0.0) == (en > 0.0)) as usize;
            q = qn;
            e = en;
            dq = dqn;
            de = den;
            d2q = d2qn;
            d2e = d2en;
            let mx = q.abs().max(e.abs());
            if !(mx < BIG && mx > SMALL) {
                if !mx.is_finite() {
                    return None;
                }
                let f = pow2_inv(mx);
                q *= f;
                e *= f;
                dq *= f;
                de *= f;
                d2q *= f;
                d2e *= f;
                if ELASTIC {
                    u *= f;
                    du *= f;
                    d2u *= f;
                }
            }
        }
        let n = self.m() + 1;
        let nu0 = neg.checked_sub(n)?;
        let (f, f1, f2, count) = if ELASTIC {
            let k = self.kappa;
            let f = q - k * u;
            let below = ((f > 0.0) != (q > 0.0) || f == 0.0) as usize;
            (f, dq - k * du, d2q - k * d2u, nu0.checked_sub(below)?)
        } else {
            (q, dq, d2q, nu0)
        };
        let g = f1 / f;
        let h = g * g - f2 / f;
        if !(g.is_finite() || f == 0.0) {
            return None;
        }
        Some(Eval { count, g, h })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_and_three_links() {
        let mut t = Tgk::default();
        // n = 2, passive base: sigma^2 = k2/L1 + k2/L2
        t.setup(&[2.0, 0.5], &[0.0, 3.0]);
        let want = 3.0 / 2.0 + 3.0 / 0.5;
        assert_eq!(t.count(want * (1.0 - 1e-14)), Some(0));
        assert_eq!(t.count(want * (1.0 + 1e-14)), Some(1));
        // n = 3 uniform pinned: k/L and 3k/L
        t.setup(&[1.0; 3], &[0.0, 1.0, 1.0]);
        assert_eq!(t.count(0.999), Some(0));
        assert_eq!(t.count(1.001), Some(1));
        assert_eq!(t.count(2.999), Some(1));
        assert_eq!(t.count(3.001), Some(2));
        assert!(t.upper >= 3.0);
    }

    #[test]
    fn passive_interior_joint_is_a_zero_load() {
        let mut t = Tgk::default();
        t.setup(&[1.0; 4], &[0.0, 1.0, 0.0, 1.0]);
        assert_eq!(t.count(1e-300), Some(1));
    }
}
