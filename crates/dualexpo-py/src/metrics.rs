//! Histogram metrics (paper Eq. 2-3): the histogram, (S, L, H, mean, N) of an image or a histogram.

use crate::errors::{dtype_err, OrRaise};
use crate::image::{extract_image, metrics_config, mtuple, MetricsTuple};
use crate::pool::pooled;
use crate::with_image;
use dualexpo_core::metrics::{self as cm, Thresholds};
use dualexpo_core::paper::{HIGH_THRESHOLD, LOW_THRESHOLD};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

/// Histogram h(j), j = 0..=K, of the sampled pixels (luminance for RGB).
#[pyfunction]
#[pyo3(signature = (img, bits=None, roi=None, stride=1))]
pub fn histogram<'py>(
    py: Python<'py>,
    img: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
    #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
    #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
) -> PyResult<Bound<'py, PyArray1<u64>>> {
    let any = extract_image("img", img)?;
    let cfg = metrics_config(bits, roi, stride, LOW_THRESHOLD, HIGH_THRESHOLD);
    let h = with_image!(py, any, "img", |im| cm::histogram(
        &im,
        cfg.bits,
        &cfg.sampling
    ))?;
    Ok(h.into_pyarray(py))
}

/// (S, L, H, mean, N) of one image.
#[pyfunction]
#[pyo3(signature = (img, bits=None, roi=None, stride=1, low_threshold=LOW_THRESHOLD, high_threshold=HIGH_THRESHOLD))]
pub fn metrics(
    py: Python<'_>,
    img: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
    #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
    #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<MetricsTuple> {
    let any = extract_image("img", img)?;
    let cfg = metrics_config(bits, roi, stride, low_threshold, high_threshold);
    let m = with_image!(py, any, "img", |im| cm::metrics(&im, &cfg))?;
    Ok(mtuple(&m))
}

/// (S, L, H, mean, N) from a histogram of 2^bits bins.
#[pyfunction]
#[pyo3(signature = (hist, low_threshold=LOW_THRESHOLD, high_threshold=HIGH_THRESHOLD))]
pub fn metrics_from_histogram(
    py: Python<'_>,
    hist: &Bound<'_, PyAny>,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<MetricsTuple> {
    let h: PyReadonlyArray1<u64> = hist
        .extract()
        .map_err(|_| dtype_err("hist", "a 1-D numpy uint64 array", hist))?;
    let thr = Thresholds {
        low: low_threshold,
        high: high_threshold,
    };
    let v = h.as_array();
    let m = py
        .detach(|| {
            pooled(|| match v.as_slice() {
                Some(s) => cm::metrics_from_histogram(s, &thr),
                None => cm::metrics_from_histogram(&v.to_vec(), &thr),
            })
        })
        .or_raise("hist")?;
    Ok(mtuple(&m))
}
