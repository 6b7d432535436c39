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
    // The u32 lanes are emptied into `out` before any of them could wrap (2^32 counts).
    let mut pending = 0usize;
    let mut slow: Vec<u64> = Vec::new();
    for i in rows {
        let y = grid.row(i);
        let cols = grid.cols();
        if pending + cols >= 1 << 31 {
            flush(&mut fast, &mut out);
            pending = 0;
        }
        pending += cols;
        let row = img.row_slice(y);
        match row.and_then(|(s, rgb)| T::bytes(s).map(|b| (b, rgb))) {
            Some((b, false)) => count_gray_u8(&b[grid.xs.clone()], grid.step, &mut fast),
            Some((b, true)) => {
                count_rgb_u8(&b[grid.xs.start * 3..grid.xs.end * 3], grid.step, &mut fast)
            }
            None => {
                if slow.is_empty() {
                    slow = vec![0u64; 2 * nbins];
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
    flush(&mut fast, &mut out);
    if !slow.is_empty() {
        for (j, o) in out.iter_mut().enumerate() {
            *o += slow[j] + slow[nbins + j];
        }
    }
    out
}

/// Adds the 8-bit lanes' counts to `out` and zeroes them.
fn flush(fast: &mut [[u32; 256]; LANES], out: &mut [u64]) {
    for lane in fast.iter_mut() {
        for (o, c) in out.iter_mut().zip(lane.iter_mut()) {
            *o += *c as u64;
            *c = 0;
        }
    }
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

/// S, L, H (and the mean) from a histogram `h(j)`, j = 0..=K, exactly as paper Eq. 2-3 (through
/// the same exact integer sums as `metrics`, so both give the same bits).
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
    let (t_low, t_high) = clamp_thresholds(k, thresholds);
    let mut m = Moments::default();
    for (j, &c) in h.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let (jj, cc) = (j as u128, c as u128);
        m.n += c;
        m.s1 += jj * cc;
        m.s2 += jj * jj * cc;
        m.s3 += jj * jj * jj * cc;
        m.low += if j as u32 <= t_low { c } else { 0 };
        m.high += if j as u32 >= t_high { c } else { 0 };
        m.max = j as u32;
    }
    if m.n == 0 {
        return Err(Error::value(
            "histogram",
            "at least one counted pixel",
            "0 pixels",
        ));
    }
    Ok(m.metrics(k))
}

/// Exact integer sums over the sampled levels j: count, sums of j, j^2 and j^3, the counts at or
/// below T_low and at or above T_high, and the largest level. S is a cubic polynomial of the level
/// and L, H are counts, so these are all that Eq. 2-3 need: no histogram, no scatter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Moments {
    pub n: u64,
    pub s1: u128,
    pub s2: u128,
    pub s3: u128,
    pub low: u64,
    pub high: u64,
    pub max: u32,
}

impl Moments {
    fn add(mut self, o: Moments) -> Moments {
        self.n += o.n;
        self.s1 += o.s1;
        self.s2 += o.s2;
        self.s3 += o.s3;
        self.low += o.low;
        self.high += o.high;
        self.max = self.max.max(o.max);
        self
    }

    /// The metrics for K: S = sum (2j - K)^3 / (N K^3), the cube sum exact in integers
    /// (8 s3 - 12 K s2 + 6 K^2 s1 - K^3 N), then one rounding.
    pub fn metrics(&self, k: u32) -> Metrics {
        let kk = k as i128;
        let cube = 8 * self.s3 as i128 - 12 * kk * self.s2 as i128 + 6 * kk * kk * self.s1 as i128
            - kk * kk * kk * self.n as i128;
        let nf = self.n as f64;
        let kf = k as f64;
        Metrics {
            skewness: cube as f64 / (nf * kf * kf * kf),
            low_ratio: self.low as f64 / nf,
            high_ratio: self.high as f64 / nf,
            mean: self.s1 as f64 / (nf * kf),
            n: self.n,
        }
    }
}

/// Pixels per block of the 8-bit kernel: the centred cubes |j - 128|^3 <= 2^21 of 1024 pixels sum
/// within i32.
const BLOCK_U8: usize = 1024;

/// Moments of contiguous 8-bit levels: the AVX2 kernel (`avx2`) where the CPU has it, the portable
/// one otherwise; both give the same integers.
#[inline]
fn moments_u8(sl: &[u8], t_low: u8, t_high: u8) -> Moments {
    #[cfg(target_arch = "x86_64")]
    if let Some(m) = avx2::moments_u8(sl, t_low, t_high) {
        return m;
    }
    moments_u8_portable(sl, t_low, t_high)
}

/// Moments of contiguous 8-bit levels, portable: widening i32 sums of the centred levels per block
/// of 1024 (left to the compiler's vectoriser: no histogram, no store-to-load chains), then exact
/// u128 totals. Compiled for AVX-512 and NEON besides the baseline, picked at run time once per row.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512bw", "x86_64+avx2", "aarch64+neon"))]
fn moments_u8_portable(sl: &[u8], t_low: u8, t_high: u8) -> Moments {
    sl.chunks(BLOCK_U8)
        .map(|c| block_u8(c, t_low, t_high))
        .fold(Moments::default(), Moments::add)
}

/// One block of at most 1024 levels: the power sums and the counts, each its own loop (together in
/// one loop the compiler keeps them scalar; apart, each is a vector loop of its own lanes: i32
/// sums, u16 counts and a u8 maximum).
#[inline(always)]
fn block_u8(c: &[u8], t_low: u8, t_high: u8) -> Moments {
    let (s1, s2, s3) = sums_u8(c);
    let (lo, hi, mx) = counts_u8(c, t_low, t_high);
    Moments {
        n: c.len() as u64,
        s1: s1 as u128,
        s2: s2 as u128,
        s3: s3 as u128,
        low: lo as u64,
        high: hi as u64,
        max: mx as u32,
    }
}

/// Sums of j, j^2, j^3 over a block, exact: the sums of the centred x = j - 128 in i32 lanes
/// (|x|^3 <= 2^21, 1024 of them within i32; centring is what lets a block be 4x longer than raw
/// u32 cubes allow, so the lanes are reduced 4x less often), then j's sums from x's with n pixels:
/// sum j = sum x + 128 n, sum j^2 = sum x^2 + 256 sum x + 128^2 n,
/// sum j^3 = sum x^3 + 384 sum x^2 + 3 128^2 sum x + 128^3 n.
#[inline(always)]
fn sums_u8(c: &[u8]) -> (u64, u64, u64) {
    let (mut x1, mut x2, mut x3) = (0i32, 0i32, 0i32);
    for &p in c.iter() {
        let x = p as i32 - 128;
        let q = x * x;
        x1 += x;
        x2 += q;
        x3 += q * x;
    }
    level_sums(c.len() as i64, x1 as i64, x2 as i64, x3 as i64)
}

/// The sums of j, j^2, j^3 over `n` levels from those of the centred x = j - 128 (`sums_u8`).
#[inline(always)]
fn level_sums(n: i64, x1: i64, x2: i64, x3: i64) -> (u64, u64, u64) {
    let s1 = x1 + 128 * n;
    let s2 = x2 + 256 * x1 + 16_384 * n;
    let s3 = x3 + 384 * x2 + 49_152 * x1 + 2_097_152 * n;
    (s1 as u64, s2 as u64, s3 as u64)
}

/// Counts at or below T_low, at or above T_high (at most 1024: u16 is exact) and the maximum. The
/// counts of each 128 pixels are u8 sums (one byte lane per pixel, 32 to a vector on AVX2), widened
/// once per 128.
#[inline(always)]
fn counts_u8(c: &[u8], t_low: u8, t_high: u8) -> (u16, u16, u8) {
    let (mut lo, mut hi, mut mx) = (0u16, 0u16, 0u8);
    for sub in c.chunks(128) {
        let (mut l, mut h) = (0u8, 0u8);
        for &p in sub {
            l += (p <= t_low) as u8;
            h += (p >= t_high) as u8;
            mx = mx.max(p);
        }
        lo += l as u16;
        hi += h as u16;
    }
    (lo, hi, mx)
}

/// The 8-bit kernel written for AVX2, which the compiler does not find on its own: 16-bit lanes and
/// `vpmaddwd` (pairwise products summed into i32) for the centred squares and cubes, `vpsadbw` for
/// the level sum, and the threshold counts and the maximum in byte lanes, all in one pass over each
/// 32 pixels; every other pixel (stride 2) is packed from 64 bytes into one such vector. The only
/// `unsafe` is the unaligned load of in-bounds bytes, the store of a vector into a local array, and
/// the call once AVX2 is detected.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use super::Moments;
    use std::arch::x86_64::*;

    /// Vectors of 32 pixels per block: a byte-lane count grows by at most 1 per vector (255 max), and
    /// each i32 cube lane takes 4 cubes per vector: 4 x 255 = 1020 cubes of magnitude <= 128^3 = 2^21
    /// sum within i32 (2^31 / 2^21 = 1024).
    const VECTORS: usize = 255;

    /// The moments of `sl` (every pixel), or None without AVX2.
    pub(super) fn moments_u8(sl: &[u8], t_low: u8, t_high: u8) -> Option<Moments> {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return None;
        }
        // SAFETY: AVX2 is present (detected above), the only requirement of `kernel`.
        Some(unsafe { kernel(sl, 1, t_low, t_high) })
    }

    /// The moments of `sl[0], sl[2], sl[4], ...`, or None without AVX2.
    pub(super) fn moments_u8_even(sl: &[u8], t_low: u8, t_high: u8) -> Option<Moments> {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return None;
        }
        // SAFETY: as in `moments_u8`.
        Some(unsafe { kernel(sl, 2, t_low, t_high) })
    }

    #[target_feature(enable = "avx2")]
    fn store<T: Default + Copy, const N: usize>(v: __m256i) -> [T; N] {
        const { assert!(std::mem::size_of::<[T; N]>() == 32) };
        let mut a = [T::default(); N];
        // SAFETY: `a` is 32 writable bytes (asserted); storeu needs no alignment.
        unsafe { _mm256_storeu_si256(a.as_mut_ptr().cast(), v) };
        a
    }

    #[target_feature(enable = "avx2")]
    fn load(v: &[u8]) -> __m256i {
        assert!(v.len() >= 32);
        // SAFETY: `v` has at least 32 in-bounds bytes (asserted); loadu needs no alignment.
        unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }
    }

    /// One block's vector sums.
    struct Acc {
        s1: __m256i,
        x2: __m256i,
        x3: __m256i,
        lo: __m256i,
        hi: __m256i,
        mx: __m256i,
    }

    impl Acc {
        #[target_feature(enable = "avx2")]
        fn new() -> Acc {
            let z = _mm256_setzero_si256();
            Acc {
                s1: z,
                x2: z,
                x3: z,
                lo: z,
                hi: z,
                mx: z,
            }
        }

        /// Adds 32 levels `p` (their order does not matter to any of the sums).
        #[target_feature(enable = "avx2")]
        fn add(&mut self, p: __m256i, tl: __m256i, th: __m256i) {
            let z = _mm256_setzero_si256();
            let bias = _mm256_set1_epi16(128);
            self.s1 = _mm256_add_epi64(self.s1, _mm256_sad_epu8(p, z));
            // x = j - 128 in i16 lanes.
            let xl = _mm256_sub_epi16(_mm256_unpacklo_epi8(p, z), bias);
            let xh = _mm256_sub_epi16(_mm256_unpackhi_epi8(p, z), bias);
            let sq = _mm256_add_epi32(_mm256_madd_epi16(xl, xl), _mm256_madd_epi16(xh, xh));
            self.x2 = _mm256_add_epi32(self.x2, sq);
            // x^2 <= 2^14 fits i16; x^2 * x summed in pairs fits i32.
            let ql = _mm256_mullo_epi16(xl, xl);
            let qh = _mm256_mullo_epi16(xh, xh);
            let cu = _mm256_add_epi32(_mm256_madd_epi16(ql, xl), _mm256_madd_epi16(qh, xh));
            self.x3 = _mm256_add_epi32(self.x3, cu);
            // p <= t_low where min(p, t_low) == p; p >= t_high where max(p, t_high) == p. The
            // masks are -1 (0xff) where true: subtracting them counts.
            let lo = _mm256_cmpeq_epi8(_mm256_min_epu8(p, tl), p);
            let hi = _mm256_cmpeq_epi8(_mm256_max_epu8(p, th), p);
            self.lo = _mm256_sub_epi8(self.lo, lo);
            self.hi = _mm256_sub_epi8(self.hi, hi);
            self.mx = _mm256_max_epu8(self.mx, p);
        }

        /// The exact moments of the `n` levels added.
        #[target_feature(enable = "avx2")]
        fn moments(&self, n: usize) -> Moments {
            if n == 0 {
                return Moments::default();
            }
            let z = _mm256_setzero_si256();
            let n = n as i64;
            let x1 = store::<u64, 4>(self.s1).iter().sum::<u64>() as i64 - 128 * n;
            let x2: i64 = store::<i32, 8>(self.x2).iter().map(|&v| v as i64).sum();
            let x3: i64 = store::<i32, 8>(self.x3).iter().map(|&v| v as i64).sum();
            let (s1, s2, s3) = super::level_sums(n, x1, x2, x3);
            Moments {
                n: n as u64,
                s1: s1 as u128,
                s2: s2 as u128,
                s3: s3 as u128,
                low: store::<u64, 4>(_mm256_sad_epu8(self.lo, z)).iter().sum(),
                high: store::<u64, 4>(_mm256_sad_epu8(self.hi, z)).iter().sum(),
                max: store::<u8, 32>(self.mx).iter().copied().max().unwrap_or(0) as u32,
            }
        }
    }

    /// The moments of every `step`-th level of `sl` from the first (step 1 or 2).
    #[target_feature(enable = "avx2")]
    fn kernel(sl: &[u8], step: usize, t_low: u8, t_high: u8) -> Moments {
        let tl = _mm256_set1_epi8(t_low as i8);
        let th = _mm256_set1_epi8(t_high as i8);
        let even = _mm256_set1_epi16(0xff);
        let width = 32 * step; // bytes per vector of 32 levels
        let mut total = Moments::default();
        for block in sl.chunks(width * VECTORS) {
            let mut acc = Acc::new();
            let mut vs = block.chunks_exact(width);
            for v in &mut vs {
                let p = if step == 1 {
                    load(v)
                } else {
                    // The even bytes of 64: the low byte of each 16-bit lane, packed with
                    // unsigned saturation (exact: each is <= 255).
                    let a = _mm256_and_si256(load(&v[..32]), even);
                    let b = _mm256_and_si256(load(&v[32..]), even);
                    _mm256_packus_epi16(a, b)
                };
                acc.add(p, tl, th);
            }
            let n = (block.len() - vs.remainder().len()) / step;
            let rest = vs.remainder();
            let tail = if step == 1 {
                super::block_u8(rest, t_low, t_high)
            } else {
                let mut buf = [0u8; 32];
                let mut k = 0usize;
                for (o, &l) in buf.iter_mut().zip(rest.iter().step_by(2)) {
                    *o = l;
                    k += 1;
                }
                super::block_u8(&buf[..k], t_low, t_high)
            };
            total = total.add(acc.moments(n)).add(tail);
        }
        total
    }
}

/// Moments of interleaved 8-bit RGB: the luminance of a block into a buffer, then `moments_u8`.
/// Compiled for AVX-512 and AVX2 besides the baseline, like `moments_u8`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512bw", "x86_64+avx2", "aarch64+neon"))]
fn moments_rgb_u8(sl: &[u8], t_low: u8, t_high: u8) -> Moments {
    let mut buf = [0u8; BLOCK_U8];
    let mut m = Moments::default();
    for c in sl.chunks(3 * BLOCK_U8) {
        let n = c.len() / 3;
        for (o, p) in buf.iter_mut().zip(c.chunks_exact(3)) {
            *o = luma_u16(p[0], p[1], p[2]);
        }
        m = m.add(moments_u8(&buf[..n], t_low, t_high));
    }
    m
}

/// `luma` of 8-bit levels in u16 lanes (twice as many per vector as u32): its largest sum,
/// 256 x 255 + 128, fits u16, so the result is the same.
#[inline(always)]
fn luma_u16(r: u8, g: u8, b: u8) -> u8 {
    ((54 * r as u16 + 183 * g as u16 + 19 * b as u16 + 128) >> 8) as u8
}

/// Moments of one sampled row: the vectorised kernels for contiguous 8-bit rows read at every
/// pixel, a per-pixel walk otherwise (strides, 16-bit, non-contiguous views).
fn moments_row<T: Pixel>(
    img: &Image<T>,
    grid: &Grid,
    y: usize,
    t_low: u32,
    t_high: u32,
) -> Moments {
    if t_high <= 255 {
        let (tl, th) = (t_low as u8, t_high as u8);
        let row = img
            .row_slice(y)
            .and_then(|(s, rgb)| T::bytes(s).map(|b| (b, rgb)));
        match row {
            Some((b, false)) if grid.step == 1 => return moments_u8(&b[grid.xs.clone()], tl, th),
            Some((b, true)) if grid.step == 1 => {
                return moments_rgb_u8(&b[grid.xs.start * 3..grid.xs.end * 3], tl, th)
            }
            // Strided: the sampled levels gathered a block at a time, then the same kernel.
            Some((b, true)) => {
                let px = b[grid.xs.start * 3..grid.xs.end * 3]
                    .chunks_exact(3)
                    .step_by(grid.step);
                return gathered(
                    px.map(|p| luma(p[0] as u32, p[1] as u32, p[2] as u32) as u8),
                    tl,
                    th,
                );
            }
            Some((b, false)) => {
                #[cfg(target_arch = "x86_64")]
                if grid.step == 2 {
                    if let Some(m) = avx2::moments_u8_even(&b[grid.xs.clone()], tl, th) {
                        return m;
                    }
                }
                return gathered(
                    b[grid.xs.clone()].iter().step_by(grid.step).copied(),
                    tl,
                    th,
                );
            }
            None => {}
        }
    }
    let mut m = Moments::default();
    img.for_each_level(y, grid.xs.clone(), grid.step, |l| {
        let j = l as u64;
        m.n += 1;
        m.s1 += j as u128;
        m.s2 += (j * j) as u128;
        // j < 2^16: j^3 < 2^48 fits u64.
        m.s3 += (j * j * j) as u128;
        m.low += (l <= t_low) as u64;
        m.high += (l >= t_high) as u64;
        m.max = m.max.max(l);
    });
    m
}

/// Moments of the whole-width image rows `ys` (stride 1): one kernel pass over them where they are
/// contiguous 8-bit memory, row by row otherwise.
fn moments_band<T: Pixel>(
    img: &Image<T>,
    grid: &Grid,
    ys: std::ops::Range<usize>,
    t_low: u32,
    t_high: u32,
) -> Moments {
    if t_high <= 255 {
        let (tl, th) = (t_low as u8, t_high as u8);
        match img
            .rows_slice(ys.clone())
            .and_then(|(s, rgb)| T::bytes(s).map(|b| (b, rgb)))
        {
            Some((b, false)) => return moments_u8(b, tl, th),
            Some((b, true)) => return moments_rgb_u8(b, tl, th),
            None => {}
        }
    }
    ys.map(|y| moments_row(img, grid, y, t_low, t_high))
        .fold(Moments::default(), Moments::add)
}

/// Moments of sampled 8-bit levels: gathered a block at a time into a buffer, then the kernel.
#[inline(always)]
fn gathered(levels: impl Iterator<Item = u8>, t_low: u8, t_high: u8) -> Moments {
    let mut buf = [0u8; BLOCK_U8];
    let (mut m, mut fill) = (Moments::default(), 0usize);
    for l in levels {
        buf[fill] = l;
        fill += 1;
        if fill == BLOCK_U8 {
            m = m.add(moments_u8(&buf, t_low, t_high));
            fill = 0;
        }
    }
    m.add(moments_u8(&buf[..fill], t_low, t_high))
}

/// The moments of the sampled pixels (luminance for RGB) of `img`, in parallel over rows.
pub fn moments<T: Pixel>(
    img: &Image<T>,
    bits: Option<u32>,
    cfg: &MetricsConfig,
) -> Result<(Moments, u32)> {
    let bits = resolve_bits::<T>(bits)?;
    let grid = cfg.sampling.grid(img.height(), img.width())?;
    let k = max_level(bits);
    let (t_low, t_high) = clamp_thresholds(k, &cfg.thresholds);
    let rows = grid.rows();
    let serial = rows * grid.cols() < SERIAL_PIXELS;
    let m = if grid.step == 1 && grid.xs == (0..img.width()) {
        // Whole rows: bands of them, each one pass where the band lies contiguous in memory.
        let bands = if serial {
            1
        } else {
            (rayon::current_num_threads() * 4).clamp(1, rows)
        };
        let band_rows = rows.div_ceil(bands).max(1);
        let band = |b: usize| {
            let lo = grid.ys.start + b * band_rows;
            let hi = (lo + band_rows).min(grid.ys.end);
            moments_band(img, &grid, lo..hi, t_low, t_high)
        };
        let n = rows.div_ceil(band_rows);
        if n <= 1 {
            (0..n).map(band).fold(Moments::default(), Moments::add)
        } else {
            (0..n)
                .into_par_iter()
                .map(band)
                .reduce(Moments::default, Moments::add)
        }
    } else {
        let row = |i: usize| moments_row(img, &grid, grid.row(i), t_low, t_high);
        if serial {
            (0..rows).map(row).fold(Moments::default(), Moments::add)
        } else {
            (0..rows)
                .into_par_iter()
                .with_min_len(8)
                .map(row)
                .reduce(Moments::default, Moments::add)
        }
    };
    if m.max > k {
        return Err(Error::value(
            "img",
            format!(
                "levels in [0, K = {k}] for a {bits}-bit image (pass bits= for the camera's depth)"
            ),
            format!("a pixel at level {}", m.max),
        ));
    }
    Ok((m, k))
}

/// The metrics of one image under `cfg`.
///
/// Computed from the exact integer moments of the levels (`moments`), not from a histogram; the
/// result is bit for bit `metrics_from_histogram` of `histogram`'s counts.
pub fn metrics<T: Pixel>(img: &Image<T>, cfg: &MetricsConfig) -> Result<Metrics> {
    cfg.validate()?;
    let (m, k) = moments(img, cfg.bits, cfg)?;
    if m.n == 0 {
        return Err(Error::value(
            "img",
            "at least one sampled pixel",
            "0 pixels",
        ));
    }
    Ok(m.metrics(k))
}

#[cfg(test)]
mod kernel_tests {
    use super::*;

    /// A deterministic xorshift stream of levels.
    fn levels(n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 56) as u8
            })
            .collect()
    }

    /// The moments summed pixel by pixel in u128, the definition.
    fn by_definition(sl: &[u8], t_low: u8, t_high: u8) -> Moments {
        let mut m = Moments::default();
        for &p in sl {
            let j = p as u128;
            m.n += 1;
            m.s1 += j;
            m.s2 += j * j;
            m.s3 += j * j * j;
            m.low += (p <= t_low) as u64;
            m.high += (p >= t_high) as u64;
            m.max = m.max.max(p as u32);
        }
        m
    }

    #[test]
    fn the_kernels_are_the_definition_at_every_block_edge() {
        let v = levels(40_000, 7);
        let lens = [
            0, 1, 2, 31, 32, 33, 63, 64, 1023, 1024, 1025, 8159, 8160, 8161, 16_320, 16_353, 40_000,
        ];
        for &(tl, th) in &[(5u8, 250u8), (0, 255), (127, 128), (254, 255), (0, 1)] {
            for &n in &lens {
                let want = by_definition(&v[..n], tl, th);
                assert_eq!(moments_u8(&v[..n], tl, th), want, "n {n} ({tl}, {th})");
                assert_eq!(moments_u8_portable(&v[..n], tl, th), want, "n {n}");
            }
        }
    }

    #[test]
    fn the_kernels_hold_the_extreme_levels_over_long_runs() {
        // All 0 makes every cube -2^21, the i32 lanes' worst case; all 255 the largest positive.
        for level in [0u8, 1, 127, 128, 129, 254, 255] {
            let v = vec![level; 3 * 8160 + 17];
            let want = by_definition(&v, 5, 250);
            assert_eq!(moments_u8(&v, 5, 250), want, "level {level}");
            assert_eq!(moments_u8_portable(&v, 5, 250), want, "level {level}");
        }
        // Alternating extremes.
        let v: Vec<u8> = (0..20_000)
            .map(|i| if i % 2 == 0 { 0 } else { 255 })
            .collect();
        assert_eq!(moments_u8(&v, 5, 250), by_definition(&v, 5, 250));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_every_other_pixel_kernel_is_the_definition() {
        let v = levels(40_000, 11);
        let lens = [
            0, 1, 2, 3, 63, 64, 65, 127, 128, 129, 16_319, 16_320, 16_321, 16_384, 39_999, 40_000,
        ];
        for &(tl, th) in &[(5u8, 250u8), (0, 255), (127, 128)] {
            for &n in &lens {
                let even: Vec<u8> = v[..n].iter().step_by(2).copied().collect();
                let want = by_definition(&even, tl, th);
                let got = avx2::moments_u8_even(&v[..n], tl, th);
                assert_eq!(got.is_some(), std::arch::is_x86_feature_detected!("avx2"));
                if let Some(m) = got {
                    assert_eq!(m, want, "n {n} ({tl}, {th})");
                }
            }
        }
        for level in [0u8, 255] {
            // The odd bytes differ from the even ones: they must not leak into the sums.
            let v: Vec<u8> = (0..3 * 16_320 + 9)
                .map(|i| if i % 2 == 0 { level } else { 255 - level })
                .collect();
            let even: Vec<u8> = v.iter().step_by(2).copied().collect();
            if let Some(m) = avx2::moments_u8_even(&v, 5, 250) {
                assert_eq!(m, by_definition(&even, 5, 250), "level {level}");
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_kernel_runs_where_the_cpu_has_it() {
        let v = levels(5000, 3);
        let got = avx2::moments_u8(&v, 5, 250);
        assert_eq!(got.is_some(), std::arch::is_x86_feature_detected!("avx2"));
        if let Some(m) = got {
            assert_eq!(m, by_definition(&v, 5, 250));
        }
    }
}

#[cfg(test)]
mod luma_tests {
    #[test]
    fn luma_u16_is_luma_on_every_colour() {
        for r in 0..=255u8 {
            for g in 0..=255u8 {
                for b in 0..=255u8 {
                    let want = crate::image::luma(r as u32, g as u32, b as u32) as u8;
                    assert_eq!(super::luma_u16(r, g, b), want, "({r}, {g}, {b})");
                }
            }
        }
    }
}
