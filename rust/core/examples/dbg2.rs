use chainstiff_core::buckling::*;
use chainstiff_core::Chain;
fn main() {
    let n: usize = std::env::args().nth(1).unwrap().parse().unwrap();
    let nf = n as f64;
    let c = Chain::uniform(n, 1.0 / nf, nf, true).unwrap();
    let t = std::time::Instant::now();
    let p = critical_force(&c, Method::Banded).unwrap();
    let exact = 4.0 * nf * nf * (std::f64::consts::PI / (2.0 * nf)).sin().powi(2);
    println!(
        "{p:.17e} {exact:.17e} rel {:e} {:?}",
        (p - exact) / exact,
        t.elapsed()
    );
}
