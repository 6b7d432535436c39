//! Integer camera images as stride-aware views, and which of their pixels to sample.

use crate::error::{Error, Result};
use ndarray::{ArrayView2, ArrayView3, Axis};
use std::ops::Range;

/// An integer pixel type a camera delivers (8- or 16-bit containers).
pub trait Pixel: Copy + Send + Sync + 'static {
    /// Bits of the container: the highest bit depth it can hold.
    const BITS: u32;
    fn level(self) -> u32;
    /// The same pixels as bytes, for 8-bit containers (the histogram's fastest path).
    fn bytes(s: &[Self]) -> Option<&[u8]>;
}

impl Pixel for u8 {
    const BITS: u32 = 8;
    #[inline(always)]
    fn level(self) -> u32 {
        self as u32
    }
    #[inline(always)]
    fn bytes(s: &[u8]) -> Option<&[u8]> {
        Some(s)
    }
}

impl Pixel for u16 {
    const BITS: u32 = 16;
    #[inline(always)]
    fn level(self) -> u32 {
        self as u32
    }
    #[inline(always)]
    fn bytes(_: &[u16]) -> Option<&[u8]> {
        None
    }
}

/// A camera image: gray `(H, W)` or colour `(H, W, 3)`, any strides.
#[derive(Clone, Copy, Debug)]
pub enum Image<'a, T> {
    Gray(ArrayView2<'a, T>),
    Rgb(ArrayView3<'a, T>),
}

impl<'a, T: Pixel> Image<'a, T> {
    /// A gray image; errors if it is empty.
    pub fn gray(view: ArrayView2<'a, T>) -> Result<Self> {
        let img = Image::Gray(view);
        img.check_nonempty()?;
        Ok(img)
    }

    /// An `(H, W, C)` image with C = 1 (gray) or C = 3 (RGB); errors otherwise or if empty.
    pub fn hwc(view: ArrayView3<'a, T>) -> Result<Self> {
        let img = match view.shape()[2] {
            1 => Image::Gray(view.index_axis_move(Axis(2), 0)),
            3 => Image::Rgb(view),
            c => {
                return Err(Error::shape(
                    "img",
                    "(H, W) or (H, W, C) with C = 1 or 3",
                    format!("{:?} ({c} channels)", view.shape()),
                ))
            }
        };
        img.check_nonempty()?;
        Ok(img)
    }

    pub fn height(&self) -> usize {
        match self {
            Image::Gray(a) => a.shape()[0],
            Image::Rgb(a) => a.shape()[0],
        }
    }

    pub fn width(&self) -> usize {
        match self {
            Image::Gray(a) => a.shape()[1],
            Image::Rgb(a) => a.shape()[1],
        }
    }

    fn check_nonempty(&self) -> Result<()> {
        if self.height() == 0 || self.width() == 0 {
            return Err(Error::shape(
                "img",
                "a non-empty image (H > 0 and W > 0)",
                format!("{}x{}", self.height(), self.width()),
            ));
        }
        Ok(())
    }

    /// Calls `f(level)` for the sampled pixels `xs` (step `step`) of row `y`; RGB is reduced to
    /// luminance on the fly, so a colour image is read once.
    #[inline(always)]
    pub(crate) fn for_each_level<F: FnMut(u32)>(
        &self,
        y: usize,
        xs: Range<usize>,
        step: usize,
        mut f: F,
    ) {
        match self {
            Image::Gray(a) => {
                let row = a.row(y);
                match row.as_slice() {
                    Some(sl) => sl[xs].iter().step_by(step).for_each(|p| f(p.level())),
                    None => xs.step_by(step).for_each(|x| f(row[x].level())),
                }
            }
            Image::Rgb(a) => {
                let row = a.index_axis(Axis(0), y);
                match row.as_slice() {
                    Some(sl) => sl[xs.start * 3..xs.end * 3]
                        .chunks_exact(3)
                        .step_by(step)
                        .for_each(|p| f(luma(p[0].level(), p[1].level(), p[2].level()))),
                    None => xs.step_by(step).for_each(|x| {
                        f(luma(
                            row[[x, 0]].level(),
                            row[[x, 1]].level(),
                            row[[x, 2]].level(),
                        ))
                    }),
                }
            }
        }
    }

    /// Row `y` as a contiguous slice (interleaved for RGB) where it is one, and whether it is RGB.
    #[inline(always)]
    pub(crate) fn row_slice(&self, y: usize) -> Option<(&'a [T], bool)> {
        match self {
            Image::Gray(a) => a.index_axis_move(Axis(0), y).to_slice().map(|s| (s, false)),
            Image::Rgb(a) => a.index_axis_move(Axis(0), y).to_slice().map(|s| (s, true)),
        }
    }

    /// Rows `ys` of the whole width as one slice (and whether RGB), where they lie contiguous in
    /// memory (a C-contiguous image): one pass over many rows instead of one per row.
    pub(crate) fn rows_slice(&self, ys: Range<usize>) -> Option<(&'a [T], bool)> {
        match self {
            Image::Gray(a) => a
                .slice_move(ndarray::s![ys, ..])
                .to_slice()
                .map(|s| (s, false)),
            Image::Rgb(a) => a
                .slice_move(ndarray::s![ys, .., ..])
                .to_slice()
                .map(|s| (s, true)),
        }
    }
}

/// Luminance of an RGB pixel in the same integer levels: Rec. 709 weights in 8-bit fixed point
/// (54 + 183 + 19 = 256), rounded, so white stays at the top level.
#[inline(always)]
pub fn luma(r: u32, g: u32, b: u32) -> u32 {
    (54 * r + 183 * g + 19 * b + 128) >> 8
}

/// A rectangular region of interest in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Roi {
    pub y: usize,
    pub x: usize,
    pub height: usize,
    pub width: usize,
}

/// Which pixels a metric looks at: an optional region of interest and a stride in both axes
/// (stride 2 reads every other pixel of every other row, a quarter of the work).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampling {
    pub roi: Option<Roi>,
    pub stride: usize,
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling {
            roi: None,
            stride: 1,
        }
    }
}

/// The sampled rows and columns of an `h x w` image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Grid {
    pub ys: Range<usize>,
    pub xs: Range<usize>,
    pub step: usize,
}

impl Grid {
    pub fn rows(&self) -> usize {
        self.ys.len().div_ceil(self.step)
    }
    pub fn cols(&self) -> usize {
        self.xs.len().div_ceil(self.step)
    }
    /// The image row of sampled row `i`.
    pub fn row(&self, i: usize) -> usize {
        self.ys.start + i * self.step
    }
}

impl Sampling {
    pub fn validate(&self) -> Result<()> {
        if self.stride == 0 {
            return Err(Error::value("stride", "an integer >= 1", 0));
        }
        Ok(())
    }

    pub(crate) fn grid(&self, h: usize, w: usize) -> Result<Grid> {
        self.validate()?;
        let (ys, xs) = match self.roi {
            None => (0..h, 0..w),
            Some(r) => {
                let fits = r.height > 0
                    && r.width > 0
                    && r.y.checked_add(r.height).is_some_and(|e| e <= h)
                    && r.x.checked_add(r.width).is_some_and(|e| e <= w);
                if !fits {
                    return Err(Error::value(
                        "roi",
                        format!("a non-empty (y, x, height, width) inside the {h}x{w} image"),
                        format!("({}, {}, {}, {})", r.y, r.x, r.height, r.width),
                    ));
                }
                (r.y..r.y + r.height, r.x..r.x + r.width)
            }
        };
        Ok(Grid {
            ys,
            xs,
            step: self.stride,
        })
    }
}

/// The sampled pixels' levels (luminance for RGB) as a `(rows, cols)` array.
pub fn sampled_levels<T: Pixel>(
    img: &Image<T>,
    sampling: &Sampling,
) -> Result<ndarray::Array2<u32>> {
    let grid = sampling.grid(img.height(), img.width())?;
    let (rows, cols) = (grid.rows(), grid.cols());
    let mut out: Vec<u32> = crate::reserve("img", &[rows, cols])?;
    for i in 0..rows {
        img.for_each_level(grid.row(i), grid.xs.clone(), grid.step, |l| out.push(l));
    }
    ndarray::Array2::from_shape_vec((rows, cols), out)
        .map_err(|e| Error::shape("img", "a sampled grid", e.to_string()))
}
