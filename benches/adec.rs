//! `cargo bench --bench adec`: the ADEC two-frame step (metrics of both frames + Algorithm 1) at the
//! paper's camera resolution (1440x928) and the CARLA rig's (1280x384), against a plain serial
//! histogram (one table, one thread) run in the same process. Prints steps/s and the ratio.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use dualexpo_core::control::{adec_step, AdecParams, Metrics};
use dualexpo_core::image::{Image, Sampling};
use dualexpo_core::metrics::{metrics, metrics_from_histogram, MetricsConfig, Thresholds};
use ndarray::Array2;
use std::hint::black_box;
use std::time::Instant;

const SIZES: [(usize, usize); 2] = [(928, 1440), (384, 1280)];

fn frames(h: usize, w: usize) -> (Array2<u8>, Array2<u8>) {
    // A deterministic xorshift texture; the second frame is brighter, as under a longer exposure.
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let a = Array2::from_shape_simple_fn((h, w), || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 56) as u8
    });
    let b = a.mapv(|v| v.saturating_add(60));
    (a, b)
}

fn ours(a: &Array2<u8>, b: &Array2<u8>, cfg: &MetricsConfig) -> f64 {
    let m1 = metrics(&Image::Gray(a.view()), cfg).unwrap();
    let m2 = metrics(&Image::Gray(b.view()), cfg).unwrap();
    adec_step(0.0, 0.0, &m1, &m2, &AdecParams::default())
        .unwrap()
        .e1
}

/// The textbook loop: one histogram table, one thread.
fn plain_metrics(a: &Array2<u8>) -> Metrics {
    let mut h = vec![0u64; 256];
    for &v in a.iter() {
        h[v as usize] += 1;
    }
    metrics_from_histogram(&h, &Thresholds::default()).unwrap()
}

fn plain(a: &Array2<u8>, b: &Array2<u8>) -> f64 {
    adec_step(
        0.0,
        0.0,
        &plain_metrics(a),
        &plain_metrics(b),
        &AdecParams::default(),
    )
    .unwrap()
    .e1
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("adec_two_frame_step");
    for (h, w) in SIZES {
        let (a, b) = frames(h, w);
        g.throughput(Throughput::Elements((2 * h * w) as u64));
        for stride in [1usize, 2] {
            let cfg = MetricsConfig {
                sampling: Sampling { roi: None, stride },
                ..Default::default()
            };
            g.bench_with_input(
                BenchmarkId::new(format!("dualexpo_stride{stride}"), format!("{w}x{h}")),
                &(),
                |bn, _| bn.iter(|| ours(black_box(&a), black_box(&b), &cfg)),
            );
        }
        g.bench_with_input(
            BenchmarkId::new("plain_serial", format!("{w}x{h}")),
            &(),
            |bn, _| bn.iter(|| plain(black_box(&a), black_box(&b))),
        );
        let c255 = Array2::from_elem((h, w), 255u8);
        g.bench_with_input(
            BenchmarkId::new("dualexpo_constant_frames", format!("{w}x{h}")),
            &(),
            |bn, _| {
                bn.iter(|| {
                    ours(
                        black_box(&c255),
                        black_box(&c255),
                        &MetricsConfig::default(),
                    )
                })
            },
        );
    }
    g.finish();
}

fn per_second(mut f: impl FnMut() -> f64) -> f64 {
    let mut n = 0u32;
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < 1.0 {
        black_box(f());
        n += 1;
    }
    n as f64 / t.elapsed().as_secs_f64()
}

fn summary() {
    println!(
        "\nADEC two-frame step, steps/s (ratio against the plain serial histogram in this run):"
    );
    for (h, w) in SIZES {
        let (a, b) = frames(h, w);
        let base = per_second(|| plain(&a, &b));
        for stride in [1usize, 2] {
            let cfg = MetricsConfig {
                sampling: Sampling { roi: None, stride },
                ..Default::default()
            };
            let fast = per_second(|| ours(&a, &b, &cfg));
            println!("  {w}x{h} stride {stride}: dualexpo {fast:8.0}/s, plain {base:6.0}/s, ratio {:5.1}x", fast / base);
        }
        let c255 = Array2::from_elem((h, w), 255u8);
        let cfg = MetricsConfig::default();
        println!(
            "  {w}x{h} constant frames: dualexpo {:8.0}/s",
            per_second(|| ours(&c255, &c255, &cfg))
        );
    }
    println!("  threads: {}", rayon::current_num_threads());
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
