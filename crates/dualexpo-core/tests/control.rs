//! Algorithm 1 branch by branch, the stateful controller, and the baselines.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use dualexpo_core::control::*;
use dualexpo_core::image::Image;
use dualexpo_core::metrics::{metrics, MetricsConfig};
use ndarray::Array2;
use proptest::prelude::*;

fn m(s: f64, l: f64, h: f64) -> Metrics {
    Metrics {
        skewness: s,
        low_ratio: l,
        high_ratio: h,
        mean: 0.5,
        n: 100,
    }
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-12, "{a} != {b}");
}

#[test]
fn diverge_when_first_frame_is_brighter() {
    let s = adec_step(
        1.0,
        0.0,
        &m(0.0, 0.2, 0.1),
        &m(0.0, 0.06, 0.3),
        &AdecParams::default(),
    )
    .unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, 1.0 + 0.5 * 0.2); // e1 + alpha L1
    close(s.e2, 0.0 - 0.5 * 0.3); // e2 - alpha H2
}

#[test]
fn diverge_from_equal_exposures_takes_the_otherwise_form() {
    let s = adec_step(
        0.0,
        0.0,
        &m(0.0, 0.2, 0.1),
        &m(0.0, 0.06, 0.3),
        &AdecParams::default(),
    )
    .unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, -0.5 * 0.1); // e1 - alpha H1
    close(s.e2, 0.5 * 0.06); // e2 + alpha L2
}

#[test]
fn hold_beyond_the_gap_and_diverge_at_it() {
    let wide = m(0.0, 0.3, 0.3);
    let s = adec_step(2.0, -0.6, &wide, &wide, &AdecParams::default()).unwrap();
    assert_eq!((s.branch, s.e1, s.e2), (Branch::Hold, 2.0, -0.6));
    let s = adec_step(2.0, -0.5, &wide, &wide, &AdecParams::default()).unwrap();
    assert_eq!(s.branch, Branch::Diverge); // |e1 - e2| = 2.5 <= tau_de
    close(s.e1, 2.15);
    close(s.e2, -0.65);
}

#[test]
fn skewness_branch_when_no_frame_is_clipped_at_both_ends() {
    // Frame 1 is dark-clipped only, frame 2 bright-clipped only: not "wide" (both in one frame).
    let s = adec_step(
        0.5,
        0.5,
        &m(0.4, 0.3, 0.01),
        &m(-0.3, 0.01, 0.3),
        &AdecParams::default(),
    )
    .unwrap();
    assert_eq!(s.branch, Branch::Skewness);
    close(s.e1, 0.5 - 0.5 * 0.4);
    close(s.e2, 0.5 + 0.5 * 0.3);
    // tau_h is strict: L = H = 0.05 is not wide.
    let s = adec_step(
        0.0,
        0.0,
        &m(0.1, 0.05, 0.05),
        &m(0.1, 0.05, 0.05),
        &AdecParams::default(),
    )
    .unwrap();
    assert_eq!(s.branch, Branch::Skewness);
}

#[test]
fn exposures_are_clamped_to_the_bounds() {
    let p = AdecParams {
        bounds: EvBounds {
            min: -1.0,
            max: 1.0,
        },
        ..Default::default()
    };
    let s = adec_step(0.9, 0.0, &m(0.0, 0.9, 0.9), &m(0.0, 0.9, 0.9), &p).unwrap();
    assert_eq!(s.e1, 1.0);
    let s = adec_step(-0.9, -0.9, &m(1.0, 0.0, 0.0), &m(1.0, 0.0, 0.0), &p).unwrap();
    assert_eq!((s.e1, s.e2), (-1.0, -1.0));
}

#[test]
fn bad_inputs_are_errors_not_nans() {
    let p = AdecParams::default();
    assert_eq!(
        adec_step(f64::NAN, 0.0, &m(0.0, 0.0, 0.0), &m(0.0, 0.0, 0.0), &p)
            .unwrap_err()
            .arg(),
        "e1"
    );
    assert_eq!(
        adec_step(0.0, f64::INFINITY, &m(0.0, 0.0, 0.0), &m(0.0, 0.0, 0.0), &p)
            .unwrap_err()
            .arg(),
        "e2"
    );
    assert_eq!(
        adec_step(0.0, 0.0, &m(0.0, 1.5, 0.0), &m(0.0, 0.0, 0.0), &p)
            .unwrap_err()
            .arg(),
        "m1.L"
    );
    let bad = AdecParams { alpha: -1.0, ..p };
    assert_eq!(
        adec_step(0.0, 0.0, &m(0.0, 0.0, 0.0), &m(0.0, 0.0, 0.0), &bad)
            .unwrap_err()
            .arg(),
        "alpha"
    );
    let bad = AdecParams {
        bounds: EvBounds { min: 1.0, max: 0.0 },
        ..p
    };
    assert_eq!(
        AdecController::new(0.0, 0.0, bad, MetricsConfig::default())
            .unwrap_err()
            .arg(),
        "ev_min"
    );
}

fn ramp(lo: u8, hi: u8) -> Array2<u8> {
    Array2::from_shape_fn((64, 64), |(y, x)| {
        let t = (y * 64 + x) as f64 / 4095.0;
        (lo as f64 + t * (hi - lo) as f64).round() as u8
    })
}

#[test]
fn controller_steps_once_per_pair_and_matches_the_pure_step() {
    let mut c =
        AdecController::new(0.0, 0.0, AdecParams::default(), MetricsConfig::default()).unwrap();
    let imgs = [
        ramp(0, 255),
        ramp(0, 200),
        ramp(30, 255),
        ramp(0, 255),
        ramp(5, 250),
        ramp(0, 240),
    ];
    let cfg = MetricsConfig::default();
    let mut pair: Vec<(f64, Metrics)> = vec![];
    for (f, img) in imgs.iter().enumerate() {
        let ev = c.exposure_for_next_frame();
        assert_eq!(
            ev,
            if f % 2 == 0 {
                c.exposures().0
            } else {
                c.exposures().1
            }
        );
        let u = c.update(&Image::gray(img.view()).unwrap(), None).unwrap();
        assert_eq!((u.frame, u.exposure_ev), (f as u64, ev));
        pair.push((
            ev,
            metrics(&Image::gray(img.view()).unwrap(), &cfg).unwrap(),
        ));
        if f % 2 == 0 {
            assert!(u.step.is_none());
            assert_eq!(u.next_exposure_ev, c.exposures().1);
        } else {
            let want = adec_step(
                pair[0].0,
                pair[1].0,
                &pair[0].1,
                &pair[1].1,
                &AdecParams::default(),
            )
            .unwrap();
            assert_eq!(u.step, Some(want));
            assert_eq!(c.exposures(), (want.e1, want.e2));
            assert_eq!(u.next_exposure_ev, want.e1);
            pair.clear();
        }
    }
    // The exposure the camera reports is the one used.
    let u = c
        .update(&Image::gray(imgs[0].view()).unwrap(), Some(3.25))
        .unwrap();
    assert_eq!(u.exposure_ev, 3.25);
}

#[test]
fn average_ae_moves_by_k_log2_target_over_mean() {
    let img = Array2::<u8>::from_elem((10, 10), 51); // mean 0.2
    let mut c = AverageAe::new(0.0, AverageParams::default(), MetricsConfig::default()).unwrap();
    let u = c.update(&Image::gray(img.view()).unwrap(), None).unwrap();
    close(u.next_exposure_ev, 0.5 * (0.5f64 / 0.2).log2());
    let black = Array2::<u8>::zeros((10, 10));
    let u = c
        .update(&Image::gray(black.view()).unwrap(), Some(0.0))
        .unwrap();
    close(u.next_exposure_ev, 0.5 * (0.5f64 / (0.5 / 255.0)).log2()); // half a level, not -inf
}

#[test]
fn gradient_update_follows_shims_nonlinear_rule() {
    let p = GradientParams::default();
    assert_eq!(gradient_ev_delta(1.0, &p), 0.0);
    // tan(atan(4/3) / 2) = 1/2, so R(0.5) = 0.75 * 0.5 and E grows by 1 + 0.2 * 0.375.
    close(gradient_ev_delta(0.5, &p), (1.0f64 + 0.2 * 0.375).log2());
    // gamma_hat > 1 uses alpha = 0.5.
    let r = 0.75 * ((1.0f64 - 1.5) * (1.0f64 / 0.75).atan()).tan();
    close(gradient_ev_delta(1.5, &p), (1.0 + 0.5 * 0.2 * r).log2());
}

#[test]
fn polyfit_recovers_a_quintic() {
    let xs = [0.5, 0.7, 0.9, 1.0, 1.2, 1.5, 1.9];
    let f = |x: f64| 1.0 - 2.0 * x + 0.5 * x.powi(3) - 0.1 * x.powi(5);
    let ys: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
    let (c, mid, s) = polyfit(&xs, &ys, 5).unwrap();
    for x in [0.55, 1.1, 1.8] {
        let u = (x - mid) / s;
        let v: f64 = c
            .iter()
            .enumerate()
            .map(|(i, a)| a * u.powi(i as i32))
            .sum();
        assert!((v - f(x)).abs() < 1e-9, "{v} vs {}", f(x));
    }
}

fn texture(scale: f64) -> Array2<u8> {
    Array2::from_shape_fn((96, 96), |(y, x)| {
        let v = 0.5 + 0.5 * ((x as f64 * 0.7).sin() * (y as f64 * 0.45).cos());
        (255.0 * (scale * v).min(1.0)).round() as u8
    })
}

#[test]
fn gradient_ae_brightens_dark_and_darkens_saturated_scenes() {
    let mut c = GradientAe::new(0.0, GradientParams::default(), MetricsConfig::default()).unwrap();
    let u = c
        .update(&Image::gray(texture(0.15).view()).unwrap(), None)
        .unwrap();
    assert!(
        c.last_gamma.unwrap() < 1.0 && u.next_exposure_ev > 0.0,
        "{:?} {}",
        c.last_gamma,
        u.next_exposure_ev
    );
    let mut c = GradientAe::new(0.0, GradientParams::default(), MetricsConfig::default()).unwrap();
    let u = c
        .update(&Image::gray(texture(3.0).view()).unwrap(), None)
        .unwrap();
    assert!(
        c.last_gamma.unwrap() > 1.0 && u.next_exposure_ev < 0.0,
        "{:?} {}",
        c.last_gamma,
        u.next_exposure_ev
    );
    // A flat frame carries no gradient information: the exposure stays.
    let flat = Array2::<u8>::from_elem((20, 20), 255);
    let u = c
        .update(&Image::gray(flat.view()).unwrap(), Some(1.0))
        .unwrap();
    assert_eq!((c.last_gamma, u.next_exposure_ev), (None, 1.0));
}

#[test]
fn fixed_dual_alternates_its_pair() {
    let mut c = FixedDual::new(-1.0, 1.5, MetricsConfig::default()).unwrap();
    let img = texture(1.0);
    let evs: Vec<f64> = (0..4)
        .map(|_| {
            c.update(&Image::gray(img.view()).unwrap(), None)
                .unwrap()
                .exposure_ev
        })
        .collect();
    assert_eq!(evs, vec![-1.0, 1.5, -1.0, 1.5]);
}

fn metric() -> impl Strategy<Value = Metrics> {
    (-1.0f64..=1.0, 0.0f64..=1.0, 0.0f64..=1.0).prop_map(|(s, l, h)| m(s, l, h))
}

proptest! {
    #[test]
    fn steps_are_finite_and_in_bounds(e1 in -50.0f64..50.0, e2 in -50.0f64..50.0, m1 in metric(), m2 in metric(),
                                      alpha in 0.0f64..2.0, gap in 0.0f64..5.0) {
        let p = AdecParams { alpha, gap, ..Default::default() };
        let s = adec_step(e1, e2, &m1, &m2, &p).unwrap();
        prop_assert!(s.e1.is_finite() && s.e2.is_finite());
        prop_assert!((p.bounds.min..=p.bounds.max).contains(&s.e1));
        prop_assert!((p.bounds.min..=p.bounds.max).contains(&s.e2));
    }

    #[test]
    fn diverge_never_starts_above_the_gap_and_widens_by_at_most_two_alpha(
        e1 in -8.0f64..8.0, e2 in -8.0f64..8.0, m1 in metric(), m2 in metric()) {
        let p = AdecParams::default();
        let s = adec_step(e1, e2, &m1, &m2, &p).unwrap();
        if s.branch == Branch::Diverge {
            let before = (e1 - e2).abs();
            prop_assert!(before <= p.gap);
            let after = (s.e1 - s.e2).abs();
            prop_assert!(after <= before + 2.0 * p.alpha + 1e-12);
            prop_assert!(after >= before - 1e-12);
        }
        if s.branch == Branch::Hold {
            prop_assert!((e1 - e2).abs() > p.gap);
            prop_assert_eq!((s.e1, s.e2), (e1, e2));
        }
    }
}

/// Shim's M(gamma) by the definition, in f64, pixel by pixel (the reference for the parallel f32 kernel).
fn gradient_scores_reference(levels: &Array2<u32>, k: u32, p: &GradientParams) -> Vec<f64> {
    let (h, w) = levels.dim();
    let norm = (p.lambda * (1.0 - p.delta) + 1.0).ln();
    p.anchors
        .iter()
        .map(|&g| {
            let v = |y: usize, x: usize| (levels[[y, x]] as f64 / k as f64).powf(g);
            let mut s = 0.0;
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let gx = v(y - 1, x + 1) + 2.0 * v(y, x + 1) + v(y + 1, x + 1)
                        - v(y - 1, x - 1)
                        - 2.0 * v(y, x - 1)
                        - v(y + 1, x - 1);
                    let gy = v(y + 1, x - 1) + 2.0 * v(y + 1, x) + v(y + 1, x + 1)
                        - v(y - 1, x - 1)
                        - 2.0 * v(y - 1, x)
                        - v(y - 1, x + 1);
                    let m = (gx * gx + gy * gy).sqrt() / (4.0 * 2f64.sqrt());
                    if m >= p.delta {
                        s += (p.lambda * (m - p.delta) + 1.0).ln() / norm;
                    }
                }
            }
            s
        })
        .collect()
}

#[test]
fn gradient_scores_match_the_definition() {
    // A hand case: one vertical step 0 -> K in a 3x4 image. Interior pixels (1, 1) and (1, 2) see
    // gx = 4 (the full step over the Sobel weights 1 + 2 + 1), gy = 0: m = 4 / (4 sqrt 2) = 0.7071
    // for every gamma, since 0^g = 0 and 1^g = 1.
    let step = Array2::from_shape_fn((3, 4), |(_, x)| if x >= 2 { 255 } else { 0 });
    let p = GradientParams::default();
    let want = 2.0 * (p.lambda * (0.5f64.sqrt() - p.delta) + 1.0).ln()
        / (p.lambda * (1.0 - p.delta) + 1.0).ln();
    for s in gradient_scores(&step, 255, &p).unwrap() {
        assert!((s - want).abs() < 1e-5, "{s} != {want}");
    }
    // Textured images of several sizes (band edges included): the parallel f32 kernel == the definition.
    for &(h, w) in &[(3usize, 3usize), (33, 7), (70, 101), (129, 64)] {
        let img = Array2::from_shape_fn((h, w), |(y, x)| {
            ((x * 37 + y * 91 + (x * y) % 17) % 256) as u32
        });
        let got = gradient_scores(&img, 255, &p).unwrap();
        let want = gradient_scores_reference(&img, 255, &p);
        for (g, r) in got.iter().zip(&want) {
            assert!(
                (g - r).abs() <= 1e-4 * r.abs().max(1.0),
                "{h}x{w}: {g} != {r}"
            );
        }
    }
}

#[test]
fn linear_domain_is_the_papers_literal_form_by_hand() {
    // e1 = 2^1 = 2, e2 = 2^0 = 1 (linear units of the reference exposure), both frames clipped at both
    // ends: diverge, e1' = 2 + 0.5 x 0.2 = 2.1, e2' = 1 - 0.5 x 0.3 = 0.85, returned as EV.
    let p = AdecParams {
        domain: Domain::Linear,
        ..Default::default()
    };
    let s = adec_step(1.0, 0.0, &m(0.0, 0.2, 0.1), &m(0.0, 0.06, 0.3), &p).unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, 2.1f64.log2());
    close(s.e2, 0.85f64.log2());
    // The gap is linear too: e = 4 and 1 differ by 3 > 2.5 (hold), though only 2 EV apart (EV: diverge).
    let wide = m(0.0, 0.2, 0.2);
    assert_eq!(
        adec_step(2.0, 0.0, &wide, &wide, &p).unwrap().branch,
        Branch::Hold
    );
    assert_eq!(
        adec_step(2.0, 0.0, &wide, &wide, &AdecParams::default())
            .unwrap()
            .branch,
        Branch::Diverge
    );
    // Skewness: e' = e - alpha S = 0.5 - 0.5 x 0.4 = 0.3; a step to or below 0 takes the lowest bound.
    let s = adec_step(-1.0, -1.0, &m(0.4, 0.0, 0.0), &m(1.0, 0.0, 0.0), &p).unwrap();
    assert_eq!(s.branch, Branch::Skewness);
    close(s.e1, 0.3f64.log2());
    close(s.e2, p.bounds.min);
    assert_eq!(Domain::parse("linear").unwrap(), Domain::Linear);
    assert!(Domain::parse("log").is_err());
}

#[test]
fn range_errors_name_open_ends_in_words() {
    // Issue 26 item 20: no float limits printed in full.
    let e = AdecController::new(
        0.0,
        0.0,
        AdecParams {
            alpha: -1.0,
            ..Default::default()
        },
        MetricsConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "alpha: expected a finite number >= 0, got -1");
    let e = AverageAe::new(
        0.0,
        AverageParams {
            target: 0.0,
            ..Default::default()
        },
        MetricsConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "target: expected a number in (0, 1], got 0");
}

/// AdecParams in the paper's linear domain, the other settings the defaults.
fn linear() -> AdecParams {
    AdecParams {
        domain: Domain::Linear,
        ..Default::default()
    }
}

// Algorithm 1 in the linear domain by hand away from EV 0, and steps below 0 (issue 36): the case
// above starts at 2^1 and 2^0 and steps to exactly 0, which log2 sends to -inf and the clamp to the
// lowest bound, so without the guard below 0 it passed while a step below 0 gave a NaN exposure.
#[test]
fn linear_domain_off_ev_zero_by_hand() {
    let p = linear();
    // Diverge, frame 1 brighter: e1 = 2^1.5 = 2.828427, e2 = 2^-0.5 = 0.707107, 2.121320 apart
    // (<= 2.5); e1' = 2.828427 + 0.5 x 0.2 = 2.928427, e2' = 0.707107 - 0.5 x 0.3 = 0.557107.
    let s = adec_step(1.5, -0.5, &m(0.0, 0.2, 0.1), &m(0.0, 0.06, 0.3), &p).unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, 2.928_427_124_746_19_f64.log2());
    close(s.e2, 0.557_106_781_186_547_5_f64.log2());
    // Diverge, frame 2 brighter (the otherwise form): e1' = 0.707107 - 0.5 x 0.1 = 0.657107,
    // e2' = 2.828427 + 0.5 x 0.06 = 2.858427.
    let s = adec_step(-0.5, 1.5, &m(0.0, 0.2, 0.1), &m(0.0, 0.06, 0.3), &p).unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, 0.657_106_781_186_547_5_f64.log2());
    close(s.e2, 2.858_427_124_746_19_f64.log2());
    // Skewness: e1 = 2^-1.5 = 0.353553 - 0.5 x -0.4 = 0.553553; e2 = 2^2 = 4 - 0.5 x 0.6 = 3.7.
    let s = adec_step(-1.5, 2.0, &m(-0.4, 0.0, 0.0), &m(0.6, 0.0, 0.0), &p).unwrap();
    assert_eq!(s.branch, Branch::Skewness);
    close(s.e1, 0.553_553_390_593_273_8_f64.log2());
    close(s.e2, 3.7f64.log2());
    // Hold: e = 2^2.5 = 5.656854 and 2^0.5 = 1.414214 are 4.24 apart (> 2.5): unchanged.
    let wide = m(0.0, 0.2, 0.2);
    let s = adec_step(2.5, 0.5, &wide, &wide, &p).unwrap();
    assert_eq!(s.branch, Branch::Hold);
    close(s.e1, 2.5);
    close(s.e2, 0.5);
}

#[test]
fn linear_domain_steps_below_zero_take_the_lowest_bound() {
    // e1 = 2^-2 = 0.25 - 0.5 x 1.0 = -0.25 < 0: no log2 (NaN without the guard), so the lowest
    // exposure the bounds allow; e2 = 2^3 = 8 - 0.5 x -1.0 = 8.5 in the same step.
    let p = linear();
    let s = adec_step(-2.0, 3.0, &m(1.0, 0.0, 0.0), &m(-1.0, 0.0, 0.0), &p).unwrap();
    assert_eq!(s.branch, Branch::Skewness);
    close(s.e1, p.bounds.min);
    close(s.e2, 8.5f64.log2());
    // Other bounds: [-3, 3]; 2^-2.5 = 0.176777 - 0.5 x 0.9 = -0.273223 -> -3; 2^2.95 = 7.727 + 0.5 x 1
    // = 8.227 = 2^3.04, past the top: 3.
    let p = AdecParams {
        bounds: EvBounds {
            min: -3.0,
            max: 3.0,
        },
        ..linear()
    };
    let s = adec_step(-2.5, 2.95, &m(0.9, 0.0, 0.0), &m(-1.0, 0.0, 0.0), &p).unwrap();
    assert!(s.e1.is_finite() && s.e2.is_finite(), "{s:?}");
    close(s.e1, -3.0);
    close(s.e2, 3.0);
    // Diverge below 0: e2 = 2^-3 = 0.125 - 0.5 x 0.9 = -0.325 -> the lowest bound, -3.
    let s = adec_step(-1.0, -3.0, &m(0.0, 0.3, 0.1), &m(0.0, 0.0, 0.9), &p).unwrap();
    assert_eq!(s.branch, Branch::Diverge);
    close(s.e1, (0.5f64 + 0.5 * 0.3).log2());
    close(s.e2, -3.0);
}
