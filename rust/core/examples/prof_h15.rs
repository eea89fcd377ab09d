use chainstiff_core::buckling::lanes::{self, Isa};
use chainstiff_core::buckling::lean;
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
/// xorshift64*: deterministic test data without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn log_uniform(&mut self, decades: f64) -> f64 {
        10f64.powf(decades * (self.next() - 0.5))
    }
    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f64) as usize).min(n - 1)
    }
}

/// `rows` chains of `n` links spread over `decades` (lengths and stiffnesses each), with
/// every fourth base passive, some passive interior joints, some mechanisms, some
/// near-mechanisms and some uniform chains.
fn chains2(rows: usize, n: usize, decades: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let (mut l, mut k) = (Vec::new(), Vec::new());
    for r in 0..rows {
        let (ul, uk) = (rng.log_uniform(decades), rng.log_uniform(decades));
        let uniform = r % 11 == 5;
        let (l0, k0) = (l.len(), k.len());
        for _ in 0..n {
            l.push(if uniform {
                ul
            } else {
                rng.log_uniform(decades)
            });
            k.push(if uniform {
                uk
            } else {
                rng.log_uniform(decades)
            });
        }
        let row = &mut k[k0..];
        if r % 4 == 0 {
            row[0] = 0.0;
        }
        if r % 7 == 3 {
            row[rng.below(n)] = 0.0;
        }
        if r % 13 == 6 {
            let kmax = row.iter().fold(0.0f64, |a, &v| a.max(v));
            row[rng.below(n)] = 1e-9 * kmax;
        }
        let _ = l0;
    }
    (l, k)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args[1] == "leanstat" {
        let dec: f64 = args[2].parse().unwrap();
        for (i, &n) in [17usize, 18, 25, 40, 64, 200, 1000, 5000]
            .iter()
            .enumerate()
        {
            let rows = if n <= 200 { 60 } else { 6 };
            let (l, k) = chains2(rows, n, dec, 300 + i as u64);
            let (mut tot, mut none) = (0, 0);
            for r in 0..rows {
                let (lr, kr) = (&l[r * n..(r + 1) * n], &k[r * n..(r + 1) * n]);
                if chainstiff_core::chain::validate(lr, kr).is_err()
                    || kr.iter().filter(|&&v| v == 0.0).count() >= 2
                {
                    continue;
                }
                tot += 1;
                if std::env::var("ROW")
                    .map(|v| v == format!("{n}:{r}"))
                    .unwrap_or(false)
                {
                    std::env::set_var("LEANDBG", "1");
                } else {
                    std::env::remove_var("LEANDBG");
                }
                if lean::critical_force(lr, kr).unwrap().is_none() {
                    none += 1;
                    if none <= 2 {
                        print!(" [{n}:{r}]");
                    }
                }
            }
            println!(" n={n} none {none}/{tot}");
        }
        return;
    }
    let args: Vec<String> = std::env::args().collect();
    let what = args[1].as_str();
    let n: usize = args[2].parse().unwrap();
    let reps: usize = args[3].parse().unwrap();
    if what == "lean" {
        let (l, k) = chains(1, n, 99);
        let mut best = f64::INFINITY;
        for _ in 0..reps {
            let t = cpu();
            std::hint::black_box(lean::critical_force(&l, &k).unwrap());
            best = best.min(cpu() - t);
        }
        println!("{:.2} ns/link", best / n as f64 * 1e9);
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
