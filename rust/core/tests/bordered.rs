//! The O(n) bordered KKT kernels against the dense kernels (LU / symmetric eigen on the
//! n x n reduced Hessian) on small chains, where both are exact; and whole curves (points and
//! every kind of event) followed on the O(n) kernels against the same followers on the dense
//! kernels, to 1e-10.

use chainstiff_core::equilibrium::{
    bordered as bd,
    curve::force_deflection_dense,
    events::{Event, EventKind},
    force_deflection, kkt, reduced, CurveOptions, Follow, Kind,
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

/// Largest differences between a curve on the dense kernels and the same curve on the O(n)
/// ones (angles in radians, forces relative to `max k / sum L`, stiffnesses relative to
/// `1 + |k|`, event deflections relative to `sum L`).
#[derive(Debug, Default, Clone, Copy)]
struct Gap {
    q: f64,
    f: f64,
    k: f64,
    event_dx: f64,
    event_load: f64,
    event_q: f64,
    event_k: f64,
    /// The state before a snap: within `BISECT_TOL sum L` of a fold in dx, where the branch
    /// depends on the square root of the distance to the fold (and its stiffness diverges).
    fold_q: f64,
    fold_load: f64,
}

impl Gap {
    fn max(self, o: Gap) -> Gap {
        Gap {
            q: self.q.max(o.q),
            f: self.f.max(o.f),
            k: self.k.max(o.k),
            event_dx: self.event_dx.max(o.event_dx),
            event_load: self.event_load.max(o.event_load),
            event_q: self.event_q.max(o.event_q),
            event_k: self.event_k.max(o.event_k),
            fold_q: self.fold_q.max(o.fold_q),
            fold_load: self.fold_load.max(o.fold_load),
        }
    }
    /// Angles, forces, event deflections and loads to `1e-10`; stiffnesses (a derivative,
    /// one more solve) to `1e-8`; the state before a snap to `sqrt(1e-10)`.
    fn check(&self) {
        assert!(self.q <= 1e-10 && self.f <= 1e-10, "{self:?}");
        assert!(
            self.event_dx <= 1e-10 && self.event_load <= 1e-10,
            "{self:?}"
        );
        assert!(self.event_q <= 1e-10, "{self:?}");
        assert!(self.k <= 1e-8 && self.event_k <= 1e-8, "{self:?}");
        assert!(self.fold_q <= 1e-5 && self.fold_load <= 1e-5, "{self:?}");
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

fn stiffness_gap(a: f64, b: f64) -> f64 {
    if a.is_finite() || b.is_finite() {
        (a - b).abs() / (1.0 + a.abs())
    } else {
        assert!(a == b || (a.is_nan() && b.is_nan()), "{a} vs {b}");
        0.0
    }
}

/// The curve on both kernels: the same labels, stability, event kinds, indices and labels;
/// returns the largest numeric differences and the event kinds.
fn compare(c: &Chain, dxs: &[f64], follow: Follow, dy: f64) -> (Gap, Vec<EventKind>) {
    let o = CurveOptions::default();
    let a = force_deflection_dense(c, dxs, follow, dy, &o).unwrap();
    let b = force_deflection(c, dxs, follow, dy, &o).unwrap();
    let fscale = c.stiffness().iter().fold(0.0f64, |m, &v| m.max(v)) / c.total_length();
    let mut g = Gap::default();
    assert_eq!(a.points.len(), b.points.len());
    for (i, (p, s)) in a.points.iter().zip(&b.points).enumerate() {
        assert_eq!(p.label, s.label, "point {i}");
        assert_eq!(p.stable, s.stable, "point {i}");
        g.q = g.q.max(max_diff(&p.angles, &s.angles));
        g.f = g.f.max((p.force - s.force).norm() / fscale);
        g.k = g.k.max(stiffness_gap(p.stiffness, s.stiffness));
    }
    let kinds = |v: &[Event]| v.iter().map(|e| (e.kind, e.index)).collect::<Vec<_>>();
    assert_eq!(
        kinds(&a.events),
        kinds(&b.events),
        "{:?}\n{:?}",
        a.events,
        b.events
    );
    for (x, y) in a.events.iter().zip(&b.events) {
        assert_eq!(x.label_before, y.label_before);
        assert_eq!(x.label_after, y.label_after);
        g.event_dx = g.event_dx.max((x.dx - y.dx).abs() / c.total_length());
        let load = (x.axial_load - y.axial_load).abs() / (fscale + x.axial_load.abs());
        let before = max_diff(&x.angles_before, &y.angles_before);
        g.event_q = g.event_q.max(max_diff(&x.angles_after, &y.angles_after));
        g.event_k = g
            .event_k
            .max(stiffness_gap(x.stiffness_after, y.stiffness_after));
        if x.kind == EventKind::Snap {
            g.fold_q = g.fold_q.max(before);
            g.fold_load = g.fold_load.max(load);
        } else {
            g.event_q = g.event_q.max(before);
            g.event_load = g.event_load.max(load);
            g.event_k = g
                .event_k
                .max(stiffness_gap(x.stiffness_before, y.stiffness_before));
        }
    }
    (g, a.events.iter().map(|e| e.kind).collect())
}

/// The paper's Table 1 chains (four unit links, unit stiffness): the U and the Z shape.
const TABLE1_U: [f64; 4] = [-0.3179, 0.0558, 0.3804, 0.3524];
const TABLE1_Z: [f64; 4] = [-0.2417, 0.6821, -0.7958, 0.5170];

fn table1(q0: [f64; 4]) -> Chain {
    Chain::new(vec![1.0; 4], vec![1.0; 4], Some(q0.to_vec())).unwrap()
}

fn three_link_z() -> Chain {
    let (a1, a2) = (PI / 10.0, -PI / 10.0);
    Chain::new(
        vec![1.0; 3],
        vec![0.0, 1.0, 1.0],
        Some(vec![phi_on_axis(a1, a2), a1, a2]),
    )
    .unwrap()
}

#[test]
fn stable_curve_of_the_three_link_z_chain_equals_the_dense_one() {
    let (g, kinds) = compare(
        &three_link_z(),
        &linspace(0.0, 1.5, 76),
        Follow::Stable,
        0.0,
    );
    assert_eq!(kinds, [EventKind::Buckling]);
    g.check();
}

#[test]
fn stable_curves_of_table1_chains_equal_the_dense_ones() {
    let mut all = Vec::new();
    for q0 in [TABLE1_U, TABLE1_Z] {
        let c = table1(q0);
        let (g, kinds) = compare(&c, &linspace(0.0, 2.0, 81), Follow::Stable, 0.0);
        g.check();
        all.extend(kinds);
    }
    assert!(all.contains(&EventKind::QuasiBuckling), "{all:?}");
}

#[test]
fn stable_curves_of_random_chains_equal_the_dense_ones() {
    let mut r = Rng(0x9e3779b97f4a7c15);
    let mut gap = Gap::default();
    for t in 0..24 {
        let n = 2 + t % 9;
        let c = random_chain(&mut r, n, t % 3 == 0, t % 2 == 0);
        let dmax = 0.6 * c.total_length();
        let (g, _) = compare(&c, &linspace(0.0, dmax, 41), Follow::Stable, 0.0);
        gap = gap.max(g);
    }
    println!("random chains: {gap:?}");
    gap.check();
}

/// Strongly bent chains pushed past their base: limit points, knees and snaps (the branch
/// ends at a fold in dx), some with a transverse offset `dy`.
#[test]
fn snapping_and_offset_curves_equal_the_dense_ones() {
    let mut r = Rng(0x2545f4914f6cdd1d);
    let (mut gap, mut kinds) = (Gap::default(), Vec::new());
    let mut compared = 0;
    for t in 0..60 {
        let n = 3 + t % 5;
        let l: Vec<f64> = (0..n).map(|_| 0.5 + r.next()).collect();
        let k: Vec<f64> = (0..n).map(|_| 0.3 + 2.0 * r.next()).collect();
        let q0: Vec<f64> = (0..n).map(|_| 3.0 * (r.next() - 0.5)).collect();
        let c = Chain::new(l, k, Some(q0)).unwrap();
        let x0 = chainstiff_core::kinematics::tip(&c, c.initial_angles()).x;
        let dmax = x0 + 0.5 * c.total_length();
        if dmax <= 0.0 {
            continue;
        }
        let dy = if t % 4 == 3 {
            0.05 * c.total_length()
        } else {
            0.0
        };
        let dxs = linspace(0.0, dmax, 41);
        let o = CurveOptions::default();
        if force_deflection_dense(&c, &dxs, Follow::Stable, dy, &o).is_err() {
            // out of reach with the offset: both paths refuse it alike
            assert!(force_deflection(&c, &dxs, Follow::Stable, dy, &o).is_err());
            continue;
        }
        let (g, ks) = compare(&c, &dxs, Follow::Stable, dy);
        gap = gap.max(g);
        kinds.extend(ks);
        compared += 1;
    }
    println!("bent chains ({compared}): {gap:?}");
    gap.check();
    assert!(compared >= 30);
    for kind in [
        EventKind::Snap,
        EventKind::LimitPoint,
        EventKind::QuasiBuckling,
    ] {
        assert!(kinds.contains(&kind), "{kind:?} not met: {kinds:?}");
    }
}

/// Straight chains leave the straight shape at dx = 0: plain, rotated (the oblique push),
/// with a passive base (the pinned column); from dx = 0 and from a first sample past it.
#[test]
fn bifurcating_straight_chains_equal_the_dense_ones() {
    let mut gap = Gap::default();
    let cases = [
        Chain::uniform(5, 1.0, 1.0, false).unwrap(),
        Chain::new(vec![1.0; 4], vec![1.0; 4], Some(vec![0.3, 0.0, 0.0, 0.0])).unwrap(),
        Chain::uniform(20, 0.05, 20.0, true).unwrap(),
        Chain::new(vec![1.0, 0.7, 1.3], vec![0.0, 2.0, 1.0], None).unwrap(),
    ];
    for c in &cases {
        let sum = c.total_length();
        for dxs in [
            linspace(0.0, 0.5 * sum, 51),
            linspace(0.01 * sum, 0.3 * sum, 31),
        ] {
            let (g, kinds) = compare(c, &dxs, Follow::Stable, 0.0);
            assert_eq!(kinds.first(), Some(&EventKind::Bifurcation), "{c:?}");
            gap = gap.max(g);
        }
    }
    println!("straight chains: {gap:?}");
    gap.check();
}

/// `follow = "global"`: the grid's minima and the branch switches located where the
/// energies cross, on both kernels.
#[test]
fn global_curves_equal_the_dense_ones() {
    let (g, kinds) = compare(
        &table1(TABLE1_Z),
        &linspace(0.0, 1.2, 61),
        Follow::Global,
        0.0,
    );
    assert_eq!(kinds, [EventKind::QuasiBuckling, EventKind::Buckling]);
    g.check();
    let (g, _) = compare(
        &three_link_z(),
        &linspace(0.0, 1.0, 41),
        Follow::Global,
        0.0,
    );
    g.check();
    let (g, kinds) = compare(
        &Chain::uniform(3, 1.0, 1.0, false).unwrap(),
        &linspace(0.0, 1.0, 21),
        Follow::Global,
        0.0,
    );
    assert_eq!(kinds.first(), Some(&EventKind::Bifurcation));
    g.check();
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
                let d = a
                    .angles
                    .iter()
                    .zip(&b.angles)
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
