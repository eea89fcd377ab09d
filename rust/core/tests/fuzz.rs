//! Property tests: every public function of the core, driven with arbitrary finite and
//! non-finite input (NaN, ±inf, -0.0, subnormals, 1e-300, 1e300, sizes that cannot be
//! allocated), returns `Ok` or a typed `Err`, never panics (a panic fails the property) and
//! never aborts. Where a result is claimed to be an equilibrium, its residual is checked
//! independently of the solver that produced it.
//!
//! Sizes are bounded so that each case is fast (n <= 8 for the O(n^3) paths, n <= 5 for the
//! grid search); huge sizes appear only where the call must fail before doing any work.

use chainstiff_core::buckling::{
    self, banded, critical_forces, dense, paper, pencil, Method, OnInvalid,
};
use chainstiff_core::equilibrium::{
    equilibria, equilibrium_under_force, events, force_deflection, force_deflection_curves, kkt,
    reduced, tip_stiffness, CurveOptions, Follow, GridOptions,
};
use chainstiff_core::kinematics::{self, LinkSums};
use chainstiff_core::{alloc, chain, shape, Chain, Error};
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config;

// ---------------------------------------------------------------------------------------
// strategies

/// Values a user may pass: mostly ordinary magnitudes, often extreme but admissible
/// magnitudes (1e-100 .. 1e100), sometimes zero, hostile specials or any bit pattern.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => (-3.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        2 => (-100.0f64..100.0).prop_map(|e| 10f64.powf(e)),
        1 => Just(0.0),
        2 => special(),
        1 => any::<f64>(),
    ]
}

fn special() -> impl Strategy<Value = f64> {
    prop::sample::select(vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        5e-324,
        f64::MIN_POSITIVE,
        1e-300,
        1e300,
        f64::MAX,
        -1.0,
        -1e-300,
        1e-101,
        1e101,
    ])
}

/// Angles: ordinary ones, large ones, or specials.
fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -4.0f64..4.0,
        1 => -1e6f64..1e6,
        1 => special(),
    ]
}

/// Mostly valid chains of `lo..=hi` links with admissible data (often with passive joints
/// and wide `k / L` spreads), or arbitrary (often invalid) vectors of any size near it.
fn chain_input(
    lo: usize,
    hi: usize,
) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Option<Vec<f64>>)> {
    chain_input_within(lo, hi, 90.0)
}

/// [`chain_input`] with the length unit within `10^-90 .. 10^max_exp`.
fn chain_input_within(
    lo: usize,
    hi: usize,
    max_exp: f64,
) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Option<Vec<f64>>)> {
    let valid = (lo..=hi).prop_flat_map(move |n| {
        // a length unit (often 1, sometimes anywhere in the admissible range) times
        // per-link factors (mostly within a factor 2, sometimes three decades)
        let unit =
            prop_oneof![4 => Just(1.0), 1 => (-90.0f64..max_exp).prop_map(|e| 10f64.powf(e))];
        let factor = prop_oneof![
            4 => (-0.3f64..0.3).prop_map(|e| 10f64.powf(e)),
            1 => (-3.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        ];
        let k = prop_oneof![
            4 => (-2.0f64..2.0).prop_map(|e| 10f64.powf(e)),
            1 => (-90.0f64..90.0).prop_map(|e| 10f64.powf(e)),
            1 => Just(0.0),
        ];
        (
            unit,
            prop::collection::vec(factor, n),
            prop::collection::vec(k, n),
            prop::option::of(prop::collection::vec(
                prop_oneof![3 => -0.8f64..0.8, 1 => -3.2f64..3.2],
                n,
            )),
        )
            .prop_map(|(u, f, k, q0)| (f.iter().map(|v| u * v).collect(), k, q0))
    });
    let hostile = (
        prop::collection::vec(value(), 0..=hi + 1),
        prop::collection::vec(value(), 0..=hi + 1),
        prop::option::of(prop::collection::vec(angle(), 0..=hi + 1)),
    );
    prop_oneof![4 => valid, 1 => hostile]
}

fn method() -> impl Strategy<Value = Method> {
    prop::sample::select(vec![
        Method::Auto,
        Method::Paper,
        Method::Dense,
        Method::Banded,
    ])
}

fn build(input: (Vec<f64>, Vec<f64>, Option<Vec<f64>>)) -> Option<Chain> {
    let (l, k, q0) = input;
    let valid = chain::validate(&l, &k);
    match Chain::new(l, k, q0) {
        Ok(c) => {
            assert!(valid.is_ok());
            Some(c)
        }
        Err(e) => {
            typed(&e);
            assert!(
                matches!(e, Error::InvalidInput { .. }),
                "a bad chain is InvalidInput: {e}"
            );
            None
        }
    }
}

/// A typed error: formats without panicking and is never `Interrupted` (no token is
/// installed in these tests).
fn typed(e: &Error) {
    let msg = e.to_string();
    assert!(!msg.is_empty());
    assert!(!matches!(e, Error::Interrupted), "{msg}");
}

fn typed_result<T>(r: &Result<T, Error>) {
    if let Err(e) = r {
        typed(e);
    }
}

/// `cases` per property, or `CHAINSTIFF_FUZZ_CASES` for a longer hunt.
fn config(cases: u32) -> Config {
    let cases = std::env::var("CHAINSTIFF_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

// ---------------------------------------------------------------------------------------
// chain, kinematics, shape

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn chain_constructors_are_total(
        input in chain_input(0, 10),
        n in prop_oneof![0usize..12, (1usize << 45)..=usize::MAX],
        length in value(),
        stiffness in value(),
        passive in any::<bool>(),
    ) {
        let _ = build(input);
        match Chain::uniform(n, length, stiffness, passive) {
            Ok(c) => {
                prop_assert_eq!(c.n(), n);
                prop_assert!(c.is_straight());
            }
            Err(e) => {
                typed(&e);
                // a size that cannot be allocated is OutOfMemory naming n, never an abort
                if n >= 1 << 45 && length.is_finite() && length > 0.0
                    && stiffness.is_finite() && stiffness > 0.0
                {
                    let oom = matches!(e, Error::OutOfMemory { n: m, .. } if m == n);
                    prop_assert!(oom, "{}", e);
                }
            }
        }
    }

    #[test]
    fn kinematics_and_shapes_are_total(
        input in chain_input(2, 8),
        q in prop::collection::vec(angle(), 0..10),
        fx in value(), fy in value(), neg in any::<bool>(),
    ) {
        let fx = if neg { -fx } else { fx };
        let f = Vector2::new(fx, fy);
        if let Some(c) = build(input) {
            let r = kinematics::try_tip(&c, &q);
            typed_result(&r);
            let ok = q.len() == c.n() && q.iter().all(|v| v.is_finite());
            prop_assert_eq!(r.is_ok(), ok);
            typed_result(&kinematics::try_jacobian(&c, &q));
            typed_result(&kinematics::try_energy(&c, &q));
            typed_result(&kinematics::try_torques(&c, &q));
            typed_result(&kinematics::try_lagrangian_hessian(&c, &q, f));
            typed_result(&kinematics::try_tip_force(&c, &q));
            typed_result(&LinkSums::try_new(c.lengths(), &q));
            if ok {
                // the unchecked kernels on checked input
                let _ = kinematics::tip(&c, &q);
                let _ = kinematics::jacobian(&c, &q);
                let _ = kinematics::lagrangian_hessian(&c, &q, f);
                let _ = kinematics::tip_force(&c, &q);
                let _ = kinematics::energy(&c, &q);
                let _ = shape::equilibrium_label(c.lengths(), &q);
            }
        }
        // the shape descriptors accept any slices
        let l: Vec<f64> = q.iter().map(|v| v.abs()).collect();
        let s = shape::signs(&q);
        let _ = shape::label(shape::half_waves(&q), &s);
        let _ = shape::mode_lateral(&l, &q);
        let _ = shape::mode_lateral(&l, &q[..q.len() / 2]);
        let _ = shape::chord_lateral(&l[..l.len() / 2], &q);
        let _ = shape::equilibrium_label(&l, &q);
        let _ = events::letters(&s);
    }

    #[test]
    fn parsers_and_error_messages_are_total(s in ".{0,12}", bytes in any::<u128>(), n in any::<usize>()) {
        typed_result(&s.parse::<Method>());
        typed_result(&s.parse::<OnInvalid>());
        typed_result(&s.parse::<Follow>());
        let e = Error::OutOfMemory { what: "a buffer", n, bytes };
        let needle = format!("{n} links");
        prop_assert!(e.to_string().contains(&needle));
        let e = alloc::try_zeros_2d("a dense matrix", n, n, n.max(1 << 40));
        let oom = matches!(e, Err(Error::OutOfMemory { .. }));
        prop_assert!(oom);
    }
}

// ---------------------------------------------------------------------------------------
// buckling

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn buckling_is_total(
        input in chain_input(2, 8),
        m in method(),
        count in prop_oneof![Just(None), (0usize..10).prop_map(Some), Just(Some(usize::MAX))],
    ) {
        let Some(c) = build(input) else { return Ok(()) };
        let f = buckling::critical_force(&c, m);
        typed_result(&f);
        if let Ok(f) = f {
            prop_assert!(f.is_finite() && f >= 0.0, "critical force {}", f);
        }
        let a = buckling::buckling_modes(&c, m, count);
        typed_result(&a);
        if let Ok(a) = &a {
            prop_assert!(a.critical_force.is_finite() && a.critical_force >= 0.0);
            prop_assert!(a.method != Method::Auto);
            for md in &a.modes {
                prop_assert!(md.load.is_finite() && md.load >= 0.0);
                prop_assert_eq!(md.angles.len(), c.n());
                prop_assert!(md.angles.iter().all(|v| v.is_finite()));
            }
            prop_assert!(a.modes.len() < c.n());
        }
        if let Some(k) = count {
            if k == 0 || k >= c.n() {
                let invalid = matches!(a, Err(Error::InvalidInput { .. }));
                prop_assert!(invalid);
            }
        }
        // the solvers' modules, on the validated chain
        let (l, k) = (c.lengths(), c.stiffness());
        typed_result(&banded::critical_force(l, k));
        typed_result(&banded::analysis(l, k, count.unwrap_or(1).clamp(1, c.n() - 1)));
        typed_result(&dense::analysis(l, k, count));
        typed_result(&paper::analysis(l, k, count));
        let _ = dense::dense_pencil(l, k);
        let _ = paper::matrices(l, k);
        let mut pen = pencil::Pencil::default();
        pen.assemble(l, k);
        let y = vec![1.0; c.n() - 1];
        let mut q = vec![0.0; c.n()];
        pencil::joint_angles(l, &y, &mut q);
        let _ = pencil::rayleigh_parts(l, k, &y);
        let _ = pencil::energy_factor(l, k, &q);
        let _ = pencil::transverse_reaction(l, k, &q, 1.0);
    }

    #[test]
    fn batch_critical_forces_is_total(
        rows in prop::collection::vec(chain_input(2, 6), 0..5),
        n_extra in prop_oneof![Just(None), (0usize..9).prop_map(Some), (1usize << 45..=usize::MAX).prop_map(Some)],
        on_invalid in prop::sample::select(vec![OnInvalid::Raise, OnInvalid::Nan]),
        first_row in 0usize..1000,
    ) {
        // rows of a common width n (truncated or padded with 1.0), or a deliberately
        // inconsistent n with a single output row (so that rows * n cannot wrap around)
        let width = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
        let (mut ls, mut ks) = (Vec::new(), Vec::new());
        for (l, k, _) in &rows {
            for j in 0..width {
                ls.push(l.get(j).copied().unwrap_or(1.0));
                ks.push(k.get(j).copied().unwrap_or(1.0));
            }
        }
        let (n, nrows) = match n_extra {
            Some(n) => (n, rows.len().min(1)),
            None => (width, rows.len()),
        };
        let mut out = vec![0.0; nrows];
        // (thread pools are the binding's: the batch runs on rayon's current pool)
        match critical_forces(&ls, &ks, n, &mut out, on_invalid, first_row) {
            Err(e) => {
                typed(&e.error);
                prop_assert!(!e.to_string().is_empty());
            }
            Ok(()) => {
                for (i, v) in out.iter().enumerate() {
                    // NaN only for an invalid row under on_invalid = "nan"
                    if v.is_nan() {
                        prop_assert_eq!(on_invalid, OnInvalid::Nan);
                        let row = &ls[i * n..(i + 1) * n];
                        prop_assert!(chain::validate(row, &ks[i * n..(i + 1) * n]).is_err());
                    } else {
                        prop_assert!(v.is_finite() && *v >= 0.0);
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// equilibria, force control, tip stiffness

/// `|k (q - q0) - J^T F|` relative to `max k + |F| sum L`.
fn torque_residual(c: &Chain, q: &[f64], f: Vector2<f64>) -> f64 {
    let sums = LinkSums::new(c.lengths(), q);
    let (k, q0) = (c.stiffness(), c.initial_angles());
    let r: f64 = (0..c.n())
        .map(|i| {
            let v = k[i] * (q[i] - q0[i]) - (-sums.sy[i] * f.x + sums.sx[i] * f.y);
            v * v
        })
        .sum::<f64>()
        .sqrt();
    let kmax = k.iter().fold(0.0f64, |a, &b| a.max(b));
    r / (kmax + f.norm() * c.total_length())
}

fn grid_options() -> impl Strategy<Value = GridOptions> {
    (
        prop_oneof![2 => Just(None), 3 => (0usize..12).prop_map(Some), 1 => Just(Some(usize::MAX))],
        prop_oneof![4 => Just(std::f64::consts::PI), 1 => value()],
    )
        .prop_map(|(grid, span)| GridOptions { grid, span })
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn equilibria_are_total(
        input in chain_input(2, 4),
        t in prop_oneof![6 => 0.0f64..0.6, 2 => -0.1f64..2.1, 1 => value()],
        dy in prop_oneof![3 => Just(0.0), 3 => -0.2f64..0.2, 1 => value()],
        opts in grid_options(),
    ) {
        let Some(c) = build(input) else { return Ok(()) };
        // deflections in units of the chain length, so that most targets are reachable
        let dx = t * c.total_length();
        let dy = dy * c.total_length();
        let r = equilibria(&c, dx, dy, &opts);
        typed_result(&r);
        if let Ok(eqs) = r {
            for e in &eqs {
                prop_assert!(e.angles.iter().all(|v| v.is_finite()));
                prop_assert!(e.force.x.is_finite() && e.force.y.is_finite() && e.energy.is_finite());
            }
        }
    }

    #[test]
    fn force_control_and_tip_stiffness_are_total(
        input in chain_input(2, 8),
        fx in value(), fy in value(), neg in any::<bool>(),
        start in prop::option::of(prop::collection::vec(angle(), 0..10)),
    ) {
        let Some(c) = build(input) else { return Ok(()) };
        let fx = if neg { -fx } else { fx };
        let r = equilibrium_under_force(&c, fx, fy, start.as_deref());
        typed_result(&r);
        if let Ok(e) = &r {
            prop_assert!(e.angles.iter().all(|v| v.is_finite()));
        }
        let q = start.unwrap_or_else(|| c.initial_angles().to_vec());
        let k = tip_stiffness(&c, &q, fx, fy);
        typed_result(&k);
        if q.len() == c.n() && q.iter().all(|v| v.is_finite()) && fx.is_finite() && fy.is_finite() {
            let f = Vector2::new(fx, fy);
            let _ = kkt::kkt_matrix(&c, &q, f);
            let _ = kkt::newton(&c, kinematics::tip(&c, &q), &q, f, 5);
            let _ = reduced::classify(&c, &q, f);
            let _ = reduced::is_min(&c, &q, f);
            let _ = reduced::reduced_hessian(&c, &q, f);
        }
    }
}

// ---------------------------------------------------------------------------------------
// force-deflection curves

fn curve_options() -> impl Strategy<Value = CurveOptions> {
    (
        grid_options(),
        prop_oneof![4 => Just(5.0), 1 => value()],
        prop_oneof![4 => Just(0.05), 1 => value()],
        // ordinary continuation steps stay >= 1e-3 sum L so that each case is fast; the
        // specials (1e-300, 5e-324, ...) must be refused, not loop
        prop_oneof![4 => Just(0.01), 1 => 1e-3f64..1.0, 1 => special()],
        prop_oneof![4 => Just(1e-5), 1 => 1e-6f64..1e-3, 1 => special()],
    )
        .prop_map(
            |(grid, quasi_ratio, quasi_window, hmax, hmin)| CurveOptions {
                grid: GridOptions {
                    grid: grid.grid.map(|g| g.min(9)),
                    ..grid
                },
                quasi_ratio,
                quasi_window,
                hmax,
                hmin,
            },
        )
}

fn sweep() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        // an increasing sweep in units of the chain length
        4 => (0.0f64..0.2, 0.01f64..0.2, 1usize..6)
            .prop_map(|(a, h, m)| (0..m).map(|i| a + h * i as f64).collect()),
        1 => prop::collection::vec(prop_oneof![-0.5f64..2.5, special()], 0..5),
    ]
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn force_deflection_is_total(
        input in chain_input(2, 4),
        dxs in sweep(),
        follow in prop::sample::select(vec![Follow::Stable, Follow::Global]),
        dy in prop_oneof![3 => Just(0.0), 1 => -0.3f64..0.3, 1 => special()],
        opts in curve_options(),
    ) {
        let Some(c) = build(input) else { return Ok(()) };
        let s = c.total_length();
        let dxs: Vec<f64> = dxs.iter().map(|t| t * s).collect();
        let r = force_deflection(&c, &dxs, follow, dy * s, &opts);
        typed_result(&r);
        if let Ok(curve) = r {
            prop_assert_eq!(curve.points.len(), dxs.len());
            for p in &curve.points {
                prop_assert!(p.angles.iter().all(|v| v.is_finite()) && p.force.x.is_finite());
            }
            for e in &curve.events {
                prop_assert!(e.index < dxs.len());
            }
        }
    }

    #[test]
    fn force_deflection_curves_is_total(
        rows in prop::collection::vec(chain_input(2, 3), 0..3),
        dxs in sweep(),
        with_q0 in any::<bool>(),
        opts in curve_options(),
    ) {
        let l: Vec<Vec<f64>> = rows.iter().map(|r| r.0.clone()).collect();
        let k: Vec<Vec<f64>> = rows.iter().map(|r| r.1.clone()).collect();
        let q0: Vec<Vec<f64>> = rows.iter().map(|r| r.2.clone().unwrap_or_default()).collect();
        let r = force_deflection_curves(
            &l, &k, with_q0.then_some(&q0[..]), &dxs, Follow::Stable, 0.0, &opts,
        );
        typed_result(&r);
        if let Ok(curves) = r {
            prop_assert_eq!(curves.len(), rows.len());
        }
    }
}

// ---------------------------------------------------------------------------------------
// independent checks of the numbers returned

proptest! {
    #![proptest_config(config(256))]

    /// An equilibrium under force control satisfies `k (q - q0) = J^T F`.
    #[test]
    fn force_control_returns_equilibria(
        input in chain_input(2, 6),
        fx in -3.0f64..3.0, fy in -3.0f64..3.0,
    ) {
        let Some(c) = build(input) else { return Ok(()) };
        let kmax = c.stiffness().iter().fold(0.0f64, |a, &b| a.max(b));
        // forces in units of max k / sum L
        let f = Vector2::new(fx, fy) * (kmax / c.total_length());
        if let Ok(e) = equilibrium_under_force(&c, f.x, f.y, None) {
            let r = torque_residual(&c, &e.angles, f);
            prop_assert!(r <= 1e-9, "residual {:e}", r);
        }
    }

    /// Equilibria satisfy the KKT system and reach the target.
    #[test]
    fn equilibria_are_equilibria(input in chain_input(2, 4), t in 0.0f64..0.8, dy in -0.2f64..0.2) {
        let Some(c) = build(input) else { return Ok(()) };
        let s = c.total_length();
        if let Ok(eqs) = equilibria(&c, t * s, dy * s, &GridOptions { grid: Some(9), ..GridOptions::default() }) {
            for e in &eqs {
                let r = torque_residual(&c, &e.angles, e.force);
                prop_assert!(r <= 1e-9, "residual {:e}", r);
                prop_assert!((e.dx - t * s).abs() <= 1e-9 * s && (e.dy - dy * s).abs() <= 1e-9 * s);
            }
        }
    }
}

/// `force_deflection` returns the point of each requested deflection, at any length scale.
#[test]
fn force_deflection_reaches_each_requested_deflection_at_any_scale() {
    for scale in [1e-20, 1e-10, 1.0, 1e10] {
        let c = Chain::new(vec![scale; 3], vec![scale; 3], Some(vec![0.3, -0.6, 0.3])).unwrap();
        let dxs: Vec<f64> = (0..5).map(|i| 0.1 * i as f64 * scale).collect();
        let curve =
            force_deflection(&c, &dxs, Follow::Stable, 0.0, &CurveOptions::default()).unwrap();
        for (p, &d) in curve.points.iter().zip(&dxs) {
            assert!(
                (p.dx - d).abs() <= 1e-9 * 3.0 * scale,
                "scale {scale}: dx {} for {d}",
                p.dx
            );
        }
    }
}

/// A chain of long links (admissible: within 1e-100 .. 1e100) gives a curve or an error.
#[test]
fn force_deflection_of_long_links_does_not_panic() {
    let l = 9.905038096658763e77;
    let c = Chain::new(vec![l; 3], vec![1.0; 3], None).unwrap();
    let r = force_deflection(
        &c,
        &[0.0306 * 3.0 * l],
        Follow::Stable,
        0.0,
        &CurveOptions::default(),
    );
    typed_result(&r);
}

/// Rows times links overflowing `usize` is an error, not a wrapped-around size check.
#[test]
fn critical_forces_rejects_sizes_that_overflow() {
    for (rows, n) in [(2usize, 1usize << 63), (4, 1 << 62)] {
        let mut out = vec![0.0; rows];
        let r = critical_forces(&[], &[], n, &mut out, OnInvalid::Raise, 0);
        assert!(matches!(r, Err(e) if matches!(e.error, Error::InvalidInput { .. })));
    }
}

/// A continuation substep too small to advance is an error, not an endless loop.
#[test]
fn tiny_continuation_steps_do_not_hang() {
    let c = Chain::new(vec![1.0; 3], vec![1.0; 3], Some(vec![0.3, -0.6, 0.3])).unwrap();
    let opts = CurveOptions {
        hmax: 1e-300,
        hmin: 1e-300,
        ..CurveOptions::default()
    };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = force_deflection(&c, &[0.0, 0.5], Follow::Stable, 0.0, &opts);
        let _ = tx.send(r.is_err());
    });
    let got = rx.recv_timeout(std::time::Duration::from_secs(10));
    assert_eq!(
        got,
        Ok(true),
        "force_deflection with hmax = 1e-300 did not return an error"
    );
}
