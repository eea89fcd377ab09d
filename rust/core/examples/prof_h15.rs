use chainstiff_core::buckling::lanes::{self, Isa};
use chainstiff_core::buckling::lean;
use std::time::Instant;
fn chains(rows: usize, n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut s = seed | 1;
    let mut r = || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        let u = (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        10f64.powf(2.0 * u - 1.0)
    };
    let (mut l, mut k) = (Vec::new(), Vec::new());
    for row in 0..rows {
        for i in 0..n {
            l.push(r());
            k.push(if i == 0 && row % 4 == 0 { 0.0 } else { r() });
        }
    }
    (l, k)
}
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap();
    s.split_whitespace().next().unwrap().parse::<f64>().unwrap() * 1e-9
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args[1].as_str();
    let n: usize = args[2].parse().unwrap();
    let reps: usize = args[3].parse().unwrap();
    if what == "lean" {
        let (l, k) = chains(1, n, 99);
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(lean::critical_force(&l, &k).unwrap());
        }
        println!(
            "{:.2} ns/link",
            t.elapsed().as_secs_f64() / (reps * n) as f64 * 1e9
        );
        return;
    }
    let isa = match what {
        "base" => Isa::Baseline,
        "avx2" => Isa::Avx2,
        _ => Isa::Avx512,
    };
    let rows = 1_000_000;
    let (l, k) = chains(rows, n, n as u64);
    let mut out = vec![0.0; rows];
    let mut fb = 0usize;
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = cpu();
        lanes::critical_forces_with(isa, &l, &k, n, &mut out, &mut |_, s| {
            fb += 1;
            *s = f64::NAN
        });
        best = best.min(cpu() - t);
    }
    println!(
        "{:.2} ns/chain, fallbacks {}",
        best / rows as f64 * 1e9,
        fb / reps
    );
}
