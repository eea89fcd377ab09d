//! The O(n) bordered KKT kernels and the O(n) stable curve against the dense kernels
//! (LU / symmetric eigen on the n x n reduced Hessian) on small chains, where both are exact.

use chainstiff_core::equilibrium::{
    bordered as bd, curve::force_deflection_dense, follow_long::force_deflection_stable, kkt,
    reduced, CurveOptions, Follow, Kind,
};
use chainstiff_core::Chain;
use nalgebra::Vector2;
use std::f64::consts::PI;

fn linspace(a: f64, b: f64, m: usize) -> Vec<f64> {
    (0..m)
        .map(|i| a + (b - a) * i as f64 / (m - 1) as f64)
        .collect()
}

/// Deterministic pseudo-random numbers in [0, 1) (xorshift).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn phi_on_axis(a1: f64, a2: f64) -> f64 {
    let f = |p: f64| p.sin() + (p + a1).sin() + (p + a1 + a2).sin();
    let (mut a, mut b) = (-PI / 2.0, PI / 2.0);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if f(a) * f(m) <= 0.0 {
            b = m
        } else {
            a = m
        }
    }
    0.5 * (a + b)
}

fn random_chain(r: &mut Rng, n: usize, passive_base: bool, bent: bool) -> Chain {
    let l: Vec<f64> = (0..n).map(|_| 0.5 + r.next()).collect();
    let mut k: Vec<f64> = (0..n).map(|_| 0.3 + 2.0 * r.next()).collect();
    if passive_base {
        k[0] = 0.0;
    }
    let q0 = bent.then(|| (0..n).map(|_| 0.6 * (r.next() - 0.5)).collect());
    Chain::new(l, k, q0).unwrap()
}

/// Dense `dq / d target`, `dF / d target` from the full KKT matrix by LU.
fn dense_sens(
    c: &Chain,
    q: &[f64],
    f: Vector2<f64>,
) -> Option<(nalgebra::DMatrix<f64>, nalgebra::Matrix2<f64>)> {
    let n = c.n();
    let m = kkt::kkt_matrix(c, q, f).ok()?;
    let mut rhs = nalgebra::DMatrix::zeros(n + 2, 2);
    rhs[(n, 0)] = 1.0;
    rhs[(n + 1, 1)] = 1.0;
    let x = m.lu().solve(&rhs)?;
    let df = nalgebra::Matrix2::new(x[(n, 0)], x[(n, 1)], x[(n + 1, 0)], x[(n + 1, 1)]);
    Some((x.rows(0, n).into_owned(), df))
}

fn compare_curves(c: &Chain, dxs: &[f64], tol: f64) {
    let o = CurveOptions::default();
    let a = force_deflection_dense(c, dxs, Follow::Stable, 0.0, &o).unwrap();
    let b = force_deflection_stable(c, dxs, 0.0, &o).unwrap();
    let scale = c.stiffness().iter().fold(0.0f64, |m, &v| m.max(v)) / c.total_length();
    for (i, (p, s)) in a.points.iter().zip(&b.points).enumerate() {
        let dq =
            p.q.iter()
                .zip(&s.q)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(dq <= tol, "point {i}: angles differ by {dq}");
        assert!(
            (p.f - s.f).norm() <= tol * scale,
            "point {i}: {} vs {}",
            p.f,
            s.f
        );
        assert_eq!(p.label, s.label, "point {i}");
        if p.stiffness.is_finite() {
            let ds = (p.stiffness - s.stiffness).abs();
            assert!(
                ds <= 1e-8 * (1.0 + p.stiffness.abs()),
                "point {i}: stiffness {} vs {} chain {:?} q {:?} f {}",
                p.stiffness,
                s.stiffness,
                c,
                s.q,
                s.f
            );
        } else {
            assert_eq!(p.stiffness.is_infinite(), s.stiffness.is_infinite());
        }
    }
    assert_eq!(
        a.events.len(),
        b.events.len(),
        "{:?}\n{:?}",
        a.events,
        b.events
    );
    for (x, y) in a.events.iter().zip(&b.events) {
        assert_eq!(x.kind, y.kind);
        assert_eq!(x.index, y.index);
        assert!((x.dx - y.dx).abs() <= 1e-12);
        assert!((x.axial_load - y.axial_load).abs() <= 1e-9 * (1.0 + x.axial_load.abs()));
    }
}

#[test]
#[ignore = "follow_long, the O(n) stable follower, does not yet locate events or take the rotated-straight rule of the public dense follower (curve.rs); kept out of the public path until it does"]
fn stable_curve_of_the_three_link_z_chain_equals_the_dense_one() {
    let (a1, a2) = (PI / 10.0, -PI / 10.0);
    let c = Chain::new(
        vec![1.0; 3],
        vec![0.0, 1.0, 1.0],
        Some(vec![phi_on_axis(a1, a2), a1, a2]),
    )
    .unwrap();
    compare_curves(&c, &linspace(0.0, 1.5, 76), 1e-10);
}

#[test]
#[ignore = "follow_long, the O(n) stable follower, does not yet locate events or take the rotated-straight rule of the public dense follower (curve.rs); kept out of the public path until it does"]
fn stable_curves_of_table1_chains_equal_the_dense_ones() {
    for q0 in [
        [-0.3179, 0.0558, 0.3804, 0.3524],
        [-0.2417, 0.6821, -0.7958, 0.5170],
    ] {
        let c = Chain::new(vec![1.0; 4], vec![1.0; 4], Some(q0.to_vec())).unwrap();
        compare_curves(&c, &linspace(0.0, 2.0, 81), 1e-10);
    }
}

#[test]
#[ignore = "follow_long, the O(n) stable follower, does not yet locate events or take the rotated-straight rule of the public dense follower (curve.rs); kept out of the public path until it does"]
fn stable_curves_of_random_chains_equal_the_dense_ones() {
    let mut r = Rng(0x9e3779b97f4a7c15);
    for t in 0..24 {
        let n = 2 + t % 9;
        let c = random_chain(&mut r, n, t % 3 == 0, t % 2 == 0);
        let dmax = 0.6 * c.total_length();
        compare_curves(&c, &linspace(0.0, dmax, 41), 1e-10);
    }
}

#[test]
fn newton_sensitivities_and_inertia_equal_the_dense_kernels() {
    let mut r = Rng(12345);
    for t in 0..200 {
        let n = 3 + t % 12;
        let c = random_chain(&mut r, n, t % 4 == 0, true);
        let q: Vec<f64> = (0..n).map(|_| 2.0 * (r.next() - 0.5)).collect();
        let f = Vector2::new(-3.0 * r.next(), 2.0 * (r.next() - 0.5));
        // inertia and lowest eigenvalue
        let (kd, wd, _) = reduced::classify(&c, &q, f).unwrap();
        let (kb, wb, vb) = bd::classify(&c, &q, f).unwrap();
        assert_eq!(kd, kb, "case {t}");
        assert!(
            (wd - wb).abs() <= 1e-9 * (1.0 + wd.abs()),
            "case {t}: {wd} vs {wb}"
        );
        assert_eq!(
            reduced::is_min(&c, &q, f).unwrap(),
            bd::is_min(&c, &q, f).unwrap()
        );
        // the direction is a unit eigenvector of Z^T H Z lifted: H v - lambda v in range(J^T)
        let (hr, z) = reduced::reduced_hessian(&c, &q, f).unwrap();
        let v = nalgebra::DVector::from_vec(vb);
        assert!((v.norm() - 1.0).abs() < 1e-9);
        let w = z.transpose() * &v;
        let res = &hr * &w - wd * &w;
        assert!(
            res.norm() <= 1e-6 * (1.0 + wd.abs()),
            "case {t}: eigen residual {}",
            res.norm()
        );
        // sensitivities
        let sd = dense_sens(&c, &q, f);
        let sb = bd::sensitivities(&c, &q, f).unwrap();
        if let (Some((dq, df)), Some((bq, bf))) = (sd, sb) {
            let s = df.norm() + 1.0;
            assert!((df - bf).norm() <= 1e-9 * s, "case {t}: {df} vs {bf}");
            for i in 0..n {
                assert!((dq[(i, 0)] - bq[0][i]).abs() <= 1e-9 * (1.0 + dq.norm()));
                assert!((dq[(i, 1)] - bq[1][i]).abs() <= 1e-9 * (1.0 + dq.norm()));
            }
        }
    }
}

#[test]
fn passive_joints_make_t_singular_but_not_the_kkt_system() {
    // two passive joints and a load-free start: K_theta has a two-dimensional null space
    let c = Chain::new(
        vec![1.0; 6],
        vec![0.0, 1.0, 0.0, 2.0, 1.0, 1.0],
        Some(vec![0.2, -0.3, 0.1, 0.4, -0.2, 0.1]),
    )
    .unwrap();
    let q = c.initial_angles().to_vec();
    let f = Vector2::zeros();
    let (dq, df) = dense_sens(&c, &q, f).unwrap();
    let (bq, bf) = bd::sensitivities(&c, &q, f).unwrap().unwrap();
    assert!(
        (df - bf).norm() <= 1e-10 * (1.0 + df.norm()),
        "{df} vs {bf}"
    );
    for i in 0..6 {
        assert!((dq[(i, 0)] - bq[0][i]).abs() <= 1e-10);
    }
    assert_eq!(
        reduced::classify(&c, &q, f).unwrap().0,
        bd::classify(&c, &q, f).unwrap().0
    );
}

#[test]
fn force_control_equals_the_dense_solver() {
    let mut r = Rng(777);
    for t in 0..40 {
        let n = 2 + t % 8;
        let c = random_chain(&mut r, n, false, true);
        let (fx, fy) = (-0.3 * r.next(), 0.3 * (r.next() - 0.5));
        let a =
            chainstiff_core::equilibrium::force::equilibrium_under_force_dense(&c, fx, fy, None);
        let b = bd::equilibrium_under_force(&c, fx, fy, None);
        match (a, b) {
            (Ok(a), Ok(b)) => {
                let d =
                    a.q.iter()
                        .zip(&b.q)
                        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                assert!(d <= 1e-10, "case {t}: {d}");
                assert_eq!(a.kind, b.kind);
                assert!(
                    (a.tip_stiffness - b.tip_stiffness).norm()
                        <= 1e-8 * (1.0 + a.tip_stiffness.norm())
                );
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!("case {t}: {a:?} vs {b:?}"),
        }
    }
    let _ = Kind::Min;
}
