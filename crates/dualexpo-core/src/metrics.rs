//! Histogram metrics of ADEC (paper Eq. 2-3): skewness S about the mid level, and the ratios L and H
//! of under- and over-exposed pixels.

use crate::error::{in_range, Error, Result};
use crate::image::{luma, Grid, Image, Pixel, Sampling};
use rayon::prelude::*;

/// Fractions of K that give the clamping thresholds T_low = floor(low K), T_high = floor(high K).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thresholds {
    pub low: f64,
    pub high: f64,
}

impl Default for Thresholds {
    /// The paper's thresholds.
    fn default() -> Self {
        Thresholds {
            low: crate::paper::LOW_THRESHOLD,
            high: crate::paper::HIGH_THRESHOLD,
        }
    }
}

impl Thresholds {
    pub fn validate(&self) -> Result<()> {
        in_range("low_threshold", self.low, 0.0, 1.0)?;
        in_range("high_threshold", self.high, 0.0, 1.0)?;
        if self.low >= self.high {
            return Err(Error::value(
                "low_threshold",
                format!("a fraction below high_threshold = {}", self.high),
                self.low,
            ));
        }
        Ok(())
    }
}

/// How a histogram is taken: bit depth (None: the pixel type's), sampled pixels, thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MetricsConfig {
    pub bits: Option<u32>,
    pub sampling: Sampling,
    pub thresholds: Thresholds,
}

impl MetricsConfig {
    pub fn validate(&self) -> Result<()> {
        if let Some(b) = self.bits {
            if !(1..=16).contains(&b) {
                return Err(Error::value("bits", "an integer in [1, 16]", b));
            }
        }
        self.sampling.validate()?;
        self.thresholds.validate()
    }
}

/// The per-frame statistics ADEC and the baselines act on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// S: third moment of (j - K/2)/(K/2) over the histogram, in [-1, 1].
    pub skewness: f64,
    /// L: fraction of pixels at or below T_low.
    pub low_ratio: f64,
    /// H: fraction of pixels at or above T_high.
    pub high_ratio: f64,
    /// Mean level as a fraction of K, in [0, 1] (AverageAE's input).
    pub mean: f64,
    /// N: number of pixels counted.
    pub n: u64,
}

/// K = 2^bits - 1, the maximum detectable level.
pub fn max_level(bits: u32) -> u32 {
    (1u32 << bits) - 1
}

/// The clamping thresholds (T_low, T_high) for K.
pub fn clamp_thresholds(k: u32, thr: &Thresholds) -> (u32, u32) {
    let k = k as f64;
    ((k * thr.low).floor() as u32, (k * thr.high).floor() as u32)
}

fn resolve_bits<T: Pixel>(bits: Option<u32>) -> Result<u32> {
    let b = bits.unwrap_or(T::BITS);
    if b == 0 || b > T::BITS {
        return Err(Error::value(
            "bits",
            format!("an integer in [1, {}] for a {}-bit image", T::BITS, T::BITS),
            b,
        ));
    }
    Ok(b)
}

/// Below this many sampled pixels the histogram runs on the calling thread.
const SERIAL_PIXELS: usize = 1 << 15;

/// Histogram `h(j)`, j = 0..=K, of the sampled pixels (luminance for RGB) of an image of depth `bits`
/// (None: the pixel type's). Errors if a pixel exceeds K.
pub fn histogram<T: Pixel>(
    img: &Image<T>,
    bits: Option<u32>,
    sampling: &Sampling,
) -> Result<Vec<u64>> {
    let bits = resolve_bits::<T>(bits)?;
    let grid = sampling.grid(img.height(), img.width())?;
    let full = count_levels(img, &grid);
    let k = max_level(bits) as usize;
    if let Some(top) = full[k + 1..].iter().rposition(|&c| c > 0) {
        return Err(Error::value(
            "img",
            format!(
                "levels in [0, K = {k}] for a {bits}-bit image (pass bits= for the camera's depth)"
            ),
            format!("a pixel at level {}", k + 1 + top),
        ));
    }
    let mut h = full;
    h.truncate(k + 1);
    Ok(h)
}

/// Counts of every level the container can hold, in parallel over row bands.
fn count_levels<T: Pixel>(img: &Image<T>, grid: &Grid) -> Vec<u64> {
    let nbins = 1usize << T::BITS;
    let rows = grid.rows();
    let pixels = rows * grid.cols();
    let bands = if pixels < SERIAL_PIXELS {
        1
    } else {
        // Few bands: each carries its own sub-histograms, which are costly to zero for 16 bits.
        let per_thread = if T::BITS <= 8 { 4 } else { 1 };
        (rayon::current_num_threads() * per_thread).clamp(1, rows)
    };
    let band_rows = rows.div_ceil(bands);
    let band = |b: usize| -> Vec<u64> {
        let lo = b * band_rows;
        let hi = ((b + 1) * band_rows).min(rows);
        count_band(img, grid, lo..hi, nbins)
    };
    if bands == 1 {
        return band(0);
    }
    (0..bands).into_par_iter().map(band).reduce(
        || vec![0u64; nbins],
        |mut a, b| {
            a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
            a
        },
    )
}

/// Interleaved sub-histograms: a run of equal pixels (a constant or clipped image) then updates
/// eight different counters in turn instead of forming one store-to-load chain on a single bin.
const LANES: usize = 8;

/// One band of sampled rows.
fn count_band<T: Pixel>(
    img: &Image<T>,
    grid: &Grid,
    rows: std::ops::Range<usize>,
    nbins: usize,
) -> Vec<u64> {
    let mut out = vec![0u64; nbins];
    let mut fast = [[0u32; 256]; LANES];
    let mut slow: Vec<u32> = Vec::new();
    for i in rows {
        let y = grid.row(i);
        let row = img.row_slice(y);
        match row.and_then(|(s, rgb)| T::bytes(s).map(|b| (b, rgb))) {
            Some((b, false)) => count_gray_u8(&b[grid.xs.clone()], grid.step, &mut fast),
            Some((b, true)) => {
                count_rgb_u8(&b[grid.xs.start * 3..grid.xs.end * 3], grid.step, &mut fast)
            }
            None => {
                if slow.is_empty() {
                    slow = vec![0u32; 2 * nbins];
                }
                let (h0, h1) = slow.split_at_mut(nbins);
                let mut k = 0usize;
                img.for_each_level(y, grid.xs.clone(), grid.step, |l| {
                    if k & 1 == 0 {
                        h0[l as usize] += 1;
                    } else {
                        h1[l as usize] += 1;
                    }
                    k += 1;
                });
            }
        }
    }
    for lane in &fast {
        for (o, &c) in out.iter_mut().zip(lane.iter()) {
            *o += c as u64;
        }
    }
    if !slow.is_empty() {
        for (j, o) in out.iter_mut().enumerate() {
            *o += slow[j] as u64 + slow[nbins + j] as u64;
        }
    }
    out
}

#[inline(always)]
fn count_gray_u8(sl: &[u8], step: usize, h: &mut [[u32; 256]; LANES]) {
    if step == 1 {
        let mut it = sl.chunks_exact(LANES);
        for c in &mut it {
            for (lane, &p) in h.iter_mut().zip(c) {
                lane[p as usize] += 1;
            }
        }
        for &p in it.remainder() {
            h[0][p as usize] += 1;
        }
    } else {
        for (k, &p) in sl.iter().step_by(step).enumerate() {
            h[k % LANES][p as usize] += 1;
        }
    }
}

#[inline(always)]
fn count_rgb_u8(sl: &[u8], step: usize, h: &mut [[u32; 256]; LANES]) {
    let lum = |p: &[u8]| (luma(p[0] as u32, p[1] as u32, p[2] as u32) & 0xff) as usize;
    if step == 1 {
        let mut it = sl.chunks_exact(3 * LANES);
        for c in &mut it {
            for (lane, p) in h.iter_mut().zip(c.chunks_exact(3)) {
                lane[lum(p)] += 1;
            }
        }
        for p in it.remainder().chunks_exact(3) {
            h[0][lum(p)] += 1;
        }
    } else {
        for (k, p) in sl.chunks_exact(3).step_by(step).enumerate() {
            h[k % LANES][lum(p)] += 1;
        }
    }
}

/// S, L, H (and the mean) from a histogram `h(j)`, j = 0..=K, exactly as paper Eq. 2-3.
pub fn metrics_from_histogram(h: &[u64], thresholds: &Thresholds) -> Result<Metrics> {
    thresholds.validate()?;
    if h.len() < 2 || !(h.len()).is_power_of_two() {
        return Err(Error::shape(
            "histogram",
            "2^bits bins (bits in [1, 16])",
            format!("{} bins", h.len()),
        ));
    }
    let k = (h.len() - 1) as u32;
    let n: u64 = h.iter().sum();
    if n == 0 {
        return Err(Error::value(
            "histogram",
            "at least one counted pixel",
            "0 pixels",
        ));
    }
    let (t_low, t_high) = clamp_thresholds(k, thresholds);
    let half = k as f64 / 2.0;
    let (mut s, mut lo, mut hi, mut mean) = (0.0f64, 0u64, 0u64, 0.0f64);
    for (j, &c) in h.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let u = (j as f64 - half) / half;
        s += u * u * u * c as f64;
        mean += j as f64 * c as f64;
        if j as u32 <= t_low {
            lo += c;
        }
        if j as u32 >= t_high {
            hi += c;
        }
    }
    let nf = n as f64;
    Ok(Metrics {
        skewness: s / nf,
        low_ratio: lo as f64 / nf,
        high_ratio: hi as f64 / nf,
        mean: mean / (nf * k as f64),
        n,
    })
}

/// The metrics of one image under `cfg`.
pub fn metrics<T: Pixel>(img: &Image<T>, cfg: &MetricsConfig) -> Result<Metrics> {
    cfg.validate()?;
    let h = histogram(img, cfg.bits, &cfg.sampling)?;
    metrics_from_histogram(&h, &cfg.thresholds)
}
