//! The two O(n) kernels of the all-modes path, run for [`W`] shifts at once: the Sturm
//! count of the bordered bidiagonal sweep ([`super::bidiagonal::Tgk`]) at `W` points, and
//! the twisted factorisation of `B^T B - lambda I` ([`super::spectrum`]) for `W` loads.
//!
//! Every load's count and shape is a chain of dependent operations along the links (a
//! division or a product per link), so one shift at a time leaves the floating-point units
//! idle for most of each step. Independent shifts side by side in `[f64; W]` lanes fill
//! them (and the vector registers, where the CPU has AVX2 or AVX-512). Each lane computes
//! exactly what the one-shift code computes, operation for operation: the power-of-two
//! rescaling of the sweep multiplies by one where the scalar code skips it, and a zero
//! pivot is replaced by the same value, so the counts are identical and every instruction
//! set gives the same bits (no fused multiply-add is used).
//!
//! The twisted factorisation (Dhillon and Parlett's kernel): with the stationary pivots
//! from the top and the progressive ones from the bottom,
//!
//! ```text
//! D+_i = q_i + s_i,  l_i = de_i / D+_i,  s_{i+1} = s_i ee_i / D+_i - lambda,   s_1 = -lambda
//! D-_k = ee_k + p_{k+1},  u_k = de_k / D-_k,  p_k = p_{k+1} q_k / D-_k - lambda,  p_m = q_m - lambda
//! ```
//!
//! (`q = d^2`, `ee = e^2`, `de = d e` of the bidiagonal `B`; a pivot smaller than `pivmin`
//! becomes `-pivmin`), the twist `r = argmin |s_r + p_r + lambda|` and `z_r = 1`,
//! `z_k = -l_k z_{k+1}` above, `z_{k+1} = -u_k z_k` below. Each pivot's reciprocal is
//! formed once and multiplied in (one division per pivot instead of two).

use super::bidiagonal::Tgk;
use super::lanes::{isa, Isa};

/// Shifts per call.
pub const W: usize = 8;

const BIG: f64 = 2.037035976334486e90; // 2^300
const SMALL: f64 = 4.909093465297727e-91; // 2^-300
const TINY_REL: f64 = 7.888609052210118e-31; // 2^-100

#[inline(always)]
fn pow2_inv(x: f64) -> f64 {
    // 2^-e with e the binary exponent of the positive normal number x.
    let e = ((x.to_bits() >> 52) & 0x7ff) as i64 - 1023;
    f64::from_bits(((1023 - e) as u64) << 52)
}

/// Number of loads `< s[j]` for each lane (`s[j] > 0`), as [`Tgk::count`] gives it; `None`
/// in a lane whose sweep overflowed (absurd input).
pub fn counts(tgk: &Tgk, s: &[f64; W]) -> [Option<usize>; W] {
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` returns an instruction set only when this CPU has it.
        Isa::Avx512 => unsafe { counts_avx512(tgk, s) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { counts_avx2(tgk, s) },
        _ => counts_body(tgk, s),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn counts_avx2(tgk: &Tgk, s: &[f64; W]) -> [Option<usize>; W] {
    counts_body(tgk, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn counts_avx512(tgk: &Tgk, s: &[f64; W]) -> [Option<usize>; W] {
    counts_body(tgk, s)
}

#[inline(always)]
fn counts_body(tgk: &Tgk, s: &[f64; W]) -> [Option<usize>; W] {
    let mut q = [1.0f64; W];
    let mut e = [1.0f64; W];
    let mut u = [0.0f64; W];
    let mut neg = [0.0f64; W];
    let mut bad = [false; W];
    let elastic = tgk.kappa > 0.0;
    for &[ea, eb, t] in tgk.coefficients() {
        for j in 0..W {
            let mut en = s[j] * q[j] - ea * e[j];
            en = if en == 0.0 { q[j] * TINY_REL } else { en };
            let mut qn = en - eb * q[j];
            qn = if qn == 0.0 { en * TINY_REL } else { qn };
            let un = if elastic { t * q[j] - ea * u[j] } else { u[j] };
            neg[j] +=
                (((en > 0.0) == (q[j] > 0.0)) as u8 + ((qn > 0.0) == (en > 0.0)) as u8) as f64;
            let mx = qn.abs().max(en.abs());
            let inside = mx < BIG && mx > SMALL;
            bad[j] |= !mx.is_finite();
            let f = if inside || !mx.is_finite() {
                1.0
            } else {
                pow2_inv(mx)
            };
            q[j] = qn * f;
            e[j] = en * f;
            u[j] = un * f;
        }
    }
    let n = tgk.m() + 1;
    let mut out = [None; W];
    for j in 0..W {
        if bad[j] {
            continue;
        }
        let Some(nu0) = (1 + neg[j] as usize).checked_sub(n) else {
            continue;
        };
        out[j] = if elastic {
            let f = q[j] - tgk.kappa * u[j];
            if !f.is_finite() {
                None
            } else {
                Some(nu0 - ((f > 0.0) != (q[j] > 0.0) || f == 0.0) as usize)
            }
        } else {
            Some(nu0)
        };
    }
    out
}

/// Work arrays of [`twisted`] for bidiagonals of `m` rows (`W` lanes each).
#[derive(Debug, Default)]
pub struct TwistedWork {
    lp: Vec<[f64; W]>,
    um: Vec<[f64; W]>,
    s: Vec<[f64; W]>,
    p: Vec<[f64; W]>,
    z: Vec<[f64; W]>,
}

impl TwistedWork {
    fn size(&mut self, m: usize) {
        for v in [
            &mut self.lp,
            &mut self.um,
            &mut self.s,
            &mut self.p,
            &mut self.z,
        ] {
            v.clear();
            v.resize(m, [0.0; W]);
        }
    }
}

/// The bidiagonal `B` as the twisted factorisation reads it (`q = d^2`, `ee = e^2`,
/// `de = d e`, `ee` and `de` of length `m` with a trailing zero) and the pivot floor.
#[derive(Debug, Clone, Copy)]
pub struct Bidiagonal<'a> {
    pub q: &'a [f64],
    pub ee: &'a [f64],
    pub de: &'a [f64],
    pub pivmin: f64,
}

/// The unit vectors `z` of `B^T B z = lambda_j z` for the `W` loads `lambda` (module notes),
/// lane `j` into `out[j * m..(j + 1) * m]`; `ok[j]` is false where the vector is not finite.
pub fn twisted(
    b: Bidiagonal<'_>,
    lambda: &[f64; W],
    work: &mut TwistedWork,
    out: &mut [f64],
    ok: &mut [bool; W],
) {
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` returns an instruction set only when this CPU has it.
        Isa::Avx512 => unsafe { twisted_avx512(b, lambda, work, out, ok) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { twisted_avx2(b, lambda, work, out, ok) },
        _ => twisted_body(b, lambda, work, out, ok),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn twisted_avx2(
    b: Bidiagonal<'_>,
    lambda: &[f64; W],
    work: &mut TwistedWork,
    out: &mut [f64],
    ok: &mut [bool; W],
) {
    twisted_body(b, lambda, work, out, ok)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn twisted_avx512(
    b: Bidiagonal<'_>,
    lambda: &[f64; W],
    work: &mut TwistedWork,
    out: &mut [f64],
    ok: &mut [bool; W],
) {
    twisted_body(b, lambda, work, out, ok)
}

#[inline(always)]
fn twisted_body(
    b: Bidiagonal<'_>,
    lambda: &[f64; W],
    work: &mut TwistedWork,
    out: &mut [f64],
    ok: &mut [bool; W],
) {
    let Bidiagonal { q, ee, de, pivmin } = b;
    let m = q.len();
    work.size(m);
    let TwistedWork { lp, um, s, p, z } = work;
    let fix = |v: f64| if v.abs() < pivmin { -pivmin } else { v };
    s[0] = lambda.map(|l| -l);
    for j in 0..W {
        p[m - 1][j] = q[m - 1] - lambda[j];
    }
    for i in 0..m - 1 {
        // stationary (from the top) and progressive (from the bottom): independent chains
        let k = m - 2 - i;
        let (qi, eei, dei) = (q[i], ee[i], de[i]);
        let (qk, eek, dek) = (q[k], ee[k], de[k]);
        let (si, pk1) = (s[i], p[k + 1]);
        let mut s1 = [0.0; W];
        let mut pk = [0.0; W];
        let mut l = [0.0; W];
        let mut u = [0.0; W];
        for j in 0..W {
            let rp = 1.0 / fix(qi + si[j]);
            l[j] = dei * rp;
            s1[j] = si[j] * eei * rp - lambda[j];
            let rm = 1.0 / fix(eek + pk1[j]);
            u[j] = dek * rm;
            pk[j] = pk1[j] * qk * rm - lambda[j];
        }
        lp[i] = l;
        s[i + 1] = s1;
        um[k] = u;
        p[k] = pk;
    }
    // the twist index of each lane
    let mut r = [0usize; W];
    let mut gmin = [f64::INFINITY; W];
    for kk in 0..m {
        for j in 0..W {
            let g = (s[kk][j] + p[kk][j] + lambda[j]).abs();
            if g < gmin[j] {
                gmin[j] = g;
                r[j] = kk;
            }
        }
    }
    // below the twist, then above it
    let mut cur = [0.0f64; W];
    for kk in 0..m {
        for j in 0..W {
            cur[j] = if kk == r[j] {
                1.0
            } else if kk > r[j] {
                -um[kk - 1][j] * cur[j]
            } else {
                0.0
            };
        }
        z[kk] = cur;
    }
    for kk in (0..m - 1).rev() {
        for j in 0..W {
            if kk < r[j] {
                z[kk][j] = -lp[kk][j] * z[kk + 1][j];
            }
        }
    }
    let mut nrm = [0.0f64; W];
    for row in z.iter() {
        for j in 0..W {
            nrm[j] += row[j] * row[j];
        }
    }
    for j in 0..W {
        ok[j] = nrm[j] > 0.0 && nrm[j].is_finite();
        let f = if ok[j] { 1.0 / nrm[j].sqrt() } else { 0.0 };
        let dst = &mut out[j * m..(j + 1) * m];
        for (kk, d) in dst.iter_mut().enumerate() {
            *d = z[kk][j] * f;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Chains over twelve decades of `k / L`, passive and elastic bases (a fixed LCG).
    fn chains() -> Vec<(Vec<f64>, Vec<f64>)> {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut u = move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut out = Vec::new();
        for (i, n) in [2usize, 3, 5, 17, 64, 301].into_iter().enumerate() {
            let l: Vec<f64> = (0..n).map(|_| 10f64.powf(6.0 * u() - 3.0)).collect();
            let mut k: Vec<f64> = (0..n).map(|_| 10f64.powf(6.0 * u() - 3.0)).collect();
            if i % 2 == 0 {
                k[0] = 0.0;
            }
            out.push((l, k));
        }
        out
    }

    #[test]
    fn counts_equal_the_one_shift_sweep() {
        for (l, k) in chains() {
            let mut tgk = Tgk::default();
            tgk.setup(&l, &k);
            let top = tgk.upper;
            for base in 0..8 {
                let s: [f64; W] =
                    std::array::from_fn(|j| top * 10f64.powf(-((base * W + j) as f64) / 2.0));
                let got = counts(&tgk, &s);
                for j in 0..W {
                    assert_eq!(got[j], tgk.count(s[j]), "n={} s={}", l.len(), s[j]);
                }
            }
        }
    }

    #[test]
    fn twisted_vectors_are_eigenvectors() {
        // B = upper bidiagonal with d = (2, 1, 3, 0.5, 1.5), e = (0.7, 0.2, 1.1, 0.4)
        let d = [2.0, 1.0, 3.0, 0.5, 1.5];
        let e = [0.7, 0.2, 1.1, 0.4, 0.0];
        let m = d.len();
        let q: Vec<f64> = d.iter().map(|v| v * v).collect();
        let ee: Vec<f64> = e.iter().map(|v| v * v).collect();
        let de: Vec<f64> = d.iter().zip(&e).map(|(a, b)| a * b).collect();
        // B^T B, and its eigenvalues by Sturm bisection on the dense tridiagonal
        let diag: Vec<f64> = (0..m)
            .map(|i| q[i] + if i > 0 { ee[i - 1] } else { 0.0 })
            .collect();
        let off: Vec<f64> = de[..m - 1].to_vec();
        let below = |x: f64| {
            let (mut c, mut p) = (0, 1.0);
            for i in 0..m {
                let o = if i > 0 { off[i - 1] * off[i - 1] } else { 0.0 };
                p = diag[i] - x - o / p;
                if p < 0.0 {
                    c += 1;
                }
            }
            c
        };
        let mut lambda = [0.0; W];
        for (j, slot) in lambda.iter_mut().enumerate().take(m) {
            let (mut a, mut b) = (0.0, 20.0);
            for _ in 0..200 {
                let c = 0.5 * (a + b);
                if below(c) > j {
                    b = c;
                } else {
                    a = c;
                }
            }
            *slot = 0.5 * (a + b);
        }
        for j in m..W {
            lambda[j] = lambda[0];
        }
        let b = Bidiagonal {
            q: &q,
            ee: &ee,
            de: &de,
            pivmin: f64::MIN_POSITIVE,
        };
        let mut work = TwistedWork::default();
        let mut z = vec![0.0; W * m];
        let mut ok = [false; W];
        twisted(b, &lambda, &mut work, &mut z, &mut ok);
        for j in 0..m {
            assert!(ok[j]);
            let v = &z[j * m..(j + 1) * m];
            for i in 0..m {
                let mut r = diag[i] * v[i] - lambda[j] * v[i];
                if i > 0 {
                    r += off[i - 1] * v[i - 1];
                }
                if i + 1 < m {
                    r += off[i] * v[i + 1];
                }
                assert!(r.abs() < 1e-13, "mode {j} row {i}: residual {r}");
            }
        }
    }
}
