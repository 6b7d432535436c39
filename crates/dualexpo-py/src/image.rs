//! Images from numpy (uint8 or uint16, (H, W) or (H, W, 3), any strides) as core views, and the
//! metrics settings every image-taking call shares.

use crate::errors::dtype_err;
use dualexpo_core::control::Metrics;
use dualexpo_core::image::{Image, Pixel, Roi, Sampling};
use dualexpo_core::metrics::{MetricsConfig, Thresholds};
use dualexpo_core::Error as CoreError;
use ndarray::{ArrayViewD, Ix2, Ix3};
use numpy::{Element, PyReadonlyArrayDyn};
use pyo3::prelude::*;

pub enum AnyImage<'py> {
    U8(PyReadonlyArrayDyn<'py, u8>),
    U16(PyReadonlyArrayDyn<'py, u16>),
}

pub fn extract_image<'py>(arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<AnyImage<'py>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, u8>>() {
        return Ok(AnyImage::U8(a));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, u16>>() {
        return Ok(AnyImage::U16(a));
    }
    Err(dtype_err(
        arg,
        "a numpy uint8 or uint16 image (H, W) or (H, W, 3)",
        obj,
    ))
}

pub fn image_view<'a, T: Pixel + Element>(
    v: ArrayViewD<'a, T>,
) -> dualexpo_core::Result<Image<'a, T>> {
    match v.ndim() {
        2 => Image::gray(
            v.into_dimensionality::<Ix2>()
                .map_err(|e| CoreError::shape("img", "(H, W)", e.to_string()))?,
        ),
        3 => Image::hwc(
            v.into_dimensionality::<Ix3>()
                .map_err(|e| CoreError::shape("img", "(H, W, C)", e.to_string()))?,
        ),
        _ => Err(CoreError::shape(
            "img",
            "(H, W) or (H, W, 3)",
            format!("{:?}", v.shape()),
        )),
    }
}

/// Runs `$body` with `$img` bound to the core image view of `$any`, the GIL released.
#[macro_export]
macro_rules! with_image {
    ($py:expr, $any:expr, $arg:expr, |$img:ident| $body:expr) => {
        match &$any {
            $crate::image::AnyImage::U8(a) => {
                let v = a.as_array();
                $crate::errors::OrRaise::or_raise(
                    $py.detach(|| {
                        $crate::pool::pooled(|| $crate::image::image_view(v).and_then(|$img| $body))
                    }),
                    $arg,
                )
            }
            $crate::image::AnyImage::U16(a) => {
                let v = a.as_array();
                $crate::errors::OrRaise::or_raise(
                    $py.detach(|| {
                        $crate::pool::pooled(|| $crate::image::image_view(v).and_then(|$img| $body))
                    }),
                    $arg,
                )
            }
        }
    };
}

pub fn metrics_config(
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> MetricsConfig {
    MetricsConfig {
        bits,
        sampling: Sampling {
            roi: roi.map(|(y, x, height, width)| Roi {
                y,
                x,
                height,
                width,
            }),
            stride,
        },
        thresholds: Thresholds {
            low: low_threshold,
            high: high_threshold,
        },
    }
}

pub type MetricsTuple = (f64, f64, f64, f64, u64);

pub fn mtuple(m: &Metrics) -> MetricsTuple {
    (m.skewness, m.low_ratio, m.high_ratio, m.mean, m.n)
}

/// Metrics for the pure ADEC step, which reads only S, L and H (its result carries no metrics).
pub fn from_mtuple(t: (f64, f64, f64)) -> Metrics {
    Metrics {
        skewness: t.0,
        low_ratio: t.1,
        high_ratio: t.2,
        mean: 0.5,
        n: 1,
    }
}
