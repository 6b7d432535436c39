//! Dual-exposure semi-global matching: the paper's fusion (Eq. 11) applied to matching costs.
//!
//! For each exposure i, census codes of the left and right images give Hamming costs H_i(p, d); they
//! are fused with the paper's weights as C(p, d) = sum_i W_i(p) H_i(p, d) / (sum_i W_i(p) + eps)
//! (frame 2's images already warped to frame 1 by the caller; W_i = 0 where no warp exists). The
//! fused costs are aggregated along 4, 8 or 16 paths (Hirschmueller, PAMI 2008, Eq. 13):
//!
//!   L_r(p, d) = C(p, d) + min(L_r(p - r, d), L_r(p - r, d +- 1) + P1, min_k L_r(p - r, k) + P2)
//!               - min_k L_r(p - r, k),
//!
//! summed into S(p, d), and S selects the disparity (winner takes all, sub-pixel, uniqueness, and the
//! left-right check against the right view's winners read from the same S).
//!
//! Stages, each testable alone: [`census`] (luminance, census, weights), [`cost`] (Hamming and
//! fusion), [`aggregate`] (the paths), [`select`] (disparity, validity, confidence, holes).
//!
//! Memory: the aggregated volume S (2 bytes per pixel and disparity), the cost volume (1 byte) where
//! both fit in 256 MiB (else the costs are computed twice), and a few rows.
//!
//! Fixed point: costs are u8 at 4 units per Hamming bit (a 64-pixel window's 63 bits give at most
//! 252), path costs and their sums u16 with saturating arithmetic. With P2 <= 255 bits every path
//! cost stays below C + P2 <= 1272 and 16 paths sum below 2^16, so no sum saturates and the result
//! does not depend on the order of the paths or the thread count.

pub mod aggregate;
pub mod census;
pub mod cost;
pub mod select;

use crate::error::{Error, Result};
use ndarray::{Array2, ArrayView2};

pub use census::{box_mean, box_sum, census, codes, luminance, trapezoid, weight_map, Window};
pub use cost::{Exposure, FusedCosts};
pub use select::fill_holes;

/// Units of the fixed-point cost per Hamming bit.
pub const COST_SCALE: u16 = 4;
/// The largest P2 (in Hamming bits) for which no sum of 16 paths can saturate.
pub const MAX_P2: u16 = 255;
/// The most disparities a call may search.
pub const MAX_DISPARITIES: usize = 4096;

/// How many aggregation paths: 4 (horizontal and vertical), 8 (and the diagonals), 16 (and the
/// knight's moves).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Paths {
    Four,
    Eight,
    Sixteen,
}

impl Paths {
    pub fn from_count(n: usize) -> Result<Paths> {
        match n {
            4 => Ok(Paths::Four),
            8 => Ok(Paths::Eight),
            16 => Ok(Paths::Sixteen),
            _ => Err(Error::value("paths", "4, 8 or 16", n)),
        }
    }

    pub fn count(self) -> usize {
        match self {
            Paths::Four => 4,
            Paths::Eight => 8,
            Paths::Sixteen => 16,
        }
    }

    /// The path directions r = (dx, dy): L_r(p) follows from L_r(p - r).
    pub fn directions(self) -> Vec<(isize, isize)> {
        let mut d = vec![(1, 0), (-1, 0), (0, 1), (0, -1)];
        if self.count() >= 8 {
            d.extend([(1, 1), (-1, 1), (1, -1), (-1, -1)]);
        }
        if self.count() == 16 {
            d.extend([
                (2, 1),
                (-2, 1),
                (1, 2),
                (-1, 2),
                (2, -1),
                (-2, -1),
                (1, -2),
                (-1, -2),
            ]);
        }
        d
    }
}

/// Sub-pixel interpolation of the winning disparity from its neighbours' aggregated costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Subpixel {
    None,
    Parabola,
    Equiangular,
}

impl Subpixel {
    pub fn name(self) -> &'static str {
        match self {
            Subpixel::None => "none",
            Subpixel::Parabola => "parabola",
            Subpixel::Equiangular => "equiangular",
        }
    }

    pub fn from_name(s: &str) -> Result<Subpixel> {
        match s {
            "none" => Ok(Subpixel::None),
            "parabola" => Ok(Subpixel::Parabola),
            "equiangular" => Ok(Subpixel::Equiangular),
            _ => Err(Error::value(
                "subpixel",
                "'none', 'parabola' or 'equiangular'",
                s,
            )),
        }
    }
}

/// Which code runs the kernels: the best this CPU has (AVX2 where detected) or the portable one.
/// Both give the same bits; `Portable` exists for the tests that say so.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    Auto,
    Portable,
}

/// Everything the matcher needs besides the images. P1 and P2 are in Hamming bits (the census
/// cost's own units); `p2_gradient` T > 0 lowers P2 across intensity edges of the guide image:
/// P2(p, r) = max(P1, P2 / (1 + |G(p) - G(p - r)| / T)), T = 0 keeps P2 constant.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    pub disparities: usize,
    pub paths: Paths,
    pub p1: u16,
    pub p2: u16,
    pub p2_gradient: f32,
    /// Percent: a winner is rejected where another disparity (not its neighbours) costs less than
    /// (100 + uniqueness)% of it (OpenCV's uniquenessRatio). 0: off.
    pub uniqueness: u32,
    /// The largest |d_left - d_right| the left-right check accepts, px; None: no check.
    pub lr_max_diff: Option<u32>,
    pub subpixel: Subpixel,
    pub kernel: Kernel,
}

/// The census window (width, height) and the radius of the box filter before it that
/// `DualExposureSGM` uses by default (docs/models/sgm.md: how they were measured).
pub const DEFAULT_WINDOW: (usize, usize) = (7, 9);
pub const DEFAULT_BLUR: usize = 0;

/// The defaults of every setting, the one place they are stated (the bindings hand them to
/// Python's `SGMConfig`; docs/models/sgm.md says how they were measured). P2 is constant: on a
/// camera's noisy captures its adaptation reads the sensor's grain as edges.
impl Default for Params {
    fn default() -> Params {
        Params {
            disparities: 128,
            paths: Paths::Eight,
            p1: 10,
            p2: 60,
            p2_gradient: 0.0,
            uniqueness: 0,
            lr_max_diff: Some(2),
            subpixel: Subpixel::Equiangular,
            kernel: Kernel::Auto,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<()> {
        if self.disparities == 0 || self.disparities > MAX_DISPARITIES {
            return Err(Error::value(
                "max_disp",
                format!("a number of disparities in [1, {MAX_DISPARITIES}]"),
                self.disparities,
            ));
        }
        if self.p2 > MAX_P2 {
            return Err(Error::value(
                "p2",
                format!("at most {MAX_P2} (Hamming bits)"),
                self.p2,
            ));
        }
        if self.p1 > self.p2 {
            return Err(Error::value(
                "p1",
                format!("at most p2 = {}", self.p2),
                self.p1,
            ));
        }
        if !(self.p2_gradient.is_finite() && self.p2_gradient >= 0.0) {
            return Err(Error::value(
                "p2_gradient",
                "T >= 0 in guide levels (0: off)",
                self.p2_gradient,
            ));
        }
        if self.uniqueness > 100 {
            return Err(Error::value(
                "uniqueness",
                "a percentage in [0, 100]",
                self.uniqueness,
            ));
        }
        Ok(())
    }
}

/// The matcher's result for frame 1's left view.
#[derive(Clone, Debug)]
pub struct Matched {
    /// Disparity, px (sub-pixel), at every pixel, including the rejected ones.
    pub disparity: Array2<f32>,
    /// True where the winner passed the uniqueness and left-right checks.
    pub valid: Array2<bool>,
    /// (S_2 - S_1) / S_2 of the best cost S_1 and the best one S_2 not next to it, in [0, 1].
    pub confidence: Array2<f32>,
}

/// A matcher for a camera loop: its parameters checked once, its buffers (the aggregated volume,
/// the costs, the paths' rows) kept between calls at one size.
pub struct Matcher {
    params: Params,
    buffers: aggregate::Buffers,
}

impl Matcher {
    pub fn new(params: Params) -> Result<Matcher> {
        params.validate()?;
        Ok(Matcher {
            params,
            buffers: aggregate::Buffers::default(),
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// `match_exposures` with this matcher's parameters and buffers.
    pub fn run(
        &mut self,
        exposures: &[Exposure<'_>],
        bits: u32,
        guide: Option<ArrayView2<'_, u8>>,
    ) -> Result<Matched> {
        let costs = FusedCosts::new(exposures, bits, self.params.disparities, self.params.kernel)?;
        aggregate::aggregate_and_select(&mut self.buffers, &costs, guide, &self.params)
    }
}

/// Disparities of the left view from one or more exposures (see the module's documentation), their
/// census codes `bits` long; `guide` is the image whose edges lower P2 (needed where `p2_gradient`
/// > 0).
pub fn match_exposures(
    exposures: &[Exposure<'_>],
    bits: u32,
    guide: Option<ArrayView2<'_, u8>>,
    params: &Params,
) -> Result<Matched> {
    params.validate()?;
    let costs = FusedCosts::new(exposures, bits, params.disparities, params.kernel)?;
    aggregate::aggregate_and_select(&mut aggregate::Buffers::default(), &costs, guide, params)
}
