use rayon::prelude::*;
use std::time::Instant;
fn main() {
    let v: Vec<u64> = (0..4).collect();
    rayon::scope(|_| {
        let t = Instant::now();
        let mut s = 0u64;
        for i in 0..3000u64 {
            s += v.par_iter().map(|x| x * i).sum::<u64>();
        }
        println!(
            "in pool: {:.2} us per region ({s})",
            t.elapsed().as_secs_f64() * 1e6 / 3000.0
        );
        let t = Instant::now();
        for i in 0..3000u64 {
            let (a, b) = rayon::join(|| i * 3, || i * 5);
            s += a + b;
        }
        println!(
            "join in pool: {:.2} us ({s})",
            t.elapsed().as_secs_f64() * 1e6 / 3000.0
        );
    });
    let t = Instant::now();
    let mut s = 0u64;
    for i in 0..3000u64 {
        s += v.par_iter().map(|x| x * i).sum::<u64>();
    }
    println!(
        "outside: {:.2} us per region ({s})",
        t.elapsed().as_secs_f64() * 1e6 / 3000.0
    );
}
