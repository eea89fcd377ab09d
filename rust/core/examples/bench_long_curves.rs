//! Benchmark: 200-point `stable` curves of long pinned-base chains (`k = EI / h`, the
//! discretised pinned column), on the O(n) bordered kernels (the public path) and on the
//! dense kernels (`force_deflection_dense`) in the same run where the dense path still
//! finishes. Two chains: slightly bent (a smooth curve, no event), and straight (the elastica:
//! it bifurcates at dx = 0). Prints a table: best of three runs, time per link.
//!
//! `cargo run --release -p chainstiff-core --example bench_long_curves`

use chainstiff_core::equilibrium::{curve::force_deflection_dense, force_deflection};
use chainstiff_core::equilibrium::{curve::Curve, CurveOptions, Follow};
use chainstiff_core::Chain;
use std::time::Instant;

fn chain(n: usize, bent: bool) -> Chain {
    let mut k = vec![n as f64; n];
    k[0] = 0.0;
    let q0 = bent.then(|| {
        (0..n)
            .map(|i| 0.02 * (3.0 * i as f64 / n as f64).sin() / n as f64)
            .collect()
    });
    Chain::new(vec![1.0 / n as f64; n], k, q0).expect("valid chain")
}

/// Best wall time of `reps` runs and the last result.
fn best(reps: usize, run: impl Fn() -> Curve) -> (f64, Curve) {
    let mut out = None;
    let mut t_best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        let c = run();
        t_best = t_best.min(t.elapsed().as_secs_f64());
        out = Some(c);
    }
    (t_best, out.expect("at least one run"))
}

fn main() {
    let o = CurveOptions::default();
    println!(
        "| chain | n | O(n) [s] | per link and point [ns] | dense [s] | max |dF| O(n) vs dense |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, bent, dmax) in [("bent", true, 0.3), ("straight", false, 0.8)] {
        let dxs: Vec<f64> = (0..200).map(|i| dmax * i as f64 / 199.0).collect();
        for n in [10usize, 100, 300, 1000, 10_000, 100_000] {
            let c = chain(n, bent);
            let reps = if n >= 100_000 { 1 } else { 3 };
            let curve = || force_deflection(&c, &dxs, Follow::Stable, 0.0, &o).expect("curve");
            let (ta, a) = best(reps, curve);
            let (td, agree) = if n <= 300 {
                let dense =
                    || force_deflection_dense(&c, &dxs, Follow::Stable, 0.0, &o).expect("curve");
                let (td, b) = best(1, dense);
                let d = a
                    .points
                    .iter()
                    .zip(&b.points)
                    .fold(0.0f64, |m, (p, q)| m.max((p.force - q.force).norm()));
                (format!("{td:.3}"), format!("{d:.1e}"))
            } else {
                ("-".into(), "-".into())
            };
            let per = ta / (n * dxs.len()) as f64 * 1e9;
            println!("| {name} | {n} | {ta:.4} | {per:.0} | {td} | {agree} |");
        }
    }
}
