//! Paper Eq. 2-3 on hand-computed histograms.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use dualexpo_core::image::{luma, Image, Roi, Sampling};
use dualexpo_core::metrics::{
    clamp_thresholds, histogram, metrics, metrics_from_histogram, MetricsConfig, Thresholds,
};
use dualexpo_core::Error;
use ndarray::{arr2, Array2, Array3, ShapeBuilder};

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-12, "{a} != {b}");
}

#[test]
fn thresholds_are_floors_of_the_paper_fractions() {
    let t = Thresholds::default();
    assert_eq!(clamp_thresholds(255, &t), (12, 242)); // floor(12.75), floor(242.25)
    assert_eq!(clamp_thresholds(1023, &t), (51, 971)); // floor(51.15), floor(971.85)
    assert_eq!(clamp_thresholds(65535, &t), (3276, 62258));
}

#[test]
fn skewness_and_ratios_of_four_pixels() {
    // Levels 0, 0, 255, 128 of an 8-bit image: u = -1, -1, 1, 0.5/127.5.
    let img = arr2(&[[0u8, 0], [255, 128]]);
    let m = metrics(&Image::gray(img.view()).unwrap(), &MetricsConfig::default()).unwrap();
    let u = 0.5f64 / 127.5;
    close(m.skewness, (-1.0 - 1.0 + 1.0 + u * u * u) / 4.0);
    close(m.low_ratio, 0.5);
    close(m.high_ratio, 0.25);
    close(m.mean, (255.0 + 128.0) / (4.0 * 255.0));
    assert_eq!(m.n, 4);
}

#[test]
fn thresholds_are_inclusive_at_their_levels() {
    // 10-bit levels in u16: T_low = 51 and T_high = 971 count, 52 and 970 do not.
    let img = arr2(&[[51u16, 52, 971, 970]]);
    let cfg = MetricsConfig {
        bits: Some(10),
        ..Default::default()
    };
    let m = metrics(&Image::gray(img.view()).unwrap(), &cfg).unwrap();
    close(m.low_ratio, 0.25);
    close(m.high_ratio, 0.25);
    let h = histogram(
        &Image::gray(img.view()).unwrap(),
        Some(10),
        &Sampling::default(),
    )
    .unwrap();
    assert_eq!(h.len(), 1024);
    assert_eq!(
        (h[51], h[52], h[970], h[971], h.iter().sum::<u64>()),
        (1, 1, 1, 1, 4)
    );
}

#[test]
fn symmetric_histogram_has_zero_skewness() {
    let mut h = vec![0u64; 256];
    h[10] = 7;
    h[245] = 7;
    h[100] = 3;
    h[155] = 3;
    let m = metrics_from_histogram(&h, &Thresholds::default()).unwrap();
    close(m.skewness, 0.0);
    close(m.low_ratio, 0.35);
    close(m.high_ratio, 0.35);
}

#[test]
fn all_dark_and_all_bright() {
    let dark = Array2::<u8>::zeros((37, 53));
    let m = metrics(
        &Image::gray(dark.view()).unwrap(),
        &MetricsConfig::default(),
    )
    .unwrap();
    close(m.skewness, -1.0);
    close(m.low_ratio, 1.0);
    close(m.high_ratio, 0.0);
    let bright = Array2::<u8>::from_elem((300, 301), 255);
    let m = metrics(
        &Image::gray(bright.view()).unwrap(),
        &MetricsConfig::default(),
    )
    .unwrap();
    close(m.skewness, 1.0);
    close(m.high_ratio, 1.0);
    assert_eq!(m.n, 300 * 301);
}

#[test]
fn rgb_is_reduced_to_rec709_luminance() {
    assert_eq!(luma(255, 0, 0), 54);
    assert_eq!(luma(0, 255, 0), 182);
    assert_eq!(luma(0, 0, 255), 19);
    assert_eq!(luma(255, 255, 255), 255);
    assert_eq!(luma(0, 0, 0), 0);
    assert_eq!(luma(65535, 65535, 65535), 65535);
    let mut img = Array3::<u8>::zeros((1, 3, 3));
    img[[0, 0, 0]] = 255;
    img[[0, 1, 1]] = 255;
    img[[0, 2, 2]] = 255;
    let h = histogram(&Image::hwc(img.view()).unwrap(), None, &Sampling::default()).unwrap();
    assert_eq!((h[54], h[182], h[19], h.iter().sum::<u64>()), (1, 1, 1, 3));
}

#[test]
fn roi_and_stride_select_pixels() {
    let img = Array2::from_shape_fn((4, 4), |(y, x)| (y * 4 + x) as u8);
    let roi = Sampling {
        roi: Some(Roi {
            y: 1,
            x: 1,
            height: 2,
            width: 2,
        }),
        stride: 1,
    };
    let h = histogram(&Image::gray(img.view()).unwrap(), None, &roi).unwrap();
    let hit: Vec<usize> = (0..256).filter(|&j| h[j] > 0).collect();
    assert_eq!(hit, vec![5, 6, 9, 10]);
    let strided = Sampling {
        roi: None,
        stride: 2,
    };
    let h = histogram(&Image::gray(img.view()).unwrap(), None, &strided).unwrap();
    let hit: Vec<usize> = (0..256).filter(|&j| h[j] > 0).collect();
    assert_eq!(hit, vec![0, 2, 8, 10]);
    let both = Sampling {
        roi: Some(Roi {
            y: 1,
            x: 0,
            height: 3,
            width: 4,
        }),
        stride: 2,
    };
    let h = histogram(&Image::gray(img.view()).unwrap(), None, &both).unwrap();
    let hit: Vec<usize> = (0..256).filter(|&j| h[j] > 0).collect();
    assert_eq!(hit, vec![4, 6, 12, 14]);
}

#[test]
fn strided_views_match_contiguous_copies() {
    // A Fortran-order image and a transposed view take the slow path; the counts must not change.
    let big = Array2::from_shape_fn((611, 333), |(y, x)| ((y * 7 + x * 13) % 256) as u8);
    let f = Array2::from_shape_fn((611, 333).f(), |(y, x)| big[[y, x]]);
    let c = histogram(
        &Image::gray(big.view()).unwrap(),
        None,
        &Sampling::default(),
    )
    .unwrap();
    let fo = histogram(&Image::gray(f.view()).unwrap(), None, &Sampling::default()).unwrap();
    assert_eq!(c, fo);
    let t = big.t();
    let tc = t.to_owned();
    let s = Sampling {
        roi: None,
        stride: 3,
    };
    assert_eq!(
        histogram(&Image::gray(t).unwrap(), None, &s).unwrap(),
        histogram(&Image::gray(tc.view()).unwrap(), None, &s).unwrap()
    );
}

#[test]
fn large_images_count_every_pixel_in_parallel() {
    let img = Array2::from_shape_fn((928, 1440), |(y, x)| ((y ^ x) & 0xff) as u8);
    let h = histogram(
        &Image::gray(img.view()).unwrap(),
        None,
        &Sampling::default(),
    )
    .unwrap();
    let mut want = vec![0u64; 256];
    img.iter().for_each(|&v| want[v as usize] += 1);
    assert_eq!(h, want);
}

#[test]
fn bad_inputs_name_their_argument() {
    let img = arr2(&[[0u8, 200]]);
    let e = histogram(
        &Image::gray(img.view()).unwrap(),
        Some(4),
        &Sampling::default(),
    )
    .unwrap_err();
    assert_eq!(e.arg(), "img");
    assert!(e.to_string().contains("K = 15"), "{e}");
    let e = histogram(
        &Image::gray(img.view()).unwrap(),
        Some(9),
        &Sampling::default(),
    )
    .unwrap_err();
    assert_eq!(e.arg(), "bits");
    let e = histogram(
        &Image::gray(img.view()).unwrap(),
        None,
        &Sampling {
            roi: None,
            stride: 0,
        },
    )
    .unwrap_err();
    assert_eq!(e.arg(), "stride");
    let roi = Sampling {
        roi: Some(Roi {
            y: 0,
            x: 1,
            height: 1,
            width: 2,
        }),
        stride: 1,
    };
    assert_eq!(
        histogram(&Image::gray(img.view()).unwrap(), None, &roi)
            .unwrap_err()
            .arg(),
        "roi"
    );
    let empty = Array2::<u8>::zeros((0, 4));
    assert!(matches!(
        Image::gray(empty.view()),
        Err(Error::Shape { .. })
    ));
    let two = Array3::<u8>::zeros((2, 2, 2));
    assert!(matches!(Image::hwc(two.view()), Err(Error::Shape { .. })));
    assert_eq!(
        metrics_from_histogram(&[0u64; 256], &Thresholds::default())
            .unwrap_err()
            .arg(),
        "histogram"
    );
    assert_eq!(
        metrics_from_histogram(&[1u64; 100], &Thresholds::default())
            .unwrap_err()
            .arg(),
        "histogram"
    );
    let bad = Thresholds {
        low: 0.6,
        high: 0.5,
    };
    assert_eq!(
        metrics_from_histogram(&[1u64; 256], &bad)
            .unwrap_err()
            .arg(),
        "low_threshold"
    );
}

mod moments_path {
    //! `metrics` runs on exact integer moments, `metrics_from_histogram` on counts: the same bits.
    use super::*;
    use proptest::prelude::*;

    fn both<T: dualexpo_core::image::Pixel>(img: &Image<T>, cfg: &MetricsConfig) {
        let direct = metrics(img, cfg).unwrap();
        let via = metrics_from_histogram(
            &histogram(img, cfg.bits, &cfg.sampling).unwrap(),
            &cfg.thresholds,
        )
        .unwrap();
        assert_eq!(direct, via, "moments and histogram disagree");
    }

    #[test]
    fn whole_row_bands_agree_in_every_memory_layout() {
        // Large enough for the parallel bands; C order (one pass per band), a column crop (rows
        // apart in memory: row by row), a row crop of a C-order image (contiguous again), RGB.
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let big = Array2::from_shape_fn((517, 611), |_| (next() % 256) as u8);
        let cfg = MetricsConfig::default();
        both(&Image::gray(big.view()).unwrap(), &cfg);
        both(
            &Image::gray(big.slice(ndarray::s![.., 3..600])).unwrap(),
            &cfg,
        );
        both(
            &Image::gray(big.slice(ndarray::s![5..500, ..])).unwrap(),
            &cfg,
        );
        let crop = big.slice(ndarray::s![5..500, ..]).to_owned();
        assert_eq!(
            metrics(
                &Image::gray(big.slice(ndarray::s![5..500, ..])).unwrap(),
                &cfg
            )
            .unwrap(),
            metrics(&Image::gray(crop.view()).unwrap(), &cfg).unwrap()
        );
        let rgb = Array3::from_shape_fn((233, 301, 3), |_| (next() % 256) as u8);
        both(&Image::hwc(rgb.view()).unwrap(), &cfg);
        both(
            &Image::hwc(rgb.slice(ndarray::s![.., 1..300, ..])).unwrap(),
            &cfg,
        );
    }

    #[test]
    fn constant_and_clipped_images_agree() {
        for v in [0u8, 1, 12, 13, 127, 128, 242, 255] {
            let a = Array2::from_elem((37, 301), v);
            both(&Image::gray(a.view()).unwrap(), &MetricsConfig::default());
        }
        // Blocks of 1024 all at 255 and all at 0: the widest i32 sums of the kernel (127^3 x 1024
        // and -128^3 x 1024 = i32::MIN), and rows of 1024 + 1 and 3 x 1024 - 1.
        for w in [1024usize, 1025, 3071] {
            let a = Array2::from_elem((4, w), 255u8);
            let m = metrics(&Image::gray(a.view()).unwrap(), &MetricsConfig::default()).unwrap();
            assert_eq!(
                (m.skewness, m.high_ratio, m.mean, m.n),
                (1.0, 1.0, 1.0, 4 * w as u64)
            );
            let a = Array2::from_elem((4, w), 0u8);
            let m = metrics(&Image::gray(a.view()).unwrap(), &MetricsConfig::default()).unwrap();
            assert_eq!(
                (m.skewness, m.low_ratio, m.mean, m.n),
                (-1.0, 1.0, 0.0, 4 * w as u64)
            );
            both(&Image::gray(a.view()).unwrap(), &MetricsConfig::default());
        }
    }

    #[test]
    fn a_level_above_k_is_refused() {
        let a = arr2(&[[3u8, 200]]);
        let cfg = MetricsConfig {
            bits: Some(7),
            ..Default::default()
        };
        let e = metrics(&Image::gray(a.view()).unwrap(), &cfg)
            .err()
            .unwrap();
        assert_eq!(e.arg(), "img");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]
        #[test]
        fn gray_u8_any_sampling(h in 1usize..40, w in 1usize..2600, seed in any::<u64>(), stride in 1usize..4,
                                roi in any::<bool>(), lo in 0.0f64..0.5, hi in 0.5f64..1.0, bits in 1u32..9) {
            let mut s = seed | 1;
            let k = (1u32 << bits) - 1;
            let a = Array2::from_shape_fn((h, w), |_| {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                // Runs of extremes as well as spread levels.
                match s % 4 { 0 => 0u8, 1 => k as u8, _ => ((s >> 8) % (k as u64 + 1)) as u8 }
            });
            let roi = if roi && h > 2 && w > 2 { Some(Roi { y: 1, x: 1, height: h - 2, width: w - 2 }) } else { None };
            let lo = lo.min(hi - 1e-3);
            let cfg = MetricsConfig {
                bits: Some(bits),
                sampling: Sampling { roi, stride },
                thresholds: Thresholds { low: lo, high: hi },
            };
            both(&Image::gray(a.view()).unwrap(), &cfg);
            // A transposed (non-contiguous) view of the same pixels.
            let t = a.t().to_owned();
            both(&Image::gray(t.t()).unwrap(), &cfg);
        }

        #[test]
        fn rgb_and_u16(h in 1usize..20, w in 1usize..300, seed in any::<u64>(), stride in 1usize..3) {
            let mut s = seed | 1;
            let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
            let rgb = Array3::from_shape_fn((h, w, 3), |_| (next() % 256) as u8);
            let cfg = MetricsConfig { sampling: Sampling { roi: None, stride }, ..Default::default() };
            both(&Image::hwc(rgb.view()).unwrap(), &cfg);
            let g16 = Array2::from_shape_fn((h, w), |_| (next() % 65536) as u16);
            both(&Image::gray(g16.view()).unwrap(), &cfg);
            let c12 = MetricsConfig { bits: Some(12), ..cfg };
            let g12 = Array2::from_shape_fn((h, w), |_| (next() % 4096) as u16);
            both(&Image::gray(g12.view()).unwrap(), &c12);
        }
    }
}

/// Counters of 2^33 + 16 pixels (a stride-0 view: no memory behind it) do not wrap at 2^32.
#[test]
fn counts_beyond_u32_do_not_wrap() {
    let one = ndarray::Array2::from_elem((1, 1), 100u8);
    let n = (1usize << 33) + 16;
    let view = one.broadcast((1, n)).unwrap();
    let h = histogram(&Image::gray(view).unwrap(), None, &Sampling::default()).unwrap();
    assert_eq!(h.iter().sum::<u64>(), n as u64);
    assert_eq!(h[100], n as u64);
}
