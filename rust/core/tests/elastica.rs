//! Long chains follow Euler's elastica, modes 1 to 3: a pinned-base chain of n links with
//! `k = EI / h` continued by the O(n) bordered Newton from each buckling mode. Load against
//! end shortening in complete elliptic integrals (by the arithmetic-geometric mean):
//! `P = 4 m^2 K(p)^2 EI / l^2`, `shortening / l = 2 (1 - E(p) / K(p))`; error ~ 1/n^2, up to
//! a shortening of 0.99 l (at l the ends, and for mode m the nodes of its half-waves, meet).
//! The stability index along mode m's branch is `m - 1` (its unstable directions).

use chainstiff_core::buckling::{buckling_modes, Method};
use chainstiff_core::equilibrium::bordered as bd;
use chainstiff_core::Chain;
use nalgebra::Vector2;
use std::f64::consts::PI;

/// `(K(m), E(m))` with parameter `m = p^2`, by the AGM.
fn ellip(m: f64) -> (f64, f64) {
    let (mut a, mut b) = (1.0f64, (1.0 - m).sqrt());
    let mut sum = 0.5 * m; // 2^-1 c0^2
    let mut pow = 0.5;
    for _ in 0..40 {
        let c = 0.5 * (a - b);
        let an = 0.5 * (a + b);
        b = (a * b).sqrt();
        a = an;
        pow *= 2.0;
        sum += pow * c * c;
        if c.abs() < 1e-17 {
            break;
        }
    }
    let k = PI / (2.0 * a);
    (k, k * (1.0 - sum))
}

/// Elastica load of mode `mode` (EI = l = 1) at the end shortening `s`.
fn elastica(mode: usize, s: f64) -> f64 {
    let (mut lo, mut hi) = (1e-16f64, 1.0 - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let (k, e) = ellip(mid);
        if 2.0 * (1.0 - e / k) < s {
            lo = mid
        } else {
            hi = mid
        }
    }
    let (k, _) = ellip(0.5 * (lo + hi));
    4.0 * (mode * mode) as f64 * k * k
}

/// Max relative load error of mode `mode`'s branch of the n-link chain on shortenings up to
/// `smax`, and the stability indices met along it.
fn branch_error(n: usize, mode: usize, smax: f64) -> (f64, Vec<usize>) {
    let mut k = vec![n as f64; n];
    k[0] = 0.0;
    let c = Chain::new(vec![1.0 / n as f64; n], k, None).unwrap();
    let modes = buckling_modes(&c, Method::Banded, Some(mode))
        .unwrap()
        .modes;
    let m = &modes[mode - 1];
    let steps = 120;
    let s0 = 1e-4;
    let mut th = 0.0;
    let mut lth2 = 0.0;
    for (lj, qj) in c.lengths().iter().zip(&m.angles) {
        th += qj;
        lth2 += lj * th * th;
    }
    let mu = (2.0 * s0 / lth2).sqrt();
    let mut q: Vec<f64> = m.angles.iter().map(|v| mu * v).collect();
    let mut f = Vector2::new(-m.load, mu * m.transverse_reaction);
    let (mut err, mut idx) = (0.0f64, Vec::new());
    let (mut qprev, mut fprev, mut sprev) = (q.clone(), f, 0.0);
    for i in 0..=steps {
        let s = s0 + (smax - s0) * i as f64 / steps as f64;
        // secant predictor
        if i > 1 {
            let r = (s - sprev) / (sprev - (s0 + (smax - s0) * (i as f64 - 2.0) / steps as f64));
            let (q1, f1) = (q.clone(), f);
            for j in 0..n {
                q[j] += r * (q1[j] - qprev[j]);
            }
            f += r * (f1 - fprev);
            qprev = q1;
            fprev = f1;
        } else {
            qprev = q.clone();
            fprev = f;
        }
        sprev = s;
        let (qn, fnew) = bd::newton(&c, Vector2::new(1.0 - s, 0.0), &q, f, 60)
            .unwrap()
            .unwrap_or_else(|| panic!("n={n} mode {mode}: no convergence at s={s}"));
        q = qn;
        f = fnew;
        err = err.max((-f.x / elastica(mode, s) - 1.0).abs());
        let ix = bd::index(&c, &q, f).unwrap();
        if !idx.contains(&ix) {
            idx.push(ix);
        }
    }
    (err, idx)
}

#[test]
fn elliptic_integrals_by_agm_match_known_values() {
    let (k, e) = ellip(0.5);
    assert!((k - 1.854_074_677_301_372).abs() < 1e-14);
    assert!((e - 1.350_643_881_047_675_5).abs() < 1e-14);
    assert!((elastica(1, 1e-12) - PI * PI).abs() < 1e-8);
}

#[test]
fn modes_one_to_three_converge_to_the_elastica_like_one_over_n_squared() {
    for mode in 1..=3 {
        let mut errs = Vec::new();
        for n in [30usize, 60, 120] {
            let (e, idx) = branch_error(n, mode, 0.99);
            assert_eq!(idx, vec![mode - 1], "n={n} mode {mode}: indices {idx:?}");
            errs.push(e);
        }
        for w in errs.windows(2) {
            let r = w[0] / w[1];
            assert!(r > 3.6 && r < 4.4, "mode {mode}: errors {errs:?}");
        }
        println!("mode {mode}: {errs:?}");
    }
}
