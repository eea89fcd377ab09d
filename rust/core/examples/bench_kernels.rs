//! Timings of the lanes kernel and the lean sweep against the banded solver's own iteration,
//! in one run (release): `cargo run --release --example bench_kernels -p chainstiff-core`.
//! Each time is the minimum of several runs, one thread.

use std::time::Instant;

use chainstiff_core::buckling::banded::Banded;
use chainstiff_core::buckling::lanes::{self, Isa};
use chainstiff_core::buckling::lean;
use chainstiff_core::chain::validate;

fn chains(rows: usize, n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut s = seed | 1;
    let mut r = || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        let u = (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        10f64.powf(2.0 * u - 1.0)
    };
    let (mut l, mut k) = (Vec::with_capacity(rows * n), Vec::with_capacity(rows * n));
    for row in 0..rows {
        for i in 0..n {
            l.push(r());
            k.push(if i == 0 && row % 4 == 0 { 0.0 } else { r() });
        }
    }
    (l, k)
}

/// CPU time of this thread (s), from `/proc/thread-self/schedstat` (time on a CPU, ns), so
/// that a shared machine's other load does not count; wall time where it is unavailable.
fn cpu_now() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

/// Minimum over `reps` runs of the thread's CPU time (wall time without schedstat).
fn best(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let (t, c) = (Instant::now(), cpu_now());
            f();
            match (c, cpu_now()) {
                (Some(a), Some(b)) => b - a,
                _ => t.elapsed().as_secs_f64(),
            }
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let rows = 1_000_000;
    println!("one thread, CPU ns per chain (minimum of 5 runs)");
    println!(
        "{:>3} {:>10} {:>10} {:>10} {:>10}",
        "n", "banded", "baseline", "avx2", "avx512"
    );
    for n in [4usize, 10, 16] {
        let (l, k) = chains(rows, n, n as u64);
        let mut out = vec![0.0; rows];
        let mut ws = Banded::new();
        let tb = best(3, || {
            for r in 0..rows {
                let (lr, kr) = (&l[r * n..(r + 1) * n], &k[r * n..(r + 1) * n]);
                out[r] = validate(lr, kr)
                    .and_then(|_| ws.loads(lr, kr, 1))
                    .map(|v| v[0])
                    .unwrap_or(f64::NAN);
            }
        });
        let mut line = format!("{n:>3} {:>10.1}", tb / rows as f64 * 1e9);
        for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512] {
            if !isa.available() {
                line += &format!(" {:>10}", "-");
                continue;
            }
            let t = best(5, || {
                lanes::critical_forces_with(isa, &l, &k, n, &mut out, &mut |_, s| *s = f64::NAN)
            });
            line += &format!(" {:>10.1}", t / rows as f64 * 1e9);
        }
        println!("{line}");
    }
    // one small chain at a time (what a single `critical_force` call costs in the core)
    let (l4, k4) = ([1.0; 4], [1.0; 4]);
    let reps = 200_000;
    let t_old = best(5, || {
        for _ in 0..reps {
            std::hint::black_box(
                Banded::new()
                    .loads(std::hint::black_box(&l4), &k4, 1)
                    .unwrap(),
            );
        }
    });
    let t_new = best(5, || {
        for _ in 0..reps {
            std::hint::black_box(
                Banded::new()
                    .critical_force(std::hint::black_box(&l4), &k4)
                    .unwrap(),
            );
        }
    });
    println!(
        "single n = 4 chain, CPU ns per call: banded iteration {:.1}, critical_force now {:.1}",
        t_old / reps as f64 * 1e9,
        t_new / reps as f64 * 1e9
    );
    let n = 1_000_000;
    let (l, k) = chains(1, n, 99);
    let tb = best(3, || {
        std::hint::black_box(Banded::new().loads(&l, &k, 1).unwrap());
    });
    let tl = best(5, || {
        std::hint::black_box(lean::critical_force(&l, &k).unwrap());
    });
    let tv = best(5, || {
        std::hint::black_box(validate(std::hint::black_box(&l), &k)).unwrap();
    });
    println!(
        "n = 10^6, CPU ns per link: banded {:.1}, lean {:.1}, validate {:.1}",
        tb / n as f64 * 1e9,
        tl / n as f64 * 1e9,
        tv / n as f64 * 1e9
    );
}
