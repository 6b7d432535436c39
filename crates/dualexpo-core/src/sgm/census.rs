//! The per-image stages of dual-exposure SGM: luminance, the census transform (Zabih & Woodfill,
//! ECCV 1994) and the paper's trapezoidal weight map (Eq. 10's W), each over a stride-aware view.

use crate::error::{alloc, Error, Result};
use crate::image::{Image, Pixel};
use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

/// The largest census window, in pixels: its bits (all but the centre) fit a u64 and four times
/// their count a u8 cost.
pub const MAX_WINDOW_PX: usize = 64;

/// A census window: `width` x `height` pixels, both odd.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub width: usize,
    pub height: usize,
}

impl Window {
    pub fn new(width: usize, height: usize) -> Result<Window> {
        let ok = width % 2 == 1
            && height % 2 == 1
            && width * height > 1
            && width * height <= MAX_WINDOW_PX;
        if !ok {
            return Err(Error::value(
                "window",
                format!("odd width and height with 1 < width x height <= {MAX_WINDOW_PX} px"),
                format!("{width}x{height}"),
            ));
        }
        Ok(Window { width, height })
    }

    /// The bits of a code: every pixel of the window but its centre.
    pub fn bits(&self) -> u32 {
        (self.width * self.height - 1) as u32
    }
}

/// The channel sum of each pixel (gray: the level itself), the luminance the census compares: any
/// positive multiple of the channel mean orders pixels as the mean does.
pub fn luminance<T: Pixel>(img: &Image<'_, T>) -> Result<Array2<u32>> {
    let (h, w) = (img.height(), img.width());
    let mut out = Array2::from_shape_vec((h, w), alloc("img", &[h, w], 0u32)?)
        .map_err(|e| Error::shape("img", "an (H, W) image", e.to_string()))?;
    match img {
        Image::Gray(a) => out.zip_mut_with(a, |o, &v| *o = v.level()),
        Image::Rgb(a) => match (a.as_slice(), out.as_slice_mut()) {
            // Contiguous RGB: three levels per pixel in order.
            (Some(src), Some(dst)) => {
                for (o, p) in dst.iter_mut().zip(src.chunks_exact(3)) {
                    *o = p[0].level() + p[1].level() + p[2].level();
                }
            }
            _ => {
                for ((y, x), o) in out.indexed_iter_mut() {
                    *o = a[(y, x, 0)].level() + a[(y, x, 1)].level() + a[(y, x, 2)].level();
                }
            }
        },
    }
    Ok(out)
}

/// The (2r+1)x(2r+1) box sum of `lum` with replicated borders (r = 0: `lum` itself). Sums of u32
/// levels up to 3 x 65535 stay below 2^32 for r <= 50.
pub fn box_sum(lum: ArrayView2<'_, u32>, r: usize) -> Result<Array2<u32>> {
    let (h, w) = lum.dim();
    if r > 50 {
        return Err(Error::value("blur", "a radius in [0, 50] px", r));
    }
    if r == 0 {
        return Ok(lum.to_owned());
    }
    let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
    // Rows, then columns: each a running window over replicated edges.
    let mut tmp = alloc("img", &[h, w], 0u32)?;
    tmp.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut s = 0u32;
                for k in -(r as isize)..=(r as isize) {
                    s += lum[(y, clamp(x as isize + k, w))];
                }
                *o = s;
            }
        });
    let mut out = alloc("img", &[h, w], 0u32)?;
    out.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for k in -(r as isize)..=(r as isize) {
                let src = &tmp[clamp(y as isize + k, h) * w..][..w];
                for (o, &v) in row.iter_mut().zip(src) {
                    *o += v;
                }
            }
        });
    Array2::from_shape_vec((h, w), out)
        .map_err(|e| Error::shape("img", "an (H, W) image", e.to_string()))
}

/// The census codes of a camera image: its luminance, box summed over (2 blur + 1)^2 where blur > 0,
/// then `census` of `window`.
pub fn codes<T: Pixel>(img: &Image<'_, T>, window: Window, blur: usize) -> Result<Array2<u64>> {
    let lum = luminance(img)?;
    if blur == 0 {
        census(lum.view(), window)
    } else {
        census(box_sum(lum.view(), blur)?.view(), window)
    }
}

/// The census code of every pixel: bit k (window pixels in raster order, the centre skipped, the
/// first in the highest bit used) is 1 where that neighbour is darker than the centre, I(q) < I(p).
/// Borders replicate the edge pixels.
pub fn census(lum: ArrayView2<'_, u32>, window: Window) -> Result<Array2<u64>> {
    let (h, w) = lum.dim();
    if h == 0 || w == 0 {
        return Err(Error::shape("img", "a non-empty image", format!("{h}x{w}")));
    }
    let (rx, ry) = ((window.width / 2) as isize, (window.height / 2) as isize);
    // The image with replicated borders, so that the inner loop has no branches.
    let (pw, ph) = (w + 2 * rx as usize, h + 2 * ry as usize);
    let mut pad = alloc("img", &[ph, pw], 0u32)?;
    pad.par_chunks_mut(pw).enumerate().for_each(|(py, row)| {
        let y = (py as isize - ry).clamp(0, h as isize - 1) as usize;
        let src = lum.row(y);
        for (px, o) in row.iter_mut().enumerate() {
            *o = src[(px as isize - rx).clamp(0, w as isize - 1) as usize];
        }
    });
    let mut out = alloc("img", &[h, w], 0u64)?;
    let rows = Rows {
        pad: &pad,
        pw,
        w,
        window,
    };
    out.par_chunks_mut(w).enumerate().for_each_init(
        || (vec![0u32; w], vec![0u32; w]),
        |(hi, lo), (y, codes)| census_row(&rows, y, codes, hi, lo),
    );
    Array2::from_shape_vec((h, w), out)
        .map_err(|e| Error::shape("img", "an (H, W) image", e.to_string()))
}

/// What one row of codes is made from: the padded luminance and the window.
struct Rows<'a> {
    pad: &'a [u32],
    pw: usize,
    w: usize,
    window: Window,
}

/// The codes of row `y`, built as two 32-bit halves (the window's last 32 neighbours in `lo`, the
/// ones before in `hi`) so that each comparison fills 32-bit lanes, then joined: the same bits as
/// shifting every neighbour into one u64.
#[multiversion::multiversion(targets("x86_64+avx2+avx", "x86_64+sse4.2"))]
fn census_row<'g>(r: &Rows<'g>, y: usize, codes: &mut [u64], hi: &mut [u32], lo: &mut [u32]) {
    let (pw, w, win) = (r.pw, r.w, r.window);
    let (rx, ry) = (win.width / 2, win.height / 2);
    let bits = win.bits() as usize;
    let n_hi = bits.saturating_sub(32);
    let centre = &r.pad[(y + ry) * pw + rx..][..w];
    hi.fill(0);
    lo.fill(0);
    let mut k = 0usize;
    for dy in 0..win.height {
        let row = &r.pad[(y + dy) * pw..][..pw];
        for dx in 0..win.width {
            if dy == ry && dx == rx {
                continue;
            }
            let nb = &row[dx..dx + w];
            let acc: &mut [u32] = if k < n_hi { &mut *hi } else { &mut *lo };
            for ((c, &q), &p) in acc.iter_mut().zip(nb).zip(centre) {
                *c = (*c << 1) | u32::from(q < p);
            }
            k += 1;
        }
    }
    for ((c, &a), &b) in codes.iter_mut().zip(hi.iter()).zip(lo.iter()) {
        *c = (u64::from(a) << 32) | u64::from(b);
    }
}

/// The paper's trapezoidal weight (Eq. 10's W_i) of an intensity `i` in [0, 1]: i / alpha below
/// alpha, 1 up to beta, 1 - (i - beta) / (1 - beta) above, clamped to [0, 1].
#[inline]
pub fn trapezoid(i: f32, alpha: f32, beta: f32) -> f32 {
    let v = if i < alpha {
        i / alpha
    } else if i > beta {
        1.0 - (i - beta) / (1.0 - beta)
    } else {
        1.0
    };
    v.clamp(0.0, 1.0)
}

/// Checks the weight's thresholds: 0 < alpha < beta < 1.
pub fn check_thresholds(alpha: f64, beta: f64) -> Result<()> {
    if !(alpha.is_finite() && beta.is_finite() && 0.0 < alpha && alpha < beta && beta < 1.0) {
        return Err(Error::value(
            "alpha, beta",
            "thresholds 0 < alpha < beta < 1",
            format!("{alpha}, {beta}"),
        ));
    }
    Ok(())
}

/// W(I) of every pixel of `img`, with I its channel mean over `max_level` (the container's top
/// level, or 2^bits - 1 of the camera's bit depth).
pub fn weight_map<T: Pixel>(
    img: &Image<'_, T>,
    max_level: u32,
    alpha: f64,
    beta: f64,
) -> Result<Array2<f32>> {
    check_thresholds(alpha, beta)?;
    if max_level == 0 {
        return Err(Error::value("max_level", "a level >= 1", max_level));
    }
    let (h, w) = (img.height(), img.width());
    let n = match img {
        Image::Gray(_) => 1.0f32,
        Image::Rgb(_) => 3.0f32,
    };
    let scale = 1.0 / (n * max_level as f32);
    let (a, b) = (alpha as f32, beta as f32);
    // The channel sum of each pixel (``luminance``'s) and its weight in one pass, rows in parallel.
    let mut out = alloc("img", &[h, w], 0f32)?;
    out.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, o)| match img {
            Image::Gray(g) => {
                for (o, &v) in o.iter_mut().zip(g.row(y).iter()) {
                    *o = trapezoid(v.level() as f32 * scale, a, b);
                }
            }
            Image::Rgb(c) => {
                let row = c.index_axis(ndarray::Axis(0), y);
                match row.as_slice() {
                    Some(px) => {
                        for (o, p) in o.iter_mut().zip(px.chunks_exact(3)) {
                            let s = p[0].level() + p[1].level() + p[2].level();
                            *o = trapezoid(s as f32 * scale, a, b);
                        }
                    }
                    None => {
                        for (x, o) in o.iter_mut().enumerate() {
                            let s = row[(x, 0)].level() + row[(x, 1)].level() + row[(x, 2)].level();
                            *o = trapezoid(s as f32 * scale, a, b);
                        }
                    }
                }
            }
        });
    Array2::from_shape_vec((h, w), out)
        .map_err(|e| Error::shape("img", "an (H, W) image", e.to_string()))
}

/// The k x k box mean of `w` with replicated borders (k odd; 1: `w` itself). Each output is the sum
/// of its row's k values left to right, then of those sums over the k rows top to bottom, times
/// 1 / k^2 (one order of additions: the result does not depend on the threads).
pub fn box_mean(w: ArrayView2<'_, f32>, k: usize) -> Result<Array2<f32>> {
    if k % 2 == 0 || k > 101 {
        return Err(Error::value(
            "weight_smooth",
            "an odd box size in [1, 101] px",
            k,
        ));
    }
    let (h, wd) = w.dim();
    let r = k / 2;
    if r == 0 || h == 0 || wd == 0 {
        return Ok(w.to_owned());
    }
    // Rows: each padded with its edge values, then a window of k sums per pixel.
    let mut tmp = alloc("w", &[h, wd], 0f32)?;
    tmp.par_chunks_mut(wd).enumerate().for_each_init(
        || vec![0f32; wd + 2 * r],
        |pad, (y, out)| {
            let row = w.row(y);
            for (i, p) in pad.iter_mut().enumerate() {
                *p = row[i.saturating_sub(r).min(wd - 1)];
            }
            for (x, o) in out.iter_mut().enumerate() {
                let mut s = 0.0f32;
                for &v in &pad[x..x + k] {
                    s += v;
                }
                *o = s;
            }
        },
    );
    // Columns: the k row sums above and below, added top to bottom.
    let norm = 1.0 / (k * k) as f32;
    let mut out = alloc("w", &[h, wd], 0f32)?;
    out.par_chunks_mut(wd).enumerate().for_each(|(y, o)| {
        for d in 0..k {
            let yy = (y + d).saturating_sub(r).min(h - 1);
            for (a, &v) in o.iter_mut().zip(&tmp[yy * wd..][..wd]) {
                *a += v;
            }
        }
        for a in o.iter_mut() {
            *a *= norm;
        }
    });
    Array2::from_shape_vec((h, wd), out)
        .map_err(|e| Error::shape("w", "an (H, W) map", e.to_string()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests fail loudly by design
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn census_of_a_3x3_case_by_hand() {
        // Centre 5; neighbours in raster order 1 9 3 / 7 _ 5 / 2 8 6: darker ones are 1, 3, 2
        // (5 itself is not darker): bits 1 0 1 0 0 1 0 0 = 0b10100100.
        let lum = array![[1u32, 9, 3], [7, 5, 5], [2, 8, 6]];
        let c = census(lum.view(), Window::new(3, 3).unwrap()).unwrap();
        assert_eq!(c[(1, 1)], 0b1010_0100);
        // The corner (0, 0) = 1 sees replicated borders: 1 1 9 / 1 _ 9 / 7 7 5, none darker.
        assert_eq!(c[(0, 0)], 0);
        // (2, 2) = 6: 5 5 5 / 8 _ 6 / 8 6 6 (replicated): darker are the three 5s: 111 00 000.
        assert_eq!(c[(2, 2)], 0b1110_0000);
    }

    /// The definition as a plain loop: clamped coordinates, one u64 shifted per neighbour.
    fn census_by_definition(lum: &Array2<u32>, win: Window) -> Array2<u64> {
        let (h, w) = lum.dim();
        let (rx, ry) = ((win.width / 2) as isize, (win.height / 2) as isize);
        Array2::from_shape_fn((h, w), |(y, x)| {
            let p = lum[(y, x)];
            let mut c = 0u64;
            for dy in -ry..=ry {
                for dx in -rx..=rx {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let qy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                    let qx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                    c = (c << 1) | u64::from(lum[(qy, qx)] < p);
                }
            }
            c
        })
    }

    #[test]
    fn census_in_two_halves_equals_the_definition() {
        // Windows of 62, 48, 32, 24 and 2 bits, images from 1x1 to wider than the window.
        let windows = [
            (7, 9),
            (9, 7),
            (7, 7),
            (3, 11),
            (5, 5),
            (3, 1),
            (63, 1),
            (1, 63),
        ];
        let mut state = 12345u64;
        for &(ww, wh) in &windows {
            let win = Window::new(ww, wh).unwrap();
            for &(h, w) in &[(1, 1), (2, 3), (5, 17), (13, 40), (31, 7)] {
                let lum = Array2::from_shape_fn((h, w), |_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((state >> 33) % 7) as u32 * 30_000 // few levels: ties are common
                });
                assert_eq!(
                    census(lum.view(), win).unwrap(),
                    census_by_definition(&lum, win),
                    "window {ww}x{wh}, image {h}x{w}"
                );
            }
        }
    }

    #[test]
    fn census_is_invariant_to_a_monotone_change_of_intensity() {
        let lum = Array2::from_shape_fn((9, 11), |(y, x)| ((y * 37 + x * 11) % 23) as u32);
        let bright = lum.mapv(|v| 3 * v * v + 7);
        let win = Window::new(5, 3).unwrap();
        assert_eq!(
            census(lum.view(), win).unwrap(),
            census(bright.view(), win).unwrap()
        );
    }

    #[test]
    fn windows_are_checked() {
        assert!(Window::new(9, 7).is_ok());
        assert_eq!(Window::new(9, 7).unwrap().bits(), 62);
        for (w, h) in [(8, 7), (9, 9), (1, 1), (0, 3), (65, 1)] {
            let e = Window::new(w, h).unwrap_err();
            assert_eq!(e.arg(), "window");
        }
    }

    #[test]
    fn box_sum_by_hand() {
        let lum = array![[1u32, 2], [3, 4]];
        let s = box_sum(lum.view(), 1).unwrap();
        // (0, 0): rows 0,0,1 and columns 0,0,1 of the replicated image: 4*1 + 2*2 + 2*3 + 4 = 18.
        assert_eq!(s[(0, 0)], 18);
        assert_eq!(s[(1, 1)], 4 * 4 + 2 * 3 + 2 * 2 + 1);
    }

    #[test]
    fn trapezoid_is_the_papers_eq_10() {
        let (a, b) = (0.02f32, 0.98f32);
        assert_eq!(trapezoid(0.0, a, b), 0.0);
        assert!((trapezoid(0.01, a, b) - 0.5).abs() < 1e-6);
        assert_eq!(trapezoid(0.02, a, b), 1.0);
        assert_eq!(trapezoid(0.5, a, b), 1.0);
        assert_eq!(trapezoid(0.98, a, b), 1.0);
        assert!((trapezoid(0.99, a, b) - 0.5).abs() < 1e-5);
        assert_eq!(trapezoid(1.0, a, b), 0.0);
    }

    #[test]
    fn weight_map_of_rgb_uses_the_channel_mean() {
        let img =
            ndarray::Array3::from_shape_vec((1, 2, 3), vec![255u8, 255, 255, 0, 0, 3]).unwrap();
        let w = weight_map(&Image::hwc(img.view()).unwrap(), 255, 0.02, 0.98).unwrap();
        assert_eq!(w[(0, 0)], 0.0);
        // Mean 1 level = 1/255 = 0.00392: 0.196 of the way up the ramp.
        assert!((w[(0, 1)] - (1.0 / 255.0) / 0.02).abs() < 1e-6);
        assert!(weight_map(&Image::hwc(img.view()).unwrap(), 255, 0.5, 0.4).is_err());
    }

    #[test]
    fn box_mean_equals_the_clamped_sum_bit_for_bit() {
        // The definition: sums over clamped coordinates, rows left to right, then columns top to
        // bottom, times 1 / k^2.
        let w = Array2::from_shape_fn((7, 12), |(y, x)| ((y * 31 + x * 17) % 13) as f32 / 7.0);
        for k in [1usize, 3, 5, 9, 15] {
            let r = (k / 2) as isize;
            let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
            let rows = Array2::from_shape_fn((7, 12), |(y, x)| {
                let mut s = 0.0f32;
                for d in -r..=r {
                    s += w[(y, clamp(x as isize + d, 12))];
                }
                s
            });
            let want = Array2::from_shape_fn((7, 12), |(y, x)| {
                let mut s = 0.0f32;
                for d in -r..=r {
                    s += rows[(clamp(y as isize + d, 7), x)];
                }
                if k == 1 {
                    w[(y, x)]
                } else {
                    s * (1.0 / (k * k) as f32)
                }
            });
            let got = box_mean(w.view(), k).unwrap();
            assert!(
                got.iter()
                    .zip(want.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "k = {k}"
            );
        }
    }

    #[test]
    fn box_mean_keeps_a_constant() {
        let w = Array2::from_elem((5, 7), 0.25f32);
        let m = box_mean(w.view(), 9).unwrap();
        assert!(m.iter().all(|&v| (v - 0.25).abs() < 1e-6));
        assert!(box_mean(w.view(), 4).is_err());
    }
}
