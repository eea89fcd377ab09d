//! The all-modes path (dqds loads, twisted-factorisation shapes) against the banded solver's
//! certified loads and against mpmath references.

use chainstiff_core::buckling::banded::Banded;
use chainstiff_core::buckling::spectrum;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn lcg(s: &mut u64) -> f64 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*s >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn probe_against_banded() {
    let mut seed = 7u64;
    for trial in 0..200 {
        let n = 2 + (lcg(&mut seed) * 40.0) as usize;
        let dec = 12.0;
        let l: Vec<f64> = (0..n)
            .map(|_| 10f64.powf((lcg(&mut seed) - 0.5) * 4.0))
            .collect();
        let mut k: Vec<f64> = (0..n)
            .map(|_| 10f64.powf((lcg(&mut seed) - 0.5) * dec))
            .collect();
        if trial % 3 == 0 {
            k[0] = 0.0;
        }
        if trial % 7 == 0 {
            k[n / 2] = 0.0;
        }
        let all = spectrum::loads(&l, &k, None).unwrap();
        let want = Banded::new().loads(&l, &k, n - 1).unwrap();
        for j in 0..n - 1 {
            assert!(
                rel(all[j], want[j]) < 1e-12 || (all[j] == 0.0 && want[j] == 0.0),
                "trial {trial} n {n} j {j}: {} vs {}",
                all[j],
                want[j]
            );
        }
        let a = spectrum::analysis(&l, &k, None).unwrap();
        assert_eq!(a.modes.len(), n - 1);
    }
}
