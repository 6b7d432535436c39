//! Dual-exposure SGM: the census transform, the paper's weight map and a matcher that keeps its
//! buffers between calls (a camera loop at one size allocates once).

use crate::errors::{core_err, OrRaise};
use crate::image::extract_image;
use crate::pool::pooled;
use dualexpo_core::sgm::{self, census, Exposure, Kernel, Params, Paths, Subpixel};
use dualexpo_core::Error as CoreError;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use std::sync::Mutex;

/// The core's defaults of the matcher's settings, the census window and its prefilter.
pub fn defaults(py: Python<'_>) -> PyResult<Bound<'_, pyo3::types::PyDict>> {
    let p = Params::default();
    let d = pyo3::types::PyDict::new(py);
    d.set_item("max_disp", p.disparities)?;
    d.set_item("paths", p.paths.count())?;
    d.set_item("p1", p.p1)?;
    d.set_item("p2", p.p2)?;
    d.set_item("p2_gradient", p.p2_gradient as f64)?;
    d.set_item("uniqueness", p.uniqueness)?;
    d.set_item("lr_max_diff", p.lr_max_diff)?;
    d.set_item("subpixel", p.subpixel.name())?;
    d.set_item("census", sgm::DEFAULT_WINDOW)?;
    d.set_item("blur", sgm::DEFAULT_BLUR)?;
    d.set_item("max_p2", sgm::MAX_P2)?;
    d.set_item("max_disparities", sgm::MAX_DISPARITIES)?;
    Ok(d)
}

fn window(w: (usize, usize)) -> PyResult<census::Window> {
    census::Window::new(w.0, w.1).map_err(core_err)
}

/// Census codes (H, W) uint64 of a uint8/uint16 image (H, W) or (H, W, 3): its channel sum, box
/// summed over (2 blur + 1)^2, then the census of `window` = (width, height).
#[pyfunction]
#[pyo3(signature = (img, window, blur))]
pub fn sgm_census<'py>(
    py: Python<'py>,
    img: &Bound<'py, PyAny>,
    window: (usize, usize),
    blur: usize,
) -> PyResult<Bound<'py, PyArray2<u64>>> {
    let win = self::window(window)?;
    let any = extract_image("img", img)?;
    let codes = crate::with_image!(py, any, "img", |im| census::codes(&im, win, blur))?;
    Ok(codes.into_pyarray(py))
}

/// The paper's weight map W(I) (Eq. 10) of a uint8/uint16 image, float32 (H, W): I its channel mean
/// over `max_level` (default: the container's top level).
#[pyfunction]
#[pyo3(signature = (img, max_level, alpha, beta))]
pub fn sgm_weight_map<'py>(
    py: Python<'py>,
    img: &Bound<'py, PyAny>,
    max_level: Option<u32>,
    alpha: f64,
    beta: f64,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let any = extract_image("img", img)?;
    let top = match &any {
        crate::image::AnyImage::U8(_) => 255,
        crate::image::AnyImage::U16(_) => 65535,
    };
    let level = max_level.unwrap_or(top);
    if level == 0 || level > top {
        return Err(core_err(CoreError::value(
            "max_level",
            format!("a level in [1, {top}] (the container's top)"),
            level,
        )));
    }
    let w = crate::with_image!(py, any, "img", |im| census::weight_map(
        &im, level, alpha, beta
    ))?;
    Ok(w.into_pyarray(py))
}

/// The k x k box mean of a float32 map (H, W), borders replicated.
#[pyfunction]
pub fn sgm_box_mean<'py>(
    py: Python<'py>,
    w: PyReadonlyArray2<'py, f32>,
    k: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let v = w.as_array();
    let out = py
        .detach(|| pooled(|| census::box_mean(v, k)))
        .or_raise("weight_smooth")?;
    Ok(out.into_pyarray(py))
}

/// Rejected pixels of `disparity` (where `valid` is False) filled from their row, favouring the
/// background (the smaller disparity of the run's two ends).
#[pyfunction]
pub fn sgm_fill_holes<'py>(
    py: Python<'py>,
    disparity: PyReadonlyArray2<'py, f32>,
    valid: PyReadonlyArray2<'py, bool>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let (d, v) = (disparity.as_array(), valid.as_array());
    let out = py
        .detach(|| pooled(|| sgm::fill_holes(d, v)))
        .or_raise("disparity")?;
    Ok(out.into_pyarray(py))
}

/// The matcher: parameters fixed at construction (named errors for bad ones), buffers kept between
/// calls. Thread-safe: calls on one matcher take turns (its buffers are one set).
#[pyclass(name = "SgmMatcher", module = "dualexpo._native", frozen)]
pub struct PySgmMatcher {
    params: Params,
    matcher: Mutex<sgm::Matcher>,
}

#[pymethods]
impl PySgmMatcher {
    /// Every argument is required: the defaults are `SGM_DEFAULTS`, read by `SGMConfig`.
    #[new]
    #[pyo3(signature = (max_disp, paths, p1, p2, p2_gradient, uniqueness, lr_max_diff, subpixel, kernel = "auto"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        max_disp: &Bound<'_, PyAny>,
        paths: usize,
        p1: u16,
        p2: u16,
        p2_gradient: f32,
        uniqueness: u32,
        lr_max_diff: Option<u32>,
        subpixel: &str,
        kernel: &str,
    ) -> PyResult<Self> {
        let disparities = crate::errors::max_disp_arg(max_disp)?;
        let kernel = match kernel {
            "auto" => Kernel::Auto,
            "portable" => Kernel::Portable,
            k => {
                return Err(core_err(CoreError::value(
                    "kernel",
                    "'auto' or 'portable'",
                    k,
                )));
            }
        };
        let params = Params {
            disparities,
            paths: Paths::from_count(paths).map_err(core_err)?,
            p1,
            p2,
            p2_gradient,
            uniqueness,
            lr_max_diff,
            subpixel: Subpixel::from_name(subpixel).map_err(core_err)?,
            kernel,
        };
        let matcher = sgm::Matcher::new(params.clone()).map_err(core_err)?;
        Ok(PySgmMatcher {
            params,
            matcher: Mutex::new(matcher),
        })
    }

    /// (disparity float32, valid bool, confidence float32), each (H, W), of frame 1's left view from
    /// one or more exposures: `lefts[i]`, `rights[i]` census codes (uint64, `bits` each) and
    /// `weights[i]` (float32 >= 0, or None for W = 1); `guide` uint8 (H, W) where p2_gradient > 0.
    #[pyo3(signature = (lefts, rights, weights, bits, guide = None))]
    #[allow(clippy::type_complexity)]
    fn match_codes<'py>(
        &self,
        py: Python<'py>,
        lefts: Vec<PyReadonlyArray2<'py, u64>>,
        rights: Vec<PyReadonlyArray2<'py, u64>>,
        weights: Vec<Option<PyReadonlyArray2<'py, f32>>>,
        bits: u32,
        guide: Option<PyReadonlyArray2<'py, u8>>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<bool>>,
        Bound<'py, PyArray2<f32>>,
    )> {
        if rights.len() != lefts.len() || weights.len() != lefts.len() {
            return Err(core_err(CoreError::value(
                "rights, weights",
                format!("one per left image ({})", lefts.len()),
                format!("{} rights, {} weights", rights.len(), weights.len()),
            )));
        }
        let lv: Vec<_> = lefts.iter().map(|a| a.as_array()).collect();
        let rv: Vec<_> = rights.iter().map(|a| a.as_array()).collect();
        let wv: Vec<_> = weights
            .iter()
            .map(|w| w.as_ref().map(|a| a.as_array()))
            .collect();
        let gv = guide.as_ref().map(|g| g.as_array());
        let matcher = &self.matcher;
        let m = py
            .detach(|| {
                pooled(|| {
                    let ex: Vec<Exposure<'_>> = (0..lv.len())
                        .map(|i| Exposure {
                            left: lv[i],
                            right: rv[i],
                            weight: wv[i],
                        })
                        .collect();
                    let mut m = matcher.lock().unwrap_or_else(|e| e.into_inner());
                    m.run(&ex, bits, gv)
                })
            })
            .or_raise("lefts")?;
        Ok((
            m.disparity.into_pyarray(py),
            m.valid.into_pyarray(py),
            m.confidence.into_pyarray(py),
        ))
    }

    #[getter]
    fn max_disp(&self) -> usize {
        self.params.disparities
    }
}
