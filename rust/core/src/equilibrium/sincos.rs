//! `sin` and `cos` of many angles at once, for the link projections `L_j cos theta_j`,
//! `L_j sin theta_j` that every O(n) KKT step needs (libm's scalar `sincos` is most of the
//! cost of a step otherwise).
//!
//! Branch-free per angle, so that the loop vectorises: the angle is reduced to
//! `r = x - m pi/2` with `|r| <= pi/4` (Cody-Waite: `pi/2` in two parts, the first with 33
//! significant bits so that `m * PIO2_HI` is exact for `|m| < 2^20`, and the rounding tail of
//! `r` kept), `sin r` and `cos r` are the minimax polynomials of fdlibm's `__kernel_sin` and
//! `__kernel_cos` (error below one ulp on `[-pi/4, pi/4]`), and the quadrant `m mod 4` swaps
//! and negates them. Angles beyond [`FAST_LIMIT`] (or not finite) take libm's scalar path.

/// `2 / pi`.
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
/// `pi / 2` to 33 bits, and the rest.
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;

/// fdlibm `__kernel_sin`: `sin x = x + x^3 (S1 + x^2 (S2 + ...))`, `[S1, .., S6]`.
const S: [f64; 6] = [
    -1.666_666_666_666_663_2e-1,
    8.333_333_333_322_49e-3,
    -1.984_126_982_985_795e-4,
    2.755_731_370_707_006_8e-6,
    -2.505_076_025_340_686_3e-8,
    1.589_690_995_211_55e-10,
];

/// fdlibm `__kernel_cos`: `cos x = 1 - x^2/2 + x^4 (C1 + x^2 (C2 + ...))`, `[C1, .., C6]`.
const C: [f64; 6] = [
    4.166_666_666_666_66e-2,
    -1.388_888_888_887_411e-3,
    2.480_158_728_947_673e-5,
    -2.755_731_435_139_066_3e-7,
    2.087_572_321_298_175e-9,
    -1.135_964_755_778_819_5e-11,
];

/// Largest `|x|` of the reduction above (`|m| < 2^20`, with a margin).
pub(crate) const FAST_LIMIT: f64 = 1e5;

/// Adding and subtracting `1.5 * 2^52` rounds a double below `2^51` to the nearest integer
/// (the default rounding mode), and leaves that integer in the low mantissa bits.
const SHIFTER: f64 = 6_755_399_441_055_744.0;

/// `(sin x, cos x)` for `|x| <= FAST_LIMIT`.
#[inline(always)]
fn sincos_reduced(x: f64) -> (f64, f64) {
    let shifted = x * TWO_OVER_PI + SHIFTER;
    let m = shifted - SHIFTER;
    // the quadrant m mod 4, from the low bits of the shifted double (two's complement)
    let q = shifted.to_bits();
    let hi = x - m * PIO2_HI;
    let lo = m * PIO2_LO;
    let r = hi - lo;
    let tail = (hi - r) - lo;
    let z = r * r;
    // sin r with the tail: r + r^3 S(z) + tail (1 - z/2)
    let ps = S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * S[5])));
    let sin_r = r + (z * r * (S[0] + z * ps) + tail * (1.0 - 0.5 * z));
    // cos r with the tail: fdlibm's split of 1 - z/2, minus r tail
    let w = z * z;
    let pc = z * (C[0] + z * (C[1] + z * C[2])) + w * w * (C[3] + z * (C[4] + z * C[5]));
    let hz = 0.5 * z;
    let one_m = 1.0 - hz;
    let cos_r = one_m + (((1.0 - one_m) - hz) + (z * pc - r * tail));
    // quadrants 1 and 3 swap sin and cos; 2 and 3 negate the sine, 1 and 2 the cosine
    let odd = q & 1 == 1;
    let (s, c) = (
        if odd { cos_r } else { sin_r },
        if odd { sin_r } else { cos_r },
    );
    let s = f64::from_bits(s.to_bits() ^ ((q & 2) << 62));
    let c = f64::from_bits(c.to_bits() ^ ((q.wrapping_add(1) & 2) << 62));
    (s, c)
}

/// `c_j = lengths_j cos theta_j`, `s_j = lengths_j sin theta_j` for the angles `theta`, on
/// the widest vector instruction set this CPU has (the same operations on each, no fused
/// multiply-add: the same bits on every CPU).
pub(crate) fn projections(lengths: &[f64], theta: &[f64], c: &mut [f64], s: &mut [f64]) {
    use crate::buckling::lanes::{isa, Isa};
    let fast = match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` returns an instruction set only when this CPU has it.
        Isa::Avx512 => unsafe { reduced_avx512(lengths, theta, c, s) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { reduced_avx2(lengths, theta, c, s) },
        _ => reduced_body(lengths, theta, c, s),
    };
    if !fast {
        for (((&l, &t), cj), sj) in lengths
            .iter()
            .zip(theta)
            .zip(c.iter_mut())
            .zip(s.iter_mut())
        {
            let (sn, cs) = t.sin_cos();
            *cj = l * cs;
            *sj = l * sn;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reduced_avx2(lengths: &[f64], theta: &[f64], c: &mut [f64], s: &mut [f64]) -> bool {
    reduced_body(lengths, theta, c, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn reduced_avx512(lengths: &[f64], theta: &[f64], c: &mut [f64], s: &mut [f64]) -> bool {
    reduced_body(lengths, theta, c, s)
}

/// The projections by the reduction above; `false` (and the output not to be used) where an
/// angle exceeds [`FAST_LIMIT`] or is not finite.
#[inline(always)]
fn reduced_body(lengths: &[f64], theta: &[f64], c: &mut [f64], s: &mut [f64]) -> bool {
    let mut ok = true;
    for (((&l, &t), cj), sj) in lengths
        .iter()
        .zip(theta)
        .zip(c.iter_mut())
        .zip(s.iter_mut())
    {
        ok &= t.abs() <= FAST_LIMIT;
        let (sn, cs) = sincos_reduced(t);
        *cj = l * cs;
        *sj = l * sn;
    }
    ok
}

/// The tip `(sum L_j cos theta_j, sum L_j sin theta_j)` of the relative angles `q`: the
/// absolute angles (a prefix sum), their projections ([`projections`], vectorised), the sums.
pub(crate) fn tip(lengths: &[f64], q: &[f64]) -> crate::Result<(f64, f64)> {
    let n = q.len();
    let what = "the link projections of a tip";
    let mut theta = crate::alloc::try_with_capacity::<f64>(what, n, n)?;
    let mut th = 0.0;
    theta.extend(q.iter().map(|&qj| {
        th += qj;
        th
    }));
    let mut c = crate::alloc::try_filled(what, n, n, 0.0)?;
    let mut s = crate::alloc::try_filled(what, n, n, 0.0)?;
    projections(lengths, &theta, &mut c, &mut s);
    Ok((c.iter().sum(), s.iter().sum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within two ulps of 1 of libm's `sin` and `cos` (which are within one ulp of the true
    /// values), over angles of every quadrant and magnitude the reduction serves.
    #[test]
    fn sin_and_cos_equal_libm_to_two_ulps() {
        let mut x = 0.123_456_789f64;
        let mut worst = 0.0f64;
        let mut angles = vec![
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
        ];
        angles.extend([
            std::f64::consts::PI,
            -4.712_388_980_384_69,
            99_999.9,
            -FAST_LIMIT,
        ]);
        for i in 0..200_000 {
            // a deterministic spread over [-FAST_LIMIT, FAST_LIMIT], dense near zero
            x = (x * 3.987_654_321 + 0.577_215_664_9).fract();
            let scale = [1e-8, 1e-3, 1.0, 10.0, 1e3, FAST_LIMIT][i % 6];
            angles.push((2.0 * x - 1.0) * scale);
        }
        for &t in &angles {
            let (s, c) = sincos_reduced(t);
            let err = (s - t.sin()).abs().max((c - t.cos()).abs());
            worst = worst.max(err);
            assert!(
                err <= 2.0 * f64::EPSILON,
                "x = {t:e}: ({s}, {c}) vs ({}, {})",
                t.sin(),
                t.cos()
            );
            // small angles: relative accuracy of the sine too
            if t != 0.0 && t.abs() < 0.5 {
                assert!(
                    (s - t.sin()).abs() <= 2.0 * f64::EPSILON * t.sin().abs(),
                    "x = {t:e}"
                );
            }
        }
        assert!(worst > 0.0 || angles.is_empty());
    }

    #[test]
    fn tip_equals_the_kinematics_tip() {
        let l = [1.0, 0.5, 2.0, 0.7];
        let q = [0.3, -1.2, 2.5, 0.05];
        let (x, y) = tip(&l, &q).unwrap();
        let (mut th, mut xe, mut ye) = (0.0f64, 0.0, 0.0);
        for (lj, qj) in l.iter().zip(q) {
            th += qj;
            xe += lj * th.cos();
            ye += lj * th.sin();
        }
        assert!((x - xe).abs() <= 4.0 * f64::EPSILON && (y - ye).abs() <= 4.0 * f64::EPSILON);
    }

    /// The projections on this CPU's widest instruction set are the baseline's bits.
    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let n = 1000;
        let l: Vec<f64> = (0..n)
            .map(|i| 0.5 + (i as f64 * 0.37).sin().abs())
            .collect();
        let th: Vec<f64> = (0..n).map(|i| 7.0 * (i as f64 * 1.618).sin()).collect();
        let (mut c, mut s) = (vec![0.0; n], vec![0.0; n]);
        let (mut cb, mut sb) = (vec![0.0; n], vec![0.0; n]);
        projections(&l, &th, &mut c, &mut s);
        assert!(reduced_body(&l, &th, &mut cb, &mut sb));
        assert!(c.iter().zip(&cb).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(s.iter().zip(&sb).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn large_or_non_finite_angles_take_libm() {
        let l = [1.0, 2.0, 0.5];
        let th = [0.3, 2e5, f64::NAN];
        let (mut c, mut s) = ([0.0; 3], [0.0; 3]);
        projections(&l, &th, &mut c, &mut s);
        assert_eq!(c[1], 2.0 * 2e5f64.cos());
        assert_eq!(s[0], 0.3f64.sin());
        assert!(c[2].is_nan() && s[2].is_nan());
    }
}
