//! Buckling against the paper (Tables 2, 3), closed forms and between solvers.

use chainstiff_core::buckling::{
    buckling_modes, critical_force, critical_forces, Method, OnInvalid,
};
use chainstiff_core::Chain;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn four() -> Chain {
    Chain::uniform(4, 1.0, 1.0, false).unwrap()
}

#[test]
fn paper_table2_eigenvalues_and_vectors() {
    let a = buckling_modes(&four(), Method::Paper, None).unwrap();
    let ev = a.eigenvalues.clone().unwrap();
    let want = [-1.0822, -0.4337, -0.2841, 0.0, 0.0];
    assert_eq!(ev.len(), 5);
    for (g, w) in ev.iter().zip(want) {
        assert!((g - w).abs() < 5e-5, "{ev:?}");
    }
    assert_eq!(ev[3], 0.0);
    assert_eq!(ev[4], 0.0);
    // Table 2 rows: (q1..q4, v5 = -fy)
    let table = [
        [0.5185, -0.0902, -0.6156, -0.5721, -0.1296],
        [0.3863, -0.6009, -0.2026, 0.6628, -0.0966],
        [0.2062, -0.5713, 0.6623, -0.4356, -0.0516],
    ];
    for (m, row) in a.modes.iter().zip(table) {
        for i in 0..4 {
            assert!(
                (m.angles[i] - row[i]).abs() < 1e-4,
                "{:?} vs {row:?}",
                m.angles
            );
        }
        assert!((m.transverse_reaction + row[4]).abs() < 1e-4);
        let norm: f64 = m.angles.iter().map(|v| v * v).sum::<f64>() + m.transverse_reaction.powi(2);
        assert!((norm - 1.0).abs() < 1e-12);
    }
    assert!((a.modes[0].transverse_reaction - 0.1296).abs() < 1e-4);
}

#[test]
fn paper_table3_loads_energy_factors_and_shapes() {
    for method in [Method::Paper, Method::Dense] {
        let a = buckling_modes(&four(), method, None).unwrap();
        // Table 3 prints 3.5199 for the Z load: that is -1/lambda of the rounded -0.2841; the
        // exact load (and the table's own energy factor) is 3.5203.
        let want = [
            (0.9240, "+---", "U", true),
            (2.3057, "+--+", "ZU", false),
            (3.5203, "+-+-", "Z", false),
        ];
        assert_eq!(a.modes.len(), 3);
        for (m, (load, signs, label, stable)) in a.modes.iter().zip(want) {
            assert!((m.load - load).abs() < 1e-4, "{method} {}", m.load);
            assert!((m.energy_factor - m.load).abs() < 1e-10 * m.load);
            assert_eq!(m.signs, signs);
            assert_eq!(m.label, label);
            assert_eq!(m.stable, stable);
        }
        assert_eq!(a.modes[0].half_waves, 1);
        assert_eq!(a.modes[2].half_waves, 3);
        assert!((a.critical_force - 0.9240).abs() < 1e-4);
    }
    // 1/1.0822 to full precision by every method
    let p = critical_force(&four(), Method::Paper).unwrap();
    for m in [Method::Dense, Method::Banded, Method::Auto] {
        assert!(rel(critical_force(&four(), m).unwrap(), p) < 1e-12);
    }
}

#[test]
fn two_and_three_link_closed_forms() {
    for &(k, l) in &[(1.0, 1.0), (3.0, 0.5), (0.02, 7.0), (1e4, 1e-2)] {
        let c2 = Chain::uniform(2, l, k, true).unwrap();
        let c3 = Chain::uniform(3, l, k, true).unwrap();
        for m in [Method::Paper, Method::Dense, Method::Banded, Method::Auto] {
            assert!(
                rel(critical_force(&c2, m).unwrap(), 2.0 * k / l) < 1e-12,
                "{m}"
            );
            let a =
                buckling_modes(&c3, m, if m == Method::Banded { Some(2) } else { None }).unwrap();
            assert!(rel(a.modes[0].load, k / l) < 1e-12, "{m}");
            assert!(rel(a.modes[1].load, 3.0 * k / l) < 1e-12, "{m}");
            assert_eq!(a.modes[0].label, "U");
            assert_eq!(a.modes[1].label, "Z");
        }
    }
}

#[test]
fn mechanism_has_zero_critical_force() {
    let c = Chain::new(vec![1.0, 2.0, 1.0, 0.5], vec![0.0, 1.0, 0.0, 2.0], None).unwrap();
    for m in [Method::Paper, Method::Dense, Method::Banded, Method::Auto] {
        assert_eq!(critical_force(&c, m).unwrap(), 0.0, "{m}");
        let a = buckling_modes(&c, m, Some(2)).unwrap();
        assert_eq!(a.modes[0].load, 0.0);
        assert!(a.modes[1].load > 0.0);
        assert!(a.modes[0].angles.iter().any(|v| v.abs() > 0.1));
    }
    let d = buckling_modes(&c, Method::Dense, None).unwrap();
    let b = buckling_modes(&c, Method::Banded, Some(3)).unwrap();
    let p = buckling_modes(&c, Method::Paper, None).unwrap();
    for i in 1..3 {
        assert!(rel(b.modes[i].load, d.modes[i].load) < 1e-10);
        assert!(rel(p.modes[i].load, d.modes[i].load) < 1e-10);
    }
    let ev = p.eigenvalues.unwrap();
    assert_eq!(ev[0], f64::NEG_INFINITY);
}

fn random_chain(seed: &mut u64, n: usize, decades: f64, passive: bool) -> (Vec<f64>, Vec<f64>) {
    let mut next = || {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let l: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(decades * (next() - 0.5)))
        .collect();
    let mut k: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(decades * (next() - 0.5)))
        .collect();
    if passive {
        k[0] = 0.0;
    }
    (l, k)
}

#[test]
fn banded_matches_dense_on_random_chains() {
    let mut seed = 7u64;
    for trial in 0..300 {
        let n = 2 + (trial * 37) % 120;
        // Dense (Cholesky + symmetric QR) is itself only accurate to ~eps * cond: past n ~ 40 at
        // three decades it is off by ~1e-10 (banded matches mpmath to 1e-15 there, see
        // tests/test_banded.py), so longer chains are drawn from two decades.
        let decades = if n > 40 { 2.0 } else { 3.0 };
        let (l, k) = random_chain(&mut seed, n, decades, trial % 3 == 0);
        let c = Chain::new(l, k, None).unwrap();
        let d = buckling_modes(&c, Method::Dense, None).unwrap();
        let cnt = (n - 1).min(3);
        let b = buckling_modes(&c, Method::Banded, Some(cnt)).unwrap();
        for i in 0..cnt {
            assert!(
                rel(b.modes[i].load, d.modes[i].load) < 1e-10,
                "trial {trial} n {n} mode {i}: {} vs {}",
                b.modes[i].load,
                d.modes[i].load
            );
        }
        if n <= 40 {
            let p = buckling_modes(&c, Method::Paper, None).unwrap();
            assert!(
                rel(p.critical_force, d.critical_force) < 1e-10,
                "trial {trial}"
            );
        }
    }
}

#[test]
fn paper_and_dense_agree_at_three_decades() {
    let mut seed = 11u64;
    for trial in 0..200 {
        let n = 2 + trial % 39;
        let (l, k) = random_chain(&mut seed, n, 3.0, trial % 2 == 0);
        let c = Chain::new(l, k, None).unwrap();
        let d = buckling_modes(&c, Method::Dense, None).unwrap();
        let p = buckling_modes(&c, Method::Paper, None).unwrap();
        for (a, b) in p.modes.iter().zip(&d.modes) {
            assert!(
                rel(a.load, b.load) < 1e-10,
                "trial {trial} n {n}: {} vs {}",
                a.load,
                b.load
            );
        }
    }
}

#[test]
fn uniform_chains_and_near_mechanisms() {
    for n in [2, 3, 5, 17, 64, 200] {
        for passive in [false, true] {
            let c = Chain::uniform(n, 0.3, 2.0, passive).unwrap();
            let d = buckling_modes(&c, Method::Dense, None).unwrap();
            let b = buckling_modes(&c, Method::Banded, Some((n - 1).min(4))).unwrap();
            for (x, y) in b.modes.iter().zip(&d.modes) {
                assert!(rel(x.load, y.load) < 1e-10, "n {n}");
            }
        }
    }
    // two nearly passive joints
    for eps in [1e-3, 1e-6, 1e-9] {
        let c = Chain::new(vec![1.0; 6], vec![eps, 1.0, 1.0, eps, 1.0, 1.0], None).unwrap();
        let d = critical_force(&c, Method::Dense).unwrap();
        let b = critical_force(&c, Method::Banded).unwrap();
        assert!(rel(b, d) < 1e-10, "{eps}: {b} vs {d}");
        assert!(b > 0.0);
    }
}

#[test]
fn euler_limit_of_uniform_pinned_chain() {
    // L = l/n, k = EI n/l, k_1 = 0: exact (4k/L) sin^2(pi/(2n)) -> pi^2 EI/l^2 (1 - pi^2/(12 n^2))
    let pi = std::f64::consts::PI;
    let mut prev_err = f64::INFINITY;
    // The banded loads keep full relative accuracy at any n (bidiagonal Sturm counts), so
    // the 1/n^2 law shows up to n = 1e5; tests/test_banded.py and the bench go to 1e6.
    for n in [10usize, 30, 100, 300, 1000, 10_000, 100_000] {
        let nf = n as f64;
        let (l, k) = (1.0 / nf, nf);
        let c = Chain::uniform(n, l, k, true).unwrap();
        let p = critical_force(&c, Method::Banded).unwrap();
        let exact = 4.0 * k / l * (pi / (2.0 * nf)).sin().powi(2);
        assert!(rel(p, exact) < 1e-12, "n {n}: {p} vs {exact}");
        let err = (pi * pi - p) / (pi * pi);
        let predicted = pi * pi / (12.0 * nf * nf);
        // err = pi^2/(12 n^2) + O(n^-4); at n = 1e5 the load's round-off (~1e-15) is 1e-5 of it
        assert!(
            (err / predicted - 1.0).abs() < 2.0 / (nf * nf) + 1e-4,
            "n {n}: {err} vs {predicted}"
        );
        // the error shrinks like 1/n^2: by ~(n / n_prev)^2 = 9..11 per step here
        assert!(err < prev_err / 8.0, "n {n}: {err} vs previous {prev_err}");
        prev_err = err;
    }
}

#[test]
fn batch_matches_single_calls_and_reports_rows() {
    let mut seed = 3u64;
    let (rows, n) = (2000, 6);
    let mut l = Vec::new();
    let mut k = Vec::new();
    for r in 0..rows {
        let (a, b) = random_chain(&mut seed, n, 3.0, r % 4 == 0);
        l.extend(a);
        k.extend(b);
    }
    let mut out = vec![0.0; rows];
    critical_forces(&l, &k, n, &mut out, OnInvalid::Raise, 0).unwrap();
    for r in (0..rows).step_by(97) {
        let c = Chain::new(
            l[r * n..(r + 1) * n].to_vec(),
            k[r * n..(r + 1) * n].to_vec(),
            None,
        )
        .unwrap();
        assert_eq!(out[r], critical_force(&c, Method::Banded).unwrap());
    }
    k[3 * n + 1] = -1.0;
    k[9 * n + 1] = -1.0;
    let e = critical_forces(&l, &k, n, &mut out, OnInvalid::Raise, 0).unwrap_err();
    assert_eq!(e.to_string(), "row 3: stiffness[1] must be >= 0, got -1");
    critical_forces(&l, &k, n, &mut out, OnInvalid::Nan, 0).unwrap();
    assert!(out[3].is_nan() && out[9].is_nan() && out[4].is_finite());
}
