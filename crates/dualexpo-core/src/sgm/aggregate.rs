//! Semi-global aggregation (Hirschmueller, PAMI 2008, Eq. 13 summed over paths, Eq. 14).
//!
//! Three stages over the aggregated volume S (u16, H x W x D):
//! 1. rows in parallel: each row's fused costs, the left-to-right and right-to-left paths;
//! 2. top to bottom, one row after another, the paths with dy > 0 (vertical, diagonal, knight's);
//! 3. bottom to top, the paths with dy < 0.
//!
//! Within a row of stages 2 and 3 the pixels are split into chunks, one task each: a pixel reads
//! only rows already finished. The cost volume is kept between the stages where it fits in
//! `Params::max_bytes` beside S; otherwise each stage computes its rows' costs again.

use super::cost::FusedCosts;
use super::{Kernel, Params, COST_SCALE};
use crate::error::{alloc, Error, Result};
use ndarray::ArrayView2;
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

/// One step of Eq. 13 at one pixel: `out[d]` = C(d) + min(prev[d], prev[d +- 1] + P1,
/// min(prev) + P2) - min(prev), and `acc[d]` += out[d]. Returns min(out).
#[inline(always)]
fn step(
    c: &[u8],
    prev: &[u16],
    prev_min: u16,
    p1: u16,
    p2: u16,
    out: &mut [u16],
    acc: &mut [u16],
) -> u16 {
    let n = c.len();
    let (out, acc, prev) = (&mut out[..n], &mut acc[..n], &prev[..n]);
    let jump = prev_min.saturating_add(p2);
    if n == 1 {
        let v = prev[0].min(jump) - prev_min;
        out[0] = v.saturating_add(c[0] as u16);
    } else {
        out[0] = (prev[0].min(prev[1].saturating_add(p1)).min(jump) - prev_min)
            .saturating_add(c[0] as u16);
        let last = n - 1;
        out[last] = (prev[last].min(prev[last - 1].saturating_add(p1)).min(jump) - prev_min)
            .saturating_add(c[last] as u16);
        let inner = out[1..last]
            .iter_mut()
            .zip(&prev[..last - 1])
            .zip(&prev[1..last])
            .zip(&prev[2..])
            .zip(&c[1..last]);
        for ((((o, &lo), &mid), &hi), &cc) in inner {
            let m = mid
                .min(lo.saturating_add(p1))
                .min(hi.saturating_add(p1))
                .min(jump);
            *o = (m - prev_min).saturating_add(cc as u16);
        }
    }
    let mut m = u16::MAX;
    for (a, &o) in acc.iter_mut().zip(out.iter()) {
        *a = a.saturating_add(o);
        m = m.min(o);
    }
    m
}

/// The start of a path: L = C; `acc` += L. Returns min(L).
#[inline(always)]
fn start(c: &[u8], out: &mut [u16], acc: &mut [u16]) -> u16 {
    let mut m = u16::MAX;
    for ((o, a), &cc) in out.iter_mut().zip(acc.iter_mut()).zip(c) {
        *o = cc as u16;
        *a = a.saturating_add(*o);
        m = m.min(*o);
    }
    m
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

/// The aggregated volume S of `costs` (H x W x D, row-major, D contiguous).
pub fn aggregate(
    costs: &FusedCosts,
    guide: Option<ArrayView2<'_, u8>>,
    params: &Params,
) -> Result<Vec<u16>> {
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
    let guide: Option<Vec<u8>> = guide.map(|g| g.iter().copied().collect());
    if let Some(g) = &guide {
        if g.len() != h * w {
            return Err(Error::shape(
                "guide",
                format!("the images' size ({h}, {w})"),
                format!("{} pixels", g.len()),
            ));
        }
    }
    let ctx = Ctx {
        w,
        d,
        p1: params.p1 * COST_SCALE,
        p2: p2_table(params),
        guide: guide.as_deref(),
    };
    let mut s = alloc::<u16>("max_disp", &[h, w, d], 0)?;
    let cells = h * w * d;
    let keep = cells.checked_mul(3).is_some_and(|b| b <= params.max_bytes);
    let mut cvol = if keep {
        Some(alloc::<u8>("max_disp", &[h, w, d], 0)?)
    } else {
        None
    };
    let kernel = costs.kernel;
    let row = w * d;
    // Stage 1: rows in parallel.
    match cvol.as_mut() {
        Some(cv) => s
            .par_chunks_mut(row)
            .zip(cv.par_chunks_mut(row))
            .enumerate()
            .for_each(|(y, (sr, cr))| {
                costs.row(y, 0, w, cr);
                horizontal(kernel, &ctx, y, cr, sr);
            }),
        None => s.par_chunks_mut(row).enumerate().for_each_init(
            || vec![0u8; row],
            |cr, (y, sr)| {
                costs.row(y, 0, w, cr);
                horizontal(kernel, &ctx, y, cr, sr);
            },
        ),
    }
    // Stages 2 and 3.
    let dirs = params.paths.directions();
    let down: Vec<(isize, isize)> = dirs.iter().copied().filter(|r| r.1 > 0).collect();
    let up: Vec<(isize, isize)> = dirs.iter().copied().filter(|r| r.1 < 0).collect();
    let cvol = cvol.as_deref();
    sweep(
        costs,
        cvol,
        &ctx,
        kernel,
        &down,
        (0..h).collect(),
        &mut s,
        h,
    )?;
    sweep(
        costs,
        cvol,
        &ctx,
        kernel,
        &up,
        (0..h).rev().collect(),
        &mut s,
        h,
    )?;
    Ok(s)
}

/// Stage 1 on row `y`: S = L_(1,0) + L_(-1,0).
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
    let mut a = vec![0u16; d];
    let mut b = vec![0u16; d];
    // Left to right: L_(1,0) goes into S directly, via `a` (the previous pixel's L).
    let mut m = start(&c[..d], &mut a, &mut s[..d]);
    for x in 1..w {
        let p2 = ctx.p2_at(base + x, base + x - 1);
        m = step(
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
    // Right to left, added.
    let mut m = start(&c[(w - 1) * d..][..d], &mut a, &mut s[(w - 1) * d..][..d]);
    for x in (0..w - 1).rev() {
        let p2 = ctx.p2_at(base + x, base + x + 1);
        m = step(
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

/// A path's last rows: L (W x D) and min_k L (W) of rows y % 3.
struct Ring {
    l: [Vec<u16>; 3],
    m: [Vec<u16>; 3],
}

/// One row's chunk of work in stages 2 and 3.
struct Task<'a> {
    x0: usize,
    s: &'a mut [u16],
    l: Vec<&'a mut [u16]>,
    m: Vec<&'a mut [u16]>,
}

/// Stage 2 or 3: the paths `dirs` (all with dy of one sign), rows in the order `rows`.
#[allow(clippy::too_many_arguments)]
fn sweep(
    costs: &FusedCosts,
    cvol: Option<&[u8]>,
    ctx: &Ctx<'_>,
    kernel: Kernel,
    dirs: &[(isize, isize)],
    rows: Vec<usize>,
    s: &mut [u16],
    h: usize,
) -> Result<()> {
    if dirs.is_empty() {
        return Ok(());
    }
    let (w, d) = (ctx.w, ctx.d);
    let mut rings = Vec::with_capacity(dirs.len());
    for _ in dirs {
        let l = || alloc::<u16>("max_disp", &[w, d], 0);
        let m = || alloc::<u16>("max_disp", &[w], 0);
        rings.push(Ring {
            l: [l()?, l()?, l()?],
            m: [m()?, m()?, m()?],
        });
    }
    let threads = rayon::current_num_threads().max(1);
    // Chunks of at least 16 pixels, one per thread.
    let cw = w.div_ceil(threads).max(16).min(w);
    for &y in &rows {
        let slot = y % 3;
        let mut cur_l: Vec<Vec<u16>> = rings
            .iter_mut()
            .map(|r| std::mem::take(&mut r.l[slot]))
            .collect();
        let mut cur_m: Vec<Vec<u16>> = rings
            .iter_mut()
            .map(|r| std::mem::take(&mut r.m[slot]))
            .collect();
        {
            let srow = &mut s[y * w * d..(y + 1) * w * d];
            let mut tasks: Vec<Task<'_>> = srow
                .chunks_mut(cw * d)
                .enumerate()
                .map(|(k, sc)| Task {
                    x0: k * cw,
                    s: sc,
                    l: Vec::with_capacity(dirs.len()),
                    m: Vec::with_capacity(dirs.len()),
                })
                .collect();
            for (lv, mv) in cur_l.iter_mut().zip(cur_m.iter_mut()) {
                for (t, (lc, mc)) in tasks
                    .iter_mut()
                    .zip(lv.chunks_mut(cw * d).zip(mv.chunks_mut(cw)))
                {
                    t.l.push(lc);
                    t.m.push(mc);
                }
            }
            let rings = &rings;
            tasks.into_par_iter().for_each_init(
                || {
                    if cvol.is_none() {
                        vec![0u8; cw * d]
                    } else {
                        Vec::new()
                    }
                },
                |buf, mut t| {
                    let n = t.s.len() / d;
                    let c: &[u8] = match cvol {
                        Some(cv) => &cv[(y * w + t.x0) * d..][..n * d],
                        None => {
                            costs.row(y, t.x0, t.x0 + n, &mut buf[..n * d]);
                            &buf[..n * d]
                        }
                    };
                    let prev =
                        |r: usize, yy: usize| (&rings[r].l[yy % 3][..], &rings[r].m[yy % 3][..]);
                    chunk(kernel, ctx, dirs, h, y, &mut t, c, &prev);
                },
            );
        }
        for ((r, l), m) in rings.iter_mut().zip(cur_l).zip(cur_m) {
            r.l[slot] = l;
            r.m[slot] = m;
        }
    }
    Ok(())
}

type Prev<'a> = dyn Fn(usize, usize) -> (&'a [u16], &'a [u16]) + Sync + 'a;

#[allow(clippy::too_many_arguments)]
fn chunk(
    kernel: Kernel,
    ctx: &Ctx<'_>,
    dirs: &[(isize, isize)],
    h: usize,
    y: usize,
    t: &mut Task<'_>,
    c: &[u8],
    prev: &Prev<'_>,
) {
    match kernel {
        Kernel::Auto => chunk_fast(ctx, dirs, h, y, t, c, prev),
        Kernel::Portable => chunk_body(ctx, dirs, h, y, t, c, prev),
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
    c: &[u8],
    prev: &Prev<'p>,
) {
    chunk_body(ctx, dirs, h, y, t, c, prev)
}

#[inline(always)]
fn chunk_body(
    ctx: &Ctx<'_>,
    dirs: &[(isize, isize)],
    h: usize,
    y: usize,
    t: &mut Task<'_>,
    c: &[u8],
    prev: &Prev<'_>,
) {
    let (w, d) = (ctx.w, ctx.d);
    let n = t.s.len() / d;
    for (r, &(dx, dy)) in dirs.iter().enumerate() {
        let py = y as isize - dy;
        let row_ok = py >= 0 && (py as usize) < h;
        let (pl, pm) = if row_ok {
            prev(r, py as usize)
        } else {
            (&[][..], &[][..])
        };
        let (lr, mr) = (&mut *t.l[r], &mut *t.m[r]);
        for i in 0..n {
            let x = t.x0 + i;
            let px = x as isize - dx;
            let cc = &c[i * d..][..d];
            let out = &mut lr[i * d..][..d];
            let acc = &mut t.s[i * d..][..d];
            mr[i] = if row_ok && px >= 0 && (px as usize) < w {
                let px = px as usize;
                let p2 = ctx.p2_at(y * w + x, py as usize * w + px);
                step(cc, &pl[px * d..][..d], pm[px], ctx.p1, p2, out, acc)
            } else {
                start(cc, out, acc)
            };
        }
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
        let (c, prev) = ([1u8, 0, 3, 2], [5u16, 2, 9, 4]);
        let (mut out, mut acc) = ([0u16; 4], [10u16; 4]);
        let m = step(&c, &prev, 2, 3, 6, &mut out, &mut acc);
        assert_eq!(out, [4, 0, 6, 4]);
        assert_eq!(acc, [14, 10, 16, 14]);
        assert_eq!(m, 0);
        // One disparity: min(prev, min + P2) - min + C.
        let (mut o1, mut a1) = ([0u16; 1], [0u16; 1]);
        assert_eq!(step(&[7], &[3], 3, 3, 6, &mut o1, &mut a1), 7);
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
