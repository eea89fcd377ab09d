//! Equilibria, force control and curves against closed forms and the paper's cases.

use chainstiff_core::equilibrium::{
    equilibria, equilibrium_under_force, events::EventKind, force_deflection,
    force_deflection_curves, tip_stiffness, CurveOptions, Follow, GridOptions, Kind,
};
use chainstiff_core::kinematics::tip;
use chainstiff_core::{Chain, Error};
use std::f64::consts::PI;

fn linspace(a: f64, b: f64, m: usize) -> Vec<f64> {
    (0..m)
        .map(|i| a + (b - a) * i as f64 / (m - 1) as f64)
        .collect()
}

fn two_link(alpha: f64, k: f64) -> Chain {
    Chain::new(
        vec![1.0, 1.0],
        vec![0.0, k],
        Some(vec![alpha, -2.0 * alpha]),
    )
    .unwrap()
}

/// Eq. 1 at the deflection `delta`: `q` from `Delta(q)`, then `F(q)`.
fn eq1(alpha: f64, k: f64, delta: f64) -> f64 {
    let q = (alpha.cos() - delta / 2.0).acos() - alpha;
    2.0 * k * q / (alpha + q).sin()
}

#[test]
fn two_link_straight_bifurcates_at_2k_over_l_then_follows_eq1() {
    let k = 3.0;
    let c = two_link(0.0, k);
    let dxs = linspace(0.0, 1.0, 21);
    let curve = force_deflection(&c, &dxs, Follow::Stable, 0.0, &CurveOptions::default()).unwrap();
    assert_eq!(curve.events.len(), 1);
    let e = &curve.events[0];
    assert_eq!(e.kind, EventKind::Bifurcation);
    assert_eq!(e.index, 1);
    assert!((e.axial_load - 2.0 * k).abs() < 1e-9, "{}", e.axial_load);
    for p in &curve.points[1..] {
        let want = eq1(0.0, k, p.dx);
        assert!(
            (-p.force.x - want).abs() < 1e-9,
            "dx {} got {} want {}",
            p.dx,
            -p.force.x,
            want
        );
        assert!(p.stable);
    }
    assert_eq!(curve.points[0].label, "straight");
    assert!(curve.points[0].stiffness.is_infinite());
}

#[test]
fn two_link_bent_is_smooth_through_zero() {
    let (alpha, k) = (PI / 6.0, 2.0);
    let c = two_link(alpha, k);
    let dxs = linspace(-0.2, 1.0, 31);
    let curve = force_deflection(&c, &dxs, Follow::Stable, 0.0, &CurveOptions::default()).unwrap();
    assert!(curve.events.is_empty(), "{:?}", curve.events);
    for p in &curve.points {
        let want = eq1(alpha, k, p.dx);
        assert!(
            (-p.force.x - want).abs() < 1e-9,
            "dx {} got {} want {}",
            p.dx,
            -p.force.x,
            want
        );
        // tangent stiffness = dF/dDelta of eq. 1 (central difference of the closed form)
        let h = 1e-5;
        let fd = (eq1(alpha, k, p.dx + h) - eq1(alpha, k, p.dx - h)) / (2.0 * h);
        assert!((p.stiffness - fd).abs() < 1e-5 * fd.abs().max(1.0));
    }
    let g = force_deflection(&c, &dxs, Follow::Global, 0.0, &CurveOptions::default()).unwrap();
    for (a, b) in g.points.iter().zip(&curve.points) {
        assert!((a.force.x - b.force.x).abs() < 1e-9);
    }
}

#[test]
fn three_link_straight_has_u_and_z_branches_near_k_and_3k() {
    let c = Chain::uniform(3, 1.0, 1.0, true).unwrap();
    let eqs = equilibria(&c, 1e-3, 0.0, &GridOptions::default()).unwrap();
    let labels: Vec<&str> = eqs.iter().map(|e| e.label.as_str()).collect();
    assert_eq!(labels, ["U+", "U-", "Z+", "Z-"]);
    for e in &eqs {
        let want = if e.label.starts_with('U') { 1.0 } else { 3.0 };
        assert!((e.axial_load() - want).abs() < 0.01 * want);
        assert_eq!(e.stable(), e.label.starts_with('U'));
        assert!(e.energy >= 0.0);
    }
}

#[test]
fn four_link_straight_at_half_has_two_stable_u() {
    let c = Chain::uniform(4, 1.0, 1.0, false).unwrap();
    let eqs = equilibria(&c, 0.5, 0.0, &GridOptions::default()).unwrap();
    let stable: Vec<&str> = eqs
        .iter()
        .filter(|e| e.stable())
        .map(|e| e.label.as_str())
        .collect();
    assert_eq!(stable, ["U+", "U-"]);
    assert!(eqs
        .iter()
        .any(|e| e.label.starts_with("Z") && e.kind == Kind::Max));
    assert!(eqs.iter().any(|e| e.label.starts_with("ZU") && !e.stable()));
}

#[test]
fn tip_stiffness_matches_finite_differences_of_equilibria() {
    let c = Chain::new(
        vec![1.0, 0.8, 1.2],
        vec![0.0, 1.0, 2.0],
        Some(vec![0.2, -0.5, 0.4]),
    )
    .unwrap();
    let e = &equilibria(&c, 0.3, 0.05, &GridOptions::default()).unwrap()[0];
    let k = tip_stiffness(&c, &e.angles, e.force.x, e.force.y).unwrap();
    let h = 1e-6;
    let curve = |dx: f64, dy: f64| {
        let eqs = equilibria(&c, dx, dy, &GridOptions::default()).unwrap();
        eqs.into_iter()
            .min_by(|a, b| {
                let da: f64 = a
                    .angles
                    .iter()
                    .zip(&e.angles)
                    .map(|(x, y)| (x - y).abs())
                    .sum();
                let db: f64 = b
                    .angles
                    .iter()
                    .zip(&e.angles)
                    .map(|(x, y)| (x - y).abs())
                    .sum();
                da.total_cmp(&db)
            })
            .unwrap()
    };
    // target x = x0 - dx, y = y0 + dy
    let fxp = curve(0.3 - h, 0.05).force;
    let fxm = curve(0.3 + h, 0.05).force;
    let dfdx = (fxp - fxm) / (2.0 * h);
    assert!((dfdx.x - k[(0, 0)]).abs() < 1e-5 * k[(0, 0)].abs().max(1.0));
    assert!((dfdx.y - k[(1, 0)]).abs() < 1e-5 * k[(1, 0)].abs().max(1.0));
}

#[test]
fn force_control_recovers_displacement_equilibrium() {
    let c = Chain::new(vec![1.0; 3], vec![1.0; 3], Some(vec![0.3, -0.6, 0.4])).unwrap();
    let e = &equilibria(&c, 0.2, 0.0, &GridOptions::default()).unwrap()[0];
    let f = equilibrium_under_force(&c, e.force.x, e.force.y, Some(&e.angles)).unwrap();
    let d: f64 = f
        .angles
        .iter()
        .zip(&e.angles)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-9);
    let z = equilibrium_under_force(&c, 0.0, 0.0, None).unwrap();
    assert_eq!(z.kind, Kind::Min);
    assert!(z.energy.abs() < 1e-20);
}

#[test]
fn bad_input_is_named_and_unreachable_is_typed() {
    let c = Chain::uniform(3, 1.0, 1.0, true).unwrap();
    let opts = CurveOptions::default();
    let e = force_deflection(&c, &[0.0, 0.2, 0.1], Follow::Stable, 0.0, &opts).unwrap_err();
    assert!(matches!(
        e,
        Error::InvalidInput {
            name: "dx_values",
            index: Some(2),
            ..
        }
    ));
    let e = force_deflection(&c, &[0.0, f64::NAN], Follow::Stable, 0.0, &opts).unwrap_err();
    assert!(matches!(
        e,
        Error::InvalidInput {
            name: "dx_values",
            index: Some(1),
            ..
        }
    ));
    let e = force_deflection(&c, &[], Follow::Stable, 0.0, &opts).unwrap_err();
    assert!(matches!(
        e,
        Error::InvalidInput {
            name: "dx_values",
            ..
        }
    ));
    let e = force_deflection(&c, &[-0.1], Follow::Stable, 0.0, &opts).unwrap_err();
    assert!(matches!(e, Error::Unreachable { .. }));
    let e = equilibria(&c, 7.0, 0.0, &GridOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Unreachable { .. }));
    let long = Chain::uniform(7, 1.0, 1.0, false).unwrap();
    let e = equilibria(&long, 0.1, 0.0, &GridOptions::default()).unwrap_err();
    assert!(e.to_string().contains("n <= 6"), "{e}");
    let e = force_deflection(&long, &[0.1], Follow::Global, 0.0, &opts).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { .. }));
    assert!("best".parse::<Follow>().is_err());
    let g = GridOptions {
        grid: Some(2),
        span: PI,
    };
    assert!(matches!(
        equilibria(&c, 0.1, 0.0, &g).unwrap_err(),
        Error::InvalidInput { name: "grid", .. }
    ));
    assert!(matches!(
        tip_stiffness(&c, &[0.0, 1.0], 0.0, 0.0).unwrap_err(),
        Error::InvalidInput { name: "angles", .. }
    ));
    assert!(matches!(
        equilibrium_under_force(&c, f64::INFINITY, 0.0, None).unwrap_err(),
        Error::InvalidInput { name: "fx", .. }
    ));
}

#[test]
fn fifty_links_stable_curve_bifurcates_at_the_critical_force() {
    let n = 50;
    let c = Chain::new(vec![1.0 / n as f64; n], vec![n as f64; n], None).unwrap();
    let dxs = linspace(0.0, 0.2, 41);
    let curve = force_deflection(&c, &dxs, Follow::Stable, 0.0, &CurveOptions::default()).unwrap();
    let e = &curve.events[0];
    assert_eq!(e.kind, EventKind::Bifurcation);
    // clamped-free analogue of Euler with the guided tip: close to pi^2 EI / l^2 (k_1 = EI n)
    assert!(
        e.axial_load > 9.0 && e.axial_load < 40.0,
        "{}",
        e.axial_load
    );
    assert!(curve.points.iter().all(|p| p.stable));
    let p0 = tip(&c, c.initial_angles());
    assert!(p0.x > 0.99);
}

#[test]
fn batch_equals_single_calls() {
    let l = vec![vec![1.0; 4]; 3];
    let k = vec![vec![1.0; 4]; 3];
    let q0 = vec![
        vec![-0.3179, 0.0558, 0.3804, 0.3524],
        vec![-0.2417, 0.6821, -0.7958, 0.5170],
        vec![0.0; 4],
    ];
    let dxs = linspace(0.0, 0.8, 33);
    let opts = CurveOptions::default();
    let b = force_deflection_curves(&l, &k, Some(&q0), &dxs, Follow::Stable, 0.0, &opts).unwrap();
    for (r, cb) in b.iter().enumerate() {
        let c = Chain::new(l[r].clone(), k[r].clone(), Some(q0[r].clone())).unwrap();
        let single = force_deflection(&c, &dxs, Follow::Stable, 0.0, &opts).unwrap();
        assert_eq!(&single, cb);
    }
    let mut bad = l.clone();
    bad[1][2] = -1.0;
    let e =
        force_deflection_curves(&bad, &k, Some(&q0), &dxs, Follow::Stable, 0.0, &opts).unwrap_err();
    assert!(e.to_string().contains("row 1"), "{e}");
}

#[test]
fn straight_chain_small_dx_has_all_post_buckling_equilibria() {
    let c = Chain::new(vec![1.0; 4], vec![1.0; 4], None).unwrap();
    // loads of the linearised problem (closed form of the uniform 4-link chain's pencil,
    // computed independently at 50 digits)
    let want = [
        0.924_027_591_295_9,
        2.305_657_727_729_6,
        3.520_314_680_974_5,
    ];
    let eqs = equilibria(&c, 1e-6, 0.0, &GridOptions::default()).unwrap();
    assert_eq!(eqs.len(), 6);
    let mut loads: Vec<f64> = eqs.iter().map(|e| e.axial_load()).collect();
    loads.sort_by(f64::total_cmp);
    for (i, w) in want.iter().enumerate() {
        assert!((loads[2 * i] - w).abs() <= 1e-5 * w, "{loads:?}");
        assert!((loads[2 * i + 1] - w).abs() <= 1e-5 * w, "{loads:?}");
    }
    let c6 = Chain::new(vec![1.0; 6], vec![1.0; 6], None).unwrap();
    for dx in [1e-4, 0.01, 0.03] {
        assert_eq!(
            equilibria(&c6, dx, 0.0, &GridOptions::default())
                .unwrap()
                .len(),
            10
        );
    }
}

#[test]
fn z_shape_quasi_buckling_does_not_depend_on_the_sampling() {
    let c = Chain::new(
        vec![1.0; 4],
        vec![1.0; 4],
        Some(vec![-0.2417, 0.6821, -0.7958, 0.5170]),
    )
    .unwrap();
    let o = CurveOptions::default();
    let a = force_deflection(&c, &linspace(0.0, 1.2, 121), Follow::Stable, 0.0, &o).unwrap();
    let b = force_deflection(&c, &linspace(0.0, 1.2, 1201), Follow::Stable, 0.0, &o).unwrap();
    assert_eq!(a.events.len(), 1);
    assert_eq!(b.events.len(), 1);
    assert_eq!(a.events[0].kind, EventKind::QuasiBuckling);
    assert!((a.events[0].dx - b.events[0].dx).abs() < 1e-6);
    assert!((a.events[0].dx - 0.16251).abs() < 2e-5);
}
