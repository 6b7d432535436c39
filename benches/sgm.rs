//! `cargo bench --bench sgm`: dual-exposure SGM at 640x384 and 1280x384 with 128 disparities, one
//! and two exposures, 1 and 2 threads, against the portable kernel (the same code without the
//! runtime-detected AVX2 clones) run in the same process. Prints pairs/s, the ratio and each stage's
//! share. OpenCV's StereoSGBM is the reference of `benches/bench_sgm.py` (same images, same run).
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use dualexpo_core::sgm::{self, census, Exposure, Kernel, Params, Paths};
use ndarray::Array2;
use std::hint::black_box;
use std::time::Instant;

const SIZES: [(usize, usize); 2] = [(384, 640), (384, 1280)];
const DISPARITIES: usize = 128;

/// A deterministic textured pair with a disparity ramp 0..96 px across the image (xorshift noise
/// box-blurred, so that the census sees structure as on a real surface).
fn pair(h: usize, w: usize, seed: u64) -> (Array2<u32>, Array2<u32>) {
    let mut s = seed | 1;
    let ww = w + 128;
    let noise: Vec<u32> = (0..h * ww)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u32
        })
        .collect();
    let tex = Array2::from_shape_vec((h, ww), noise).unwrap();
    let tex = census::box_sum(tex.view(), 1).unwrap();
    let left = Array2::from_shape_fn((h, w), |(y, x)| tex[(y, x + 100)]);
    let right = Array2::from_shape_fn((h, w), |(y, x)| {
        let d = 96 * x / w;
        tex[(y, (x + 100 + d).min(ww - 1))]
    });
    (left, right)
}

struct Case {
    codes: Vec<(Array2<u64>, Array2<u64>)>,
    weights: Vec<Array2<f32>>,
    guide: Array2<u8>,
    bits: u32,
}

fn case(h: usize, w: usize, dual: bool) -> Case {
    let win = census::Window::new(sgm::DEFAULT_WINDOW.0, sgm::DEFAULT_WINDOW.1).unwrap();
    let n = if dual { 2 } else { 1 };
    let guide = pair(h, w, 0x2545_f491_4f6c_dd1d)
        .0
        .mapv(|v| (v / 9).min(255) as u8);
    let codes = (0..n)
        .map(|i| {
            let (l, r) = pair(h, w, 0x2545_f491_4f6c_dd1d + i);
            (
                census::census(l.view(), win).unwrap(),
                census::census(r.view(), win).unwrap(),
            )
        })
        .collect();
    let weights = if dual {
        (0..2)
            .map(|i| Array2::from_shape_fn((h, w), |(y, x)| ((x + y * i) % 7) as f32 / 6.0))
            .collect()
    } else {
        vec![]
    };
    Case {
        codes,
        weights,
        guide,
        bits: win.bits(),
    }
}

fn run(c: &Case, m: &mut sgm::Matcher) -> f32 {
    let ex: Vec<Exposure<'_>> = c
        .codes
        .iter()
        .enumerate()
        .map(|(i, (l, r))| Exposure {
            left: l.view(),
            right: r.view(),
            weight: c.weights.get(i).map(|a| a.view()),
        })
        .collect();
    m.run(&ex, c.bits, Some(c.guide.view())).unwrap().disparity[(0, 0)]
}

fn bench(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("sgm");
    g.sample_size(10);
    for (h, w) in SIZES {
        g.throughput(Throughput::Elements((h * w * DISPARITIES) as u64));
        for dual in [false, true] {
            let c = case(h, w, dual);
            let p = Params {
                disparities: DISPARITIES,
                ..Params::default()
            };
            let name = if dual {
                "dual_default"
            } else {
                "single_default"
            };
            g.bench_with_input(BenchmarkId::new(name, format!("{w}x{h}")), &(), |b, _| {
                let mut m = sgm::Matcher::new(p.clone()).unwrap();
                b.iter(|| run(black_box(&c), &mut m))
            });
        }
    }
    g.finish();
}

fn per_second(mut f: impl FnMut() -> f32) -> f64 {
    black_box(f());
    let mut n = 0u32;
    let t = Instant::now();
    while n < 3 || t.elapsed().as_secs_f64() < 2.0 {
        black_box(f());
        n += 1;
    }
    n as f64 / t.elapsed().as_secs_f64()
}

fn summary() {
    println!("\nSGM (the default settings), pairs/s with {DISPARITIES} disparities and the left-right check (ratio: against the portable kernel, same run):");
    for (h, w) in SIZES {
        for dual in [false, true] {
            let c = case(h, w, dual);
            for paths in [Paths::Four, Paths::Eight] {
                for threads in [1usize, 2] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let p = Params {
                        disparities: DISPARITIES,
                        paths,
                        ..Params::default()
                    };
                    let mut m = sgm::Matcher::new(p.clone()).unwrap();
                    let fast = pool.install(|| per_second(|| run(&c, &mut m)));
                    let portable = Params {
                        kernel: Kernel::Portable,
                        ..p.clone()
                    };
                    let mut m = sgm::Matcher::new(portable).unwrap();
                    let base = pool.install(|| per_second(|| run(&c, &mut m)));
                    println!(
                        "  {w}x{h} {} {:2} paths, {threads} thread(s): {fast:6.1} pairs/s ({:6.1} ms), portable {base:6.1}/s, ratio {:4.2}x",
                        if dual { "dual  " } else { "single" },
                        paths.count(),
                        1000.0 / fast,
                        fast / base
                    );
                }
            }
        }
    }
}

criterion_group!(benches, bench);

fn main() {
    if std::env::args().any(|a| a == "--summary-only") {
        summary();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
