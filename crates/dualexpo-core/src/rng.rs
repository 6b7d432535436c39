//! Counter-based noise: standard normal `i` of stream (seed, view) is a function of (seed, view, i)
//! alone, so a capture is the same for any thread count, and the same on every instruction set (the
//! arithmetic below is plain IEEE adds, multiplies and square roots, never contracted to FMA).
//!
//! The normals come in pairs by Box-Muller: z0, z1 = r cos(theta), r sin(theta) with
//! r = sqrt(-2 ln u1) and theta uniform, from the two 32-bit halves of SplitMix64's output at
//! counter n (its finaliser of `key + n * golden gamma`). ln, sin and cos are Cephes' single-precision
//! polynomials: every step is branch-free arithmetic on lanes, so the compiler vectorises it (AVX-512
//! / AVX2 / NEON picked at run time), where a ziggurat's table lookups and rejection branch stay
//! scalar.
//!
//! u1 = (m + 1/2) 2^-31 from 31 bits, so the tails reach r = 6.66 (1 draw in 10^9 lies beyond
//! 6.1). theta: two bits pick the signs of cos and sin (the quadrant), 24 bits the angle within it.

/// Elements per parallel work item (any multiple of `GROUP`; the values do not depend on it).
pub const BLOCK: usize = 4096;

/// Elements computed together: the cosines of HALF pairs, then their sines. Each stage is its own
/// loop over the group's lanes, which the compiler vectorises.
const GROUP: usize = 256;
const HALF: usize = GROUP / 2;

fn mix(mut z: u64) -> u64 {
    // SplitMix64 finaliser.
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// The key of stream (`seed`, `view`).
pub fn stream_key(seed: u64, view: u64) -> u64 {
    mix(mix(seed ^ GAMMA).wrapping_add(view.wrapping_mul(0xd1b5_4a32_d192_ed03)))
}

/// ln x = ln m + e ln 2 for a normal, finite x > 0, in three steps (`ln_split`, `ln_poly`,
/// `ln_join`) so that a group runs each as its own short loop: x = 2^e m with m in
/// [sqrt(1/2), sqrt(2)), ln m by Cephes' logf polynomial in f = m - 1, e ln 2 in two parts. Within
/// 2 ulp.
#[inline(always)]
fn ln_split(x: f32) -> (f32, f32) {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    let m = if big { m * 0.5 } else { m };
    (m - 1.0, (e + big as i32) as f32)
}

#[inline(always)]
fn ln_poly(f: f32) -> f32 {
    let mut y = 7.037_683_6e-2f32;
    y = y * f - 1.151_461e-1;
    y = y * f + 1.167_699_9e-1;
    y = y * f - 1.242_014_1e-1;
    y = y * f + 1.424_932_3e-1;
    y = y * f - 1.666_805_8e-1;
    y = y * f + 2.000_071_4e-1;
    y = y * f - 2.499_999_4e-1;
    y * f + 3.333_333e-1
}

#[inline(always)]
fn ln_join(f: f32, e: f32, y: f32) -> f32 {
    let z = f * f;
    let mut r = y * f * z;
    r += -2.121_944_4e-4 * e;
    r += -0.5 * z;
    let r = f + r;
    r + 0.693_359_4 * e
}

#[cfg(test)]
fn ln(x: f32) -> f32 {
    let (f, e) = ln_split(x);
    ln_join(f, e, ln_poly(f))
}

/// sin and cos of |x| <= pi/4 (Cephes sinf / cosf polynomials, within 2e-7).
#[inline(always)]
fn sin_cos(x: f32) -> (f32, f32) {
    let z = x * x;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * x + x;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    (s, c)
}

/// u1 in (0, 1) from a word's low 31 bits: (m + 1/2) 2^-31.
#[inline(always)]
fn uniform(w: u32) -> f32 {
    (w & 0x7fff_ffff) as i32 as f32 * (1.0 / 2_147_483_648.0) + (1.0 / 4_294_967_296.0)
}

/// The pair r (cos(theta), sin(theta)) from `hi` (bits 32-63 of the hash), the sign of cos from
/// bit 31 of `lo`, and `r` = r / sqrt(2): bit 0 of `hi` is the sign of sin, bits 8-31 the angle
/// within the quadrant, theta = pi/4 + a with a in [-pi/4, pi/4), where cos(theta) = (c - s) /
/// sqrt(2) and sin(theta) = (c + s) / sqrt(2) are both >= 0.
#[inline(always)]
fn rotate(lo: u32, hi: u32, r: f32) -> (f32, f32) {
    let t = (hi >> 8) as i32 as f32 * (1.0 / 16_777_216.0);
    let (s, c) = sin_cos((t - 0.5) * std::f32::consts::FRAC_PI_2);
    let (x, y) = (r * (c - s), r * (c + s));
    (
        if lo >> 31 != 0 { -x } else { x },
        if hi & 1 != 0 { -y } else { y },
    )
}

/// The `GROUP` normals of group `g` of the stream with `key`: element j is the cosine of pair j for
/// j < HALF and the sine of pair j - HALF above. One short loop per stage (hash, ln's three steps,
/// rotation), on 32-bit lanes, so that the compiler vectorises each at full width and many lanes'
/// latency chains overlap (one loop for all is 2.5x slower).
#[inline(always)]
fn group(key: u64, g: u64, out: &mut [f32; GROUP]) {
    let (mut lo, mut hi) = ([0u32; HALF], [0u32; HALF]);
    let base = key.wrapping_add(g.wrapping_mul(HALF as u64).wrapping_mul(GAMMA));
    // SplitMix64's Weyl sequence as an induction variable (a multiply per word costs a third more).
    let mut counter = base;
    for (l, h) in lo.iter_mut().zip(hi.iter_mut()) {
        counter = counter.wrapping_add(GAMMA);
        let w = mix(counter);
        (*l, *h) = (w as u32, (w >> 32) as u32);
    }
    let (mut f, mut e, mut r) = ([0f32; HALF], [0f32; HALF], [0f32; HALF]);
    for ((f, e), &l) in f.iter_mut().zip(e.iter_mut()).zip(&lo) {
        (*f, *e) = ln_split(uniform(l));
    }
    for (r, &f) in r.iter_mut().zip(&f) {
        *r = ln_poly(f);
    }
    // r / sqrt(2) = sqrt(-ln u1): the rotation carries the sqrt(2).
    for ((r, &f), &e) in r.iter_mut().zip(&f).zip(&e) {
        *r = (-ln_join(f, e, *r)).sqrt();
    }
    let (cos, sin) = out.split_at_mut(HALF);
    for ((c, s), ((&l, &h), &r)) in cos
        .iter_mut()
        .zip(sin.iter_mut())
        .zip(lo.iter().zip(&hi).zip(&r))
    {
        (*c, *s) = rotate(l, h, r);
    }
}

/// Fills `out` with elements `first..first + out.len()` of stream (`seed`, `view`); `first` a
/// multiple of `GROUP` (every `BLOCK` start is: `fill_block` is the entry point).
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512dq+avx512vl+avx512bw",
    "x86_64+avx2",
    "aarch64+neon"
))]
fn fill(out: &mut [f32], seed: u64, view: u64, first: usize) {
    debug_assert_eq!(first % GROUP, 0);
    let key = stream_key(seed, view);
    let g0 = (first / GROUP) as u64;
    let mut chunks = out.chunks_exact_mut(GROUP);
    let mut g = g0;
    for c in &mut chunks {
        // Always GROUP long (chunks_exact_mut); the conversion only names the length.
        if let Ok(c) = <&mut [f32; GROUP]>::try_from(c) {
            group(key, g, c);
        }
        g += 1;
    }
    let rest = chunks.into_remainder();
    if !rest.is_empty() {
        let mut tmp = [0f32; GROUP];
        group(key, g, &mut tmp);
        rest.copy_from_slice(&tmp[..rest.len()]);
    }
}

/// Fills block `block` (elements from `block * BLOCK`) of stream (`seed`, `view`).
pub fn fill_block(out: &mut [f32], seed: u64, view: u64, block: u64) {
    fill(out, seed, view, block as usize * BLOCK);
}

/// The standard normals of stream (`seed`, `view`) for `n` elements.
pub fn standard_normal(n: usize, seed: u64, view: u64) -> crate::Result<Vec<f32>> {
    use rayon::prelude::*;
    let mut out = crate::alloc("shape", &[n], 0f32)?;
    out.par_chunks_mut(BLOCK)
        .enumerate()
        .for_each(|(b, chunk)| fill_block(chunk, seed, view, b as u64));
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests fail loudly by design
mod tests {
    use super::*;

    #[test]
    fn ln_matches_f64_within_2_ulp() {
        let mut worst = 0f64;
        let mut x = 1e-30f32;
        while x < 1e30 {
            let got = ln(x) as f64;
            let want = (x as f64).ln();
            let ulp = (want as f32).abs().max(f32::MIN_POSITIVE) as f64 * f32::EPSILON as f64;
            worst = worst.max((got - want).abs() / ulp.max(1e-45));
            x *= 1.000_37;
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
    }

    #[test]
    fn sin_cos_match_f64_on_the_octant() {
        let mut worst = 0f64;
        for i in 0..=100_000 {
            let x = (i as f64 / 100_000.0 - 0.5) * std::f64::consts::FRAC_PI_2;
            let (s, c) = sin_cos(x as f32);
            let x = x as f32 as f64;
            worst = worst
                .max((s as f64 - x.sin()).abs())
                .max((c as f64 - x.cos()).abs());
        }
        assert!(worst < 2e-7, "worst error {worst}");
    }

    #[test]
    fn a_pair_is_box_muller_of_its_word() {
        // Hand case: lo = 2^30 (u1 = 1/2 + 2^-32, cos sign +), hi = 2^31 (angle t = 1/2: a = 0,
        // theta = pi/4; sin sign +): r = sqrt(-2 ln u1) = 1.17741, both = r / sqrt(2) = 0.832555.
        let lo = 1u32 << 30;
        let hi = 1u32 << 31;
        let (f, e) = ln_split(uniform(lo));
        let r = (-ln_join(f, e, ln_poly(f))).sqrt();
        let (x, y) = rotate(lo, hi, r);
        assert!(
            (x - 0.832_555).abs() < 1e-6 && (y - 0.832_555).abs() < 1e-6,
            "{x} {y}"
        );
        // The sign bits flip each side alone.
        let (x2, y2) = rotate(lo | 1 << 31, hi | 1, r);
        assert_eq!((x2, y2), (-x, -y));
        // The extremes of u1 and of the angle stay finite: u1 = 2^-32 gives r = 6.66.
        for (lo, hi) in [(0u32, 0u32), (0x7fff_ffff, 0xffff_ffff), (0, 0xffff_ff00)] {
            let (f, e) = ln_split(uniform(lo));
            let r = (-ln_join(f, e, ln_poly(f))).sqrt();
            let (x, y) = rotate(lo, hi, r);
            assert!(
                x.is_finite() && y.is_finite() && (x * x + y * y).sqrt() <= 6.67,
                "{x} {y}"
            );
        }
    }

    #[test]
    fn moments_are_those_of_a_standard_normal() {
        let z = standard_normal(1 << 22, 7, 0).unwrap();
        let n = z.len() as f64;
        let m1 = z.iter().map(|&v| v as f64).sum::<f64>() / n;
        let m2 = z.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / n;
        let m3 = z.iter().map(|&v| (v as f64).powi(3)).sum::<f64>() / n;
        let m4 = z.iter().map(|&v| (v as f64).powi(4)).sum::<f64>() / n;
        // Standard errors at n = 4.2e6: mean 4.9e-4, var 6.9e-4, m3 1.2e-3, m4 4.7e-3: 5 sigma.
        assert!(m1.abs() < 2.5e-3, "mean {m1}");
        assert!((m2 - 1.0).abs() < 3.5e-3, "variance {m2}");
        assert!(m3.abs() < 6e-3, "third moment {m3}");
        assert!((m4 - 3.0).abs() < 2.4e-2, "fourth moment {m4}");
        // Tail mass beyond 3 sigma: 0.0026998, binomial sd 2.5e-5.
        let tail = z.iter().filter(|v| v.abs() > 3.0).count() as f64 / n;
        assert!((tail - 0.002_699_8).abs() < 1.3e-4, "tail {tail}");
        // The CDF at five points (Phi from tables), within 5 binomial standard errors.
        for (x, phi) in [
            (-2.0f32, 0.022_750_1),
            (-1.0, 0.158_655_3),
            (0.0, 0.5),
            (0.5, 0.691_462_5),
            (1.5, 0.933_192_8),
        ] {
            let p = z.iter().filter(|&&v| v < x).count() as f64 / n;
            let se = (phi * (1.0 - phi) / n).sqrt();
            assert!((p - phi).abs() < 5.0 * se, "P(z < {x}) = {p}, Phi = {phi}");
        }
        // The two of a pair (cos and sin, HALF apart) and neighbours are uncorrelated, and the pair
        // independent in squares (E z0^2 z1^2 = 1): standard errors 4.9e-4 and ~2e-3.
        let pairs = z
            .chunks_exact(GROUP)
            .flat_map(|g| g[..HALF].iter().zip(&g[HALF..]));
        let (mut c01, mut c22, mut m) = (0f64, 0f64, 0usize);
        for (&a, &b) in pairs {
            c01 += (a * b) as f64;
            c22 += ((a * a) * (b * b)) as f64;
            m += 1;
        }
        assert!(
            (c01 / m as f64).abs() < 2.5e-3,
            "pair correlation {}",
            c01 / m as f64
        );
        assert!(
            (c22 / m as f64 - 1.0).abs() < 1.5e-2,
            "E z0^2 z1^2 = {}",
            c22 / m as f64
        );
        let lag1 = z.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>() / (n - 1.0);
        assert!(lag1.abs() < 2.5e-3, "lag-1 correlation {lag1}");
    }

    #[test]
    fn an_element_depends_on_its_index_alone() {
        let all = standard_normal(10_000, 3, 1).unwrap();
        for first in [0usize, GROUP, 4096, 8192 + GROUP] {
            let mut part = vec![0f32; 10_000 - first - 5];
            fill(&mut part, 3, 1, first);
            assert_eq!(&part[..], &all[first..10_000 - 5]);
        }
        // Other seeds and views are other streams.
        assert_ne!(standard_normal(64, 3, 2).unwrap(), all[..64].to_vec());
        assert_ne!(standard_normal(64, 4, 1).unwrap(), all[..64].to_vec());
    }
}
