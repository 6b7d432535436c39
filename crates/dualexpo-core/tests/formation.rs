//! Eq. 1: exposure split, levels, noise statistics, saturation, seeds, thread-count independence.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use dualexpo_core::formation::*;
use dualexpo_core::rng::standard_normal;
use ndarray::{ArrayD, IxDyn};

fn field(shape: &[usize], v: f32) -> ArrayD<f32> {
    ArrayD::from_elem(IxDyn(shape), v)
}

#[test]
fn split_uses_the_longest_shutter_then_gain() {
    let cam = CameraModel::physical();
    let s = cam.split(0.0).unwrap();
    assert_eq!((s.shutter_s, s.gain, s.clamped), (5e-3, 1.0, false));
    // EV 3: e = 40 ms > t_max = 1/30 s, so g = e / t_max = 1.2 and t = t_max.
    let s = cam.split(3.0).unwrap();
    assert!((s.gain - 1.2).abs() < 1e-12 && (s.shutter_s - 1.0 / 30.0).abs() < 1e-15);
    assert!((s.shutter_s * s.gain - 0.04).abs() < 1e-15);
    let s = cam.split(20.0).unwrap();
    assert!(s.clamped && s.gain == 64.0 && (s.exposure_ev - cam.ev_bounds().1).abs() < 1e-12);
    let s = cam.split(-20.0).unwrap();
    assert!(s.clamped && s.shutter_s == 1e-5);
    let (lo, hi) = cam.ev_bounds();
    assert!(
        lo < -8.0 && hi > 8.0,
        "default bounds must not bind within +-8 EV: {lo} {hi}"
    );
    assert_eq!(cam.split(f64::NAN).unwrap_err().arg(), "exposure_ev");
}

#[test]
fn noiseless_physical_levels_by_hand() {
    let cam = CameraModel::physical();
    // Radiance 0.4 at EV 0: 800 e- of a 10 000 e- well -> 800 * 255 / 10 000 = 20.4 -> 20.
    // Radiance 1.0: 2000 e- -> 51. Radiance 9.0: 18 000 e- saturates -> 255.
    let r = ndarray::arr1(&[0.4f32, 1.0, 9.0, 0.0]).into_dyn();
    let (out, _) = capture::<u8>(
        &r.view().into_shape_with_order(IxDyn(&[2, 2])).unwrap(),
        0.0,
        &cam,
        Noise::Off,
    )
    .unwrap();
    assert_eq!(
        out.iter().cloned().collect::<Vec<_>>(),
        vec![20, 51, 255, 0]
    );
    // One more EV doubles the signal: 0.4 -> 40.8 -> 41.
    let (out, _) = capture::<u8>(
        &r.view().into_shape_with_order(IxDyn(&[2, 2])).unwrap(),
        1.0,
        &cam,
        Noise::Off,
    )
    .unwrap();
    assert_eq!(
        out.iter().cloned().collect::<Vec<_>>(),
        vec![41, 102, 255, 0]
    );
    // A black level lifts zero signal and keeps the top: 4 + 800 * 251 / 10 000 = 24.08 -> 24.
    let cam = CameraModel {
        black_level: 4.0,
        ..cam
    };
    let (out, _) = capture::<u8>(
        &r.view().into_shape_with_order(IxDyn(&[2, 2])).unwrap(),
        0.0,
        &cam,
        Noise::Off,
    )
    .unwrap();
    assert_eq!(
        out.iter().cloned().collect::<Vec<_>>(),
        vec![24, 54, 255, 4]
    );
}

#[test]
fn noiseless_paper_recipe_by_hand() {
    let cam = CameraModel::paper();
    // max = 8: mid 4, interval 4 * 7/9, bounds [8/9, 64/9]; at EV 0 (e = 1 < t_max) g = 1, t = 1.
    let r = ndarray::arr2(&[[0.0f32, 1.0, 4.5, 8.0]]).into_dyn();
    let (out, _) = capture::<u8>(&r.view(), 0.0, &cam, Noise::Off).unwrap();
    let (lo, hi) = (8.0 / 9.0, 64.0 / 9.0);
    let want: Vec<u8> = [0.0f64, 1.0, 4.5, 8.0]
        .iter()
        .map(|&p: &f64| ((p.clamp(lo, hi) - lo) / (hi - lo) * 255.0).round() as u8)
        .collect();
    assert_eq!(want, vec![0, 5, 148, 255]);
    assert_eq!(out.iter().cloned().collect::<Vec<_>>(), want);
}

fn mean_var(v: &ArrayD<u8>) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    (
        m,
        v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

#[test]
fn noise_statistics_match_the_model() {
    let cam = CameraModel::physical();
    let scale = 255.0 / 10_000.0;
    // EV 0, radiance 1: signal 2000 e-, variance 3^2 + 2000 + 2^2 e-^2; plus 1/12 of quantisation.
    let r = field(&[1000, 1000], 1.0);
    let (out, _) = capture::<u8>(&r.view(), 0.0, &cam, Noise::Seeded { seed: 3, view: 0 }).unwrap();
    let (m, v) = mean_var(&out);
    assert!((m - 2000.0 * scale).abs() < 0.01, "mean {m}");
    let want = (9.0 + 2000.0 + 4.0) * scale * scale + 1.0 / 12.0;
    assert!((v / want - 1.0).abs() < 0.02, "var {v} vs {want}");
    // EV 5: e = 160 ms -> g = 4.8, t = 1/30 s: signal 0.1 * 2000 * (1/30) / 5e-3 = 1333.3 e-.
    let r = field(&[1000, 1000], 0.1);
    let (out, split) =
        capture::<u8>(&r.view(), 5.0, &cam, Noise::Seeded { seed: 4, view: 0 }).unwrap();
    assert!((split.gain - 4.8).abs() < 1e-12);
    let s = 0.1 * 2000.0 * (1.0 / 30.0) / 5e-3;
    let (m, v) = mean_var(&out);
    assert!(
        (m - 4.8 * s * scale).abs() < 0.02,
        "mean {m} vs {}",
        4.8 * s * scale
    );
    let want = (4.8f64 * 4.8 * (9.0 + s) + 4.0) * scale * scale + 1.0 / 12.0;
    assert!((v / want - 1.0).abs() < 0.02, "var {v} vs {want}");
}

#[test]
fn levels_are_integers_within_range_and_saturation_clips() {
    let cam = CameraModel {
        bits: 12,
        ..CameraModel::physical()
    };
    let r = ArrayD::from_shape_fn(IxDyn(&[64, 64, 3]), |i| (i[0] * 64 + i[1]) as f32 / 500.0);
    let (out, _) =
        capture::<u16>(&r.view(), 2.0, &cam, Noise::Seeded { seed: 0, view: 0 }).unwrap();
    assert!(out.iter().all(|&v| v <= 4095));
    assert!(
        out.iter().filter(|&&v| v == 4095).count() > 1000,
        "bright pixels must clip at K"
    );
    let (k, _) = capture::<u16>(
        &field(&[8, 8], 1e6).view(),
        0.0,
        &cam,
        Noise::Seeded { seed: 0, view: 0 },
    )
    .unwrap();
    assert!(k.iter().all(|&v| v == 4095));
}

#[test]
fn seeds_reproduce_and_differ() {
    let cam = CameraModel::physical();
    let r = field(&[100, 120, 3], 0.7);
    let a = capture::<u8>(&r.view(), 0.0, &cam, Noise::Seeded { seed: 11, view: 0 })
        .unwrap()
        .0;
    let b = capture::<u8>(&r.view(), 0.0, &cam, Noise::Seeded { seed: 11, view: 0 })
        .unwrap()
        .0;
    let c = capture::<u8>(&r.view(), 0.0, &cam, Noise::Seeded { seed: 12, view: 0 })
        .unwrap()
        .0;
    let d = capture::<u8>(&r.view(), 0.0, &cam, Noise::Seeded { seed: 11, view: 1 })
        .unwrap()
        .0;
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_ne!(a, d);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let cam = CameraModel::physical();
    let r = ArrayD::from_shape_fn(IxDyn(&[301, 257, 3]), |i| {
        ((i[0] * 7 + i[1] * 3 + i[2]) % 97) as f32 / 40.0
    });
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let z = standard_normal(r.len(), 5, 2).unwrap();
                let img = capture::<u8>(&r.view(), 0.3, &cam, Noise::Seeded { seed: 5, view: 2 })
                    .unwrap()
                    .0;
                (z, img)
            })
    };
    let (z1, i1) = run(1);
    let (z3, i3) = run(3);
    assert_eq!(z1, z3);
    assert_eq!(i1, i3);
    // The seeded stream is exactly the one `standard_normal` returns.
    let (given, _) = capture::<u8>(&r.view(), 0.3, &cam, Noise::Given(&z1)).unwrap();
    assert_eq!(given, i1);
}

#[test]
fn stereo_pairs_share_the_exposure_and_the_paper_bounds() {
    let cam = CameraModel::paper();
    let l = ndarray::arr2(&[[1.0f32, 2.0, 3.0, 4.0]]).into_dyn();
    let r = ndarray::arr2(&[[1.0f32, 2.0, 3.0, 8.0]]).into_dyn();
    let (out, _) = capture_many::<u8>(
        &[&l.view(), &r.view()],
        0.0,
        &cam,
        &[Noise::Off, Noise::Off],
    )
    .unwrap();
    // Joint bounds from max 8: the left view's 4.0 does not map to 255.
    assert!(out[0][[0, 3]] < 255 && out[1][[0, 3]] == 255);
    let bad = ndarray::arr2(&[[1.0f32, 2.0]]).into_dyn();
    let e = capture_many::<u8>(
        &[&l.view(), &bad.view()],
        0.0,
        &cam,
        &[Noise::Off, Noise::Off],
    )
    .unwrap_err();
    assert_eq!(e.arg(), "right");
}

#[test]
fn bad_radiance_and_parameters_are_named() {
    let cam = CameraModel::physical();
    let mut r = field(&[10, 10], 1.0);
    r[[3, 4]] = f32::NAN;
    let e = capture::<u8>(&r.view(), 0.0, &cam, Noise::Off).unwrap_err();
    assert_eq!(e.arg(), "radiance");
    assert!(e.to_string().contains("flat index 34"), "{e}");
    r[[3, 4]] = -1.0;
    assert_eq!(
        capture::<u8>(&r.view(), 0.0, &cam, Noise::Off)
            .unwrap_err()
            .arg(),
        "radiance"
    );
    r[[3, 4]] = f32::INFINITY;
    assert_eq!(
        capture::<u8>(&r.view(), 0.0, &CameraModel::paper(), Noise::Off)
            .unwrap_err()
            .arg(),
        "radiance"
    );
    let four = field(&[2, 2, 4], 1.0);
    assert_eq!(
        capture::<u8>(&four.view(), 0.0, &cam, Noise::Off)
            .unwrap_err()
            .arg(),
        "radiance"
    );
    let bad = CameraModel {
        shutter_max_s: -1.0,
        ..cam
    };
    assert_eq!(bad.validate().unwrap_err().arg(), "camera.shutter_max_s");
    let bad = CameraModel { bits: 17, ..cam };
    assert_eq!(bad.validate().unwrap_err().arg(), "camera.bits");
    let z = vec![0f32; 3];
    assert_eq!(
        capture::<u8>(&field(&[2, 2], 1.0).view(), 0.0, &cam, Noise::Given(&z))
            .unwrap_err()
            .arg(),
        "noise"
    );
}

#[test]
fn a_signal_beyond_float32_saturates_with_noise_in_both_recipes() {
    // Issue 26 item 11: 3e38 at EV 0 overflows the signal; inf - inf through the clip made half the
    // pixels 0.
    let mut r = field(&[16, 16], 3e38);
    r[[0, 0]] = 0.0;
    for cam in [CameraModel::physical(), CameraModel::paper()] {
        for ev in [0.0, 8.0] {
            let (out, _) =
                capture::<u8>(&r.view(), ev, &cam, Noise::Seeded { seed: 3, view: 0 }).unwrap();
            assert!(out.iter().skip(1).all(|&v| v == 255), "{:?}", cam.recipe);
        }
    }
}

#[test]
fn non_finite_noise_and_constants_beyond_float32_are_named() {
    let cam = CameraModel::physical();
    let mut z = vec![0f32; 4];
    z[2] = f32::NAN;
    let e = capture::<u8>(&field(&[2, 2], 1.0).view(), 0.0, &cam, Noise::Given(&z)).unwrap_err();
    assert!(
        e.arg() == "noise" && e.to_string().contains("flat index 2"),
        "{e}"
    );
    for bad in [
        CameraModel {
            full_well_e: 1e39,
            ..cam
        },
        CameraModel {
            full_well_e: 1e-30,
            ..cam
        },
    ] {
        assert_eq!(bad.validate().unwrap_err().arg(), "camera.full_well_e");
    }
    let bad = CameraModel {
        sigma_pre: 1e30,
        ..cam
    };
    assert_eq!(bad.validate().unwrap_err().arg(), "camera.sigma_pre");
}

#[test]
fn ev_for_level_by_hand_in_both_recipes() {
    // Physical: 18% of 255 = 45.9 levels = 1800 e-; radiance 1.0 gives 2000 e- per unit exposure:
    // 2^EV = 0.9.
    let cam = CameraModel::physical();
    assert!((cam.ev_for_level(1.0, 0.0, 0.18).unwrap() - 0.9f64.log2()).abs() < 1e-12);
    // A black level of 5.1 (2% of 255): (45.9 - 5.1) of the 249.9 levels above black = 1632.65 e-.
    let cam = CameraModel {
        black_level: 5.1,
        ..cam
    };
    let want = (40.8 / 249.9 * 10_000.0 / 2000.0f64).log2();
    assert!((cam.ev_for_level(1.0, 0.0, 0.18).unwrap() - want).abs() < 1e-12);
    assert_eq!(cam.ev_for_level(1.0, 0.0, 0.01).unwrap_err().arg(), "level"); // below the black level
                                                                              // Paper: phi_max 9 gives the window [1, 8]; 18% of it is 2.26, reached by phi 1 at e = 2.26.
    let cam = CameraModel::paper();
    assert!((cam.ev_for_level(1.0, 9.0, 0.18).unwrap() - 2.26f64.log2()).abs() < 1e-12);
    assert_eq!(cam.ev_for_level(0.0, 9.0, 0.18).unwrap_err().arg(), "phi");
    assert_eq!(cam.ev_for_level(1.0, 9.0, 1.0).unwrap_err().arg(), "level");
    assert_eq!(
        cam.ev_for_level(1.0, f64::NAN, 0.18).unwrap_err().arg(),
        "phi_max"
    );
}
