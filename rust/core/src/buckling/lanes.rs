//! Critical forces of many short chains at once, one chain per SIMD lane.
//!
//! For `n <= MAX_LINKS` links the per-chain work of the banded solver (a few O(n) sweeps, each
//! a short serial recursion with branches) is dominated by latency and bookkeeping. This
//! kernel runs `W = 8` chains side by side through one branch-free schedule, so that every
//! arithmetic operation is a vector operation over the eight chains:
//!
//! 1. **Input check** per lane: every length in `[1e-100, 1e100]`, every stiffness `0` or in
//!    that range (NaN and infinities fail the comparisons), at least one elastic joint. A row
//!    that fails goes to the caller's fallback, which words the error with
//!    [`crate::chain::validate`].
//! 2. **Setup**: the coefficients `(ea, eb, t)` of the bidiagonal sweep, by the same
//!    operations in the same order as [`super::bidiagonal::Tgk::setup`], divided by a power of
//!    two `sigma >= ` the Gershgorin bound on the loads (exact, so every count below is the
//!    one of the unscaled sweep, and the coefficients are `<= 1`).
//! 3. **Characteristic polynomial** `F(x) = G(-x)` (`x = s / sigma`), `G(y) = sum c_j y^j`,
//!    by the sweep's recursion on polynomials, written in `y = -x` so that every update adds
//!    like-signed terms (`a, b, t >= 0`):
//!
//!    ```text
//!    E' = y Q + a E,   Q' = E' + b Q,   V' = t Q + a V,   G = Q + kappa V
//!    ```
//!
//!    Every coefficient is a sum of positive products, accurate to a few ulps.
//! 4. **Iteration** (a fixed schedule): one Laguerre step from `x = 0` (where `F, F', F''`
//!    are `c_0, -c_1, 2 c_2`), [`POLY_STEPS`] Halley steps
//!    `x <- x - 2 F F' / (2 F'^2 - F F'')` on `G(-x)` (value and derivatives by Horner; one
//!    division and no square root each, where a Laguerre step needs both), then
//!    [`TGK_STEPS`] Halley steps with `F, F', F''` from the bidiagonal sweep itself
//!    (the banded solver's evaluation, accurate where the polynomial's coefficients are
//!    ill-conditioned). For a polynomial with only real roots, Laguerre's step from the left
//!    of the lowest root stays on its left and converges to it cubically; so does Halley's
//!    (`2 S / (S^2 + sum u_i^2) <= 1 / u_1` with `u_i = 1 / (r_i - x)`, `S = sum u_i`). A lane
//!    whose last step exceeds `1e-9` relatively is not converged and goes to the fallback.
//! 5. **Certificate**, the banded solver's: with `delta = 1e-13`, the Sturm counts of the
//!    bidiagonal sweep at `v (1 - delta)` and `v (1 + delta)` (both in one pass) must be `0`
//!    and `>= 1`. The sweep has no zero-pivot substitution: any pivot, or `u`, below `2^-600`
//!    in magnitude (where a substitution or a subnormal could change a sign) flags the lane.
//!
//! A lane whose certificate fails (a cluster of loads the fixed schedule did not resolve, a
//! chain spread over so many decades that a coefficient underflows, a bad row) is handed to
//! the caller's fallback, the banded solver. So every number returned is certified exactly
//! like the banded solver's, and the counts are the same counts.
//!
//! The code is written once over `[f64; W]` lanes and compiled three times: baseline x86-64
//! (SSE2), AVX2 and AVX-512, chosen at run time ([`isa`]; `CHAINSTIFF_SIMD=baseline` forces
//! the baseline). No fused multiply-add is used (Rust never contracts `a * b + c`), so every
//! path computes bit-for-bit the same numbers.
//!
//! Why hand-written: the per-lane algorithm is specific to this problem; `std::arch` feature
//! detection with `#[target_feature]` compiles one portable body for each instruction set, so
//! no SIMD crate is needed.

use std::sync::OnceLock;

use super::tolerances::UPPER_BOUND_SLACK;
use crate::chain::MAGNITUDE_RANGE;

/// Longest chain the kernel takes (the polynomial's coefficient recursion is O(n^2)).
pub const MAX_LINKS: usize = 16;

/// Halley steps on the characteristic polynomial after Laguerre's step from 0.
pub const POLY_STEPS: usize = 4;

/// Halley steps on the bidiagonal sweep's evaluation after the Laguerre steps.
pub const TGK_STEPS: usize = 1;

/// Largest relative size of the last Halley step of a converged lane (the iteration is
/// cubic: the error after it is far below an ulp).
const STEP_TOL: f64 = 1e-9;

/// Chains per block (one `[f64; W]` per quantity; sixteen with AVX-512 for the shortest
/// chains). The lanes are independent, so the width changes no number.
const LANES: usize = 8;
/// Columns of the sweep at most.
const MCOL: usize = MAX_LINKS - 1;
/// Rows per call of the instruction-set-specific kernel (its certificate flags live on the
/// stack).
const SUB_ROWS: usize = 512;
/// Relative half-width of the certificate (the banded solver's for `n <= 10^4`).
const DELTA: f64 = 1e-13;
/// Smallest magnitude of a pivot (or `u`, `F`) in the certificate sweep: `2^-600`.
const TINY: f64 = 2.4147364481224816e-181;
/// Smallest non-zero scaled coefficient or shift: `2^-300` (so every product in the sweep
/// is a normal number and the power-of-two scaling is exact).
const COEF_MIN: f64 = 4.909093465297727e-91;

/// The instruction sets the kernel is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// The build target's baseline (SSE2 on x86-64); every CPU.
    Baseline,
    /// AVX2 (four lanes per instruction).
    Avx2,
    /// AVX-512F (eight lanes per instruction).
    Avx512,
}

impl Isa {
    /// Name as accepted by `CHAINSTIFF_SIMD`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// Whether this CPU runs this instruction set.
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Every instruction set this CPU runs, baseline first.
    pub fn all_available() -> Vec<Isa> {
        [Isa::Baseline, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| i.available())
            .collect()
    }

    /// The widest instruction set this CPU runs.
    pub fn best() -> Isa {
        *Self::all_available().last().unwrap_or(&Isa::Baseline)
    }
}

/// The instruction set the kernel uses: the environment variable `CHAINSTIFF_SIMD`
/// (`baseline`, `avx2`, `avx512`; read once; a set this CPU lacks, or anything else, means the
/// widest available), else the widest available.
pub fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        let want = std::env::var("CHAINSTIFF_SIMD").unwrap_or_default();
        [Isa::Baseline, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .find(|i| i.name() == want.trim().to_ascii_lowercase() && i.available())
            .unwrap_or_else(Isa::best)
    })
}

/// Whether the kernel takes chains of `n` links.
pub fn supports(n: usize) -> bool {
    (2..=MAX_LINKS).contains(&n)
}

/// Critical forces of the rows of the row-major `(out.len(), n)` arrays into `out`, with the
/// instruction set [`isa`]. Every row the kernel cannot certify (bad input, failed
/// certificate) is passed to `fallback(row, slot)`, which must write its result; all others
/// hold a certified critical force (`0.0` for a mechanism) when this returns.
/// `n` must satisfy [`supports`] (otherwise every row goes to `fallback`).
pub fn critical_forces(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: &mut [f64],
    fallback: &mut dyn FnMut(usize, &mut f64),
) {
    critical_forces_with(isa(), lengths, stiffness, n, out, fallback)
}

/// [`critical_forces`] with an explicit instruction set (the baseline if `isa` is not
/// available on this CPU).
pub fn critical_forces_with(
    isa: Isa,
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: &mut [f64],
    fallback: &mut dyn FnMut(usize, &mut f64),
) {
    let rows = out.len();
    if !supports(n) || lengths.len() < rows * n || stiffness.len() < rows * n {
        out.iter_mut()
            .enumerate()
            .for_each(|(r, slot)| fallback(r, slot));
        return;
    }
    let isa = if isa.available() { isa } else { Isa::Baseline };
    let mut ok = [false; SUB_ROWS];
    for r0 in (0..rows).step_by(SUB_ROWS) {
        let len = SUB_ROWS.min(rows - r0);
        let (l, k) = (
            &lengths[r0 * n..(r0 + len) * n],
            &stiffness[r0 * n..(r0 + len) * n],
        );
        let o = &mut out[r0..r0 + len];
        let flags = &mut ok[..len];
        match isa {
            // SAFETY: `isa.available()` checked above that the CPU has the instruction set.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { kernel_avx512(l, k, n, o, flags) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { kernel_avx2(l, k, n, o, flags) },
            _ => kernel::<LANES>(l, k, n, o, flags),
        }
        for (r, slot) in o.iter_mut().enumerate() {
            if !flags[r] {
                fallback(r0 + r, slot);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn kernel_avx2(l: &[f64], k: &[f64], n: usize, out: &mut [f64], ok: &mut [bool]) {
    kernel::<LANES>(l, k, n, out, ok)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn kernel_avx512(l: &[f64], k: &[f64], n: usize, out: &mut [f64], ok: &mut [bool]) {
    // two vectors per quantity for short chains: two independent dependency chains hide the
    // latency (longer chains need the registers)
    if n <= WIDE_LINKS {
        kernel::<{ 2 * LANES }>(l, k, n, out, ok)
    } else {
        kernel::<LANES>(l, k, n, out, ok)
    }
}

/// Longest chain the AVX-512 kernel runs sixteen lanes at a time.
const WIDE_LINKS: usize = 7;

/// All rows, `W` at a time (the last block padded with a valid dummy chain).
/// `|x| < 2^-600` or NaN: a pivot too small to trust its sign without substitution.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn tiny(x: f64) -> bool {
    !(x.abs() >= TINY)
}

#[inline(always)]
fn kernel<const W: usize>(
    lengths: &[f64],
    stiffness: &[f64],
    n: usize,
    out: &mut [f64],
    ok: &mut [bool],
) {
    let rows = out.len();
    let mut l = [[1.0; W]; MAX_LINKS];
    let mut k = [[1.0; W]; MAX_LINKS];
    let mut work = Work::<W>::new();
    for r0 in (0..rows).step_by(W) {
        let lanes = W.min(rows - r0);
        for j in 0..lanes {
            let row = (r0 + j) * n;
            for i in 0..n {
                l[i][j] = lengths[row + i];
                k[i][j] = stiffness[row + i];
            }
        }
        for j in lanes..W {
            for i in 0..n {
                l[i][j] = 1.0;
                k[i][j] = 1.0;
            }
        }
        let (v, cert) = block(&l, &k, n, &mut work);
        out[r0..r0 + lanes].copy_from_slice(&v[..lanes]);
        ok[r0..r0 + lanes].copy_from_slice(&cert[..lanes]);
    }
}

/// `2^(e + 1)` and its inverse, `2^e <= x < 2^(e + 1)`, for positive normal `x`.
#[inline(always)]
fn pow2_above(x: f64) -> (f64, f64) {
    let e = ((x.to_bits() >> 52) & 0x7ff).clamp(1, 2045);
    (
        f64::from_bits((e + 1) << 52),
        f64::from_bits((2045 - e) << 52),
    )
}

/// The critical force of one chain (validated or not) by the same schedule, in one lane:
/// bit for bit the number the batch kernel gives for it. `None` when the lane is not
/// certified (or `n` is out of range): then the banded solver must answer.
pub fn critical_force(lengths: &[f64], stiffness: &[f64]) -> Option<f64> {
    let n = lengths.len();
    if !supports(n) || stiffness.len() != n {
        return None;
    }
    let mut l = [[1.0; 1]; MAX_LINKS];
    let mut k = [[1.0; 1]; MAX_LINKS];
    for i in 0..n {
        l[i][0] = lengths[i];
        k[i][0] = stiffness[i];
    }
    let (v, ok) = block::<1>(&l, &k, n, &mut Work::new());
    ok[0].then_some(v[0])
}

/// Scratch of [`block`], reused from block to block (no re-initialisation of unused
/// entries): the scaled sweep coefficients and the polynomials' coefficients.
struct Work<const W: usize> {
    a: [[f64; W]; MCOL],
    b: [[f64; W]; MCOL],
    t: [[f64; W]; MCOL],
    qp: [[f64; W]; MAX_LINKS],
    ep: [[f64; W]; MAX_LINKS],
    vp: [[f64; W]; MAX_LINKS],
    c: [[f64; W]; MAX_LINKS],
}

impl<const W: usize> Work<W> {
    fn new() -> Self {
        Work {
            a: [[0.0; W]; MCOL],
            b: [[0.0; W]; MCOL],
            t: [[0.0; W]; MCOL],
            qp: [[0.0; W]; MAX_LINKS],
            ep: [[0.0; W]; MAX_LINKS],
            vp: [[0.0; W]; MAX_LINKS],
            c: [[0.0; W]; MAX_LINKS],
        }
    }
}

/// One block of `W` chains: the critical force of each lane and whether it is certified.
#[inline(always)]
fn block<const W: usize>(
    l: &[[f64; W]; MAX_LINKS],
    k: &[[f64; W]; MAX_LINKS],
    n: usize,
    work: &mut Work<W>,
) -> ([f64; W], [bool; W]) {
    let m = n - 1;
    let (lo, hi) = MAGNITUDE_RANGE;
    // 1. input check
    let mut good = [true; W];
    let mut passive = [0.0; W];
    for i in 0..n {
        for j in 0..W {
            let (x, y) = (l[i][j], k[i][j]);
            let zero = y == 0.0;
            good[j] &= (x >= lo) & (x <= hi) & (zero | ((y >= lo) & (y <= hi)));
            passive[j] += if zero { 1.0 } else { 0.0 };
        }
    }
    let mut mech = [false; W];
    for j in 0..W {
        good[j] &= passive[j] < n as f64;
        mech[j] = passive[j] >= 2.0;
    }
    let valid = good;

    // 2. setup, as `Tgk::setup`, then scaled by the power of two sigma
    let Work {
        a,
        b,
        t,
        qp,
        ep,
        vp,
        c,
    } = work;
    let mut kappa = [0.0; W];
    let mut elastic = [false; W];
    let mut total = [0.0; W];
    let mut inv_next = [0.0; W];
    for j in 0..W {
        kappa[j] = k[0][j] / (l[0][j] * l[0][j]);
        elastic[j] = kappa[j] > 0.0;
        inv_next[j] = 1.0 / l[n - 1][j];
    }
    for li in l.iter().take(n) {
        for j in 0..W {
            total[j] += li[j];
        }
    }
    let mut scale = [0.0; W];
    for j in 0..W {
        if !elastic[j] {
            total[j] = 1.0;
        }
        scale[j] = l[0][j] / total[j];
    }
    let (mut suffix, mut prev_ea, mut gmax) = ([0.0f64; W], [0.0f64; W], [0.0f64; W]);
    for c in (0..m).rev() {
        let s = m - 1 - c;
        for j in 0..W {
            let kk = k[c + 1][j];
            let inv = 1.0 / l[c][j];
            let ea = kk * inv_next[j];
            let eb = kk * inv;
            suffix[j] += l[c + 1][j];
            a[s][j] = ea;
            b[s][j] = eb;
            t[s][j] = if elastic[j] {
                scale[j] * suffix[j]
            } else {
                0.0
            };
            gmax[j] = gmax[j].max(ea + eb).max(ea + prev_ea[j]);
            prev_ea[j] = eb;
            inv_next[j] = inv;
        }
    }
    let mut sigma = [0.0; W];
    let mut inv_sigma = [0.0; W];
    for j in 0..W {
        let g = gmax[j].max(prev_ea[j]);
        let l0 = l[0][j];
        let t1 = if elastic[j] {
            l0 * (total[j] - l0) / total[j]
        } else {
            0.0
        };
        let upper = (2.0 * g + kappa[j] * t1) * (1.0 + UPPER_BOUND_SLACK) + f64::MIN_POSITIVE;
        (sigma[j], inv_sigma[j]) = pow2_above(upper);
    }
    for s in 0..m {
        for j in 0..W {
            let is = inv_sigma[j];
            let (x, y, z) = (a[s][j] * is, b[s][j] * is, t[s][j] * is);
            a[s][j] = x;
            b[s][j] = y;
            t[s][j] = z;
            good[j] &= (x == 0.0 || x >= COEF_MIN)
                & (y == 0.0 || y >= COEF_MIN)
                & (z == 0.0 || z >= COEF_MIN);
        }
    }

    // 3. coefficients of G(y), y = -x, by the sweep's recursion (like-signed updates)
    for d in 0..=m {
        (qp[d], ep[d], vp[d]) = ([0.0; W], [0.0; W], [0.0; W]);
    }
    qp[0] = [1.0; W];
    ep[0] = [1.0; W];
    for s in 0..m {
        let (aa, bb, tt) = (a[s], b[s], t[s]);
        for d in (0..=s + 1).rev() {
            let qprev = if d > 0 { qp[d - 1] } else { [0.0; W] };
            for j in 0..W {
                let qold = qp[d][j];
                vp[d][j] = tt[j] * qold + aa[j] * vp[d][j];
                let e = qprev[j] + aa[j] * ep[d][j];
                ep[d][j] = e;
                qp[d][j] = e + bb[j] * qold;
            }
        }
    }
    for d in 0..=m {
        for j in 0..W {
            c[d][j] = qp[d][j] + kappa[j] * vp[d][j];
        }
    }

    // 4. one Laguerre step from 0, then Halley steps
    let deg = m as f64;
    let mut x = [0.0; W];
    for j in 0..W {
        // Laguerre's step with g = F'/F and h = g^2 - F''/F multiplied through by F (one
        // division): F g = -c_1, F^2 h = c_1^2 - 2 c_2 c_0
        let (f, fg) = (c[0][j], -c[1][j]);
        let f2h = fg * fg - if m >= 2 { 2.0 * c[2][j] * f } else { 0.0 };
        let disc = ((deg - 1.0) * (deg * f2h - fg * fg)).max(0.0).sqrt();
        x[j] = -deg * f / (fg - disc);
    }
    let mut plast = [0.0; W];
    for _ in 0..POLY_STEPS {
        // Halley's step on F(x) = G(-x) (one division, no square root): with p = G, p1 = G',
        // p2 = G''/2 at -x, F = p, F' = -p1, F'' = 2 p2 and
        // x - 2 F F' / (2 F'^2 - F F'') = x + p p1 / (p1^2 - p p2)
        let mut p = c[m];
        let mut p1 = [0.0; W];
        let mut p2 = [0.0; W];
        for d in (0..m).rev() {
            for j in 0..W {
                let z = -x[j];
                p2[j] = p2[j] * z + p1[j];
                p1[j] = p1[j] * z + p[j];
                p[j] = p[j] * z + c[d][j];
            }
        }
        for j in 0..W {
            let step = p[j] * p1[j] / (p1[j] * p1[j] - p[j] * p2[j]);
            // p == 0: x is the root (the step is 0/0)
            plast[j] = if p[j] == 0.0 { 0.0 } else { step };
            x[j] += plast[j];
        }
    }

    // then TGK_STEPS Halley steps with F, F', F'' from the bidiagonal sweep itself (as
    // accurate as the banded solver's evaluation: each pivot exact for slightly perturbed
    // entries), which removes the polynomial's conditioning from the answer; a lane whose
    // last step is larger than STEP_TOL relatively is not taken as converged (fallback)
    let mut last = plast;
    for _ in 0..TGK_STEPS {
        let (mut q, mut e, mut u) = ([1.0; W], [1.0; W], [0.0; W]);
        let (mut dq, mut de, mut du) = ([0.0; W], [0.0; W], [0.0; W]);
        let (mut d2q, mut d2e, mut d2u) = ([0.0; W], [0.0; W], [0.0; W]);
        for s in 0..m {
            let (aa, bb, tt) = (a[s], b[s], t[s]);
            for j in 0..W {
                let xs = x[j];
                let en = xs * q[j] - aa[j] * e[j];
                let qn = en - bb[j] * q[j];
                let den = q[j] + xs * dq[j] - aa[j] * de[j];
                let dqn = den - bb[j] * dq[j];
                let d2en = 2.0 * dq[j] + xs * d2q[j] - aa[j] * d2e[j];
                let d2qn = d2en - bb[j] * d2q[j];
                u[j] = tt[j] * q[j] - aa[j] * u[j];
                du[j] = tt[j] * dq[j] - aa[j] * du[j];
                d2u[j] = tt[j] * d2q[j] - aa[j] * d2u[j];
                (q[j], e[j], dq[j], de[j], d2q[j], d2e[j]) = (qn, en, dqn, den, d2qn, d2en);
            }
        }
        for j in 0..W {
            let f = q[j] - kappa[j] * u[j];
            let f1 = dq[j] - kappa[j] * du[j];
            let f2 = d2q[j] - kappa[j] * d2u[j];
            let step = 2.0 * f * f1 / (2.0 * f1 * f1 - f * f2);
            last[j] = if f == 0.0 { 0.0 } else { step };
            x[j] -= last[j];
        }
    }
    for j in 0..W {
        good[j] &= last[j].abs() <= STEP_TOL * x[j];
    }

    // 5. certificate: counts at x (1 -+ delta) in one pass
    let mut sa = [0.0; W];
    let mut sb = [0.0; W];
    for j in 0..W {
        good[j] &= x[j] >= COEF_MIN && x[j] <= 1.0;
        sa[j] = x[j] * (1.0 - DELTA);
        sb[j] = x[j] * (1.0 + DELTA);
    }
    let (mut qa, mut ea, mut ua) = ([1.0; W], [1.0; W], [0.0; W]);
    let (mut qb, mut eb, mut ub) = ([1.0; W], [1.0; W], [0.0; W]);
    let mut diff_a = [0u64; W];
    let mut diff_b = [0u64; W];
    let mut small = [false; W];
    for s in 0..m {
        let (aa, bb, tt) = (a[s], b[s], t[s]);
        for j in 0..W {
            let en = sa[j] * qa[j] - aa[j] * ea[j];
            let qn = en - bb[j] * qa[j];
            ua[j] = tt[j] * qa[j] - aa[j] * ua[j];
            diff_a[j] +=
                ((en.to_bits() ^ qa[j].to_bits()) >> 63) + ((qn.to_bits() ^ en.to_bits()) >> 63);
            let fb = sb[j] * qb[j] - aa[j] * eb[j];
            let gb = fb - bb[j] * qb[j];
            ub[j] = tt[j] * qb[j] - aa[j] * ub[j];
            diff_b[j] +=
                ((fb.to_bits() ^ qb[j].to_bits()) >> 63) + ((gb.to_bits() ^ fb.to_bits()) >> 63);
            small[j] |= tiny(en)
                | tiny(qn)
                | tiny(fb)
                | tiny(gb)
                | (elastic[j] & (tiny(ua[j]) | tiny(ub[j])));
            qa[j] = qn;
            ea[j] = en;
            qb[j] = gb;
            eb[j] = fb;
        }
    }
    let mut v = [0.0; W];
    let mut cert = [false; W];
    for j in 0..W {
        let (mut na, mut nb) = (m as i64 - diff_a[j] as i64, m as i64 - diff_b[j] as i64);
        if elastic[j] {
            let fa = qa[j] - kappa[j] * ua[j];
            let fb = qb[j] - kappa[j] * ub[j];
            small[j] |= tiny(fa) | tiny(fb);
            na -= ((fa > 0.0) != (qa[j] > 0.0)) as i64;
            nb -= ((fb > 0.0) != (qb[j] > 0.0)) as i64;
        }
        v[j] = if mech[j] { 0.0 } else { x[j] * sigma[j] };
        // a chain that is not a mechanism has a positive load: a zero (a load far below the
        // scale of the coefficients) is never certified here, the banded solver answers
        let certified = good[j] && !small[j] && na == 0 && nb >= 1 && v[j] > 0.0;
        cert[j] = valid[j] && (mech[j] || certified);
    }
    (v, cert)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pow2_above_brackets() {
        for x in [f64::MIN_POSITIVE, 0.75, 1.0, 3.0, 1e200] {
            let (s, i) = pow2_above(x);
            assert!(
                s > x && s <= 2.0 * x.max(f64::MIN_POSITIVE) * 2.0,
                "{x} {s}"
            );
            assert_eq!(s * i, 1.0);
        }
    }

    #[test]
    fn two_links_closed_form() {
        // n = 2, passive base: k2/L1 + k2/L2
        let (l, k) = ([2.0, 0.5], [0.0, 3.0]);
        let mut out = [0.0];
        let mut calls = 0;
        critical_forces_with(Isa::Baseline, &l, &k, 2, &mut out, &mut |_, _| calls += 1);
        assert_eq!(calls, 0);
        let want = 3.0 / 2.0 + 3.0 / 0.5;
        assert!((out[0] - want).abs() <= 1e-15 * want, "{}", out[0]);
    }
}
