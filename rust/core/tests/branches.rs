//! Bifurcation diagrams against independent results: the buckling loads (Table 3), the grid
//! search of equilibria at sampled deflections (every branch crossing is one of its equilibria,
//! with the matching kind, and it finds no other), the dense reduced Hessian (a zero eigenvalue
//! at each fold and bifurcation point), the dense KKT stiffness (zero at a limit point), the
//! stable curve's buckling event, the two-link closed form (eq. 1-3) and Euler's elastica.

use chainstiff_core::cancel::{self, Token};
use chainstiff_core::equilibrium::branches::{
    branches, Branch, BranchEnd, BranchOptions, Diagram, SpecialKind,
};
use chainstiff_core::equilibrium::{
    bordered as bd, equilibria, force_deflection, kkt, reduced, CurveOptions, Follow, GridOptions,
    Kind,
};
use chainstiff_core::{Chain, Error};
use nalgebra::{SymmetricEigen, Vector2};
use std::f64::consts::PI;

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

fn three_link(a1: f64, a2: f64) -> Chain {
    let q0 = vec![phi_on_axis(a1, a2), a1, a2];
    Chain::new(vec![1.0; 3], vec![0.0, 1.0, 1.0], Some(q0)).unwrap()
}

fn opts(dx_max: f64) -> BranchOptions {
    BranchOptions::new(dx_max)
}

fn angles(b: &Branch, i: usize, n: usize) -> Vec<f64> {
    b.angles[i * n..(i + 1) * n].to_vec()
}

fn target(c: &Chain, d: f64) -> Vector2<f64> {
    let (mut th, mut x, mut y) = (0.0, 0.0, 0.0);
    for (l, q) in c.lengths().iter().zip(c.initial_angles()) {
        th += q;
        x += l * th.cos();
        y += l * th.sin();
    }
    Vector2::new(x - d, y)
}

/// Every crossing of `dx = d` by a branch of the diagram, polished by the bordered Newton at
/// that `d`: `(q, F, index of the nearer end)`.
fn crossings(c: &Chain, dg: &Diagram, d: f64) -> Vec<(Vec<f64>, Vector2<f64>, usize)> {
    let n = c.n();
    let mut out = Vec::new();
    for b in &dg.branches {
        for i in 0..b.len().saturating_sub(1) {
            let (d0, d1) = (b.dx[i], b.dx[i + 1]);
            if (d0 - d) * (d1 - d) > 0.0 || d0 == d1 {
                continue;
            }
            if d1 == d && i + 2 < b.len() {
                continue; // counted at the next segment
            }
            let s = (d - d0) / (d1 - d0);
            let (qa, qb) = (angles(b, i, n), angles(b, i + 1, n));
            let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + s * (b - a)).collect();
            let f = Vector2::new(
                b.fx[i] + s * (b.fx[i + 1] - b.fx[i]),
                b.fy[i] + s * (b.fy[i + 1] - b.fy[i]),
            );
            let (q, f) = bd::newton(c, target(c, d), &q, f, 60)
                .unwrap()
                .expect("a branch crossing is an equilibrium");
            let idx = if s < 0.5 { b.index[i] } else { b.index[i + 1] };
            out.push((q, f, idx));
        }
    }
    out
}

fn wrap(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Same state: angles equal (passive joints modulo 2 pi) and forces equal.
fn same(c: &Chain, qa: &[f64], fa: Vector2<f64>, qb: &[f64], fb: Vector2<f64>) -> bool {
    let k = c.stiffness();
    let dq = qa
        .iter()
        .zip(qb)
        .zip(k)
        .map(|((a, b), &kk)| {
            if kk == 0.0 {
                wrap(a - b).abs()
            } else {
                (a - b).abs()
            }
        })
        .fold(0.0f64, f64::max);
    dq < 1e-6 && (fa - fb).norm() < 1e-6 * (1.0 + fa.norm())
}

/// Within the grid's search domain: every spring wound by less than `pi` (passive joints
/// are free).
fn in_grid_domain(c: &Chain, q: &[f64]) -> bool {
    q.iter()
        .zip(c.initial_angles())
        .zip(c.stiffness())
        .all(|((a, b), &k)| k == 0.0 || (a - b).abs() < PI - 1e-2)
}

/// The diagram and the grid agree at `d`: each crossing in the grid's search domain is a grid
/// equilibrium of the kind its index says, and each grid equilibrium (of load within the
/// window; Newton may have taken it out of the domain) is a crossing.
fn agrees_with_grid(c: &Chain, dg: &Diagram, d: f64) {
    let eqs = equilibria(c, d, 0.0, &GridOptions::default()).unwrap();
    let xs = crossings(c, dg, d);
    let m = c.n().saturating_sub(2);
    for (q, f, idx) in xs.iter().filter(|(q, _, _)| in_grid_domain(c, q)) {
        let e = eqs
            .iter()
            .find(|e| same(c, q, *f, &e.angles, e.force))
            .unwrap_or_else(|| {
                panic!("dx={d}: branch state {q:?} F={f:?} is not found by the grid")
            });
        let want = match e.kind {
            Kind::Min => *idx == 0,
            Kind::Max => *idx == m,
            Kind::Saddle => *idx > 0 && *idx < m,
        };
        assert!(want, "dx={d}: index {idx} but the grid says {:?}", e.kind);
    }
    for e in eqs.iter().filter(|e| e.force.x.abs() <= dg.load_max) {
        assert!(
            xs.iter()
                .any(|(q, f, _)| same(c, q, *f, &e.angles, e.force)),
            "dx={d}: the grid's {} {:?} at load {} is not on the diagram",
            e.label,
            e.kind,
            -e.force.x
        );
    }
    // no branch crosses twice at the same state
    for i in 0..xs.len() {
        for j in 0..i {
            assert!(
                !same(c, &xs[i].0, xs[i].1, &xs[j].0, xs[j].1),
                "dx={d}: two branches through one state"
            );
        }
    }
}

/// Eigenvalue of the dense reduced Hessian nearest zero, relative to the torque scale.
fn nearest_zero_eig(c: &Chain, q: &[f64], f: Vector2<f64>) -> f64 {
    let (hr, _) = reduced::reduced_hessian(c, q, f).unwrap();
    let e = SymmetricEigen::new(hr);
    let kmax = c.stiffness().iter().fold(0.0f64, |a, &b| a.max(b));
    let scale = kmax + f.norm() * c.total_length();
    e.eigenvalues
        .iter()
        .fold(f64::INFINITY, |m, v| m.min(v.abs()))
        / scale
}

#[test]
fn straight_four_link_pairs_leave_at_table3_loads_and_pass_the_grids_six_equilibria() {
    let c = Chain::uniform(4, 1.0, 1.0, false).unwrap();
    let dg = branches(&c, &opts(1.5)).unwrap();
    let table3 = [0.9240, 2.3057, 3.5203];
    let modes = chainstiff_core::buckling::buckling_modes(
        &c,
        chainstiff_core::buckling::Method::Banded,
        None,
    )
    .unwrap()
    .modes;
    assert_eq!(dg.points.len(), 3);
    for (i, p) in dg.points.iter().enumerate() {
        assert_eq!(p.kind, SpecialKind::Bifurcation);
        assert_eq!(p.dx, 0.0);
        assert!((p.load() - table3[i]).abs() < 5e-5, "{}", p.load());
        assert!((p.load() - modes[i].load).abs() <= 1e-12 * modes[i].load);
        assert_eq!(p.branches, vec![0, 2 * i + 1, 2 * i + 2]);
    }
    assert_eq!(dg.branches.len(), 7);
    assert_eq!(dg.branches[0].label, "straight");
    assert_eq!(dg.branches[0].index, vec![0, 0, 1, 2, 3]);
    let labels: Vec<&str> = dg.branches[1..].iter().map(|b| b.label.as_str()).collect();
    assert_eq!(labels, ["U+", "U-", "ZU+", "ZU-", "Z+", "Z-"]);
    for (i, b) in dg.branches[1..].iter().enumerate() {
        // born at the bifurcation point, index i / 2 all along, out to dx_max
        assert_eq!(b.dx[0], 0.0);
        assert!((-b.fx[0] - table3[i / 2]).abs() < 5e-5);
        assert!(b.index.iter().all(|&x| x == i / 2), "{:?}", b.index);
        assert_eq!(b.end, BranchEnd::DxMax);
        assert_eq!(*b.dx.last().unwrap(), 1.5);
        assert!(b.len() > 100);
    }
    for d in [0.05, 0.5, 1.0, 1.5] {
        assert_eq!(crossings(&c, &dg, d).len(), 6);
        agrees_with_grid(&c, &dg, d);
    }
    // the initial post-buckling slope of U at its birth equals the stable curve's
    let curve = force_deflection(
        &c,
        &[0.0, 0.01],
        Follow::Stable,
        0.0,
        &CurveOptions::default(),
    )
    .unwrap();
    let k0 = curve.events[0].stiffness_after;
    let kb = dg.branches[1].stiffness[0];
    assert!((kb - k0).abs() <= 1e-5 * k0.abs(), "{kb} vs {k0}");
}

#[test]
fn three_link_z_shape_breaks_its_symmetry_at_a_located_bifurcation_point() {
    let c = three_link(PI / 10.0, -PI / 10.0);
    let dg = branches(&c, &opts(0.3)).unwrap();
    let bps: Vec<_> = dg
        .points
        .iter()
        .filter(|p| p.kind == SpecialKind::Bifurcation)
        .collect();
    assert_eq!(bps.len(), 1, "{:?}", dg.points);
    let bp = bps[0];
    // the stable curve's buckling event is the same point (located on the stable branch)
    let curve = force_deflection(
        &c,
        &[0.0, 0.02, 0.04, 0.06, 0.1],
        Follow::Stable,
        0.0,
        &CurveOptions::default(),
    )
    .unwrap();
    let ev = &curve.events[0];
    assert!((bp.dx - ev.dx).abs() < 1e-8, "{} vs {}", bp.dx, ev.dx);
    assert!((bp.load() - ev.axial_load).abs() < 1e-8);
    assert!((bp.dx - 0.04).abs() < 1e-3);
    // singular there: the dense reduced Hessian has a zero eigenvalue
    assert!(nearest_zero_eig(&c, &bp.angles, bp.f) < 1e-9);
    // the symmetric branch goes unstable; two stable asymmetric branches are born
    assert_eq!(bp.branches.len(), 3);
    let sym = &dg.branches[bp.branches[0]];
    assert_eq!(sym.index[0], 0);
    assert_eq!(*sym.index.last().unwrap(), 1);
    let (a, b) = (&dg.branches[bp.branches[1]], &dg.branches[bp.branches[2]]);
    for br in [a, b] {
        assert_eq!(br.dx[0], bp.dx);
        assert!(br.index[1..].iter().all(|&i| i == 0));
    }
    let mut ends = [a.label.as_str(), b.label.as_str()];
    ends.sort();
    assert_eq!(ends, ["U+", "U-"]);
    for d in [0.02, 0.1, 0.3] {
        agrees_with_grid(&c, &dg, d);
    }
}

#[test]
fn folds_and_limit_points_are_singular_and_stationary_points() {
    // the 4-link Z shape of Table 1: a fold (a pair of branches born at dx ~ 0.196) and
    // limit points
    let q0 = vec![-0.2417, 0.6821, -0.7958, 0.5170];
    let c = Chain::new(vec![1.0; 4], vec![1.0; 4], Some(q0)).unwrap();
    let dg = branches(&c, &opts(1.2)).unwrap();
    let folds: Vec<_> = dg
        .points
        .iter()
        .filter(|p| p.kind == SpecialKind::Fold)
        .collect();
    let limits: Vec<_> = dg
        .points
        .iter()
        .filter(|p| p.kind == SpecialKind::LimitPoint)
        .collect();
    assert!(!folds.is_empty() && !limits.is_empty(), "{:?}", dg.points);
    let n = c.n();
    for p in &folds {
        assert!(nearest_zero_eig(&c, &p.angles, p.f) < 1e-9);
        // dx is extremal along the branch there
        let b = &dg.branches[p.branches[0]];
        let i = (0..b.len()).find(|&i| b.dx[i] == p.dx).unwrap();
        let (l, r) = (b.dx[i - 1] - p.dx, b.dx[i + 1] - p.dx);
        assert!(l * r > 0.0, "not a turning point in dx: {l} {r}");
        // the index changes by one across it
        assert_eq!(b.index[i - 1].abs_diff(b.index[i + 1]), 1);
        assert_eq!(angles(b, i, n), p.angles);
    }
    for p in &limits {
        let ks = kkt::tip_stiffness(&c, &p.angles, p.f.x, p.f.y).unwrap();
        let scale = c.stiffness()[0] / 1.0;
        assert!(
            ks[(0, 0)].abs() < 1e-8 * scale,
            "stiffness {} at a limit point",
            ks[(0, 0)]
        );
        let b = &dg.branches[p.branches[0]];
        let i = (0..b.len()).find(|&i| b.dx[i] == p.dx).unwrap();
        let (l, r) = (-b.fx[i - 1] - p.load(), -b.fx[i + 1] - p.load());
        assert!(l * r > 0.0, "the load is not extremal: {l} {r}");
    }
    for d in [0.1, 0.25, 0.6, 1.2] {
        agrees_with_grid(&c, &dg, d);
    }
}

#[test]
fn random_small_chains_agree_with_the_grid() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..6 {
        let n = 3 + case % 2;
        let l: Vec<f64> = (0..n).map(|_| 0.6 + 0.8 * next()).collect();
        let mut k: Vec<f64> = (0..n).map(|_| 0.5 + 1.5 * next()).collect();
        if case % 3 == 0 {
            k[0] = 0.0;
        }
        let q0: Vec<f64> = (0..n).map(|_| 0.8 * (next() - 0.5)).collect();
        let c = Chain::new(l, k, Some(q0)).unwrap();
        let dmax = 0.3 * c.total_length();
        let dg = branches(&c, &opts(dmax)).unwrap();
        assert!(
            dg.branches.iter().all(|b| b.end != BranchEnd::Stalled),
            "case {case}"
        );
        for p in &dg.points {
            if p.kind == SpecialKind::LimitPoint {
                let ks = kkt::tip_stiffness(&c, &p.angles, p.f.x, p.f.y).unwrap();
                assert!(ks[(0, 0)].abs() < 1e-9, "case {case}: {p:?}");
            } else {
                assert!(
                    nearest_zero_eig(&c, &p.angles, p.f) < 1e-12,
                    "case {case}: {p:?}"
                );
            }
        }
        for f in [0.13, 0.41, 0.77] {
            agrees_with_grid(&c, &dg, f * dmax);
        }
    }
}

#[test]
fn two_link_branch_follows_the_closed_form() {
    // eq. 1-3 with alpha = 0: F = 2 k q / (L sin q), dx = 2 L (1 - cos q)
    let (l, k) = (0.7, 2.5);
    let c = Chain::new(vec![l, l], vec![0.0, k], None).unwrap();
    let dg = branches(&c, &opts(1.0)).unwrap();
    assert_eq!(dg.points.len(), 1);
    assert!((dg.points[0].load() - 2.0 * k / l).abs() < 1e-12);
    for b in &dg.branches[1..] {
        for i in 1..b.len() {
            let q = b.angles[2 * i].abs();
            let dx = 2.0 * l * (1.0 - q.cos());
            assert!((b.dx[i] - dx).abs() < 1e-10);
            let f = 2.0 * k * q / (l * q.sin());
            assert!((-b.fx[i] - f).abs() < 1e-9 * f);
        }
    }
}

/// `(K(m), E(m))`, parameter `m = p^2`, by the arithmetic-geometric mean.
fn ellip(m: f64) -> (f64, f64) {
    let (mut a, mut b) = (1.0f64, (1.0 - m).sqrt());
    let (mut sum, mut pow) = (0.5 * m, 0.5);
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

/// Elastica load of mode `mode` (EI = l = 1) at the end shortening `s`:
/// `P = 4 mode^2 K^2`, `s = 2 (1 - E / K)`.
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

#[test]
fn long_chain_branches_follow_the_elastica_modes() {
    let mut errs = vec![Vec::new(); 3];
    for n in [40usize, 80] {
        let mut k = vec![n as f64; n];
        k[0] = 0.0;
        let c = Chain::new(vec![1.0 / n as f64; n], k, None).unwrap();
        let mut o = opts(0.5);
        o.count = Some(3);
        o.resolution = 60;
        let dg = branches(&c, &o).unwrap();
        assert_eq!(dg.branches.len(), 7);
        for mode in 1..=3 {
            let b = &dg.branches[2 * mode - 1];
            assert!(b.index.iter().all(|&i| i == mode - 1));
            let mut e = 0.0f64;
            for i in 1..b.len() {
                e = e.max((-b.fx[i] / elastica(mode, b.dx[i]) - 1.0).abs());
            }
            errs[mode - 1].push(e);
        }
    }
    for (mode, e) in errs.iter().enumerate() {
        let r = e[0] / e[1];
        assert!(
            e[1] < 2e-3 * ((mode + 1) * (mode + 1)) as f64,
            "mode {}: {e:?}",
            mode + 1
        );
        assert!(
            r > 3.5 && r < 4.5,
            "mode {}: errors {e:?} fall like 1/n^2",
            mode + 1
        );
    }
}

#[test]
fn bad_options_are_named_errors() {
    let c = Chain::uniform(4, 1.0, 1.0, false).unwrap();
    let bent = three_link(0.3, -0.2);
    let name = |r: Result<Diagram, Error>| match r {
        Err(Error::InvalidInput { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    let mut o = opts(f64::NAN);
    assert_eq!(name(branches(&c, &o)), "dx_max");
    o = opts(0.5);
    o.dx_min = 0.5;
    assert_eq!(name(branches(&c, &o)), "dx_max");
    o = opts(0.5);
    o.dx_min = -0.1;
    assert_eq!(name(branches(&c, &o)), "dx_min");
    o = opts(0.5);
    o.count = Some(4);
    assert_eq!(name(branches(&c, &o)), "count");
    o = opts(0.5);
    o.count = Some(1);
    assert_eq!(name(branches(&bent, &o)), "count");
    o = opts(0.5);
    o.resolution = 5;
    assert_eq!(name(branches(&c, &o)), "resolution");
    o = opts(0.5);
    o.load_max = Some(0.0);
    assert_eq!(name(branches(&c, &o)), "load_max");
    assert_eq!(name(branches(&c, &opts(9.0))), "dx_max");
    let mech = Chain::new(vec![1.0; 3], vec![0.0, 0.0, 1.0], None).unwrap();
    assert_eq!(name(branches(&mech, &opts(0.5))), "chain");
}

#[test]
fn a_cancelled_token_stops_the_continuation() {
    let c = Chain::uniform(50, 0.02, 50.0, true).unwrap();
    let t = Token::new();
    t.cancel();
    let r = cancel::scope(&t, || branches(&c, &opts(0.5)));
    assert_eq!(r, Err(Error::Interrupted));
}

#[test]
fn load_max_cuts_the_straight_branch_and_the_modes() {
    let c = Chain::uniform(4, 1.0, 1.0, false).unwrap();
    let mut o = opts(0.5);
    o.load_max = Some(3.0);
    let dg = branches(&c, &o).unwrap();
    // the Z mode (3.52) is beyond the window
    assert_eq!(dg.points.len(), 2);
    assert_eq!(dg.branches.len(), 5);
    assert!(dg
        .branches
        .iter()
        .all(|b| b.fx.iter().all(|f| f.abs() <= 3.0 + 1e-12)));
}

#[test]
fn a_fold_is_located_where_m_is_singular_to_working_precision() {
    // on this chain an iterate of the fold's root finding lands where the bordered matrix is
    // singular to working precision: the eigenvalue test then shifts (the fold once came out
    // with a residual eigenvalue of 6e-9)
    let c = Chain::new(
        vec![
            1.3215253132620126,
            1.306109320926501,
            0.7077441342287264,
            1.0998949990775464,
        ],
        vec![
            1.8388284932158183,
            0.800413069876466,
            1.1221118256136886,
            1.5697327813454078,
        ],
        Some(vec![
            0.11089486128639137,
            0.13513511165826964,
            -0.11750176419044761,
            0.12165885898835938,
        ]),
    )
    .unwrap();
    let mut o = opts(1.0837840499405096);
    o.resolution = 60;
    let dg = branches(&c, &o).unwrap();
    let folds: Vec<_> = dg
        .points
        .iter()
        .filter(|p| p.kind == SpecialKind::Fold)
        .collect();
    assert_eq!(folds.len(), 2);
    for p in folds {
        assert!(nearest_zero_eig(&c, &p.angles, p.f) < 1e-13, "{p:?}");
    }
}
