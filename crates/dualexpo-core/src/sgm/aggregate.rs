//! Semi-global aggregation (Hirschmueller, PAMI 2008, Eq. 13 summed over paths) in two passes over
//! the rows, each row's work done while its data is in cache:
//!
//! 1. top to bottom: V(y), row y's fused costs (computed beforehand, rows in parallel, where they
//!    are kept) and the paths coming from above (dy > 0), into S(y); then H(y), the horizontal paths
//!    of row y on the same costs, added to S(y). H(y) runs as a task of its own, beside V(y + 1),
//!    which needs only V(y).
//! 2. bottom to top: row y's costs again and the paths coming from below (dy < 0), added to S(y),
//!    which is then complete; its selection runs as a task of its own, beside the next row.
//!
//! S (H x W x D u16) is kept whole; the costs too where both fit in `KEEP_COSTS_BYTES`, else they
//! are computed again in pass 2.

use super::cost::FusedCosts;
use super::select::{select_row, RowOut};
use super::{Kernel, Matched, Params, COST_SCALE};
use crate::error::{alloc, Error, Result};
use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

/// P2 in cost units for each guide difference 0..=255 (constant where `p2_gradient` is 0).
pub(crate) fn p2_table(params: &Params) -> [u16; 256] {
    let (p1, p2) = (params.p1 as f32, params.p2 as f32);
    let t = params.p2_gradient;
    let mut lut = [0u16; 256];
    for (g, o) in lut.iter_mut().enumerate() {
        let v = if t > 0.0 {
            (p2 / (1.0 + g as f32 / t)).max(p1)
        } else {
            p2
        };
        *o = (v * COST_SCALE as f32).round() as u16;
    }
    lut
}

/// L of one pixel is kept with a guard either side: `[MAX, L(0), ..., L(D - 1), MAX]` (D + 2 u16),
/// so that d - 1 and d + 1 exist for every d and one loop covers all disparities (a saturated
/// guard plus P1 is never the minimum).
const GUARD: usize = 2;

/// One step of Eq. 13 at one pixel: `out[1 + d]` = C(d) + min(prev[d], prev[d +- 1] + P1,
/// min(prev) + P2) - min(prev), `prev` and `out` with guards; `acc[d]` += out (`ADD`) or = out.
/// Returns min(out).
#[inline(always)]
fn step<const ADD: bool>(
    c: &[u8],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    acc: &mut [u16],
) -> u16 {
    let n = c.len();
    let (out, acc, prev) = (&mut out[1..n + 1], &mut acc[..n], &prev[..n + GUARD]);
    let jump = prev_min.saturating_add(p2);
    let cell = |lo: u16, mid: u16, hi: u16, cc: u8, a: &mut u16| {
        let best = mid
            .min(lo.saturating_add(p1))
            .min(hi.saturating_add(p1))
            .min(jump);
        let v = (best - prev_min).saturating_add(cc as u16);
        *a = if ADD { a.saturating_add(v) } else { v };
        v
    };
    // Blocks of 16 disparities (one AVX2 vector of u16) with fixed bounds, which the compiler
    // vectorises whatever the call site; the rest one by one.
    const B: usize = 16;
    let full = n / B * B;
    let mut mins = [u16::MAX; B];
    for k0 in (0..full).step_by(B) {
        let (o, a) = (&mut out[k0..k0 + B], &mut acc[k0..k0 + B]);
        let (lo, mid, hi) = (
            &prev[k0..k0 + B],
            &prev[k0 + 1..k0 + 1 + B],
            &prev[k0 + 2..k0 + 2 + B],
        );
        let cc = &c[k0..k0 + B];
        for i in 0..B {
            let v = cell(lo[i], mid[i], hi[i], cc[i], &mut a[i]);
            o[i] = v;
            mins[i] = mins[i].min(v);
        }
    }
    let mut m = mins.iter().copied().min().unwrap_or(u16::MAX);
    for k in full..n {
        let v = cell(prev[k], prev[k + 1], prev[k + 2], c[k], &mut acc[k]);
        out[k] = v;
        m = m.min(v);
    }
    m
}

/// The start of a path: L = C (`out` with guards); `acc` += L (`ADD`) or = L. Returns min(L).
#[inline(always)]
fn start<const ADD: bool>(c: &[u8], out: &mut [u16], acc: &mut [u16]) -> u16 {
    let n = c.len();
    let mut m = u16::MAX;
    for ((o, a), &cc) in out[1..n + 1].iter_mut().zip(acc[..n].iter_mut()).zip(c) {
        *o = cc as u16;
        *a = if ADD { a.saturating_add(*o) } else { *o };
        m = m.min(*o);
    }
    m
}

/// A buffer of `pixels` guarded L vectors of `d` disparities, guards set.
fn guarded(pixels: usize, d: usize) -> Result<Vec<u16>> {
    alloc::<u16>("max_disp", &[pixels, d + GUARD], u16::MAX)
}

/// What every stage reads: the parameters in cost units and the guide.
struct Ctx<'a> {
    w: usize,
    d: usize,
    p1: u16,
    p2: [u16; 256],
    guide: Option<&'a [u8]>,
}

impl Ctx<'_> {
    #[inline(always)]
    fn p2_at(&self, a: usize, b: usize) -> u16 {
        match self.guide {
            Some(g) => self.p2[g[a].abs_diff(g[b]) as usize],
            None => self.p2[0],
        }
    }
}

/// What a matcher keeps between calls at one size: S, the cost rows in flight and the paths' last
/// rows, so that a camera loop allocates (and the system zeroes) nothing after its first frame.
pub struct Buffers {
    /// Bytes S and the costs may take together for the costs to be kept.
    budget: usize,
    s: Vec<u16>,
    /// The cost volume, where it fits in `KEEP_COSTS_BYTES` beside S (else empty: pass 2 computes
    /// the costs again).
    c: Vec<u8>,
    rows: RowPool,
    rings: Vec<Ring>,
}

/// The most bytes S and the cost volume may take together for the costs to be kept (3 bytes per
/// pixel and disparity): 640x384 with 128 disparities keeps them, 1280x384 with 192 does not.
pub const KEEP_COSTS_BYTES: usize = 256 << 20;

impl Default for Buffers {
    fn default() -> Buffers {
        Buffers::with_budget(KEEP_COSTS_BYTES)
    }
}

impl Buffers {
    /// Buffers that keep the cost volume only where S and it take at most `bytes` (0: never).
    pub fn with_budget(bytes: usize) -> Buffers {
        Buffers {
            budget: bytes,
            s: Vec::new(),
            c: Vec::new(),
            rows: RowPool::default(),
            rings: Vec::new(),
        }
    }

    fn prepare(&mut self, h: usize, w: usize, d: usize, dirs: usize) -> Result<()> {
        let n = h.checked_mul(w).and_then(|v| v.checked_mul(d));
        if n != Some(self.s.len()) {
            self.s = Vec::new(); // the old volume goes before the new one is had
            self.s = alloc::<u16>("max_disp", &[h, w, d], 0)?;
            self.rows.lock().unwrap_or_else(|e| e.into_inner()).clear();
            self.rings.clear();
            self.c = Vec::new();
            if h * w * d * 3 <= self.budget {
                self.c = alloc::<u8>("max_disp", &[h, w, d], 0)?;
            }
        }
        let fits = self.rings.first().map_or(true, |r| {
            r.m[0].len() == w && r.l[0].len() == w * (d + GUARD)
        });
        if !fits {
            self.rings.clear();
        }
        while self.rings.len() < dirs {
            let l = || guarded(w, d);
            let m = || alloc::<u16>("max_disp", &[w], 0);
            self.rings.push(Ring {
                l: [l()?, l()?, l()?],
                m: [m()?, m()?, m()?],
            });
        }
        Ok(())
    }
}

type RowPool = std::sync::Mutex<Vec<Vec<u8>>>;

/// A cost row of `n` bytes, recycled where one is free.
fn take_row(pool: &RowPool, n: usize) -> Result<Vec<u8>> {
    let free = pool.lock().unwrap_or_else(|e| e.into_inner()).pop();
    match free {
        Some(v) if v.len() == n => Ok(v),
        _ => alloc::<u8>("max_disp", &[n], 0),
    }
}

fn give_row(pool: &RowPool, v: Vec<u8>) {
    pool.lock().unwrap_or_else(|e| e.into_inner()).push(v);
}

/// The aggregated volume S of `costs` (H x W x D, row-major, D contiguous).
pub fn aggregate(
    costs: &FusedCosts,
    guide: Option<ArrayView2<'_, u8>>,
    params: &Params,
) -> Result<Vec<u16>> {
    let guide = check(costs, guide, params)?;
    let mut b = Buffers::default();
    rayon::scope(|_| passes(&mut b, costs, guide.as_deref(), params, None))?;
    Ok(b.s)
}

/// Aggregation and selection (`select::select_row` on each finished row): the disparities of
/// `costs`, with `buffers` reused.
pub fn aggregate_and_select(
    buffers: &mut Buffers,
    costs: &FusedCosts,
    guide: Option<ArrayView2<'_, u8>>,
    params: &Params,
) -> Result<Matched> {
    let guide = check(costs, guide, params)?;
    let (h, w) = costs.dim();
    let mut disp = alloc("max_disp", &[h, w], 0f32)?;
    let mut valid = alloc("max_disp", &[h, w], false)?;
    let mut conf = alloc("max_disp", &[h, w], 0f32)?;
    let outs: Vec<RowOut<'_>> = disp
        .chunks_mut(w)
        .zip(valid.chunks_mut(w))
        .zip(conf.chunks_mut(w))
        .map(|((d, v), c)| RowOut {
            disparity: d,
            valid: v,
            confidence: c,
        })
        .collect();
    rayon::scope(|_| passes(buffers, costs, guide.as_deref(), params, Some(outs)))?;
    let arr = |v, what: &str| {
        Array2::from_shape_vec((h, w), v).map_err(|e| Error::shape(what, "(H, W)", e.to_string()))
    };
    Ok(Matched {
        disparity: arr(disp, "disparity")?,
        valid: Array2::from_shape_vec((h, w), valid)
            .map_err(|e| Error::shape("valid", "(H, W)", e.to_string()))?,
        confidence: arr(conf, "confidence")?,
    })
}

fn check(
    costs: &FusedCosts,
    guide: Option<ArrayView2<'_, u8>>,
    params: &Params,
) -> Result<Option<Vec<u8>>> {
    params.validate()?;
    let (h, w) = costs.dim();
    let d = costs.disparities();
    if d != params.disparities {
        return Err(Error::value(
            "max_disp",
            format!("the costs' {d} disparities"),
            params.disparities,
        ));
    }
    match guide {
        Some(g) if g.dim() != (h, w) => Err(Error::shape(
            "guide",
            format!("the images' size ({h}, {w})"),
            format!("{:?}", g.dim()),
        )),
        Some(g) => Ok(Some(g.iter().copied().collect())),
        None if params.p2_gradient > 0.0 => Err(Error::value(
            "guide",
            "an image where p2_gradient > 0",
            "None",
        )),
        None => Ok(None),
    }
}

/// A path's last rows: L (W x D) and min_k L (W) of rows y % 3.
struct Ring {
    l: [Vec<u16>; 3],
    m: [Vec<u16>; 3],
}

/// Both passes (S out in `buffers`); with `outs`, each finished row is selected into its `RowOut`.
/// The tasks it spawns are the rows' second halves.
fn passes(
    buffers: &mut Buffers,
    costs: &FusedCosts,
    guide: Option<&[u8]>,
    params: &Params,
    outs: Option<Vec<RowOut<'_>>>,
) -> Result<()> {
    let (h, w) = costs.dim();
    let d = params.disparities;
    let ctx = Ctx {
        w,
        d,
        p1: params.p1 * COST_SCALE,
        p2: p2_table(params),
        guide,
    };
    let kernel = params.kernel;
    let dirs = params.paths.directions();
    let down: Vec<(isize, isize)> = dirs.iter().copied().filter(|r| r.1 > 0).collect();
    let up: Vec<(isize, isize)> = dirs.iter().copied().filter(|r| r.1 < 0).collect();
    buffers.prepare(h, w, d, down.len().max(up.len()))?;
    let threads = rayon::current_num_threads().max(1);
    // Chunks of a row for the vertical work: one per thread, at least 32 pixels.
    let cw = w.div_ceil(threads).max(32).min(w);
    let ctx = &ctx;
    let Buffers {
        s,
        c: cvol,
        rows,
        rings,
        ..
    } = buffers;
    let pool: &RowPool = rows;
    let keep = !cvol.is_empty();
    // The kept costs first, rows in parallel (they depend on nothing): the passes then only read them.
    if keep {
        cvol.par_chunks_mut(w * d)
            .enumerate()
            .for_each(|(y, c)| costs.row(y, 0, w, c));
    }
    // Pass 1.
    let res = rayon::scope(|sc| -> Result<()> {
        let mut kept = cvol.chunks_mut(w * d);
        for (y, srow) in s.chunks_mut(w * d).enumerate() {
            let rings = &mut rings[..down.len()];
            match kept.next() {
                Some(c) => {
                    vertical(
                        kernel,
                        ctx,
                        costs,
                        &down,
                        rings,
                        (y, h, cw),
                        c,
                        false,
                        srow,
                        true,
                    );
                    let c: &[u8] = c;
                    sc.spawn(move |_| horizontal(kernel, ctx, y, c, srow));
                }
                None => {
                    let mut c = take_row(pool, w * d)?;
                    vertical(
                        kernel,
                        ctx,
                        costs,
                        &down,
                        rings,
                        (y, h, cw),
                        &mut c,
                        true,
                        srow,
                        true,
                    );
                    sc.spawn(move |_| {
                        horizontal(kernel, ctx, y, &c, srow);
                        give_row(pool, c);
                    });
                }
            }
        }
        Ok(())
    });
    // Pass 2.
    res.and_then(|()| {
        let mut c = if keep {
            Vec::new()
        } else {
            take_row(pool, w * d)?
        };
        let mut outs = outs.map(|o| o.into_iter().map(Some).collect::<Vec<_>>());
        rayon::scope(|sc| {
            for (y, srow) in s.chunks_mut(w * d).enumerate().rev() {
                let rings = &mut rings[..up.len()];
                let (row, compute) = if keep {
                    (&mut cvol[y * w * d..][..w * d], false)
                } else {
                    (&mut c[..], true)
                };
                vertical(
                    kernel,
                    ctx,
                    costs,
                    &up,
                    rings,
                    (y, h, cw),
                    row,
                    compute,
                    srow,
                    false,
                );
                if let Some(out) = outs.as_mut().and_then(|o| o[y].take()) {
                    let srow: &[u16] = srow;
                    sc.spawn(move |_| {
                        let mut right = vec![u32::MAX; w];
                        select_row(kernel, srow, d, params, &mut right, out);
                    });
                }
            }
        });
        if !keep {
            give_row(pool, c);
        }
        Ok(())
    })
}

/// Row y's costs (into `c` where `compute`, else read from it) and the paths `dirs` (all from
/// above or all from below), added to `srow` (written, where `assign`); in chunks of `cw` pixels
/// in parallel. `at`: (y, the image's height, cw).
#[allow(clippy::too_many_arguments)]
fn vertical(
    kernel: Kernel,
    ctx: &Ctx<'_>,
    costs: &FusedCosts,
    dirs: &[(isize, isize)],
    ring: &mut [Ring],
    (y, h, cw): (usize, usize, usize),
    c: &mut [u8],
    compute: bool,
    srow: &mut [u16],
    assign: bool,
) {
    let d = ctx.d;
    let slot = y % 3;
    let mut cur_l: Vec<Vec<u16>> = ring
        .iter_mut()
        .map(|r| std::mem::take(&mut r.l[slot]))
        .collect();
    let mut cur_m: Vec<Vec<u16>> = ring
        .iter_mut()
        .map(|r| std::mem::take(&mut r.m[slot]))
        .collect();
    {
        let mut tasks: Vec<Task<'_>> = srow
            .chunks_mut(cw * d)
            .zip(c.chunks_mut(cw * d))
            .enumerate()
            .map(|(k, (sc, cc))| Task {
                x0: k * cw,
                assign,
                s: sc,
                c: cc,
                l: Vec::with_capacity(dirs.len()),
                m: Vec::with_capacity(dirs.len()),
            })
            .collect();
        for (lv, mv) in cur_l.iter_mut().zip(cur_m.iter_mut()) {
            let lchunks = lv.chunks_mut(cw * (d + GUARD));
            for (t, (lc, mc)) in tasks.iter_mut().zip(lchunks.zip(mv.chunks_mut(cw))) {
                t.l.push(lc);
                t.m.push(mc);
            }
        }
        let ring = &*ring;
        let prev = |r: usize, yy: usize| (&ring[r].l[yy % 3][..], &ring[r].m[yy % 3][..]);
        tasks.into_par_iter().for_each(|mut t| {
            let n = t.s.len() / d;
            if compute {
                costs.row(y, t.x0, t.x0 + n, t.c);
            }
            chunk(kernel, ctx, dirs, h, y, &mut t, &prev);
        });
    }
    for ((r, l), m) in ring.iter_mut().zip(cur_l).zip(cur_m) {
        r.l[slot] = l;
        r.m[slot] = m;
    }
}

/// Row y's horizontal paths: S(y) += L_(1,0) + L_(-1,0).
fn horizontal(kernel: Kernel, ctx: &Ctx<'_>, y: usize, c: &[u8], s: &mut [u16]) {
    match kernel {
        Kernel::Auto => horizontal_fast(ctx, y, c, s),
        Kernel::Portable => horizontal_body(ctx, y, c, s),
    }
}

#[multiversion::multiversion(targets(
    "x86_64+avx2+avx+popcnt+bmi1+bmi2+lzcnt",
    "x86_64+sse4.2+popcnt"
))]
fn horizontal_fast<'g>(ctx: &Ctx<'g>, y: usize, c: &[u8], s: &mut [u16]) {
    horizontal_body(ctx, y, c, s)
}

#[inline(always)]
fn horizontal_body(ctx: &Ctx<'_>, y: usize, c: &[u8], s: &mut [u16]) {
    let (w, d) = (ctx.w, ctx.d);
    let base = y * w;
    let mut a = vec![u16::MAX; d + GUARD];
    let mut b = vec![u16::MAX; d + GUARD];
    for forward in [true, false] {
        let x_first = if forward { 0 } else { w - 1 };
        let mut m = start::<true>(&c[x_first * d..][..d], &mut a, &mut s[x_first * d..][..d]);
        for i in 1..w {
            let (x, px) = if forward {
                (i, i - 1)
            } else {
                (w - 1 - i, w - i)
            };
            let p2 = ctx.p2_at(base + x, base + px);
            m = step::<true>(
                &c[x * d..][..d],
                &a,
                m,
                ctx.p1,
                p2,
                &mut b,
                &mut s[x * d..][..d],
            );
            std::mem::swap(&mut a, &mut b);
        }
    }
}

/// One row's chunk of the vertical work.
struct Task<'a> {
    x0: usize,
    /// The first path writes S instead of adding to it (pass 1: S is not cleared first).
    assign: bool,
    s: &'a mut [u16],
    c: &'a mut [u8],
    l: Vec<&'a mut [u16]>,
    m: Vec<&'a mut [u16]>,
}

type Prev<'a> = dyn Fn(usize, usize) -> (&'a [u16], &'a [u16]) + Sync + 'a;

fn chunk(
    kernel: Kernel,
    ctx: &Ctx<'_>,
    dirs: &[(isize, isize)],
    h: usize,
    y: usize,
    t: &mut Task<'_>,
    prev: &Prev<'_>,
) {
    match kernel {
        Kernel::Auto => chunk_fast(ctx, dirs, h, y, t, prev),
        Kernel::Portable => chunk_body(ctx, dirs, h, y, t, prev),
    }
}

#[multiversion::multiversion(targets(
    "x86_64+avx2+avx+popcnt+bmi1+bmi2+lzcnt",
    "x86_64+sse4.2+popcnt"
))]
fn chunk_fast<'g, 't, 'p>(
    ctx: &Ctx<'g>,
    dirs: &[(isize, isize)],
    h: usize,
    y: usize,
    t: &mut Task<'t>,
    prev: &Prev<'p>,
) {
    chunk_body(ctx, dirs, h, y, t, prev)
}

#[inline(always)]
fn chunk_body(
    ctx: &Ctx<'_>,
    dirs: &[(isize, isize)],
    h: usize,
    y: usize,
    t: &mut Task<'_>,
    prev: &Prev<'_>,
) {
    for (r, &dir) in dirs.iter().enumerate() {
        // The first path of pass 1 writes S (it is not cleared first); every other one adds.
        if r > 0 || !t.assign {
            path_row::<true>(ctx, dir, r, h, y, t, prev)
        } else {
            path_row::<false>(ctx, dir, r, h, y, t, prev)
        }
    }
}

/// Path `r` (direction `dir`) over the task's pixels of row y: each pixel's L from the row it
/// follows (a step of Eq. 13), or the path's start where that pixel is outside the image.
#[inline(always)]
fn path_row<const ADD: bool>(
    ctx: &Ctx<'_>,
    (dx, dy): (isize, isize),
    r: usize,
    h: usize,
    y: usize,
    t: &mut Task<'_>,
    prev: &Prev<'_>,
) {
    let (w, d) = (ctx.w, ctx.d);
    let n = t.s.len() / d;
    let py = y as isize - dy;
    let from_row = (py >= 0 && (py as usize) < h).then(|| (py as usize, prev(r, py as usize)));
    let (lr, mr) = (&mut *t.l[r], &mut *t.m[r]);
    for i in 0..n {
        let x = t.x0 + i;
        let px = x as isize - dx;
        let cc = &t.c[i * d..][..d];
        let out = &mut lr[i * (d + GUARD)..][..d + GUARD];
        let acc = &mut t.s[i * d..][..d];
        mr[i] = match from_row {
            Some((py, (pl, pm))) if px >= 0 && (px as usize) < w => {
                let px = px as usize;
                let p2 = ctx.p2_at(y * w + x, py * w + px);
                let pl = &pl[px * (d + GUARD)..][..d + GUARD];
                step::<ADD>(cc, pl, pm[px], ctx.p1, p2, out, acc)
            }
            _ => start::<ADD>(cc, out, acc),
        };
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests fail loudly by design
mod tests {
    use super::*;

    #[test]
    fn one_recursion_step_by_hand() {
        // prev = [5, 2, 9, 4], min 2; C = [1, 0, 3, 2]; P1 = 3, P2 = 6:
        // d0: min(5, 2+3, 2+6) - 2 + 1 = 4; d1: min(2, 5+3, 9+3, 8) - 2 + 0 = 0;
        // d2: min(9, 2+3, 4+3, 8) - 2 + 3 = 6; d3: min(4, 9+3, 8) - 2 + 2 = 4.
        let (c, prev) = ([1u8, 0, 3, 2], [u16::MAX, 5, 2, 9, 4, u16::MAX]);
        let (mut out, mut acc) = ([u16::MAX; 6], [10u16; 4]);
        let m = step::<true>(&c, &prev, 2, 3, 6, &mut out, &mut acc);
        assert_eq!(out, [u16::MAX, 4, 0, 6, 4, u16::MAX]);
        assert_eq!(acc, [14, 10, 16, 14]);
        assert_eq!(m, 0);
        // One disparity: min(prev, min + P2) - min + C.
        let (mut o1, mut a1) = ([u16::MAX; 3], [0u16; 1]);
        assert_eq!(
            step::<true>(&[7], &[u16::MAX, 3, u16::MAX], 3, 3, 6, &mut o1, &mut a1),
            7
        );
    }

    #[test]
    fn the_p2_table_follows_the_guide() {
        let mut p = Params {
            p1: 10,
            p2: 120,
            p2_gradient: 0.0,
            ..Params::default()
        };
        assert!(p2_table(&p).iter().all(|&v| v == 480));
        p.p2_gradient = 10.0;
        let t = p2_table(&p);
        assert_eq!(t[0], 480);
        assert_eq!(t[10], 240); // 120 / (1 + 10 / 10) = 60 bits
        assert_eq!(t[255], 40); // floored at P1
    }
}
