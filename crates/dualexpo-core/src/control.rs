//! Exposure control: ADEC (paper Algorithm 1) and the baselines it is compared with, all on
//! exposures in EV (log2 of the exposure relative to the camera's reference exposure).

use crate::error::{finite, in_range, positive, Error, Result};
use crate::image::{Image, Pixel};
pub use crate::metrics::Metrics;
use crate::metrics::{max_level, metrics, MetricsConfig};
use crate::paper;
use rayon::prelude::*;

/// Bounds on the exposure in EV, e.g. from the camera's shortest shutter and longest shutter x gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvBounds {
    pub min: f64,
    pub max: f64,
}

impl Default for EvBounds {
    /// Wide enough not to bind within +-8 EV of the reference exposure.
    fn default() -> Self {
        EvBounds {
            min: paper::EV_MIN,
            max: paper::EV_MAX,
        }
    }
}

impl EvBounds {
    pub fn validate(&self) -> Result<()> {
        finite("ev_min", self.min)?;
        finite("ev_max", self.max)?;
        if self.min >= self.max {
            return Err(Error::value(
                "ev_min",
                format!("a value below ev_max = {}", self.max),
                self.min,
            ));
        }
        Ok(())
    }
    pub fn clamp(&self, ev: f64) -> f64 {
        ev.clamp(self.min, self.max)
    }
}

/// The quantity Algorithm 1's steps and gap are taken in. The exposures going in and out are EV
/// either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Domain {
    /// EV = log2(e / e_ref): a step of alpha L is a fraction of a stop wherever the exposure is.
    #[default]
    Ev,
    /// The paper's literal form: the linear exposure e = 2^EV (units of the reference exposure),
    /// e' = e + alpha L etc., gap |e1 - e2| <= tau_de in those units.
    Linear,
}

impl Domain {
    pub fn name(&self) -> &'static str {
        match self {
            Domain::Ev => "ev",
            Domain::Linear => "linear",
        }
    }

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "ev" => Ok(Domain::Ev),
            "linear" => Ok(Domain::Linear),
            other => Err(Error::value(
                "domain",
                "'ev' or 'linear'",
                format!("{other:?}"),
            )),
        }
    }
}

/// ADEC's constants (paper Sec. 4): step alpha, extreme-pixel threshold tau_h, maximum gap tau_de,
/// and the domain the steps are taken in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdecParams {
    pub alpha: f64,
    pub tau_h: f64,
    pub gap: f64,
    pub bounds: EvBounds,
    pub domain: Domain,
}

impl Default for AdecParams {
    fn default() -> Self {
        AdecParams {
            alpha: paper::ALPHA,
            tau_h: paper::TAU_H,
            gap: paper::GAP_EV,
            bounds: EvBounds::default(),
            domain: Domain::Ev,
        }
    }
}

impl AdecParams {
    pub fn validate(&self) -> Result<()> {
        in_range("alpha", self.alpha, 0.0, f64::MAX)?;
        in_range("tau_h", self.tau_h, 0.0, 1.0)?;
        in_range("gap", self.gap, 0.0, f64::MAX)?;
        self.bounds.validate()
    }
}

/// Which branch of Algorithm 1 a step took.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Branch {
    /// Scene DR wider than the camera's and gap <= tau_de: exposures move apart.
    Diverge,
    /// Scene DR wider than the camera's but the gap already exceeds tau_de: no change.
    Hold,
    /// Otherwise: each exposure moves to zero its histogram's skewness.
    Skewness,
}

impl Branch {
    pub fn name(&self) -> &'static str {
        match self {
            Branch::Diverge => "diverge",
            Branch::Hold => "hold",
            Branch::Skewness => "skewness",
        }
    }
}

/// The next dual exposure and the branch that produced it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdecStep {
    pub e1: f64,
    pub e2: f64,
    pub branch: Branch,
}

fn check_metrics(arg: &str, m: &Metrics) -> Result<()> {
    in_range(&format!("{arg}.S"), m.skewness, -1.0, 1.0)?;
    in_range(&format!("{arg}.L"), m.low_ratio, 0.0, 1.0)?;
    in_range(&format!("{arg}.H"), m.high_ratio, 0.0, 1.0)?;
    Ok(())
}

/// One step of Algorithm 1 from the exposures `e1`, `e2` (EV) and the metrics of the two frames
/// they produced. Pure: the same inputs always give the same step.
pub fn adec_step(e1: f64, e2: f64, m1: &Metrics, m2: &Metrics, p: &AdecParams) -> Result<AdecStep> {
    p.validate()?;
    finite("e1", e1)?;
    finite("e2", e2)?;
    check_metrics("m1", m1)?;
    check_metrics("m2", m2)?;
    // Algorithm 1 on the exposures x1, x2 of the chosen domain.
    let (x1, x2) = match p.domain {
        Domain::Ev => (e1, e2),
        Domain::Linear => (e1.exp2(), e2.exp2()),
    };
    let wide = |m: &Metrics| m.low_ratio > p.tau_h && m.high_ratio > p.tau_h;
    let (y1, y2, branch) = if wide(m1) || wide(m2) {
        if (x1 - x2).abs() <= p.gap {
            // Eq. 4: the brighter frame gains alpha*L (its dark pixels), the darker loses alpha*H.
            if x1 > x2 {
                (
                    x1 + p.alpha * m1.low_ratio,
                    x2 - p.alpha * m2.high_ratio,
                    Branch::Diverge,
                )
            } else {
                (
                    x1 - p.alpha * m1.high_ratio,
                    x2 + p.alpha * m2.low_ratio,
                    Branch::Diverge,
                )
            }
        } else {
            (x1, x2, Branch::Hold)
        }
    } else {
        // Eq. 5.
        (
            x1 - p.alpha * m1.skewness,
            x2 - p.alpha * m2.skewness,
            Branch::Skewness,
        )
    };
    // A linear exposure stepped to or below 0 takes the lowest one the bounds allow.
    let to_ev = |y: f64| match p.domain {
        Domain::Ev => y,
        Domain::Linear => y.max(p.bounds.min.exp2()).log2(),
    };
    let (n1, n2) = (to_ev(y1), to_ev(y2));
    Ok(AdecStep {
        e1: p.bounds.clamp(n1),
        e2: p.bounds.clamp(n2),
        branch,
    })
}

/// What a controller did with one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameUpdate {
    /// Index of the frame just observed (0, 1, 2, ...).
    pub frame: u64,
    /// The exposure that frame was captured with (EV).
    pub exposure_ev: f64,
    /// Its metrics.
    pub metrics: Metrics,
    /// The exposure to capture the next frame with (EV).
    pub next_exposure_ev: f64,
    /// ADEC only: the dual-exposure step taken after this frame (after odd frames, which complete a pair).
    pub step: Option<AdecStep>,
}

fn applied_or(arg: &str, applied: Option<f64>, commanded: f64) -> Result<f64> {
    match applied {
        Some(ev) => finite(arg, ev),
        None => Ok(commanded),
    }
}

/// What every exposure controller does with a frame: the four controllers differ only in `observe`
/// (their rule); metrics, the applied exposure and the frame count are shared here.
pub trait Controller {
    /// The pixels and thresholds its metrics are computed with.
    fn metrics_config(&self) -> &MetricsConfig;
    /// The exposure (EV) to capture the next frame with.
    fn exposure_for_next_frame(&self) -> f64;
    /// Frames observed so far.
    fn frame(&self) -> u64;
    /// Counts one more observed frame.
    fn advance(&mut self);
    /// The controller's rule: takes the frame (`img`, its `metrics`, the exposure `used_ev` it was
    /// captured with) and sets the next exposure; ADEC returns the step it took.
    fn observe<T: Pixel>(
        &mut self,
        img: &Image<T>,
        metrics: &Metrics,
        used_ev: f64,
    ) -> Result<Option<AdecStep>>;

    /// Observes a left image captured with the exposure this controller set (or with `applied_ev`,
    /// what the camera reports it really used).
    fn update<T: Pixel>(&mut self, img: &Image<T>, applied_ev: Option<f64>) -> Result<FrameUpdate> {
        let m = metrics(img, self.metrics_config())?;
        let used = applied_or("exposure_ev", applied_ev, self.exposure_for_next_frame())?;
        let step = self.observe(img, &m, used)?;
        Ok(self.finish(m, used, step))
    }

    /// The update record of the frame just observed; counts it.
    fn finish(&mut self, metrics: Metrics, used_ev: f64, step: Option<AdecStep>) -> FrameUpdate {
        let frame = self.frame();
        self.advance();
        FrameUpdate {
            frame,
            exposure_ev: used_ev,
            metrics,
            next_exposure_ev: self.exposure_for_next_frame(),
            step,
        }
    }
}

/// ADEC for one camera stream: even frames are captured at e1, odd frames at e2; each completed pair
/// (frames 2k, 2k + 1) drives one step of Algorithm 1, whose exposures the next pair uses.
#[derive(Clone, Debug)]
pub struct AdecController {
    pub params: AdecParams,
    pub metrics: MetricsConfig,
    ev: [f64; 2],
    last: [Option<(f64, Metrics)>; 2],
    frame: u64,
}

impl AdecController {
    /// Starts at `e1`, `e2` (EV); the paper starts both equal.
    pub fn new(e1: f64, e2: f64, params: AdecParams, metrics: MetricsConfig) -> Result<Self> {
        params.validate()?;
        metrics.validate()?;
        finite("e1", e1)?;
        finite("e2", e2)?;
        Ok(AdecController {
            params,
            metrics,
            ev: [params.bounds.clamp(e1), params.bounds.clamp(e2)],
            last: [None, None],
            frame: 0,
        })
    }

    /// The current dual exposure (e1, e2) in EV.
    pub fn exposures(&self) -> (f64, f64) {
        (self.ev[0], self.ev[1])
    }

    /// As `update`, from metrics computed elsewhere.
    pub fn update_metrics(&mut self, m: Metrics, applied_ev: Option<f64>) -> Result<FrameUpdate> {
        check_metrics("metrics", &m)?;
        let used = applied_or("exposure_ev", applied_ev, self.exposure_for_next_frame())?;
        let step = self.step_pair(&m, used)?;
        Ok(self.finish(m, used, step))
    }

    /// Records frame `m` at `used`; a completed pair (frames 2k, 2k + 1) takes one step.
    fn step_pair(&mut self, m: &Metrics, used: f64) -> Result<Option<AdecStep>> {
        check_metrics("metrics", m)?;
        let i = (self.frame % 2) as usize;
        self.last[i] = Some((used, *m));
        Ok(match (i, self.last[0], self.last[1]) {
            (1, Some((e1, m1)), Some((e2, m2))) => {
                let s = adec_step(e1, e2, &m1, &m2, &self.params)?;
                self.ev = [s.e1, s.e2];
                self.last = [None, None];
                Some(s)
            }
            _ => None,
        })
    }
}

impl Controller for AdecController {
    fn metrics_config(&self) -> &MetricsConfig {
        &self.metrics
    }
    /// e1 on even frames, e2 on odd frames.
    fn exposure_for_next_frame(&self) -> f64 {
        self.ev[(self.frame % 2) as usize]
    }
    fn frame(&self) -> u64 {
        self.frame
    }
    fn advance(&mut self) {
        self.frame += 1;
    }
    fn observe<T: Pixel>(
        &mut self,
        _img: &Image<T>,
        m: &Metrics,
        used_ev: f64,
    ) -> Result<Option<AdecStep>> {
        self.step_pair(m, used_ev)
    }
}

/// AverageAE (camera products): drive the mean level to `target` of full scale,
/// e <- e + k log2(target / mean).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AverageParams {
    pub target: f64,
    pub k: f64,
    pub bounds: EvBounds,
}

impl Default for AverageParams {
    fn default() -> Self {
        AverageParams {
            target: 0.5,
            k: 0.5,
            bounds: EvBounds::default(),
        }
    }
}

impl AverageParams {
    pub fn validate(&self) -> Result<()> {
        in_range("target", self.target, f64::MIN_POSITIVE, 1.0)?;
        in_range("k", self.k, 0.0, f64::MAX)?;
        self.bounds.validate()
    }
}

#[derive(Clone, Debug)]
pub struct AverageAe {
    pub params: AverageParams,
    pub metrics: MetricsConfig,
    ev: f64,
    frame: u64,
}

impl AverageAe {
    pub fn new(ev: f64, params: AverageParams, metrics: MetricsConfig) -> Result<Self> {
        params.validate()?;
        metrics.validate()?;
        finite("exposure_ev", ev)?;
        Ok(AverageAe {
            params,
            metrics,
            ev: params.bounds.clamp(ev),
            frame: 0,
        })
    }
}

impl Controller for AverageAe {
    fn metrics_config(&self) -> &MetricsConfig {
        &self.metrics
    }
    fn exposure_for_next_frame(&self) -> f64 {
        self.ev
    }
    fn frame(&self) -> u64 {
        self.frame
    }
    fn advance(&mut self) {
        self.frame += 1;
    }
    /// e <- e + k log2(target / mean).
    fn observe<T: Pixel>(
        &mut self,
        _img: &Image<T>,
        m: &Metrics,
        used_ev: f64,
    ) -> Result<Option<AdecStep>> {
        let bits = self.metrics.bits.unwrap_or(T::BITS);
        // A black frame has no finite log ratio: count it as half a level.
        let floor = 0.5 / max_level(bits) as f64;
        let mean = m.mean.max(floor);
        self.ev = self
            .params
            .bounds
            .clamp(used_ev + self.params.k * (self.params.target / mean).log2());
        Ok(None)
    }
}

/// GradientAE (Shim et al. 2018), as the method notes give it.
#[derive(Clone, Debug, PartialEq)]
pub struct GradientParams {
    /// Gamma anchors (at least 6 for the 5th-order fit).
    pub anchors: Vec<f64>,
    pub lambda: f64,
    pub delta: f64,
    pub kp: f64,
    pub d: f64,
    pub bounds: EvBounds,
}

impl Default for GradientParams {
    fn default() -> Self {
        GradientParams {
            anchors: vec![1.0 / 1.9, 1.0 / 1.5, 1.0 / 1.2, 1.0, 1.2, 1.5, 1.9],
            lambda: 1e3,
            delta: 0.02,
            kp: 0.2,
            d: 0.75,
            bounds: EvBounds::default(),
        }
    }
}

impl GradientParams {
    pub fn validate(&self) -> Result<()> {
        if self.anchors.len() < 6 {
            return Err(Error::value(
                "anchors",
                "at least 6 gamma anchors (5th-order fit)",
                format!("{}", self.anchors.len()),
            ));
        }
        for &g in &self.anchors {
            positive("anchors", g)?;
        }
        positive("lambda", self.lambda)?;
        // The scores run in float32: a lambda beyond its range would be inf there.
        in_range(
            "lambda",
            self.lambda,
            f64::MIN_POSITIVE,
            f32::MAX as f64 / 4.0,
        )?;
        in_range("delta", self.delta, 0.0, 0.999)?;
        in_range("kp", self.kp, 0.0, 4.0)?;
        positive("d", self.d)?;
        self.bounds.validate()
    }
}

/// Sobel magnitude of a [0, 1] image is at most 4 sqrt(2); dividing by it maps m to [0, 1].
const SOBEL_MAX: f32 = 4.0 * std::f32::consts::SQRT_2;

/// Shim's gradient information M(gamma) of a gray level image (levels 0..=K) for each anchor.
/// Its working images are allocated fallibly: too large an image is `Error::Memory`, not an abort.
pub fn gradient_scores(
    levels: &ndarray::Array2<u32>,
    k: u32,
    p: &GradientParams,
) -> Result<Vec<f64>> {
    let (h, w) = levels.dim();
    if h < 3 || w < 3 {
        return Ok(vec![0.0; p.anchors.len()]);
    }
    let norm = (p.lambda * (1.0 - p.delta) + 1.0).ln() as f32;
    let (lambda, delta) = (p.lambda as f32, p.delta as f32);
    let imgs: Vec<ndarray::Array2<f32>> = p
        .anchors
        .par_iter()
        .map(|&gamma| {
            let lut: Vec<f32> = (0..=k)
                .map(|j| (j as f64 / k as f64).powf(gamma) as f32)
                .collect();
            let mut v = crate::alloc("img", &[h, w], 0f32)?;
            for (o, &l) in v.iter_mut().zip(levels.iter()) {
                *o = lut[l as usize];
            }
            ndarray::Array2::from_shape_vec((h, w), v)
                .map_err(|e| Error::shape("img", "a sampled grid", e.to_string()))
        })
        .collect::<Result<_>>()?;
    // Tasks of (anchor, band of rows), so that both cores stay busy whatever the anchor count; each
    // row's sum is f64, the per-pixel terms f32 (their rounding is far below the fit's sensitivity).
    const BAND: usize = 32;
    let bands = (h - 2).div_ceil(BAND);
    let parts: Vec<(usize, f64)> = (0..imgs.len() * bands)
        .into_par_iter()
        .map(|task| {
            let (a, band) = (task / bands, task % bands);
            let img = &imgs[a];
            let mut score = 0.0f64;
            for y in 1 + band * BAND..(1 + (band + 1) * BAND).min(h - 1) {
                let (r0, r1, r2) = (img.row(y - 1), img.row(y), img.row(y + 1));
                let mut row = 0.0f32;
                for x in 1..w - 1 {
                    let gx = (r0[x + 1] + 2.0 * r1[x + 1] + r2[x + 1])
                        - (r0[x - 1] + 2.0 * r1[x - 1] + r2[x - 1]);
                    let gy = (r2[x - 1] + 2.0 * r2[x] + r2[x + 1])
                        - (r0[x - 1] + 2.0 * r0[x] + r0[x + 1]);
                    let m = (gx * gx + gy * gy).sqrt() / SOBEL_MAX;
                    if m >= delta {
                        row += (lambda * (m - delta) + 1.0).ln();
                    }
                }
                score += (row / norm) as f64;
            }
            (a, score)
        })
        .collect();
    let mut out = vec![0.0f64; imgs.len()];
    for (a, s) in parts {
        out[a] += s;
    }
    Ok(out)
}

/// Least-squares polynomial of `degree` through (x, y); coefficients of (x - c)^i / s, with c, s
/// centring and scaling x for conditioning.
pub fn polyfit(x: &[f64], y: &[f64], degree: usize) -> Result<(Vec<f64>, f64, f64)> {
    let n = degree + 1;
    if x.len() != y.len() || x.len() < n {
        return Err(Error::value(
            "anchors",
            format!("at least {n} points"),
            x.len(),
        ));
    }
    let c = x.iter().sum::<f64>() / x.len() as f64;
    let s = x
        .iter()
        .map(|v| (v - c).abs())
        .fold(0.0, f64::max)
        .max(1e-12);
    // Normal equations A^T A a = A^T y, solved by Gaussian elimination with partial pivoting.
    let mut m = vec![vec![0.0f64; n + 1]; n];
    for (&xi, &yi) in x.iter().zip(y) {
        let u = (xi - c) / s;
        let pw: Vec<f64> = (0..n).map(|i| u.powi(i as i32)).collect();
        for r in 0..n {
            for col in 0..n {
                m[r][col] += pw[r] * pw[col];
            }
            m[r][n] += pw[r] * yi;
        }
    }
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))
            .unwrap_or(col);
        m.swap(col, piv);
        if m[col][col].abs() < 1e-300 {
            return Err(Error::value(
                "anchors",
                "distinct gamma anchors",
                "a singular fit",
            ));
        }
        let pivot = m[col].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                for (v, p) in row.iter_mut().zip(&pivot).skip(col) {
                    *v -= f * p;
                }
            }
        }
    }
    Ok(((0..n).map(|i| m[i][n] / m[i][i]).collect(), c, s))
}

fn polyval(coef: &[f64], c: f64, s: f64, x: f64) -> f64 {
    let u = (x - c) / s;
    coef.iter().rev().fold(0.0, |acc, &a| acc * u + a)
}

/// gamma_hat: the maximiser of the fitted M(gamma) over the anchors' span (None if the image has no
/// gradient above delta at any gamma, where the fit carries no information).
pub fn gradient_gamma(scores: &[f64], p: &GradientParams) -> Result<Option<f64>> {
    if scores.iter().all(|&v| v <= 0.0) {
        return Ok(None);
    }
    let (coef, c, s) = polyfit(&p.anchors, scores, 5)?;
    let lo = p.anchors.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = p.anchors.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    const SAMPLES: usize = 2001;
    let mut best = (lo, f64::NEG_INFINITY);
    for i in 0..SAMPLES {
        let g = lo + (hi - lo) * i as f64 / (SAMPLES - 1) as f64;
        let v = polyval(&coef, c, s, g);
        if v > best.1 {
            best = (g, v);
        }
    }
    Ok(Some(best.0))
}

/// Shim's update E <- (1 + alpha K_p R) E with R = d tan((1 - gamma_hat) atan(1/d)), in EV.
pub fn gradient_ev_delta(gamma_hat: f64, p: &GradientParams) -> f64 {
    let r = p.d * ((1.0 - gamma_hat) * (1.0 / p.d).atan()).tan();
    let alpha = if gamma_hat < 1.0 { 1.0 } else { 0.5 };
    (1.0 + alpha * p.kp * r).max(1e-6).log2()
}

#[derive(Clone, Debug)]
pub struct GradientAe {
    pub params: GradientParams,
    pub metrics: MetricsConfig,
    ev: f64,
    frame: u64,
    /// gamma_hat of the last frame (None if it had no gradient information).
    pub last_gamma: Option<f64>,
}

impl GradientAe {
    pub fn new(ev: f64, params: GradientParams, metrics: MetricsConfig) -> Result<Self> {
        params.validate()?;
        metrics.validate()?;
        finite("exposure_ev", ev)?;
        Ok(GradientAe {
            ev: params.bounds.clamp(ev),
            params,
            metrics,
            frame: 0,
            last_gamma: None,
        })
    }
}

impl Controller for GradientAe {
    fn metrics_config(&self) -> &MetricsConfig {
        &self.metrics
    }
    fn exposure_for_next_frame(&self) -> f64 {
        self.ev
    }
    fn frame(&self) -> u64 {
        self.frame
    }
    fn advance(&mut self) {
        self.frame += 1;
    }
    /// Shim's gamma fit on the frame's gradient information, then the exposure step it implies.
    fn observe<T: Pixel>(
        &mut self,
        img: &Image<T>,
        _m: &Metrics,
        used_ev: f64,
    ) -> Result<Option<AdecStep>> {
        let bits = self.metrics.bits.unwrap_or(T::BITS);
        let levels = crate::image::sampled_levels(img, &self.metrics.sampling)?;
        let scores = gradient_scores(&levels, max_level(bits), &self.params)?;
        self.last_gamma = gradient_gamma(&scores, &self.params)?;
        let delta = self
            .last_gamma
            .map_or(0.0, |g| gradient_ev_delta(g, &self.params));
        self.ev = self.params.bounds.clamp(used_ev + delta);
        Ok(None)
    }
}

/// A constant pair of exposures, alternated (the ablation "without ADEC").
#[derive(Clone, Debug)]
pub struct FixedDual {
    pub metrics: MetricsConfig,
    ev: [f64; 2],
    frame: u64,
}

impl FixedDual {
    pub fn new(e1: f64, e2: f64, metrics: MetricsConfig) -> Result<Self> {
        metrics.validate()?;
        Ok(FixedDual {
            metrics,
            ev: [finite("e1", e1)?, finite("e2", e2)?],
            frame: 0,
        })
    }
}

impl Controller for FixedDual {
    fn metrics_config(&self) -> &MetricsConfig {
        &self.metrics
    }
    fn exposure_for_next_frame(&self) -> f64 {
        self.ev[(self.frame % 2) as usize]
    }
    fn frame(&self) -> u64 {
        self.frame
    }
    fn advance(&mut self) {
        self.frame += 1;
    }
    /// The pair never changes.
    fn observe<T: Pixel>(
        &mut self,
        _img: &Image<T>,
        _m: &Metrics,
        _used_ev: f64,
    ) -> Result<Option<AdecStep>> {
        Ok(None)
    }
}
