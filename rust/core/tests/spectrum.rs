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

/// The three chains where the dense pencil and Algorithm 1 lost the loads; every load from
/// mpmath at 100 digits (`eigsy` of `L^-1 P L^-T`).
#[test]
fn issue_chains_every_load() {
    let cases: [(&[f64], &[f64], &[f64]); 3] = [
        (
            &[1.0, 1e-8, 1.0, 1.0],
            &[1.0; 4],
            &[1.232408117810015, 2.4342585449677623, 200000000.99999997],
        ),
        (
            &[1.0; 4],
            &[1.0, 1.0, 1.0, 1e16],
            &[1.181270695591156, 3.0687293044088437, 2.0000000000000004e16],
        ),
        (
            &[1.0; 6],
            &[1e-30, 1.0, 1.0, 1.0, 1.0, 1e30],
            &[
                0.2881113307447736,
                1.1876290410779435,
                2.4595553448804575,
                3.564704283296826,
                2.0000000000000006e30,
            ],
        ),
    ];
    for (l, k, want) in cases {
        let a = spectrum::analysis(l, k, None).unwrap();
        assert_eq!(a.modes.len(), want.len());
        for (m, w) in a.modes.iter().zip(want) {
            assert!(rel(m.load, *w) < 1e-12, "{l:?} {k:?}: {} vs {w}", m.load);
            assert!(rel(m.energy_factor, *w) < 1e-6);
        }
    }
}

#[test]
fn two_links_and_mechanisms() {
    // n = 2: 2k/L (passive base) and k2/L1 + k2/L2 + k1/L1^2 * ... from the closed form
    let v = spectrum::loads(&[2.0, 0.5], &[0.0, 3.0], None).unwrap();
    assert!(rel(v[0], 3.0 / 2.0 + 3.0 / 0.5) < 1e-15);
    // three passive joints of five: two zero loads, then positive ones
    let l = [1.0, 0.7, 1.3, 0.9, 1.1];
    let k = [0.0, 1.0, 0.0, 2.0, 0.0];
    let a = spectrum::analysis(&l, &k, None).unwrap();
    assert_eq!(a.modes[0].load, 0.0);
    assert_eq!(a.modes[1].load, 0.0);
    assert!(a.modes[2].load > 0.0);
    let want = Banded::new().loads(&l, &k, 4).unwrap();
    for (m, w) in a.modes.iter().zip(&want) {
        assert!(m.load == *w || rel(m.load, *w) < 1e-13);
    }
}

#[test]
fn too_many_modes_is_out_of_memory_not_an_abort() {
    let n = 100_000;
    let l = vec![1.0; n];
    let k = vec![1.0; n];
    let e = spectrum::analysis(&l, &k, None).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, chainstiff_core::Error::OutOfMemory { n: 100_000, .. }),
        "{msg}"
    );
    assert!(msg.contains("count="), "{msg}");
}

/// On a thread pool the loads and shapes of a long chain are computed with dqds and the
/// shapes overlapped, the shapes fanned out over the workers: the same bits as one thread,
/// on chains with well-separated loads, with clusters (localised modes of a quasi-periodic
/// chain) and with mechanism modes.
#[test]
fn a_thread_pool_gives_the_same_modes() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut seed = 11u64;
    for case in 0..4 {
        let n = 700;
        let l: Vec<f64> = (0..n)
            .map(|i| match case {
                0 => 1.0,
                1 => 1.0 + 0.3 * ((i * 7919) % 13) as f64 / 13.0,
                _ => 10f64.powf(2.0 * lcg(&mut seed) - 1.0),
            })
            .collect();
        let mut k: Vec<f64> = (0..n)
            .map(|i| match case {
                0 => 1.0,
                1 => 1.0 + 0.5 * ((i * 104729) % 17) as f64 / 17.0,
                _ => 10f64.powf(6.0 * lcg(&mut seed) - 3.0),
            })
            .collect();
        if case != 2 {
            k[0] = 0.0;
        }
        if case == 3 {
            k[100] = 0.0;
            k[400] = 0.0;
        }
        let one = spectrum::analysis(&l, &k, None).unwrap();
        let two = pool.install(|| spectrum::analysis(&l, &k, None).unwrap());
        assert_eq!(one.modes.len(), n - 1);
        assert!(one == two, "case {case}: the pool changed the modes");
        // and the loads are the certified ones
        let want = Banded::new().loads(&l, &k, 5).unwrap();
        for (m, w) in one.modes.iter().zip(&want) {
            assert!(m.load == *w || rel(m.load, *w) < 1e-13, "case {case}");
        }
    }
}

/// A mechanism asked for fewer loads than its zero loads: the zeros, no panic.
#[test]
fn fewer_loads_than_mechanism_zeros() {
    let l = [1.0, 0.7, 1.3, 0.9, 1.1];
    let k = [0.0, 1.0, 0.0, 2.0, 0.0]; // three passive joints: two zero loads
    assert_eq!(spectrum::loads(&l, &k, Some(1)).unwrap(), vec![0.0]);
    let a = spectrum::analysis(&l, &k, Some(1)).unwrap();
    assert_eq!(a.modes.len(), 1);
    assert_eq!(a.modes[0].load, 0.0);
}

/// Links over thirty decades: the link rotations cancel in the Rayleigh quotient evaluated
/// from the joint angles, which is then known to its rounding bound only; the shapes are
/// still the modes (each load certified), not an error.
#[test]
fn lengths_over_thirty_decades_give_their_modes() {
    let cases: [(&[f64], &[f64]); 4] = [
        (&[1e-30, 1.0], &[1.0, 1.0]),
        (&[1e-27, 1.0, 1.0], &[1.0, 1.0, 1.0]),
        (&[1.0, 1.0, 1.0, 1.0, 1.0, 1e30], &[1.0; 6]),
        (&[1e-15, 1.0, 1.0, 1.0, 1.0, 1e15], &[1.0; 6]),
    ];
    for (l, k) in cases {
        let a = spectrum::analysis(l, k, None).unwrap();
        let want = Banded::new().loads(l, k, l.len() - 1).unwrap();
        assert_eq!(a.modes.len(), l.len() - 1);
        for (m, w) in a.modes.iter().zip(&want) {
            assert!(rel(m.load, *w) < 1e-13, "{l:?}: {} vs {w}", m.load);
            let nrm: f64 =
                m.angles.iter().map(|v| v * v).sum::<f64>() + m.transverse_reaction.powi(2);
            assert!((nrm.sqrt() - 1.0).abs() < 1e-12);
        }
    }
}
