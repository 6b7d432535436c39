//! Image formation (paper Eq. 1): exposure to shutter and gain, pre- and post-gain noise, clip to the
//! camera's range, quantise to its bit depth.
//!
//! Two recipes share Eq. 1:
//! * `Physical` (default): radiance -> electrons (`electrons_per_unit` at the reference exposure),
//!   shot noise (Gaussian, variance = signal) and read noise before the gain, ADC noise after it,
//!   saturation at the full well, a black level, then round to integer levels.
//! * `Paper` (supplement Sec. 1.2): clip to [Phi_mid - interval, Phi_mid + interval] with
//!   Phi_mid = max(Phi)/2 and interval = Phi_mid (r - 1)/(r + 1), min-max normalise, round(x K).
//!
//! Noise: g n_pre + n_post with independent zero-mean Gaussians is itself Gaussian with variance
//! g^2 sigma_pre^2 + sigma_post^2, so one standard normal z per element is drawn and scaled; this is
//! Eq. 1 in distribution, at half the draws.

use crate::error::{finite, in_range, positive, Error, Result};
use crate::rng::{fill_block, BLOCK};
use ndarray::{ArrayViewD, IxDyn};
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recipe {
    Physical,
    Paper,
}

/// The largest full well and electrons per radiance unit a camera may have (the capture computes in
/// float32, where a full well of 1e39 e- would be inf and every pixel black).
pub const MAX_CONSTANT: f64 = 1e9;
/// The largest noise sigma: squared and times the largest gain squared (1e18) it stays finite in
/// float32.
pub const MAX_SIGMA: f64 = 1e6;
/// The smallest full well and electrons per radiance unit (their ratio scales the levels).
pub const MIN_CONSTANT: f64 = 1e-6;

/// A camera: exposure limits, noise, range and bit depth. Fields a recipe does not use are ignored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    pub recipe: Recipe,
    /// Bit depth of the output (K = 2^bits - 1); <= 8 gives u8 pixels, more gives u16.
    pub bits: u32,
    /// Exposure (shutter x gain, seconds at unit gain) that EV 0 means.
    pub exposure_ref_s: f64,
    pub shutter_min_s: f64,
    /// t_max: the longest shutter; longer exposures use gain.
    pub shutter_max_s: f64,
    /// Highest analog gain (linear, >= 1).
    pub gain_max: f64,
    /// Physical: read noise before the gain (electrons). Paper: sigma_pre as a fraction of Phi_upper.
    pub sigma_pre: f64,
    /// Physical: noise after the gain (electrons at unit gain). Paper: a fraction of Phi_upper.
    pub sigma_post: f64,
    /// Physical: add shot noise (Poisson, as a Gaussian of variance = signal in electrons).
    pub shot_noise: bool,
    /// Physical: electrons at saturation.
    pub full_well_e: f64,
    /// Physical: electrons that radiance 1.0 produces in the reference exposure.
    pub electrons_per_unit: f64,
    /// Physical: output level of zero signal.
    pub black_level: f64,
    /// Paper: the range r of the clip interval (upper / lower bound).
    pub dr_range: f64,
}

impl Default for CameraModel {
    fn default() -> Self {
        CameraModel::physical()
    }
}

impl CameraModel {
    /// An 8-bit machine-vision camera: 10k e- full well, 3 e- read noise, 1/30 s longest shutter,
    /// 36 dB of gain, EV 0 at 5 ms. Its exposure bounds (-8.97, +8.74 EV) do not bind within +-8 EV.
    pub fn physical() -> Self {
        CameraModel {
            recipe: Recipe::Physical,
            bits: 8,
            exposure_ref_s: 5e-3,
            shutter_min_s: 1e-5,
            shutter_max_s: 1.0 / 30.0,
            gain_max: 64.0,
            sigma_pre: 3.0,
            sigma_post: 2.0,
            shot_noise: true,
            full_well_e: 10_000.0,
            electrons_per_unit: 2_000.0,
            black_level: 0.0,
            dr_range: 8.0,
        }
    }

    /// The supplement's recipe: r = 8, 8 bits, exposure e = 2^EV (reference 1), t_max = 5 (the
    /// authors' code), small Gaussian noise.
    pub fn paper() -> Self {
        CameraModel {
            recipe: Recipe::Paper,
            bits: 8,
            exposure_ref_s: 1.0,
            shutter_min_s: 1e-4,
            shutter_max_s: 5.0,
            gain_max: 1e4,
            sigma_pre: 1e-3,
            sigma_post: 1e-3,
            shot_noise: false,
            full_well_e: 10_000.0,
            electrons_per_unit: 2_000.0,
            black_level: 0.0,
            dr_range: 8.0,
        }
    }

    pub fn max_level(&self) -> f64 {
        ((1u32 << self.bits) - 1) as f64
    }

    pub fn validate(&self) -> Result<()> {
        if !(1..=16).contains(&self.bits) {
            return Err(Error::value(
                "camera.bits",
                "an integer in [1, 16]",
                self.bits,
            ));
        }
        positive("camera.exposure_ref_s", self.exposure_ref_s)?;
        positive("camera.shutter_min_s", self.shutter_min_s)?;
        positive("camera.shutter_max_s", self.shutter_max_s)?;
        if self.shutter_min_s > self.shutter_max_s {
            return Err(Error::value(
                "camera.shutter_min_s",
                format!("at most shutter_max_s = {}", self.shutter_max_s),
                self.shutter_min_s,
            ));
        }
        in_range("camera.gain_max", self.gain_max, 1.0, 1e9)?;
        in_range("camera.sigma_pre", self.sigma_pre, 0.0, MAX_SIGMA)?;
        in_range("camera.sigma_post", self.sigma_post, 0.0, MAX_SIGMA)?;
        match self.recipe {
            Recipe::Physical => {
                in_range(
                    "camera.full_well_e",
                    self.full_well_e,
                    MIN_CONSTANT,
                    MAX_CONSTANT,
                )?;
                in_range(
                    "camera.electrons_per_unit",
                    self.electrons_per_unit,
                    MIN_CONSTANT,
                    MAX_CONSTANT,
                )?;
                in_range(
                    "camera.black_level",
                    self.black_level,
                    0.0,
                    self.max_level() - 1.0,
                )?;
            }
            Recipe::Paper => {
                if !(self.dr_range.is_finite() && self.dr_range > 1.0) {
                    return Err(Error::value(
                        "camera.dr_range",
                        "a finite number > 1",
                        self.dr_range,
                    ));
                }
            }
        }
        Ok(())
    }

    /// The exposure range in EV the camera can realise.
    pub fn ev_bounds(&self) -> (f64, f64) {
        (
            (self.shutter_min_s / self.exposure_ref_s).log2(),
            (self.shutter_max_s * self.gain_max / self.exposure_ref_s).log2(),
        )
    }

    /// The exposure (EV, unclamped) at which radiance `phi` lands at the fraction `level` of full
    /// scale, noiselessly. Physical: `black + x (K - black) / full_well = level K` with x the signal
    /// in electrons. Paper: `phi e` at `level` of the clip window the scene's `phi_max` gives
    /// (`paper_bounds`; its min-max normalisation spans the window when something in view clips at
    /// both ends). `phi_max` is unused by the physical recipe.
    pub fn ev_for_level(&self, phi: f64, phi_max: f64, level: f64) -> Result<f64> {
        self.validate()?;
        positive("phi", phi)?;
        if !(level.is_finite() && level > 0.0 && level < 1.0) {
            return Err(Error::value("level", "a fraction in (0, 1)", level));
        }
        // The exposure e [s at unit gain] that does it.
        let e = match self.recipe {
            Recipe::Physical => {
                let k = self.max_level();
                if level * k <= self.black_level {
                    return Err(Error::value(
                        "level",
                        format!(
                            "above the black level, {} of full scale",
                            self.black_level / k
                        ),
                        level,
                    ));
                }
                let electrons =
                    (level * k - self.black_level) * self.full_well_e / (k - self.black_level);
                electrons / (self.electrons_per_unit * phi) * self.exposure_ref_s
            }
            Recipe::Paper => {
                positive("phi_max", phi_max)?;
                let (lo, hi) = paper_bounds(phi_max, self.dr_range);
                (lo + level * (hi - lo)) / phi
            }
        };
        Ok((e / self.exposure_ref_s).log2())
    }

    /// Shutter and gain for an exposure in EV (paper: g = max(1, e / t_max), t = e / g), after
    /// clamping the exposure to what the camera can do.
    pub fn split(&self, exposure_ev: f64) -> Result<ExposureSplit> {
        self.validate()?;
        finite("exposure_ev", exposure_ev)?;
        let e_req = self.exposure_ref_s * exposure_ev.exp2();
        let e = e_req.clamp(self.shutter_min_s, self.shutter_max_s * self.gain_max);
        let gain = (e / self.shutter_max_s).max(1.0);
        let shutter_s = e / gain;
        Ok(ExposureSplit {
            exposure_ev: (e / self.exposure_ref_s).log2(),
            exposure_s: e,
            shutter_s,
            gain,
            clamped: e != e_req,
        })
    }
}

/// The camera settings that realise an exposure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExposureSplit {
    /// The exposure actually applied (after clamping), EV.
    pub exposure_ev: f64,
    /// e = shutter x gain, seconds at unit gain.
    pub exposure_s: f64,
    pub shutter_s: f64,
    /// Linear analog gain (>= 1); in dB: 20 log10(gain).
    pub gain: f64,
    /// Whether the requested exposure was outside the camera's range.
    pub clamped: bool,
}

/// Where the standard normals of a capture come from.
#[derive(Clone, Copy, Debug)]
pub enum Noise<'a> {
    /// Counter-based stream (seed, view): reproducible for any thread count.
    Seeded { seed: u64, view: u64 },
    /// Given standard normals, one per radiance element (parity tests, the torch mirror).
    Given(&'a [f32]),
    /// Noise-free.
    Off,
}

/// Output pixel container.
pub trait Level: Copy + Send + Sync + Default + 'static {
    /// The level nearest to `x` (ties to even, as torch.round), for 0 <= x <= 65535.
    fn quantise(x: f32) -> Self;
}

/// 1.5 * 2^23: adding it to 0 <= x < 2^22 leaves round(x) (ties to even, the FPU's default mode) in
/// the low mantissa bits. Unlike `round_ties_even` and a float-to-int cast, this is plain arithmetic
/// the compiler vectorises on baseline x86-64, which makes quantisation several times faster.
const MAGIC: f32 = 12_582_912.0;

#[inline(always)]
fn rounded_bits(x: f32) -> u32 {
    (x + MAGIC).to_bits() & 0x3f_ffff
}

impl Level for u8 {
    #[inline(always)]
    fn quantise(x: f32) -> Self {
        rounded_bits(x) as u8
    }
}
impl Level for u16 {
    #[inline(always)]
    fn quantise(x: f32) -> Self {
        rounded_bits(x) as u16
    }
}

/// Radiance must be float32, finite and >= 0, (H, W) or (H, W, 3).
fn check_radiance(arg: &str, r: &ArrayViewD<f32>) -> Result<()> {
    let s = r.shape();
    let ok = match s.len() {
        2 => true,
        3 => s[2] == 1 || s[2] == 3,
        _ => false,
    };
    if !ok {
        return Err(Error::shape(
            arg,
            "(H, W) or (H, W, 3) float32 radiance",
            format!("{s:?}"),
        ));
    }
    if r.is_empty() {
        return Err(Error::shape(
            arg,
            "a non-empty radiance map",
            format!("{s:?}"),
        ));
    }
    Ok(())
}

fn bad_radiance(arg: &str, data: &[f32]) -> Error {
    let (i, v) = data
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        .map(|(i, v)| (i, *v))
        .unwrap_or((0, f32::NAN));
    Error::value(
        arg,
        "finite radiance >= 0",
        format!("{v} at flat index {i}"),
    )
}

/// Per-capture constants: signal = a * Phi, x = g signal + sqrt(b + c signal) z, level = off + x s.
#[derive(Clone, Copy)]
struct Affine {
    a: f32,
    gain: f32,
    var0: f32,
    var_signal: f32,
    /// The noise sigma's factor outside the square root: 1, or the paper recipe's upper bound where
    /// its square is beyond float32 (a radiance near float32's largest).
    sd_scale: f32,
    lo: f32,
    hi: f32,
}

fn affine(cam: &CameraModel, split: &ExposureSplit, phi_max: f32) -> Affine {
    let g = split.gain;
    match cam.recipe {
        Recipe::Physical => {
            let a = cam.electrons_per_unit * split.shutter_s / cam.exposure_ref_s;
            Affine {
                a: a as f32,
                gain: g as f32,
                var0: (g * g * cam.sigma_pre * cam.sigma_pre + cam.sigma_post * cam.sigma_post)
                    as f32,
                var_signal: if cam.shot_noise { (g * g) as f32 } else { 0.0 },
                sd_scale: 1.0,
                lo: 0.0,
                hi: cam.full_well_e as f32,
            }
        }
        Recipe::Paper => {
            let (lo, hi) = paper_bounds(phi_max as f64, cam.dr_range);
            // sigma = sqrt(rel) hi: as one square root of rel hi^2 where that is a float32.
            let rel = g * g * cam.sigma_pre * cam.sigma_pre + cam.sigma_post * cam.sigma_post;
            let squared = (rel * hi * hi) as f32;
            Affine {
                a: split.shutter_s as f32,
                gain: g as f32,
                var0: if squared.is_finite() {
                    squared
                } else {
                    rel as f32
                },
                var_signal: 0.0,
                sd_scale: if squared.is_finite() { 1.0 } else { hi as f32 },
                lo: lo as f32,
                hi: hi as f32,
            }
        }
    }
}

/// The supplement's clip bounds [Phi_mid - interval, Phi_mid + interval].
pub fn paper_bounds(phi_max: f64, r: f64) -> (f64, f64) {
    let mid = phi_max / 2.0;
    let interval = mid * (r - 1.0) / (r + 1.0);
    (mid - interval, mid + interval)
}

/// `x` clipped to [lo, hi], NaN to `hi`. With finite radiance and finite noise a NaN signal only
/// comes from an overflow (inf - inf, inf * 0 of a signal beyond float32): its limit is +inf, a
/// saturated pixel (`f32::min` returns the operand that is not NaN; the order matters).
#[inline(always)]
fn saturate(x: f32, lo: f32, hi: f32) -> f32 {
    x.min(hi).max(lo)
}

/// The standard normals of elements `start..start + z.len()` (block-aligned) into `z`; false if off.
fn normals(z: &mut [f32], noise: Noise, start: usize) -> bool {
    match noise {
        Noise::Off => return false,
        Noise::Given(g) => z.copy_from_slice(&g[start..start + z.len()]),
        Noise::Seeded { seed, view } => fill_block(z, seed, view, (start / BLOCK) as u64),
    }
    true
}

/// clip(g (Phi t + n_pre) + n_post) for one block, into `out`; false if a radiance is bad. Plain
/// loops over slices, so the compiler vectorises them.
fn clipped_signal(phi: &[f32], out: &mut [f32], aff: Affine, noise: Noise, start: usize) -> bool {
    let mut z = [0f32; BLOCK];
    let z = &mut z[..phi.len()];
    let noisy = normals(z, noise, start);
    let ok = phi
        .iter()
        .fold(true, |ok, &p| ok & (p.is_finite() & (p >= 0.0)));
    if noisy {
        for ((o, &p), &z) in out.iter_mut().zip(phi).zip(z.iter()) {
            let s = aff.a * p;
            let sd = aff.sd_scale * (aff.var0 + aff.var_signal * s).sqrt();
            *o = saturate(aff.gain * s + sd * z, aff.lo, aff.hi);
        }
    } else {
        for (o, &p) in out.iter_mut().zip(phi) {
            *o = saturate(aff.gain * aff.a * p, aff.lo, aff.hi);
        }
    }
    ok
}

/// The physical recipe for one block, fused from radiance to levels; false if a radiance is bad.
/// Compiled for AVX-512 and AVX2 besides the baseline (8 or 16 lanes, not SSE2's 4), picked at run
/// time; plain IEEE arithmetic, so every target gives the same levels.
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2",
    "aarch64+neon"
))]
fn physical_block<L: Level>(
    phi: &[f32],
    lv: &mut [L],
    aff: Affine,
    noise: Noise,
    start: usize,
    black: f32,
    scale: f32,
    k: f32,
) -> bool {
    let ok = phi
        .iter()
        .fold(true, |ok, &p| ok & (p.is_finite() & (p >= 0.0)));
    let level = |x: f32| {
        L::quantise(
            (black + saturate(x, aff.lo, aff.hi) * scale)
                .max(0.0)
                .min(k),
        )
    };
    let mut z = [0f32; BLOCK];
    let z = &mut z[..phi.len()];
    if normals(z, noise, start) {
        for ((l, &p), &z) in lv.iter_mut().zip(phi).zip(z.iter()) {
            let s = aff.a * p;
            *l = level(aff.gain * s + (aff.var0 + aff.var_signal * s).sqrt() * z);
        }
    } else {
        for (l, &p) in lv.iter_mut().zip(phi) {
            *l = level(aff.gain * aff.a * p);
        }
    }
    ok
}

fn contiguous<'a>(r: &'a ArrayViewD<'a, f32>) -> std::borrow::Cow<'a, [f32]> {
    match r.as_slice() {
        Some(s) => std::borrow::Cow::Borrowed(s),
        None => std::borrow::Cow::Owned(r.iter().cloned().collect()),
    }
}

/// One capture (Eq. 1) of `radiance`, float32 (H, W) or (H, W, 3), at `exposure_ev`. Returns the
/// levels in the radiance's shape and the exposure actually applied.
pub fn capture<L: Level>(
    radiance: &ArrayViewD<f32>,
    exposure_ev: f64,
    cam: &CameraModel,
    noise: Noise,
) -> Result<(ndarray::ArrayD<L>, ExposureSplit)> {
    let (mut out, split) = capture_many::<L>(&[radiance], exposure_ev, cam, &[noise])?;
    Ok((out.remove(0), split))
}

/// A stereo pair (or any set of views) at one exposure. With the paper recipe the clip bounds and
/// the min-max normalisation are taken over all views together, so the views stay photometrically
/// consistent (the supplement states them for one image).
pub fn capture_many<L: Level>(
    views: &[&ArrayViewD<f32>],
    exposure_ev: f64,
    cam: &CameraModel,
    noise: &[Noise],
) -> Result<(Vec<ndarray::ArrayD<L>>, ExposureSplit)> {
    cam.validate()?;
    let split = cam.split(exposure_ev)?;
    let names = ["radiance", "right"];
    let arg = |i: usize| {
        if views.len() == 1 {
            "radiance"
        } else {
            names[i.min(1)]
        }
    };
    for (i, v) in views.iter().enumerate() {
        check_radiance(arg(i), v)?;
        if v.shape() != views[0].shape() {
            return Err(Error::shape(
                arg(i),
                format!("the left view's shape {:?}", views[0].shape()),
                format!("{:?}", v.shape()),
            ));
        }
        if let Noise::Given(z) = noise[i] {
            if z.len() != v.len() {
                return Err(Error::shape(
                    "noise",
                    format!("{} values (one per radiance element)", v.len()),
                    format!("{}", z.len()),
                ));
            }
            if let Some((j, x)) = z.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(Error::value(
                    "noise",
                    "finite standard normals",
                    format!("{x} at flat index {j}"),
                ));
            }
        }
    }
    let data: Vec<std::borrow::Cow<[f32]>> = views.iter().map(|v| contiguous(v)).collect();
    let k = cam.max_level() as f32;
    let phi_max = match cam.recipe {
        // The clip bounds come from max(Phi): check every radiance first, so no NaN reaches them.
        Recipe::Paper => {
            let mut m = 0.0f32;
            for (i, d) in data.iter().enumerate() {
                let (mx, ok) = d
                    .par_iter()
                    .fold(
                        || (0.0f32, true),
                        |(m, ok), &p| (m.max(p), ok & p.is_finite() & (p >= 0.0)),
                    )
                    .reduce(|| (0.0f32, true), |(a, x), (b, y)| (a.max(b), x & y));
                if !ok {
                    return Err(bad_radiance(arg(i), d));
                }
                m = m.max(mx);
            }
            m
        }
        Recipe::Physical => 0.0,
    };
    let aff = affine(cam, &split, phi_max);
    let mut outs = Vec::with_capacity(views.len());
    match cam.recipe {
        Recipe::Physical => {
            let scale = (k - cam.black_level as f32) / cam.full_well_e as f32;
            let black = cam.black_level as f32;
            for (i, d) in data.iter().enumerate() {
                let mut levels = vec![L::default(); d.len()];
                let ok = levels
                    .par_chunks_mut(BLOCK)
                    .zip(d.par_chunks(BLOCK))
                    .enumerate()
                    .map(|(b, (lv, phi))| {
                        physical_block(phi, lv, aff, noise[i], b * BLOCK, black, scale, k)
                    })
                    .reduce(|| true, |a, b| a && b);
                if !ok {
                    return Err(bad_radiance(arg(i), d));
                }
                outs.push(levels);
            }
        }
        Recipe::Paper => {
            let mut xs = Vec::with_capacity(views.len());
            for (i, d) in data.iter().enumerate() {
                let mut x = vec![0f32; d.len()];
                let ok = x
                    .par_chunks_mut(BLOCK)
                    .zip(d.par_chunks(BLOCK))
                    .enumerate()
                    .map(|(b, (xc, phi))| clipped_signal(phi, xc, aff, noise[i], b * BLOCK))
                    .reduce(|| true, |a, b| a && b);
                if !ok {
                    return Err(bad_radiance(arg(i), d));
                }
                xs.push(x);
            }
            let (mn, mx) = xs
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), x| {
                    let (c, d) = x
                        .par_iter()
                        .fold(
                            || (f32::INFINITY, f32::NEG_INFINITY),
                            |(a, b), &v| (a.min(v), b.max(v)),
                        )
                        .reduce(
                            || (f32::INFINITY, f32::NEG_INFINITY),
                            |(a, b), (c, d)| (a.min(c), b.max(d)),
                        );
                    (a.min(c), b.max(d))
                });
            let span = mx - mn;
            for x in xs {
                let levels: Vec<L> = x
                    .par_iter()
                    .map(|&v| {
                        let u = if span > 0.0 { (v - mn) / span } else { 0.0 };
                        L::quantise((u * k).max(0.0).min(k))
                    })
                    .collect();
                outs.push(levels);
            }
        }
    }
    let shape = IxDyn(views[0].shape());
    let arrays = outs
        .into_iter()
        .map(|v| {
            ndarray::ArrayD::from_shape_vec(shape.clone(), v)
                .map_err(|e| Error::shape("radiance", "a valid shape", e.to_string()))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((arrays, split))
}
