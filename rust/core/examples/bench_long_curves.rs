//! Benchmark: the 200-point `stable` curve of a slightly bent pinned-base chain of n links,
//! O(n) bordered kernels against the dense kernels, in one run. Prints a table.
//!
//! `cargo run --release -p chainstiff-core --example bench_long_curves`

use chainstiff_core::equilibrium::{curve::force_deflection_dense, force_deflection};
use chainstiff_core::equilibrium::{CurveOptions, Follow};
use chainstiff_core::Chain;
use std::time::Instant;

fn chain(n: usize) -> Chain {
    let mut k = vec![n as f64; n];
    k[0] = 0.0;
    let q0: Vec<f64> = (0..n)
        .map(|i| 0.02 * (3.0 * i as f64 / n as f64).sin() / n as f64)
        .collect();
    Chain::new(vec![1.0 / n as f64; n], k, Some(q0)).expect("valid chain")
}

fn main() {
    let dxs: Vec<f64> = (0..200).map(|i| 0.3 * i as f64 / 199.0).collect();
    let o = CurveOptions::default();
    println!("| n | O(n) bordered [s] | per link [us] | dense [s] | max |dF| |");
    println!("|---|---|---|---|---|");
    for n in [10usize, 50, 100, 300, 1000, 10_000, 100_000] {
        let c = chain(n);
        let t = Instant::now();
        let a = force_deflection(&c, &dxs, Follow::Stable, 0.0, &o).expect("curve");
        let ta = t.elapsed().as_secs_f64();
        let (td, agree) = if n <= 300 {
            let t = Instant::now();
            let b = force_deflection_dense(&c, &dxs, Follow::Stable, 0.0, &o).expect("curve");
            let td = t.elapsed().as_secs_f64();
            let d = a
                .points
                .iter()
                .zip(&b.points)
                .fold(0.0f64, |m, (p, q)| m.max((p.f - q.f).norm()));
            (format!("{td:.3}"), format!("{d:.1e}"))
        } else {
            ("-".into(), "-".into())
        };
        println!(
            "| {n} | {ta:.4} | {:.3} | {td} | {agree} |",
            ta / n as f64 * 1e6
        );
    }
}
