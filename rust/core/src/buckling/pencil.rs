//! The symmetric-definite buckling pencil `P y = lambda T y` in node lateral displacements
//! (docs/theory.md §2), and the O(n) maps between a mode's node displacements, link angles and joint
//! angles.
//!
//! Unknowns: the lateral displacements `y_1..y_{n-1}` of the inner nodes (length units), with
//! `y_0 = y_n = 0` (base pinned, tip guided on the x axis). With `a_j = 1 / L_j`:
//!
//! - link angles `theta_j = a_j (y_j - y_{j-1})` (radians, linearised), `j = 1..n`;
//! - joint angles `q_i = theta_i - theta_{i-1}` (`theta_0 = 0`), `i = 1..n`;
//! - strain energy `E = 1/2 sum k_i q_i^2 = 1/2 y^T P y`, `P = Dq^T K Dq` (pentadiagonal);
//! - work of the axial load `P * delta_x = P/2 sum L_j theta_j^2 = P/2 y^T T y`,
//!   `T = Dt^T diag(L) Dt` (tridiagonal, SPD).
//!
//! A buckling load is a stationary value of `E / delta_x`, i.e. an eigenvalue of `(P, T)`
//! (force units). Its Rayleigh quotient `sum k q^2 / sum L theta^2` is the paper's energy
//! factor (eq. 39).

/// Banded storage of the pencil: `p0, p1, p2` are the diagonal and the first and second
/// super-diagonals of `P`; `t0, t1` those of `T`. Size `m = n - 1`.
#[derive(Debug, Clone, Default)]
pub struct Pencil {
    pub p0: Vec<f64>,
    pub p1: Vec<f64>,
    pub p2: Vec<f64>,
    pub t0: Vec<f64>,
    pub t1: Vec<f64>,
}

impl Pencil {
    /// Assembles the pencil of the chain `(lengths, stiffness)` into `self`, reusing its
    /// buffers (no allocation when they are large enough). O(n).
    /// A shape no chain has (fewer than 2 links, or `stiffness` of another size) leaves an
    /// empty pencil.
    pub fn assemble(&mut self, lengths: &[f64], stiffness: &[f64]) {
        let n = lengths.len();
        let m = if n >= 2 && stiffness.len() == n {
            n - 1
        } else {
            0
        };
        for v in [
            &mut self.p0,
            &mut self.p1,
            &mut self.p2,
            &mut self.t0,
            &mut self.t1,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        if m == 0 {
            return;
        }
        // T: theta_j contributes L_j a_j^2 = a_j on nodes j-1, j (1-based nodes; 0-based
        // unknown index = node - 1).
        for (j, &lj) in lengths.iter().enumerate() {
            let a = 1.0 / lj;
            // unknowns j-1 (node j) and j-2 (node j-1) in 0-based y indexing:
            // theta_j (0-based link j) = a (Y_{j+1} - Y_j), Y_i = y[i-1].
            let hi = j; // y index of node j+1
            if hi < m {
                self.t0[hi] += a;
            }
            if j >= 1 {
                self.t0[j - 1] += a;
                if hi < m {
                    self.t1[j - 1] -= a;
                }
            }
        }
        // P: joint i (0-based) at node i, q_i = a_{i-1} Y_{i-1} - (a_{i-1} + a_i) Y_i + a_i Y_{i+1}
        // (a_{-1} = 0, Y_0 = Y_n = 0), i.e. columns y[i-2], y[i-1], y[i].
        for i in 0..n {
            let k = stiffness[i];
            if k == 0.0 {
                continue;
            }
            let ap = if i >= 1 { 1.0 / lengths[i - 1] } else { 0.0 };
            let ai = 1.0 / lengths[i];
            let c = [ap, -(ap + ai), ai];
            let base = i as isize - 2;
            for r in 0..3 {
                let cr = base + r as isize;
                if cr < 0 || cr >= m as isize {
                    continue;
                }
                let cr = cr as usize;
                self.p0[cr] += k * c[r] * c[r];
                for s in (r + 1)..3 {
                    let cs = base + s as isize;
                    if cs < 0 || cs >= m as isize {
                        continue;
                    }
                    let v = k * c[r] * c[s];
                    match s - r {
                        1 => self.p1[cr] += v,
                        _ => self.p2[cr] += v,
                    }
                }
            }
        }
    }

    /// Size `m = n - 1` of the pencil.
    pub fn m(&self) -> usize {
        self.p0.len()
    }

    /// `out = T x` (tridiagonal product).
    pub fn t_mul(&self, x: &[f64], out: &mut [f64]) {
        let m = self.m();
        for i in 0..m {
            let mut s = self.t0[i] * x[i];
            if i >= 1 {
                s += self.t1[i - 1] * x[i - 1];
            }
            if i + 1 < m {
                s += self.t1[i] * x[i + 1];
            }
            out[i] = s;
        }
    }
}

/// Joint angles `q` (length n) of the node displacements `y` (length n-1).
pub fn joint_angles(lengths: &[f64], y: &[f64], q: &mut [f64]) {
    let n = lengths.len();
    let node = |i: usize| if i == 0 || i == n { 0.0 } else { y[i - 1] };
    let mut prev = 0.0;
    for j in 0..n {
        let theta = (node(j + 1) - node(j)) / lengths[j];
        q[j] = theta - prev;
        prev = theta;
    }
}

/// Rayleigh quotient `sum k_i q_i^2 / sum L_j theta_j^2` of the node displacements `y`,
/// computed from the differences directly (accurate even when `P` is ill-conditioned).
/// Force units. Returns `(numerator, denominator)`.
pub fn rayleigh_parts(lengths: &[f64], stiffness: &[f64], y: &[f64]) -> (f64, f64) {
    let n = lengths.len();
    let mut num = 0.0;
    let mut den = 0.0;
    let mut prev_theta = 0.0;
    let mut prev_y = 0.0;
    for j in 0..n {
        let yj = if j + 1 == n { 0.0 } else { y[j] };
        let theta = (yj - prev_y) / lengths[j];
        let q = theta - prev_theta;
        num += stiffness[j] * q * q;
        den += lengths[j] * theta * theta;
        prev_theta = theta;
        prev_y = yj;
    }
    (num, den)
}

/// The energy factor (eq. 39) of joint angles `q`: `sum k q^2 / sum_s L_s (sum_{j<=s} q_j)^2`.
pub fn energy_factor(lengths: &[f64], stiffness: &[f64], q: &[f64]) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    let mut theta = 0.0;
    for j in 0..q.len() {
        theta += q[j];
        num += stiffness[j] * q[j] * q[j];
        den += lengths[j] * theta * theta;
    }
    if den > 0.0 {
        num / den
    } else {
        f64::NAN
    }
}

/// Transverse reaction `fy` of a mode `(q, y)` at load `load`: the least-squares solution of
/// the linearised equilibrium (eq. 29 with `fx = -load`), `k_i q_i + load * Y_i = S0_i fy`,
/// where `Y_i` is the lateral displacement of joint i's node and `S0_i = sum_{j>=i} L_j`.
pub fn transverse_reaction(lengths: &[f64], stiffness: &[f64], q: &[f64], load: f64) -> f64 {
    let n = lengths.len();
    // Y_i from q by linearised kinematics; S0 by suffix sums.
    let mut s0 = lengths.iter().sum::<f64>();
    let (mut yy, mut theta) = (0.0, 0.0);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..n {
        let r = stiffness[i] * q[i] + load * yy;
        num += s0 * r;
        den += s0 * s0;
        theta += q[i];
        yy += lengths[i] * theta;
        s0 -= lengths[i];
    }
    num / den
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_link_pencil() {
        let mut p = Pencil::default();
        p.assemble(&[2.0, 2.0], &[0.0, 3.0]);
        // q_1 = y/L, q_2 = -2y/L; P = k (2/L)^2, T = 2/L, lambda = 2k/L.
        assert!((p.p0[0] - 3.0).abs() < 1e-15);
        assert!((p.t0[0] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn rayleigh_matches_assembled_quadratic_forms() {
        let l = [1.0, 0.5, 2.0, 0.7, 1.3];
        let k = [0.0, 2.0, 1.0, 3.0, 0.5];
        let mut p = Pencil::default();
        p.assemble(&l, &k);
        let y = [0.3, -0.2, 0.9, 0.1];
        let m = 4;
        let mut py = 0.0;
        for i in 0..m {
            py += p.p0[i] * y[i] * y[i];
            if i + 1 < m {
                py += 2.0 * p.p1[i] * y[i] * y[i + 1];
            }
            if i + 2 < m {
                py += 2.0 * p.p2[i] * y[i] * y[i + 2];
            }
        }
        let mut ty = vec![0.0; m];
        p.t_mul(&y, &mut ty);
        let tyy: f64 = ty.iter().zip(&y).map(|(a, b)| a * b).sum();
        let (num, den) = rayleigh_parts(&l, &k, &y);
        assert!((num - py).abs() < 1e-12 * num);
        assert!((den - tyy).abs() < 1e-12 * den);
        let mut q = [0.0; 5];
        joint_angles(&l, &y, &mut q);
        assert!((energy_factor(&l, &k, &q) - num / den).abs() < 1e-12 * num / den);
    }
}
