//! Histogram metrics on arbitrary sizes, channels, bit depths, strides, regions and pixels.
//! The body of the cargo-fuzz target of the same name (fuzz/fuzz_targets/), also replayed on
//! seeded inputs by tests/fuzz_replay.rs, so that CI runs it on stable Rust.
use dualexpo_core::image::{Image, Roi, Sampling};
use dualexpo_core::metrics::{metrics, MetricsConfig, Thresholds};

fn cfg(d: &[u8]) -> MetricsConfig {
    let roi = (d[5] & 1 == 1).then(|| Roi {
        y: (d[6] % 9) as usize,
        x: (d[7] % 9) as usize,
        height: (d[8] % 40) as usize,
        width: (d[9] % 40) as usize,
    });
    MetricsConfig {
        bits: (d[3] & 0x80 == 0).then_some((d[3] % 20) as u32),
        sampling: Sampling {
            roi,
            stride: (d[4] % 6) as usize,
        },
        thresholds: Thresholds {
            low: d[10] as f64 / 200.0,
            high: d[11] as f64 / 200.0,
        },
    }
}

/// Returns whether `data` reached the assertions (the u8 or the u16 image was measured).
pub fn run(data: &[u8]) -> bool {
    if data.len() < 12 {
        return false;
    }
    let mut reached = false;
    let (h, w) = ((data[0] % 41) as usize, (data[1] % 41) as usize);
    let c = [1usize, 3, 2][(data[2] % 3) as usize];
    let cfg = cfg(data);
    let px = &data[12..];
    let get = |i: usize| if px.is_empty() { 0 } else { px[i % px.len()] };
    let a8 = ndarray::Array3::from_shape_fn((h, w, c), |(y, x, k)| get((y * w + x) * c + k));
    if let Ok(img) = Image::hwc(a8.view()) {
        if let Ok(m) = metrics(&img, &cfg) {
            assert!(
                (-1.0..=1.0).contains(&m.skewness) && (0.0..=1.0).contains(&m.low_ratio) && m.n > 0
            );
            reached = true;
        }
    }
    let a16 = ndarray::Array3::from_shape_fn((h, w, c), |(y, x, k)| {
        let i = (y * w + x) * c + k;
        (get(2 * i) as u16) << 8 | get(2 * i + 1) as u16
    });
    if let Ok(img) = Image::hwc(a16.view()) {
        if let Ok(m) = metrics(&img, &cfg) {
            assert!((0.0..=1.0).contains(&m.high_ratio) && m.mean.is_finite());
            reached = true;
        }
    }
    reached
}
