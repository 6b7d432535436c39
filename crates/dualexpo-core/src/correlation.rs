//! The 1D correlation of RAFT-Stereo on the disparity band: C(x, y, d) = <F_l(x, y), F_r(x - d, y)> / sqrt(C)
//! for d in [0, D), its pyramid (mean of disparity pairs per level) and the radius-r lookup at the
//! current disparity, each with its backward pass so an encoder trains through it.
//!
//! Layouts: features channels-last `(B, H, W, C)` (contiguous C vectors for the dot products) or
//! channels-first `(B, C, H, W)` (`*_nchw`: each row gathered), volumes `(B, H, W, D)`, lookups
//! `(B, H, W, levels (2r + 1))` (`lookup_nhwc`) or `(B, levels (2r + 1), H, W)` (`lookup`). Work is
//! parallel over image rows, each written by one task: results do not depend on the thread count.

use crate::error::{Error, Result};
use num_traits::Float;
use rayon::prelude::*;

fn shape_err(arg: &str, expected: String, got: String) -> Error {
    Error::shape(arg, expected, got)
}

/// Dimensions of a channels-last feature map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    pub b: usize,
    pub h: usize,
    pub w: usize,
    pub c: usize,
}

impl Dims {
    pub fn len(&self) -> usize {
        self.b * self.h * self.w * self.c
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Sum of the partial sums, pairwise (halves added lane by lane): vector adds, not a scalar chain.
#[inline(always)]
fn hsum<F: Float>(mut acc: [F; LANES], tail: F) -> F {
    let mut n = LANES / 2;
    while n >= 1 {
        for k in 0..n {
            acc[k] = acc[k] + acc[k + n];
        }
        n /= 2;
    }
    acc[0] + tail
}

/// Partial sums per dot product: independent accumulation chains the compiler keeps in vector registers.
const LANES: usize = 16;
/// Disparities per block: one load of the left feature vector serves this many dot products.
const BLOCK: usize = 4;

#[inline(always)]
fn dot<F: Float>(a: &[F], b: &[F]) -> F {
    let mut acc = [F::zero(); LANES];
    let mut ca = a.chunks_exact(LANES);
    let mut cb = b.chunks_exact(LANES);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..LANES {
            acc[k] = acc[k] + x[k] * y[k];
        }
    }
    let mut s = F::zero();
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s = s + *x * *y;
    }
    hsum(acc, s)
}

/// `BLOCK` dot products of `a` with `b[0..BLOCK]` at once: each chunk of `a` is loaded once for all of
/// them (the volume's inner loop is bound by loads). With `FMA` (a target with fused multiply-add) each
/// term is one fused operation, else a product and a sum.
#[inline(always)]
fn dot_block<F: Float, const FMA: bool>(a: &[F], b: [&[F]; BLOCK]) -> [F; BLOCK] {
    // Four named accumulators (not an array of arrays): LLVM keeps each in a vector register.
    let (mut s0, mut s1, mut s2, mut s3) = (
        [F::zero(); LANES],
        [F::zero(); LANES],
        [F::zero(); LANES],
        [F::zero(); LANES],
    );
    let ca = a.chunks_exact(LANES);
    let tail = ca.remainder().len();
    let [b0, b1, b2, b3] = b;
    let it = ca
        .zip(b0.chunks_exact(LANES))
        .zip(b1.chunks_exact(LANES))
        .zip(b2.chunks_exact(LANES))
        .zip(b3.chunks_exact(LANES));
    let madd = |acc: F, x: F, y: F| if FMA { x.mul_add(y, acc) } else { acc + x * y };
    for ((((x, y0), y1), y2), y3) in it {
        for k in 0..LANES {
            s0[k] = madd(s0[k], x[k], y0[k]);
            s1[k] = madd(s1[k], x[k], y1[k]);
            s2[k] = madd(s2[k], x[k], y2[k]);
            s3[k] = madd(s3[k], x[k], y3[k]);
        }
    }
    let start = a.len() - tail;
    let fin = |acc: [F; LANES], bj: &[F]| {
        let mut t = F::zero();
        for k in start..a.len() {
            t = t + a[k] * bj[k];
        }
        hsum(acc, t)
    };
    [fin(s0, b0), fin(s1, b1), fin(s2, b2), fin(s3, b3)]
}

/// A 4 x 4 tile of the volume: dots of the rows `a[i]` (pixels x + i) with `b[m]` (pixels x - k + m - 3,
/// m = i - j + 3) for disparities k + j: out[i][j] = <a[i], b[i - j + 3]>. Sixteen dot products from
/// 4 + 7 loads per chunk (register blocking as in a matrix product): the volume's inner loop is
/// bound by loads from L2, and the tile reads each right row once for four pixels.
#[inline(always)]
fn dot_tile<F: Float, const FMA: bool>(a: [&[F]; 4], b: [&[F]; 7]) -> [[F; 4]; 4] {
    let mut s00 = [F::zero(); LANES];
    let mut s01 = [F::zero(); LANES];
    let mut s02 = [F::zero(); LANES];
    let mut s03 = [F::zero(); LANES];
    let mut s10 = [F::zero(); LANES];
    let mut s11 = [F::zero(); LANES];
    let mut s12 = [F::zero(); LANES];
    let mut s13 = [F::zero(); LANES];
    let mut s20 = [F::zero(); LANES];
    let mut s21 = [F::zero(); LANES];
    let mut s22 = [F::zero(); LANES];
    let mut s23 = [F::zero(); LANES];
    let mut s30 = [F::zero(); LANES];
    let mut s31 = [F::zero(); LANES];
    let mut s32 = [F::zero(); LANES];
    let mut s33 = [F::zero(); LANES];
    let c = a[0].len();
    let full = c - c % LANES;
    let madd = |acc: F, x: F, y: F| if FMA { x.mul_add(y, acc) } else { acc + x * y };
    let mut i = 0;
    while i < full {
        let ch =
            |r: &[F]| -> [F; LANES] { r[i..i + LANES].try_into().unwrap_or([F::zero(); LANES]) };
        let (x0, x1, x2, x3) = (ch(a[0]), ch(a[1]), ch(a[2]), ch(a[3]));
        let (y0, y1, y2, y3, y4, y5, y6) = (
            ch(b[0]),
            ch(b[1]),
            ch(b[2]),
            ch(b[3]),
            ch(b[4]),
            ch(b[5]),
            ch(b[6]),
        );
        for k in 0..LANES {
            s00[k] = madd(s00[k], x0[k], y3[k]);
            s01[k] = madd(s01[k], x0[k], y2[k]);
            s02[k] = madd(s02[k], x0[k], y1[k]);
            s03[k] = madd(s03[k], x0[k], y0[k]);
            s10[k] = madd(s10[k], x1[k], y4[k]);
            s11[k] = madd(s11[k], x1[k], y3[k]);
            s12[k] = madd(s12[k], x1[k], y2[k]);
            s13[k] = madd(s13[k], x1[k], y1[k]);
            s20[k] = madd(s20[k], x2[k], y5[k]);
            s21[k] = madd(s21[k], x2[k], y4[k]);
            s22[k] = madd(s22[k], x2[k], y3[k]);
            s23[k] = madd(s23[k], x2[k], y2[k]);
            s30[k] = madd(s30[k], x3[k], y6[k]);
            s31[k] = madd(s31[k], x3[k], y5[k]);
            s32[k] = madd(s32[k], x3[k], y4[k]);
            s33[k] = madd(s33[k], x3[k], y3[k]);
        }
        i += LANES;
    }
    let fin = |acc: [F; LANES], ar: &[F], br: &[F]| {
        let mut t = F::zero();
        for k in full..c {
            t = t + ar[k] * br[k];
        }
        hsum(acc, t)
    };
    [
        [
            fin(s00, a[0], b[3]),
            fin(s01, a[0], b[2]),
            fin(s02, a[0], b[1]),
            fin(s03, a[0], b[0]),
        ],
        [
            fin(s10, a[1], b[4]),
            fin(s11, a[1], b[3]),
            fin(s12, a[1], b[2]),
            fin(s13, a[1], b[1]),
        ],
        [
            fin(s20, a[2], b[5]),
            fin(s21, a[2], b[4]),
            fin(s22, a[2], b[3]),
            fin(s23, a[2], b[2]),
        ],
        [
            fin(s30, a[3], b[6]),
            fin(s31, a[3], b[5]),
            fin(s32, a[3], b[4]),
            fin(s33, a[3], b[3]),
        ],
    ]
}

fn check_features<F>(f1: &[F], f2: &[F], d: Dims, max_disp: usize) -> Result<()> {
    if d.is_empty() {
        return Err(shape_err(
            "fmap1",
            "non-empty (B, H, W, C) features".into(),
            format!("{d:?}"),
        ));
    }
    if f1.len() != d.len() {
        return Err(shape_err(
            "fmap1",
            format!("{} values for {d:?}", d.len()),
            format!("{}", f1.len()),
        ));
    }
    if f2.len() != d.len() {
        return Err(shape_err(
            "fmap2",
            format!("fmap1's shape {d:?}"),
            format!("{} values", f2.len()),
        ));
    }
    if max_disp == 0 {
        return Err(Error::value("max_disp", "an integer >= 1", 0));
    }
    Ok(())
}

/// One image row of the volume: `o` (W, D) from the rows `a`, `b` (W, C): 4 x 4 tiles of (pixel,
/// disparity) where the whole tile is inside the band, blocks of 4 disparities or single dot products at
/// the edges (same sums either way).
#[inline(always)]
fn volume_row<F: Float, const FMA: bool>(
    o: &mut [F],
    a: &[F],
    b: &[F],
    w: usize,
    c: usize,
    max_disp: usize,
    scale: F,
) {
    let row = |x: usize| &a[x * c..(x + 1) * c];
    let rrow = |x: usize| &b[x * c..(x + 1) * c];
    let mut x = 0;
    while x + 4 <= w {
        // Tiles k..k+4 need x - k - 3 >= 0 (every right pixel inside the row) and k + 4 <= max_disp.
        let mut k = 0;
        while k + 4 <= max_disp && k + 3 <= x {
            let t = dot_tile::<F, FMA>(
                [row(x), row(x + 1), row(x + 2), row(x + 3)],
                std::array::from_fn(|m| rrow(x + m - k - 3)),
            );
            for (i, ti) in t.iter().enumerate() {
                for (j, v) in ti.iter().enumerate() {
                    o[(x + i) * max_disp + k + j] = *v * scale;
                }
            }
            k += 4;
        }
        for i in 0..4 {
            volume_cells::<F, FMA>(o, row(x + i), b, x + i, k, c, max_disp, scale);
        }
        x += 4;
    }
    while x < w {
        volume_cells::<F, FMA>(o, row(x), b, x, 0, c, max_disp, scale);
        x += 1;
    }
}

/// The cells of pixel `x` from disparity `k0` on (to max_disp or the row's start): blocks of 4, then
/// single dot products.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn volume_cells<F: Float, const FMA: bool>(
    o: &mut [F],
    fa: &[F],
    b: &[F],
    x: usize,
    k0: usize,
    c: usize,
    max_disp: usize,
    scale: F,
) {
    let od = &mut o[x * max_disp..(x + 1) * max_disp];
    let n = max_disp.min(x + 1);
    let mut k = k0;
    while k + BLOCK <= n {
        let r = |j: usize| &b[(x - k - j) * c..(x - k - j + 1) * c];
        let s = dot_block::<F, FMA>(fa, [r(0), r(1), r(2), r(3)]);
        for j in 0..BLOCK {
            od[k + j] = s[j] * scale;
        }
        k += BLOCK;
    }
    for (kk, v) in od.iter_mut().enumerate().take(n).skip(k) {
        let xr = x - kk;
        *v = dot(fa, &b[xr * c..(xr + 1) * c]) * scale;
    }
}

/// The float32 row kernel compiled for AVX-512 and AVX2 besides the baseline, picked at run time:
/// the dot products are the volume's whole cost.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512vl+fma",
    "x86_64+avx2+avx+fma",
    "x86_64+avx2+avx",
    "x86_64+sse4.1"
))]
fn volume_row_f32(
    o: &mut [f32],
    a: &[f32],
    b: &[f32],
    w: usize,
    c: usize,
    max_disp: usize,
    scale: f32,
) {
    if multiversion::target::selected_target!().supports_feature_str("fma") {
        volume_row::<f32, true>(o, a, b, w, c, max_disp, scale)
    } else {
        volume_row::<f32, false>(o, a, b, w, c, max_disp, scale)
    }
}

/// Float types of the correlation: float32 takes the run-time dispatched kernel, float64 (used for
/// gradient checks) the portable one.
pub trait CorrFloat: Float + Send + Sync + 'static {
    fn volume_row(
        o: &mut [Self],
        a: &[Self],
        b: &[Self],
        w: usize,
        c: usize,
        max_disp: usize,
        scale: Self,
    );
}

impl CorrFloat for f32 {
    fn volume_row(
        o: &mut [f32],
        a: &[f32],
        b: &[f32],
        w: usize,
        c: usize,
        max_disp: usize,
        scale: f32,
    ) {
        volume_row_f32(o, a, b, w, c, max_disp, scale)
    }
}

impl CorrFloat for f64 {
    fn volume_row(
        o: &mut [f64],
        a: &[f64],
        b: &[f64],
        w: usize,
        c: usize,
        max_disp: usize,
        scale: f64,
    ) {
        volume_row::<f64, false>(o, a, b, w, c, max_disp, scale)
    }
}

/// The correlation volume on the band d in [0, max_disp): `(B, H, W, max_disp)`, zero where x - d < 0.
pub fn volume<F: CorrFloat>(f1: &[F], f2: &[F], d: Dims, max_disp: usize) -> Result<Vec<F>> {
    volume_in(f1, f2, d, max_disp, Layout::Last)
}

/// One row of the volume's backward pass: `o1`, `o2` (W, C) accumulate the gradients of the rows
/// `a`, `b` (W, C) from the volume row's gradient `gr` (W, D).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn backward_row<F: Float>(
    o1: &mut [F],
    o2: &mut [F],
    a: &[F],
    b: &[F],
    gr: &[F],
    w: usize,
    c: usize,
    max_disp: usize,
    scale: F,
) {
    for x in 0..w {
        let gx = &gr[x * max_disp..(x + 1) * max_disp];
        for (k, &gv) in gx.iter().enumerate().take(max_disp.min(x + 1)) {
            if gv == F::zero() {
                continue;
            }
            let xr = x - k;
            let s = gv * scale;
            for ch in 0..c {
                o1[x * c + ch] = o1[x * c + ch] + s * b[xr * c + ch];
                o2[xr * c + ch] = o2[xr * c + ch] + s * a[x * c + ch];
            }
        }
    }
}

fn check_grad<F>(g: &[F], d: Dims, max_disp: usize) -> Result<()> {
    if g.len() != d.b * d.h * d.w * max_disp {
        return Err(shape_err(
            "grad",
            format!("the volume's {} values", d.b * d.h * d.w * max_disp),
            format!("{}", g.len()),
        ));
    }
    Ok(())
}

fn inv_sqrt<F: Float>(c: usize) -> F {
    F::one() / F::from(c).unwrap_or(F::one()).sqrt()
}

/// Gradients of `volume` with respect to both feature maps, given the volume's gradient `g`.
pub fn volume_backward<F: Float + Send + Sync>(
    f1: &[F],
    f2: &[F],
    g: &[F],
    d: Dims,
    max_disp: usize,
) -> Result<(Vec<F>, Vec<F>)> {
    volume_backward_in(f1, f2, g, d, max_disp, Layout::Last)
}

// ---------------------------------------------------------------------------------------------
// Channels-first features (B, C, H, W), torch's layout: each task gathers its row of both maps into
// (W, C) buffers (cheap beside the W D C products) instead of a whole-tensor transpose beforehand.

/// Channels per step of the row gather: the writes of one step fill whole cache lines.
const GATHER: usize = 16;

/// Row `row` (= b H + y) of the channels-first map `f` into `buf` as (W, C).
fn gather_row<F: Float>(f: &[F], d: Dims, row: usize, buf: &mut [F]) {
    let (bi, y) = (row / d.h, row % d.h);
    let plane = d.h * d.w;
    let base = bi * d.c * plane + y * d.w;
    let mut c0 = 0;
    while c0 < d.c {
        let n = GATHER.min(d.c - c0);
        let mut src: [&[F]; GATHER] = [&[]; GATHER];
        for (j, s) in src.iter_mut().enumerate().take(n) {
            let start = base + (c0 + j) * plane;
            *s = &f[start..start + d.w];
        }
        for (x, dst) in buf.chunks_exact_mut(d.c).enumerate() {
            for (v, s) in dst[c0..c0 + n].iter_mut().zip(&src) {
                *v = s[x];
            }
        }
        c0 += n;
    }
}

/// Rows per task: few enough tasks that the per-task gather buffers are allocated rarely.
fn rows_per_task(d: Dims) -> usize {
    (d.b * d.h / (4 * rayon::current_num_threads().max(1))).max(1)
}

/// `volume` of channels-first features (B, C, H, W): the same `(B, H, W, max_disp)` volume.
pub fn volume_nchw<F: CorrFloat>(f1: &[F], f2: &[F], d: Dims, max_disp: usize) -> Result<Vec<F>> {
    volume_in(f1, f2, d, max_disp, Layout::First)
}

/// `volume_backward` of channels-first features: gradients (B, C, H, W).
pub fn volume_backward_nchw<F: Float + Send + Sync>(
    f1: &[F],
    f2: &[F],
    g: &[F],
    d: Dims,
    max_disp: usize,
) -> Result<(Vec<F>, Vec<F>)> {
    volume_backward_in(f1, f2, g, d, max_disp, Layout::First)
}

/// The layout of a pair of feature maps: channels-last rows are sliced as they are, channels-first
/// ones gathered into a per-task buffer.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layout {
    Last,
    First,
}

impl Layout {
    /// Row `r` (= b H + y) of `f` as (W, C): a slice of `f`, or `buf` filled by the gather.
    #[inline(always)]
    fn row<'a, F: Float>(self, f: &'a [F], d: Dims, r: usize, buf: &'a mut [F]) -> &'a [F] {
        match self {
            Layout::Last => &f[r * d.w * d.c..(r + 1) * d.w * d.c],
            Layout::First => {
                gather_row(f, d, r, buf);
                buf
            }
        }
    }

    /// The per-task row buffers: needed for the gather only.
    fn buffers<F: Float>(self, d: Dims) -> (Vec<F>, Vec<F>) {
        let n = if self == Layout::First { d.w * d.c } else { 0 };
        (vec![F::zero(); n], vec![F::zero(); n])
    }
}

fn volume_in<F: CorrFloat>(
    f1: &[F],
    f2: &[F],
    d: Dims,
    max_disp: usize,
    layout: Layout,
) -> Result<Vec<F>> {
    check_features(f1, f2, d, max_disp)?;
    let scale = inv_sqrt::<F>(d.c);
    let mut out = crate::alloc("max_disp", &[d.b, d.h, d.w, max_disp], F::zero())?;
    out.par_chunks_mut(d.w * max_disp)
        .enumerate()
        .with_min_len(rows_per_task(d))
        .for_each_init(
            || layout.buffers(d),
            |(ba, bb), (r, o)| {
                let (a, b) = (layout.row(f1, d, r, ba), layout.row(f2, d, r, bb));
                F::volume_row(o, a, b, d.w, d.c, max_disp, scale);
            },
        );
    Ok(out)
}

fn volume_backward_in<F: Float + Send + Sync>(
    f1: &[F],
    f2: &[F],
    g: &[F],
    d: Dims,
    max_disp: usize,
    layout: Layout,
) -> Result<(Vec<F>, Vec<F>)> {
    check_features(f1, f2, d, max_disp)?;
    check_grad(g, d, max_disp)?;
    let scale = inv_sqrt::<F>(d.c);
    let row = d.w * d.c;
    // Rows in parallel into channels-last gradients (then, for channels-first maps, one parallel pass
    // to channels-first planes).
    let mut g1 = crate::alloc("fmap1", &[f1.len()], F::zero())?;
    let mut g2 = crate::alloc("fmap2", &[f2.len()], F::zero())?;
    g1.par_chunks_mut(row)
        .zip(g2.par_chunks_mut(row))
        .zip(g.par_chunks(d.w * max_disp))
        .enumerate()
        .with_min_len(rows_per_task(d))
        .for_each_init(
            || layout.buffers(d),
            |(ba, bb), (r, ((o1, o2), gr))| {
                let (a, b) = (layout.row(f1, d, r, ba), layout.row(f2, d, r, bb));
                backward_row(o1, o2, a, b, gr, d.w, d.c, max_disp, scale);
            },
        );
    Ok(match layout {
        Layout::Last => (g1, g2),
        Layout::First => (to_nchw(&g1, d), to_nchw(&g2, d)),
    })
}

/// (B, H, W, C) -> (B, C, H, W), parallel over output planes.
fn to_nchw<F: Float + Send + Sync>(v: &[F], d: Dims) -> Vec<F> {
    let plane = d.h * d.w;
    let mut out = vec![F::zero(); v.len()];
    out.par_chunks_mut(plane.max(1))
        .enumerate()
        .for_each(|(bc, o)| {
            let (bi, ch) = (bc / d.c, bc % d.c);
            let src = &v[bi * plane * d.c..(bi + 1) * plane * d.c];
            for (p, x) in o.iter_mut().enumerate() {
                *x = src[p * d.c + ch];
            }
        });
    out
}

/// Mean of disparity pairs of a `(N, D)` volume (N = B H W): `(N, floor(D / 2))`.
pub fn pool_pairs<F: Float + Send + Sync>(v: &[F], n: usize, disp: usize) -> Result<Vec<F>> {
    if v.len() != n * disp || disp < 2 {
        return Err(shape_err(
            "volume",
            format!("{n} x D values with D >= 2"),
            format!("{} (D = {disp})", v.len()),
        ));
    }
    let half = F::from(0.5).unwrap_or(F::one());
    let d2 = disp / 2;
    let mut out = crate::alloc("volume", &[n, d2], F::zero())?;
    out.par_chunks_mut(d2.max(1) * 256)
        .zip(v.par_chunks(disp * 256))
        .for_each(|(o, s)| {
            for (oo, ss) in o.chunks_mut(d2).zip(s.chunks(disp)) {
                for k in 0..d2 {
                    oo[k] = (ss[2 * k] + ss[2 * k + 1]) * half;
                }
            }
        });
    Ok(out)
}

/// Gradient of `pool_pairs`: each pair member gets half its mean's gradient (an odd last one, none).
pub fn pool_pairs_backward<F: Float + Send + Sync>(
    g: &[F],
    n: usize,
    disp: usize,
) -> Result<Vec<F>> {
    let d2 = disp / 2;
    if g.len() != n * d2 || disp < 2 {
        return Err(shape_err(
            "grad",
            format!("{n} x {d2} values"),
            format!("{}", g.len()),
        ));
    }
    let half = F::from(0.5).unwrap_or(F::one());
    let mut out = crate::alloc("grad", &[n, disp], F::zero())?;
    out.par_chunks_mut(disp * 256)
        .zip(g.par_chunks(d2 * 256))
        .for_each(|(o, gg)| {
            for (oo, g2) in o.chunks_mut(disp).zip(gg.chunks(d2)) {
                for k in 0..d2 {
                    oo[2 * k] = g2[k] * half;
                    oo[2 * k + 1] = g2[k] * half;
                }
            }
        });
    Ok(out)
}

/// Lookup of every level at once: for each pixel, level l's volume at disparity
/// `disp / 2^l + r - j`, j = 0..=2r (RAFT-Stereo's order: increasing target column), linearly
/// interpolated (zero outside [0, D_l - 1]); output `(B, L (2r + 1), H, W)`: `lookup_nhwc`'s result
/// transposed to channel planes.
pub fn lookup<F: Float + Send + Sync>(
    vols: &[(&[F], usize)],
    disp: &[F],
    b: usize,
    h: usize,
    w: usize,
    radius: usize,
) -> Result<Vec<F>> {
    let last = lookup_nhwc(vols, disp, b, h, w, radius)?;
    Ok(to_nchw(
        &last,
        Dims {
            b,
            h,
            w,
            c: (2 * radius + 1) * vols.len(),
        },
    ))
}

/// The lookup's radius: 2 r + 1 taps per level must fit the volume's band many times over.
const MAX_RADIUS: usize = 1 << 16;

fn check_radius(radius: usize) -> Result<()> {
    if radius > MAX_RADIUS {
        return Err(Error::value(
            "radius",
            format!("an integer in 0..={MAX_RADIUS}"),
            radius,
        ));
    }
    Ok(())
}

fn check_lookup<F>(vols: &[(&[F], usize)], disp: &[F], b: usize, h: usize, w: usize) -> Result<()> {
    let n = b * h * w;
    if disp.len() != n {
        return Err(shape_err(
            "disparity",
            format!("(B, H, W) = {b}x{h}x{w} values"),
            format!("{}", disp.len()),
        ));
    }
    for (v, dl) in vols {
        if v.len() != n * dl || *dl == 0 {
            return Err(shape_err(
                "volumes",
                format!("{n} x D values per level"),
                format!("{} (D = {dl})", v.len()),
            ));
        }
    }
    Ok(())
}

/// `lookup` with its output channels-last, `(B, H, W, L (2r + 1))`: each pixel's L (2r + 1) values
/// are contiguous, so rows are written in parallel straight into the result (no tile buffer, no
/// transpose). As a torch tensor it is the (B, C, H, W) lookup in channels-last memory format, the
/// layout the network's convolutions run in.
pub fn lookup_nhwc<F: Float + Send + Sync>(
    vols: &[(&[F], usize)],
    disp: &[F],
    b: usize,
    h: usize,
    w: usize,
    radius: usize,
) -> Result<Vec<F>> {
    check_lookup(vols, disp, b, h, w)?;
    check_radius(radius)?;
    let taps = 2 * radius + 1;
    let ch = taps * vols.len();
    let r = F::from(radius).unwrap_or(F::zero());
    let mut out = crate::alloc("volumes", &[b, h, w, ch], F::zero())?;
    out.par_chunks_mut(ch * w).enumerate().for_each(|(row, o)| {
        for x in 0..w {
            let p = row * w + x;
            for (l, (v, dl)) in vols.iter().enumerate() {
                let inv = F::one() / F::from(1u64 << l).unwrap_or(F::one());
                let at = x * ch + l * taps;
                sample_taps(
                    &v[p * dl..(p + 1) * dl],
                    disp[p] * inv + r,
                    &mut o[at..at + taps],
                );
            }
        }
    });
    Ok(out)
}

/// The `taps` samples of one pixel's volume row `v` at `pos - j`, j = 0..taps, linear (zero outside
/// [0, D - 1]): all share one floor and one fraction, and away from the band's ends no bounds checks.
#[inline(always)]
fn sample_taps<F: Float>(v: &[F], pos: F, out: &mut [F]) {
    let taps = out.len();
    let Some((i0, t)) = split(pos) else {
        out.fill(F::zero());
        return;
    };
    let u = F::one() - t;
    let dl = v.len() as i64;
    let lo = i0 + 1 - taps as i64;
    if lo >= 0 && i0 + 1 < dl {
        // The window v[i0 - taps + 1 ..= i0 + 1]: tap j interpolates its pair taps - 1 - j.
        let win = &v[lo as usize..lo as usize + taps + 1];
        let (lower, upper) = (&win[..taps], &win[1..]);
        for (j, o) in out.iter_mut().enumerate() {
            *o = lower[taps - 1 - j] * u + upper[taps - 1 - j] * t;
        }
    } else {
        let at = |i: i64| {
            if i >= 0 && i < dl {
                v[i as usize]
            } else {
                F::zero()
            }
        };
        for (j, o) in out.iter_mut().enumerate() {
            let i = i0 - j as i64;
            *o = at(i) * u + at(i + 1) * t;
        }
    }
}

/// (floor, fraction) of a sample position; None where it is not finite or beyond any band.
#[inline(always)]
fn split<F: Float>(pos: F) -> Option<(i64, F)> {
    if !pos.is_finite() || pos.abs() > F::from(1u64 << 40).unwrap_or(F::max_value()) {
        return None;
    }
    // floor by truncation and a correction: `floor` is a library call on baseline x86-64 (no SSE4.1).
    let mut i = pos.to_i64()?;
    let mut x0 = F::from(i)?;
    if x0 > pos {
        i -= 1;
        x0 = x0 - F::one();
    }
    Some((i, pos - x0))
}

/// Gradient of one level's lookup with respect to its volume (the disparity is not differentiated:
/// RAFT detaches it between iterations).
#[allow(clippy::too_many_arguments)]
pub fn lookup_backward<F: Float + Send + Sync>(
    grad_out: &[F],
    dl: usize,
    disp: &[F],
    b: usize,
    h: usize,
    w: usize,
    level: u32,
    radius: usize,
    channels: usize,
    offset: usize,
) -> Result<Vec<F>> {
    check_offset(radius, channels, offset)?;
    let hw = h * w;
    lookup_backward_at(
        grad_out,
        dl,
        disp,
        b,
        h,
        w,
        level,
        radius,
        channels,
        |pix, k| (pix / hw * channels + offset + k) * hw + pix % hw,
    )
}

/// `lookup_backward` for a channels-last output gradient `(B, H, W, channels)` (`lookup_nhwc`'s layout).
#[allow(clippy::too_many_arguments)]
pub fn lookup_backward_nhwc<F: Float + Send + Sync>(
    grad_out: &[F],
    dl: usize,
    disp: &[F],
    b: usize,
    h: usize,
    w: usize,
    level: u32,
    radius: usize,
    channels: usize,
    offset: usize,
) -> Result<Vec<F>> {
    check_offset(radius, channels, offset)?;
    lookup_backward_at(
        grad_out,
        dl,
        disp,
        b,
        h,
        w,
        level,
        radius,
        channels,
        |pix, k| pix * channels + offset + k,
    )
}

fn check_offset(radius: usize, channels: usize, offset: usize) -> Result<()> {
    if offset + 2 * radius + 1 > channels {
        return Err(shape_err(
            "grad",
            format!(
                "a level's {} taps from channel {offset} within {channels}",
                2 * radius + 1
            ),
            format!("{channels} channels"),
        ));
    }
    Ok(())
}

/// The backward pass with the output gradient of (pixel, tap k) at `index(pixel, k)`.
#[allow(clippy::too_many_arguments)]
fn lookup_backward_at<F: Float + Send + Sync>(
    grad_out: &[F],
    dl: usize,
    disp: &[F],
    b: usize,
    h: usize,
    w: usize,
    level: u32,
    radius: usize,
    channels: usize,
    index: impl Fn(usize, usize) -> usize + Sync,
) -> Result<Vec<F>> {
    check_radius(radius)?;
    let n = b * h * w;
    let taps = 2 * radius + 1;
    if grad_out.len() != b * channels * h * w || taps > channels || disp.len() != n {
        return Err(shape_err(
            "grad",
            format!("(B, {channels}, H, W) and (B, H, W) disparity"),
            format!("{}", grad_out.len()),
        ));
    }
    let inv = F::one() / F::from(1u64 << level).unwrap_or(F::one());
    let mut gv = crate::alloc("grad", &[n, dl], F::zero())?;
    // Parallel over pixels: each owns its volume row and gathers from every tap's gradient.
    gv.par_chunks_mut(dl).enumerate().for_each(|(pix, g)| {
        let Some((i0, t)) = split(disp[pix] * inv + F::from(radius).unwrap_or(F::zero())) else {
            return;
        };
        let dl = dl as i64;
        for k in 0..taps {
            let go = grad_out[index(pix, k)];
            if go == F::zero() {
                continue;
            }
            let i = i0 - k as i64;
            if i >= 0 && i < dl {
                g[i as usize] = g[i as usize] + go * (F::one() - t);
            }
            if i + 1 >= 0 && i + 1 < dl {
                g[(i + 1) as usize] = g[(i + 1) as usize] + go * t;
            }
        }
    });
    Ok(gv)
}
