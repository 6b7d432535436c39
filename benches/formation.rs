//! `cargo bench --bench formation`: one capture (Eq. 1, physical recipe, seeded noise) of an RGB
//! radiance map at 1440x928 and 1280x384, against a plain serial loop of the same model (one
//! generator, one thread) run in the same process. Prints ms/frame and the ratio.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use dualexpo_core::formation::{capture, CameraModel, Noise};
use ndarray::{ArrayD, IxDyn};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;
use std::time::Instant;

const SIZES: [(usize, usize); 2] = [(928, 1440), (384, 1280)];

fn radiance(h: usize, w: usize) -> ArrayD<f32> {
    ArrayD::from_shape_fn(IxDyn(&[h, w, 3]), |i| {
        ((i[0] * 31 + i[1] * 17 + i[2] * 7) % 1000) as f32 / 250.0
    })
}

fn ours(r: &ArrayD<f32>, cam: &CameraModel) -> u8 {
    let (img, _) = capture::<u8>(&r.view(), 0.5, cam, Noise::Seeded { seed: 1, view: 0 }).unwrap();
    img[[0, 0, 0]]
}

/// The model written as a plain loop: one generator, one thread.
fn plain(r: &ArrayD<f32>, cam: &CameraModel) -> u8 {
    let s = cam.split(0.5).unwrap();
    let (g, a) = (
        s.gain as f32,
        (cam.electrons_per_unit * s.shutter_s / cam.exposure_ref_s) as f32,
    );
    let k = cam.max_level() as f32;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let out: Vec<u8> = r
        .iter()
        .map(|&p| {
            let sig = a * p;
            let sd = (g * g * (cam.sigma_pre as f32).powi(2)
                + (cam.sigma_post as f32).powi(2)
                + g * g * sig)
                .sqrt();
            let z: f32 = StandardNormal.sample(&mut rng);
            let x = (g * sig + sd * z).clamp(0.0, cam.full_well_e as f32);
            (x * k / cam.full_well_e as f32).round().clamp(0.0, k) as u8
        })
        .collect();
    out[0]
}

fn bench(c: &mut Criterion) {
    let cam = CameraModel::physical();
    let mut g = c.benchmark_group("capture_rgb");
    g.sample_size(20);
    for (h, w) in SIZES {
        let r = radiance(h, w);
        g.throughput(Throughput::Elements((h * w) as u64));
        g.bench_with_input(
            BenchmarkId::new("dualexpo", format!("{w}x{h}")),
            &(),
            |b, _| b.iter(|| ours(black_box(&r), &cam)),
        );
        g.bench_with_input(
            BenchmarkId::new("plain_serial", format!("{w}x{h}")),
            &(),
            |b, _| b.iter(|| plain(black_box(&r), &cam)),
        );
    }
    g.finish();
}

fn ms(mut f: impl FnMut() -> u8) -> f64 {
    let mut n = 0u32;
    let t = Instant::now();
    while t.elapsed().as_secs_f64() < 1.0 || n < 5 {
        black_box(f());
        n += 1;
    }
    1e3 * t.elapsed().as_secs_f64() / n as f64
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    let cam = CameraModel::physical();
    println!("\ncapture of an RGB frame, ms (ratio against the plain serial loop in this run):");
    for (h, w) in SIZES {
        let r = radiance(h, w);
        let (fast, base) = (ms(|| ours(&r, &cam)), ms(|| plain(&r, &cam)));
        println!(
            "  {w}x{h}x3: dualexpo {fast:6.2} ms, plain {base:6.2} ms, ratio {:4.1}x",
            base / fast
        );
    }
}
