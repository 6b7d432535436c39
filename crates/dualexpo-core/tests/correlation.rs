//! The band correlation: a hand case, and each backward pass as the adjoint of its forward pass.
#![allow(clippy::unwrap_used)] // tests and benches fail loudly by design

use dualexpo_core::correlation::*;

fn lcg(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn volume_by_hand() {
    // One row of 3 pixels, 4 channels: C(2, d) = <F_l(2), F_r(2 - d)> / 2.
    let d = Dims {
        b: 1,
        h: 1,
        w: 3,
        c: 4,
    };
    let f1 = [0., 0., 0., 0., 0., 0., 0., 0., 1., 2., 0., 1.];
    let f2 = [3., 1., 5., 1., 0., 0., 0., 0., 1., 1., 1., 1.];
    let v = volume::<f64>(&f1, &f2, d, 3).unwrap();
    assert_eq!(&v[6..9], &[2.0, 0.0, 3.0]);
    assert_eq!(v[1], 0.0); // x - d < 0
    let v32 = volume::<f32>(&f1.map(|x| x as f32), &f2.map(|x| x as f32), d, 3).unwrap();
    assert_eq!(&v32[6..9], &[2.0f32, 0.0, 3.0]);
}

#[test]
fn backward_passes_are_adjoints() {
    let d = Dims {
        b: 2,
        h: 3,
        w: 17,
        c: 11,
    };
    let (f1, f2) = (lcg(d.len(), 1), lcg(d.len(), 2));
    let (u1, u2) = (lcg(d.len(), 3), lcg(d.len(), 4));
    let dd = 8;
    let g = lcg(d.b * d.h * d.w * dd, 5);
    // The volume is bilinear: its derivative along (u1, u2) is V(u1, f2) + V(f1, u2).
    let jv: Vec<f64> = volume(&u1, &f2, d, dd)
        .unwrap()
        .iter()
        .zip(volume(&f1, &u2, d, dd).unwrap())
        .map(|(a, b)| a + b)
        .collect();
    let (g1, g2) = volume_backward(&f1, &f2, &g, d, dd).unwrap();
    assert!((dot(&g, &jv) - (dot(&g1, &u1) + dot(&g2, &u2))).abs() < 1e-10);
    // Pooling and lookup are linear in the volume.
    let n = d.b * d.h * d.w;
    let v = lcg(n * dd, 6);
    let gp = lcg(n * dd / 2, 7);
    let back = pool_pairs_backward(&gp, n, dd).unwrap();
    assert!((dot(&gp, &pool_pairs(&v, n, dd).unwrap()) - dot(&back, &v)).abs() < 1e-10);
    let disp: Vec<f64> = lcg(n, 8).iter().map(|x| (x + 0.5) * 9.0 - 1.0).collect();
    let radius = 2;
    let out = lookup(&[(&v[..], dd)], &disp, d.b, d.h, d.w, radius).unwrap();
    let go = lcg(out.len(), 9);
    let gv = lookup_backward(&go, dd, &disp, d.b, d.h, d.w, 0, radius, 5, 0).unwrap();
    assert!((dot(&go, &out) - dot(&gv, &v)).abs() < 1e-10);
}

#[test]
fn bad_shapes_are_errors() {
    let d = Dims {
        b: 1,
        h: 1,
        w: 3,
        c: 4,
    };
    assert_eq!(
        volume::<f32>(&[0.0; 12], &[0.0; 11], d, 2)
            .unwrap_err()
            .arg(),
        "fmap2"
    );
    assert_eq!(
        volume::<f32>(&[0.0; 12], &[0.0; 12], d, 0)
            .unwrap_err()
            .arg(),
        "max_disp"
    );
    assert_eq!(
        lookup::<f32>(&[(&[0.0; 5], 2)], &[0.0; 3], 1, 1, 3, 1)
            .unwrap_err()
            .arg(),
        "volumes"
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let d = Dims {
        b: 2,
        h: 7,
        w: 33,
        c: 19,
    };
    let f1: Vec<f32> = lcg(d.len(), 11).iter().map(|&x| x as f32).collect();
    let f2: Vec<f32> = lcg(d.len(), 12).iter().map(|&x| x as f32).collect();
    let disp: Vec<f32> = lcg(d.b * d.h * d.w, 13)
        .iter()
        .map(|x| ((x + 0.5) * 14.0) as f32)
        .collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let v = volume(&f1, &f2, d, 16).unwrap();
                assert_eq!(volume_nchw(&f1, &f2, d, 16).unwrap().len(), v.len());
                let gn = volume_backward_nchw(&f1, &f2, &v, d, 16).unwrap();
                let g = volume_backward(&f1, &f2, &v, d, 16).unwrap();
                let p = pool_pairs(&v, d.b * d.h * d.w, 16).unwrap();
                let l = lookup(&[(&v[..], 16), (&p[..], 8)], &disp, d.b, d.h, d.w, 3).unwrap();
                (v, g, l, gn)
            })
    };
    assert_eq!(run(1), run(3));
}

/// (B, H, W, C) -> (B, C, H, W).
fn to_nchw(v: &[f64], d: Dims) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    for b in 0..d.b {
        for y in 0..d.h {
            for x in 0..d.w {
                for c in 0..d.c {
                    out[((b * d.c + c) * d.h + y) * d.w + x] =
                        v[((b * d.h + y) * d.w + x) * d.c + c];
                }
            }
        }
    }
    out
}

/// The definition, one dot product at a time.
fn volume_by_definition(f1: &[f64], f2: &[f64], d: Dims, dd: usize) -> Vec<f64> {
    let mut out = vec![0.0; d.b * d.h * d.w * dd];
    for p in 0..d.b * d.h * d.w {
        let x = p % d.w;
        for k in 0..dd.min(x + 1) {
            out[p * dd + k] = dot(
                &f1[p * d.c..(p + 1) * d.c],
                &f2[(p - k) * d.c..(p - k + 1) * d.c],
            ) / (d.c as f64).sqrt();
        }
    }
    out
}

#[test]
fn tiled_volume_matches_the_definition_in_both_layouts() {
    // Widths and bands that leave partial tiles, channels that leave a partial chunk of lanes.
    for (w, c, dd) in [(23, 37, 10), (9, 16, 4), (40, 70, 13), (5, 3, 8)] {
        let d = Dims { b: 2, h: 3, w, c };
        let (f1, f2) = (lcg(d.len(), 21), lcg(d.len(), 22));
        let want = volume_by_definition(&f1, &f2, d, dd);
        let close =
            |got: &[f64], tol: f64| got.iter().zip(&want).all(|(a, b)| (a - b).abs() <= tol);
        assert!(close(&volume(&f1, &f2, d, dd).unwrap(), 1e-12));
        assert!(close(
            &volume_nchw(&to_nchw(&f1, d), &to_nchw(&f2, d), d, dd).unwrap(),
            1e-12
        ));
        let (a32, b32): (Vec<f32>, Vec<f32>) = (
            f1.iter().map(|&x| x as f32).collect(),
            f2.iter().map(|&x| x as f32).collect(),
        );
        let v32: Vec<f64> = volume(&a32, &b32, d, dd)
            .unwrap()
            .iter()
            .map(|&x| x as f64)
            .collect();
        assert!(close(&v32, 1e-5));
        // Backward in channels-first layout: the channels-last gradients, transposed.
        let g = lcg(want.len(), 23);
        let (g1, g2) = volume_backward(&f1, &f2, &g, d, dd).unwrap();
        let (h1, h2) = volume_backward_nchw(&to_nchw(&f1, d), &to_nchw(&f2, d), &g, d, dd).unwrap();
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(same(&to_nchw(&g1, d), &h1) && same(&to_nchw(&g2, d), &h2));
    }
}

#[test]
fn lookup_matches_per_tap_sampling() {
    // Disparities inside the band, at its ends and beyond them, and not finite.
    let (n, dl, radius) = (64, 12, 3);
    let v = lcg(n * dl, 31);
    let mut disp: Vec<f64> = lcg(n, 32).iter().map(|x| (x + 0.5) * 20.0 - 4.0).collect();
    disp[0] = f64::NAN;
    disp[1] = 1e30;
    disp[2] = 0.0;
    disp[3] = (dl - 1) as f64;
    let out = lookup(&[(&v[..], dl)], &disp, 1, 1, n, radius).unwrap();
    let taps = 2 * radius + 1;
    for p in 0..n {
        for j in 0..taps {
            let x = disp[p] + radius as f64 - j as f64;
            let want = if !x.is_finite() || x.abs() > 1e12 {
                0.0
            } else {
                let (x0, t) = (x.floor(), x - x.floor());
                let at = |i: f64| {
                    if i >= 0.0 && (i as usize) < dl {
                        v[p * dl + i as usize]
                    } else {
                        0.0
                    }
                };
                at(x0) * (1.0 - t) + at(x0 + 1.0) * t
            };
            assert!(
                (out[j * n + p] - want).abs() < 1e-12,
                "pixel {p} tap {j}: {} vs {want}",
                out[j * n + p]
            );
        }
    }
}

#[test]
fn channels_last_lookup_is_the_transposed_lookup_with_the_same_gradients() {
    let (b, h, w, radius) = (2, 3, 11, 2);
    let n = b * h * w;
    let (v0, v1) = (lcg(n * 10, 41), lcg(n * 5, 42));
    let disp: Vec<f64> = lcg(n, 43).iter().map(|x| (x + 0.5) * 14.0 - 2.0).collect();
    let vols = [(&v0[..], 10), (&v1[..], 5)];
    let (planes, last) = (
        lookup(&vols, &disp, b, h, w, radius).unwrap(),
        lookup_nhwc(&vols, &disp, b, h, w, radius).unwrap(),
    );
    let ch = 2 * (2 * radius + 1);
    for p in 0..n {
        for c in 0..ch {
            assert_eq!(
                last[p * ch + c],
                planes[((p / (h * w)) * ch + c) * h * w + p % (h * w)]
            );
        }
    }
    let go = lcg(n * ch, 44);
    let mut go_planes = vec![0.0; go.len()];
    for p in 0..n {
        for c in 0..ch {
            go_planes[((p / (h * w)) * ch + c) * h * w + p % (h * w)] = go[p * ch + c];
        }
    }
    for (l, dl) in [(0u32, 10usize), (1, 5)] {
        let off = l as usize * (2 * radius + 1);
        assert_eq!(
            lookup_backward_nhwc(&go, dl, &disp, b, h, w, l, radius, ch, off).unwrap(),
            lookup_backward(&go_planes, dl, &disp, b, h, w, l, radius, ch, off).unwrap()
        );
    }
    assert_eq!(
        lookup_backward_nhwc(&go, 10, &disp, b, h, w, 0, radius, ch, ch - 1)
            .unwrap_err()
            .arg(),
        "grad"
    );
}
