//! Dual-exposure SGM against a plain-loop reference: Eq. 13 of Hirschmueller (PAMI 2008) computed
#![allow(clippy::unwrap_used)] // tests fail loudly by design
//! path by path in i64 over the whole image, the selection by its definition. Also: the vectorised
//! kernels against the portable ones, 1 thread against 2 and 3.

use dualexpo_core::sgm::{
    self, aggregate, census, Exposure, FusedCosts, Kernel, Params, Paths, Subpixel,
};
use ndarray::Array2;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A random scene-like pair: a textured left image and the right one shifted by `shift` px.
fn codes(
    rng: &mut Lcg,
    h: usize,
    w: usize,
    shift: usize,
    win: census::Window,
) -> (Array2<u64>, Array2<u64>) {
    let tex: Vec<u32> = (0..h * (w + shift)).map(|_| rng.below(50) as u32).collect();
    // left(x) = right(x - shift): disparity `shift` everywhere.
    let left = Array2::from_shape_fn((h, w), |(y, x)| tex[y * (w + shift) + x]);
    let right = Array2::from_shape_fn((h, w), |(y, x)| tex[y * (w + shift) + x + shift]);
    (
        census::census(left.view(), win).unwrap(),
        census::census(right.view(), win).unwrap(),
    )
}

/// One exposure's left and right codes and its weight map.
type Codes = (Array2<u64>, Array2<u64>, Option<Array2<f32>>);

/// The fused cost by its definition (shares rounded to 2^-10 as the core documents).
fn ref_costs(ex: &[Codes], bits: u32, d: usize) -> Vec<i64> {
    let (h, w) = ex[0].0.dim();
    let mut out = vec![0i64; h * w * d];
    for y in 0..h {
        for x in 0..w {
            let ws: Vec<f32> = ex
                .iter()
                .map(|e| e.2.as_ref().map_or(1.0, |a| a[(y, x)]))
                .collect();
            let total: f32 = ws.iter().sum::<f32>() + sgm::cost::EPS;
            for k in 0..d {
                out[(y * w + x) * d + k] = if k > x {
                    2 * bits as i64
                } else if ex.len() == 1 && ex[0].2.is_none() {
                    4 * (ex[0].0[(y, x)] ^ ex[0].1[(y, x - k)]).count_ones() as i64
                } else {
                    let mut a = 0i64;
                    for (e, &wi) in ex.iter().zip(&ws) {
                        let f = ((wi / total) * 1024.0).round() as i64;
                        a += f * (e.0[(y, x)] ^ e.1[(y, x - k)]).count_ones() as i64;
                    }
                    ((a * 4 + 512) >> 10).min(255)
                };
            }
        }
    }
    out
}

fn ref_p2(p: &Params, g: u8) -> i64 {
    let v = if p.p2_gradient > 0.0 {
        (p.p2 as f32 / (1.0 + g as f32 / p.p2_gradient)).max(p.p1 as f32)
    } else {
        p.p2 as f32
    };
    (v * 4.0).round() as i64
}

/// S by Eq. 13 along each path, in i64.
fn ref_aggregate(
    c: &[i64],
    h: usize,
    w: usize,
    d: usize,
    guide: Option<&Array2<u8>>,
    p: &Params,
) -> Vec<i64> {
    let mut s = vec![0i64; h * w * d];
    let p1 = 4 * p.p1 as i64;
    for (dx, dy) in p.paths.directions() {
        let mut l = vec![i64::MAX; h * w * d];
        let ys: Vec<usize> = if dy >= 0 {
            (0..h).collect()
        } else {
            (0..h).rev().collect()
        };
        let xs: Vec<usize> = if dx >= 0 {
            (0..w).collect()
        } else {
            (0..w).rev().collect()
        };
        for &y in &ys {
            for &x in &xs {
                let (px, py) = (x as isize - dx, y as isize - dy);
                let inside = px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h;
                for k in 0..d {
                    let cc = c[(y * w + x) * d + k];
                    l[(y * w + x) * d + k] = if !inside {
                        cc
                    } else {
                        let q = (py as usize * w + px as usize) * d;
                        let prev = &l[q..q + d];
                        let m = *prev.iter().min().unwrap();
                        let p2 = ref_p2(
                            p,
                            guide.map_or(0, |g| g[(y, x)].abs_diff(g[(py as usize, px as usize)])),
                        );
                        let mut best = prev[k].min(m + p2);
                        if k > 0 {
                            best = best.min(prev[k - 1] + p1);
                        }
                        if k + 1 < d {
                            best = best.min(prev[k + 1] + p1);
                        }
                        cc + best - m
                    };
                }
            }
        }
        for (a, b) in s.iter_mut().zip(&l) {
            *a += b;
        }
    }
    s
}

/// The selection by its definition.
fn ref_select(
    s: &[i64],
    h: usize,
    w: usize,
    d: usize,
    p: &Params,
) -> (Vec<f32>, Vec<bool>, Vec<f32>) {
    let (mut disp, mut valid, mut conf) =
        (vec![0f32; h * w], vec![false; h * w], vec![0f32; h * w]);
    for y in 0..h {
        let at = |x: usize, k: usize| s[(y * w + x) * d + k];
        let right_winner = |xr: usize| {
            let mut best = (i64::MAX, 0usize);
            for k in 0..d {
                if xr + k < w && at(xr + k, k) < best.0 {
                    best = (at(xr + k, k), k);
                }
            }
            best.1
        };
        for x in 0..w {
            let n = d;
            let mut b = 0;
            for k in 0..n {
                if at(x, k) < at(x, b) {
                    b = k;
                }
            }
            let s1 = at(x, b);
            let s2 = (0..n)
                .filter(|&k| k.abs_diff(b) > 1)
                .map(|k| at(x, k))
                .min();
            let mut ok = true;
            if let Some(s2) = s2 {
                if p.uniqueness > 0 && s2 * (100 - p.uniqueness as i64) < s1 * 100 {
                    ok = false;
                }
            }
            if b > x {
                ok = false; // its match is outside the right image: nothing to check it against
            } else if let Some(m) = p.lr_max_diff {
                if b.abs_diff(right_winner(x - b)) > m as usize {
                    ok = false;
                }
            }
            let off = if b > 0 && b + 1 < n {
                sgm::select::subpixel_offset(
                    p.subpixel,
                    at(x, b - 1) as u16,
                    s1 as u16,
                    at(x, b + 1) as u16,
                )
            } else {
                0.0
            };
            disp[y * w + x] = b as f32 + off;
            valid[y * w + x] = ok;
            conf[y * w + x] = match s2 {
                Some(s2) if s2 > 0 => (s2 - s1) as f32 / s2 as f32,
                _ => 0.0,
            };
        }
    }
    (disp, valid, conf)
}

#[test]
fn sgm_equals_the_plain_loop_reference() {
    let mut rng = Lcg(7);
    let mut cases = 0;
    for &(h, w) in &[(1, 1), (1, 7), (5, 3), (9, 17), (20, 33), (13, 64)] {
        for &d in &[1usize, 2, 5, 16, 40] {
            for paths in [Paths::Four, Paths::Eight, Paths::Sixteen] {
                let win = census::Window::new([3, 5, 9][cases % 3], [3, 5, 7][cases % 3]).unwrap();
                let dual = cases % 2 == 1;
                let gradient = cases % 3 == 2;
                let (l1, r1) = codes(&mut rng, h, w, 1 + cases % 4, win);
                let (l2, r2) = codes(&mut rng, h, w, 1 + cases % 4, win);
                let wmap = |rng: &mut Lcg| {
                    Array2::from_shape_fn((h, w), |_| [0.0, 0.3, 1.0][rng.below(3) as usize])
                };
                let ex = if dual {
                    vec![
                        (l1, r1, Some(wmap(&mut rng))),
                        (l2, r2, Some(wmap(&mut rng))),
                    ]
                } else {
                    vec![(l1, r1, None)]
                };
                let guide = Array2::from_shape_fn((h, w), |_| rng.below(256) as u8);
                let params = Params {
                    disparities: d,
                    paths,
                    p1: 3 + (cases % 5) as u16,
                    p2: 40 + (cases % 7) as u16 * 30,
                    p2_gradient: if gradient { 12.0 } else { 0.0 },
                    uniqueness: [0, 5, 15][cases % 3],
                    lr_max_diff: [None, Some(0), Some(1)][cases % 3],
                    subpixel: [Subpixel::Parabola, Subpixel::Equiangular, Subpixel::None]
                        [cases % 3],
                    ..Params::default()
                };
                let exposures: Vec<Exposure<'_>> = ex
                    .iter()
                    .map(|e| Exposure {
                        left: e.0.view(),
                        right: e.1.view(),
                        weight: e.2.as_ref().map(|a| a.view()),
                    })
                    .collect();
                let g = gradient.then(|| guide.view());
                let got = sgm::match_exposures(&exposures, win.bits(), g, &params).unwrap();
                let c = ref_costs(&ex, win.bits(), d);
                let s = ref_aggregate(&c, h, w, d, gradient.then_some(&guide), &params);
                let costs = FusedCosts::new(&exposures, win.bits(), d, Kernel::Auto).unwrap();
                let s_fast = aggregate::aggregate(&costs, g, &params).unwrap();
                assert_eq!(
                    s_fast.iter().map(|&v| v as i64).collect::<Vec<_>>(),
                    s,
                    "S at case {cases}"
                );
                let (disp, valid, conf) = ref_select(&s, h, w, d, &params);
                assert_eq!(
                    got.disparity.iter().copied().collect::<Vec<_>>(),
                    disp,
                    "disparity at case {cases}"
                );
                assert_eq!(
                    got.valid.iter().copied().collect::<Vec<_>>(),
                    valid,
                    "validity at case {cases}"
                );
                assert_eq!(
                    got.confidence.iter().copied().collect::<Vec<_>>(),
                    conf,
                    "confidence at case {cases}"
                );
                cases += 1;
            }
        }
    }
    assert_eq!(cases, 90);
}

#[test]
fn kernels_threads_and_memory_modes_give_the_same_bits() {
    let mut rng = Lcg(11);
    let win = census::Window::new(9, 7).unwrap();
    let (h, w) = (37, 131);
    let (l1, r1) = codes(&mut rng, h, w, 6, win);
    let (l2, r2) = codes(&mut rng, h, w, 6, win);
    let w1 = Array2::from_shape_fn((h, w), |_| rng.below(1000) as f32 / 999.0);
    let w2 = Array2::from_shape_fn((h, w), |_| rng.below(1000) as f32 / 999.0);
    let guide = Array2::from_shape_fn((h, w), |_| rng.below(256) as u8);
    let ex = [
        Exposure {
            left: l1.view(),
            right: r1.view(),
            weight: Some(w1.view()),
        },
        Exposure {
            left: l2.view(),
            right: r2.view(),
            weight: Some(w2.view()),
        },
    ];
    for paths in [Paths::Four, Paths::Eight, Paths::Sixteen] {
        let base = Params {
            disparities: 48,
            paths,
            p2_gradient: 8.0,
            ..Params::default()
        };
        let run = |p: &Params, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| sgm::match_exposures(&ex, win.bits(), Some(guide.view()), p).unwrap())
        };
        let a = run(&base, 1);
        let variants = [
            (
                Params {
                    kernel: Kernel::Portable,
                    ..base.clone()
                },
                1,
            ),
            (base.clone(), 3),
            (Params { ..base.clone() }, 2),
            (
                Params {
                    kernel: Kernel::Portable,
                    ..base.clone()
                },
                3,
            ),
        ];
        for (p, t) in variants {
            let b = run(&p, t);
            assert_eq!(a.disparity, b.disparity, "{paths:?} {p:?} {t} threads");
            assert_eq!(a.valid, b.valid);
            assert_eq!(a.confidence, b.confidence);
        }
        // The costs computed twice (no room to keep them) give the same bits.
        let costs = FusedCosts::new(&ex, win.bits(), 48, Kernel::Auto).unwrap();
        let mut recompute = aggregate::Buffers::with_budget(0);
        let b = aggregate::aggregate_and_select(&mut recompute, &costs, Some(guide.view()), &base)
            .unwrap();
        assert_eq!(
            (a.disparity.clone(), a.valid.clone()),
            (b.disparity, b.valid)
        );
        // And a second call on the same buffers (a camera loop's) the same again.
        let c = aggregate::aggregate_and_select(&mut recompute, &costs, Some(guide.view()), &base)
            .unwrap();
        assert_eq!(a.confidence, c.confidence);
        // The disparities are mostly the true shift: the test scene is not degenerate.
        let right = a
            .disparity
            .iter()
            .zip(a.valid.iter())
            .filter(|(d, v)| **v && (**d - 6.0).abs() < 0.5)
            .count();
        assert!(
            right > h * w / 2,
            "{right} of {} pixels at the shift",
            h * w
        );
    }
}
