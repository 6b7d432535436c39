//! dualexpo._native: thin bindings of dualexpo-core. Check types, release the GIL, call the core,
//! map its errors to dualexpo.errors. The public API is the Python package around this module.

use dualexpo_core::control::{
    adec_step, AdecController, AdecParams, AverageAe, AverageParams, EvBounds, FixedDual, FrameUpdate,
    GradientAe, GradientParams, Metrics,
};
use dualexpo_core::formation::{capture_many, CameraModel, ExposureSplit, Noise, Recipe};
use dualexpo_core::image::{Image, Pixel, Roi, Sampling};
use dualexpo_core::metrics::{self as cm, MetricsConfig, Thresholds};
use dualexpo_core::Error as CoreError;
use ndarray::{ArrayViewD, Ix2, Ix3};
use numpy::{Element, IntoPyArray, PyArray1, PyArrayDyn, PyReadonlyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyType;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

// ---------------------------------------------------------------------------------------------
// Errors: one place maps core errors (and binding-level type errors) to dualexpo.errors.

fn raise(py: Python<'_>, class: &str, msg: String) -> PyErr {
    let cls = py
        .import("dualexpo.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
    match cls {
        Ok(c) => PyErr::from_type(c, msg),
        Err(_) => pyo3::exceptions::PyValueError::new_err(msg),
    }
}

fn core_err(py: Python<'_>, e: CoreError) -> PyErr {
    let class = match e {
        CoreError::Shape { .. } => "ShapeError",
        CoreError::Value { .. } => "InvalidValueError",
    };
    raise(py, class, e.to_string())
}

fn dtype_err(py: Python<'_>, arg: &str, expected: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    let got = match obj.getattr("dtype") {
        Ok(d) => format!("dtype {}", d.str().map(|s| s.to_string()).unwrap_or_default()),
        Err(_) => format!("{}", obj.get_type().name().map(|s| s.to_string()).unwrap_or_default()),
    };
    raise(py, "DTypeError", format!("{arg}: expected {expected}, got {got}"))
}

trait OrRaise<T> {
    fn or_raise(self, py: Python<'_>, arg: &str) -> PyResult<T>;
}

impl<T> OrRaise<T> for dualexpo_core::Result<T> {
    /// Maps a core error, renaming a generic "img"/"radiance" argument to the caller's name.
    fn or_raise(self, py: Python<'_>, arg: &str) -> PyResult<T> {
        self.map_err(|e| {
            let e = if matches!(e.arg(), "img" | "radiance") { e.renamed(arg) } else { e };
            core_err(py, e)
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Fork safety. rayon's global pool does not survive fork(): its threads are gone in the child, and
// the first parallel call there would wait for them forever (a DataLoader worker hangs). After a
// fork, work runs in a pool the child makes for itself.

static FORKED: AtomicBool = AtomicBool::new(false);
static CHILD_POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// Called by os.register_at_fork(after_in_child=...) from dualexpo/__init__.py.
#[pyfunction]
fn _after_fork_in_child() {
    FORKED.store(true, Ordering::SeqCst);
}

/// Runs `f` in rayon's global pool, or after a fork in this process's own pool.
fn pooled<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    if !FORKED.load(Ordering::Relaxed) {
        return f();
    }
    let pid = std::process::id();
    let pool = {
        let mut slot = CHILD_POOL.lock().unwrap_or_else(|e| e.into_inner());
        match &*slot {
            Some((p, pool)) if *p == pid => Some(pool.clone()),
            _ => {
                // A pool inherited from a parent process has no threads here: leak it, never join.
                if let Some(old) = slot.take() {
                    std::mem::forget(old);
                }
                let n = std::thread::available_parallelism().map_or(1, |n| n.get());
                let made = rayon::ThreadPoolBuilder::new().num_threads(n).build().ok().map(Arc::new);
                if let Some(p) = &made {
                    *slot = Some((pid, p.clone()));
                }
                made
            }
        }
    };
    match pool {
        Some(p) => p.install(f),
        // No threads to be had: a pool of this thread alone.
        None => match rayon::ThreadPoolBuilder::new().num_threads(1).use_current_thread().build() {
            Ok(p) => p.install(f),
            Err(_) => f(),
        },
    }
}

// ---------------------------------------------------------------------------------------------
// Images.

enum AnyImage<'py> {
    U8(PyReadonlyArrayDyn<'py, u8>),
    U16(PyReadonlyArrayDyn<'py, u16>),
}

fn extract_image<'py>(py: Python<'py>, arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<AnyImage<'py>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, u8>>() {
        return Ok(AnyImage::U8(a));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'py, u16>>() {
        return Ok(AnyImage::U16(a));
    }
    Err(dtype_err(py, arg, "a numpy uint8 or uint16 image (H, W) or (H, W, 3)", obj))
}

fn image_view<'a, T: Pixel + Element>(v: ArrayViewD<'a, T>) -> dualexpo_core::Result<Image<'a, T>> {
    match v.ndim() {
        2 => Image::gray(v.into_dimensionality::<Ix2>().map_err(|e| CoreError::shape("img", "(H, W)", e.to_string()))?),
        3 => Image::hwc(v.into_dimensionality::<Ix3>().map_err(|e| CoreError::shape("img", "(H, W, C)", e.to_string()))?),
        _ => Err(CoreError::shape("img", "(H, W) or (H, W, 3)", format!("{:?}", v.shape()))),
    }
}

/// Runs `$body` with `$img` bound to the core image view of `$any`, the GIL released.
macro_rules! with_image {
    ($py:expr, $any:expr, $arg:expr, |$img:ident| $body:expr) => {
        match &$any {
            AnyImage::U8(a) => {
                let v = a.as_array();
                $py.detach(|| pooled(|| image_view(v).and_then(|$img| $body))).or_raise($py, $arg)
            }
            AnyImage::U16(a) => {
                let v = a.as_array();
                $py.detach(|| pooled(|| image_view(v).and_then(|$img| $body))).or_raise($py, $arg)
            }
        }
    };
}

fn metrics_config(
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> MetricsConfig {
    MetricsConfig {
        bits,
        sampling: Sampling {
            roi: roi.map(|(y, x, height, width)| Roi { y, x, height, width }),
            stride,
        },
        thresholds: Thresholds {
            low: low_threshold,
            high: high_threshold,
        },
    }
}

type MetricsTuple = (f64, f64, f64, f64, u64);

fn mtuple(m: &Metrics) -> MetricsTuple {
    (m.skewness, m.low_ratio, m.high_ratio, m.mean, m.n)
}

/// Metrics for the pure ADEC step, which reads only S, L and H (its result carries no metrics).
fn from_mtuple(t: (f64, f64, f64)) -> Metrics {
    Metrics {
        skewness: t.0,
        low_ratio: t.1,
        high_ratio: t.2,
        mean: 0.5,
        n: 1,
    }
}

/// Histogram h(j), j = 0..=K, of the sampled pixels (luminance for RGB).
#[pyfunction]
#[pyo3(signature = (img, bits=None, roi=None, stride=1))]
fn histogram<'py>(
    py: Python<'py>,
    img: &Bound<'py, PyAny>,
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
) -> PyResult<Bound<'py, PyArray1<u64>>> {
    let any = extract_image(py, "img", img)?;
    let cfg = metrics_config(bits, roi, stride, 0.05, 0.95);
    let h = with_image!(py, any, "img", |im| cm::histogram(&im, cfg.bits, &cfg.sampling))?;
    Ok(h.into_pyarray(py))
}

/// (S, L, H, mean, N) of one image.
#[pyfunction]
#[pyo3(signature = (img, bits=None, roi=None, stride=1, low_threshold=0.05, high_threshold=0.95))]
fn metrics(
    py: Python<'_>,
    img: &Bound<'_, PyAny>,
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<MetricsTuple> {
    let any = extract_image(py, "img", img)?;
    let cfg = metrics_config(bits, roi, stride, low_threshold, high_threshold);
    let m = with_image!(py, any, "img", |im| cm::metrics(&im, &cfg))?;
    Ok(mtuple(&m))
}

/// (S, L, H, mean, N) from a histogram of 2^bits bins.
#[pyfunction]
#[pyo3(signature = (hist, low_threshold=0.05, high_threshold=0.95))]
fn metrics_from_histogram(
    py: Python<'_>,
    hist: &Bound<'_, PyAny>,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<MetricsTuple> {
    let h: PyReadonlyArray1<u64> = hist
        .extract()
        .map_err(|_| dtype_err(py, "hist", "a 1-D numpy uint64 array", hist))?;
    let thr = Thresholds {
        low: low_threshold,
        high: high_threshold,
    };
    let v = h.as_array();
    let m = py
        .detach(|| match v.as_slice() {
            Some(s) => cm::metrics_from_histogram(s, &thr),
            None => cm::metrics_from_histogram(&v.to_vec(), &thr),
        })
        .or_raise(py, "hist")?;
    Ok(mtuple(&m))
}

fn adec_params(alpha: f64, tau_h: f64, gap: f64, ev_min: f64, ev_max: f64) -> AdecParams {
    AdecParams {
        alpha,
        tau_h,
        gap,
        bounds: EvBounds { min: ev_min, max: ev_max },
    }
}

type StepTuple = (f64, f64, &'static str);

/// One ADEC step from two images: (e1, e2, branch, metrics1, metrics2).
#[pyfunction]
#[pyo3(signature = (e1, e2, img1, img2, alpha=0.5, tau_h=0.05, gap=2.5, ev_min=-10.0, ev_max=10.0,
                    bits=None, roi=None, stride=1, low_threshold=0.05, high_threshold=0.95))]
#[allow(clippy::too_many_arguments)]
fn adec_step_images(
    py: Python<'_>,
    e1: f64,
    e2: f64,
    img1: &Bound<'_, PyAny>,
    img2: &Bound<'_, PyAny>,
    alpha: f64,
    tau_h: f64,
    gap: f64,
    ev_min: f64,
    ev_max: f64,
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<(f64, f64, &'static str, MetricsTuple, MetricsTuple)> {
    let p = adec_params(alpha, tau_h, gap, ev_min, ev_max);
    py.detach(|| p.validate()).or_raise(py, "params")?;
    let cfg = metrics_config(bits, roi, stride, low_threshold, high_threshold);
    let a1 = extract_image(py, "img1", img1)?;
    let a2 = extract_image(py, "img2", img2)?;
    let m1 = with_image!(py, a1, "img1", |im| cm::metrics(&im, &cfg))?;
    let m2 = with_image!(py, a2, "img2", |im| cm::metrics(&im, &cfg))?;
    let s = adec_step(e1, e2, &m1, &m2, &p).or_raise(py, "e")?;
    Ok((s.e1, s.e2, s.branch.name(), mtuple(&m1), mtuple(&m2)))
}

/// One ADEC step from metrics (S, L, H) of the two frames: (e1, e2, branch).
#[pyfunction]
#[pyo3(signature = (e1, e2, m1, m2, alpha=0.5, tau_h=0.05, gap=2.5, ev_min=-10.0, ev_max=10.0))]
#[allow(clippy::too_many_arguments)]
fn adec_step_metrics(
    py: Python<'_>,
    e1: f64,
    e2: f64,
    m1: (f64, f64, f64),
    m2: (f64, f64, f64),
    alpha: f64,
    tau_h: f64,
    gap: f64,
    ev_min: f64,
    ev_max: f64,
) -> PyResult<StepTuple> {
    let p = adec_params(alpha, tau_h, gap, ev_min, ev_max);
    let s = adec_step(e1, e2, &from_mtuple(m1), &from_mtuple(m2), &p).or_raise(py, "m")?;
    Ok((s.e1, s.e2, s.branch.name()))
}

type UpdateTuple = (u64, f64, MetricsTuple, f64, Option<StepTuple>);

fn utuple(u: &FrameUpdate) -> UpdateTuple {
    (
        u.frame,
        u.exposure_ev,
        mtuple(&u.metrics),
        u.next_exposure_ev,
        u.step.map(|s| (s.e1, s.e2, s.branch.name())),
    )
}

/// Controllers share one Python surface; the macro writes it once for each core type.
macro_rules! controller_methods {
    ($ty:ident) => {
        #[pymethods]
        impl $ty {
            /// The exposure (EV) to capture the next frame with.
            fn exposure_for_next_frame(&self) -> f64 {
                self.inner.exposure_for_next_frame()
            }

            /// Observes one captured image: (frame, exposure_ev, metrics, next_exposure_ev, step).
            #[pyo3(signature = (img, exposure_ev=None))]
            fn update(&mut self, py: Python<'_>, img: &Bound<'_, PyAny>, exposure_ev: Option<f64>) -> PyResult<UpdateTuple> {
                let any = extract_image(py, "img", img)?;
                let inner = &mut self.inner;
                let u = with_image!(py, any, "img", |im| inner.update(&im, exposure_ev))?;
                Ok(utuple(&u))
            }
        }
    };
}

#[pyclass(name = "AdecController", module = "dualexpo._native")]
struct PyAdec {
    inner: AdecController,
}

#[pymethods]
impl PyAdec {
    #[new]
    #[pyo3(signature = (e1=0.0, e2=0.0, alpha=0.5, tau_h=0.05, gap=2.5, ev_min=-10.0, ev_max=10.0,
                        bits=None, roi=None, stride=1, low_threshold=0.05, high_threshold=0.95))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        e1: f64,
        e2: f64,
        alpha: f64,
        tau_h: f64,
        gap: f64,
        ev_min: f64,
        ev_max: f64,
        bits: Option<u32>,
        roi: Option<(usize, usize, usize, usize)>,
        stride: usize,
        low_threshold: f64,
        high_threshold: f64,
    ) -> PyResult<Self> {
        let inner = AdecController::new(
            e1,
            e2,
            adec_params(alpha, tau_h, gap, ev_min, ev_max),
            metrics_config(bits, roi, stride, low_threshold, high_threshold),
        )
        .or_raise(py, "params")?;
        Ok(PyAdec { inner })
    }

    /// The current dual exposure (e1, e2), EV.
    fn exposures(&self) -> (f64, f64) {
        self.inner.exposures()
    }

    /// Updates from the full metrics (S, L, H, mean, N) of a frame computed elsewhere: they are
    /// reported back in the update, so none may be made up here.
    #[pyo3(signature = (m, exposure_ev=None))]
    fn update_metrics(&mut self, py: Python<'_>, m: MetricsTuple, exposure_ev: Option<f64>) -> PyResult<UpdateTuple> {
        let m = Metrics { skewness: m.0, low_ratio: m.1, high_ratio: m.2, mean: m.3, n: m.4 };
        let u = self.inner.update_metrics(m, exposure_ev).or_raise(py, "m")?;
        Ok(utuple(&u))
    }
}
controller_methods!(PyAdec);

#[pyclass(name = "AverageAe", module = "dualexpo._native")]
struct PyAverage {
    inner: AverageAe,
}

#[pymethods]
impl PyAverage {
    #[new]
    #[pyo3(signature = (exposure_ev=0.0, target=0.5, k=0.5, ev_min=-10.0, ev_max=10.0,
                        bits=None, roi=None, stride=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        exposure_ev: f64,
        target: f64,
        k: f64,
        ev_min: f64,
        ev_max: f64,
        bits: Option<u32>,
        roi: Option<(usize, usize, usize, usize)>,
        stride: usize,
    ) -> PyResult<Self> {
        let p = AverageParams {
            target,
            k,
            bounds: EvBounds { min: ev_min, max: ev_max },
        };
        let inner = AverageAe::new(exposure_ev, p, metrics_config(bits, roi, stride, 0.05, 0.95)).or_raise(py, "params")?;
        Ok(PyAverage { inner })
    }
}
controller_methods!(PyAverage);

#[pyclass(name = "GradientAe", module = "dualexpo._native")]
struct PyGradient {
    inner: GradientAe,
}

#[pymethods]
impl PyGradient {
    #[new]
    #[pyo3(signature = (exposure_ev=0.0, anchors=None, lam=1e3, delta=0.02, kp=0.2, d=0.75,
                        ev_min=-10.0, ev_max=10.0, bits=None, roi=None, stride=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        exposure_ev: f64,
        anchors: Option<Vec<f64>>,
        lam: f64,
        delta: f64,
        kp: f64,
        d: f64,
        ev_min: f64,
        ev_max: f64,
        bits: Option<u32>,
        roi: Option<(usize, usize, usize, usize)>,
        stride: usize,
    ) -> PyResult<Self> {
        let p = GradientParams {
            anchors: anchors.unwrap_or_else(|| GradientParams::default().anchors),
            lambda: lam,
            delta,
            kp,
            d,
            bounds: EvBounds { min: ev_min, max: ev_max },
        };
        let inner = GradientAe::new(exposure_ev, p, metrics_config(bits, roi, stride, 0.05, 0.95)).or_raise(py, "params")?;
        Ok(PyGradient { inner })
    }

    /// gamma_hat of the last frame (None where it had no gradient information).
    #[getter]
    fn last_gamma(&self) -> Option<f64> {
        self.inner.last_gamma
    }
}
controller_methods!(PyGradient);

#[pyclass(name = "FixedDual", module = "dualexpo._native")]
struct PyFixed {
    inner: FixedDual,
}

#[pymethods]
impl PyFixed {
    #[new]
    #[pyo3(signature = (e1, e2, bits=None, roi=None, stride=1))]
    fn new(
        py: Python<'_>,
        e1: f64,
        e2: f64,
        bits: Option<u32>,
        roi: Option<(usize, usize, usize, usize)>,
        stride: usize,
    ) -> PyResult<Self> {
        let inner = FixedDual::new(e1, e2, metrics_config(bits, roi, stride, 0.05, 0.95)).or_raise(py, "params")?;
        Ok(PyFixed { inner })
    }
}
controller_methods!(PyFixed);

// ---------------------------------------------------------------------------------------------
// Image formation.

#[pyclass(name = "Camera", module = "dualexpo._native", frozen)]
#[derive(Clone)]
struct PyCamera {
    inner: CameraModel,
}

type SplitTuple = (f64, f64, f64, f64, bool);

fn stuple(s: &ExposureSplit) -> SplitTuple {
    (s.exposure_ev, s.exposure_s, s.shutter_s, s.gain, s.clamped)
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (recipe, bits, exposure_ref_s, shutter_min_s, shutter_max_s, gain_max, sigma_pre,
                        sigma_post, shot_noise, full_well_e, electrons_per_unit, black_level, dr_range))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        recipe: &str,
        bits: u32,
        exposure_ref_s: f64,
        shutter_min_s: f64,
        shutter_max_s: f64,
        gain_max: f64,
        sigma_pre: f64,
        sigma_post: f64,
        shot_noise: bool,
        full_well_e: f64,
        electrons_per_unit: f64,
        black_level: f64,
        dr_range: f64,
    ) -> PyResult<Self> {
        let recipe = match recipe {
            "physical" => Recipe::Physical,
            "paper" => Recipe::Paper,
            other => {
                return Err(core_err(
                    py,
                    CoreError::value("camera.recipe", "'physical' or 'paper'", format!("{other:?}")),
                ))
            }
        };
        let inner = CameraModel {
            recipe,
            bits,
            exposure_ref_s,
            shutter_min_s,
            shutter_max_s,
            gain_max,
            sigma_pre,
            sigma_post,
            shot_noise,
            full_well_e,
            electrons_per_unit,
            black_level,
            dr_range,
        };
        inner.validate().or_raise(py, "camera")?;
        Ok(PyCamera { inner })
    }

    /// (exposure_ev applied, exposure_s, shutter_s, gain, clamped) for an exposure in EV.
    fn split(&self, py: Python<'_>, exposure_ev: f64) -> PyResult<SplitTuple> {
        Ok(stuple(&self.inner.split(exposure_ev).or_raise(py, "exposure_ev")?))
    }

    /// (min, max) exposure in EV that the camera can realise.
    fn ev_bounds(&self) -> (f64, f64) {
        self.inner.ev_bounds()
    }

    /// The EV (unclamped) at which radiance `phi` lands at `level` of full scale (paper recipe: of
    /// the clip window that `phi_max` gives).
    fn ev_for_level(&self, py: Python<'_>, phi: f64, phi_max: f64, level: f64) -> PyResult<f64> {
        self.inner.ev_for_level(phi, phi_max, level).map_err(|e| core_err(py, e))
    }
}

fn extract_radiance<'py>(py: Python<'py>, arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    obj.extract::<PyReadonlyArrayDyn<'py, f32>>()
        .map_err(|_| dtype_err(py, arg, "a numpy float32 radiance map (H, W) or (H, W, 3)", obj))
}

fn extract_noise<'py>(py: Python<'py>, arg: &str, obj: Option<&Bound<'py, PyAny>>) -> PyResult<Option<PyReadonlyArrayDyn<'py, f32>>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => o
            .extract::<PyReadonlyArrayDyn<'py, f32>>()
            .map(Some)
            .map_err(|_| dtype_err(py, arg, "a numpy float32 array of standard normals shaped like the radiance", o)),
    }
}

fn levels_to_py<'py, L: Element>(py: Python<'py>, arrays: Vec<ndarray::ArrayD<L>>) -> Vec<Bound<'py, PyAny>> {
    arrays.into_iter().map(|a| a.into_pyarray(py).into_any()).collect()
}

/// Captures views at one exposure: ([levels per view], split). Noise per view: given standard
/// normals, else the seeded stream (seed, view index), else none if `noiseless`.
#[allow(clippy::too_many_arguments)]
fn capture_views<'py>(
    py: Python<'py>,
    names: &[&str],
    views: &[&Bound<'py, PyAny>],
    noises: &[Option<&Bound<'py, PyAny>>],
    exposure_ev: f64,
    camera: &PyCamera,
    seed: u64,
    first_view: u64,
    noiseless: bool,
) -> PyResult<(Vec<Bound<'py, PyAny>>, SplitTuple)> {
    let rs = views
        .iter()
        .zip(names)
        .map(|(v, n)| extract_radiance(py, n, v))
        .collect::<PyResult<Vec<_>>>()?;
    let zs = noises
        .iter()
        .zip(names)
        .map(|(z, n)| extract_noise(py, &format!("noise_{n}"), *z))
        .collect::<PyResult<Vec<_>>>()?;
    for (z, (r, n)) in zs.iter().zip(rs.iter().zip(names)) {
        if let Some(z) = z {
            if z.shape() != r.shape() {
                return Err(core_err(
                    py,
                    CoreError::shape(&format!("noise_{n}"), format!("the radiance's shape {:?}", r.shape()), format!("{:?}", z.shape())),
                ));
            }
        }
    }
    let rviews: Vec<ArrayViewD<f32>> = rs.iter().map(|r| r.as_array()).collect();
    let zviews: Vec<Option<ArrayViewD<f32>>> = zs.iter().map(|z| z.as_ref().map(|z| z.as_array())).collect();
    let cam = camera.inner;
    let bits = cam.bits;
    let name = names[0];
    let run = || -> dualexpo_core::Result<(Vec<ndarray::ArrayD<u16>>, Vec<ndarray::ArrayD<u8>>, ExposureSplit)> {
        let zbufs: Vec<Option<std::borrow::Cow<[f32]>>> = zviews
            .iter()
            .map(|z| {
                z.as_ref().map(|z| match z.as_slice() {
                    Some(s) => std::borrow::Cow::Borrowed(s),
                    None => std::borrow::Cow::Owned(z.iter().cloned().collect()),
                })
            })
            .collect();
        let noise: Vec<Noise> = zbufs
            .iter()
            .enumerate()
            .map(|(i, z)| match z {
                Some(z) => Noise::Given(z),
                None if noiseless => Noise::Off,
                None => Noise::Seeded {
                    seed,
                    view: first_view + i as u64,
                },
            })
            .collect();
        let refs: Vec<&ArrayViewD<f32>> = rviews.iter().collect();
        if bits <= 8 {
            let (o, s) = capture_many::<u8>(&refs, exposure_ev, &cam, &noise)?;
            Ok((vec![], o, s))
        } else {
            let (o, s) = capture_many::<u16>(&refs, exposure_ev, &cam, &noise)?;
            Ok((o, vec![], s))
        }
    };
    let (o16, o8, s) = py.detach(|| pooled(run)).map_err(|e| {
        let e = match e.arg() {
            "radiance" => e.renamed(name),
            "right" => e.renamed(names.get(1).copied().unwrap_or("right")),
            _ => e,
        };
        core_err(py, e)
    })?;
    let out = if bits <= 8 { levels_to_py(py, o8) } else { levels_to_py(py, o16) };
    Ok((out, stuple(&s)))
}

/// One capture (paper Eq. 1): (levels, split).
#[pyfunction]
#[pyo3(signature = (radiance, exposure_ev, camera, seed=0, view=0, noise=None, noiseless=false))]
#[allow(clippy::too_many_arguments)]
fn capture<'py>(
    py: Python<'py>,
    radiance: &Bound<'py, PyAny>,
    exposure_ev: f64,
    camera: &PyCamera,
    seed: u64,
    view: u64,
    noise: Option<&Bound<'py, PyAny>>,
    noiseless: bool,
) -> PyResult<(Bound<'py, PyAny>, SplitTuple)> {
    let (mut out, s) = capture_views(py, &["radiance"], &[radiance], &[noise], exposure_ev, camera, seed, view, noiseless)?;
    Ok((out.remove(0), s))
}

/// A stereo pair at one exposure: (left levels, right levels, split); views 0 and 1 of the seed.
#[pyfunction]
#[pyo3(signature = (left, right, exposure_ev, camera, seed=0, noise_left=None, noise_right=None, noiseless=false))]
#[allow(clippy::too_many_arguments)]
fn capture_stereo<'py>(
    py: Python<'py>,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
    exposure_ev: f64,
    camera: &PyCamera,
    seed: u64,
    noise_left: Option<&Bound<'py, PyAny>>,
    noise_right: Option<&Bound<'py, PyAny>>,
    noiseless: bool,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, SplitTuple)> {
    let (mut out, s) = capture_views(
        py,
        &["left", "right"],
        &[left, right],
        &[noise_left, noise_right],
        exposure_ev,
        camera,
        seed,
        0,
        noiseless,
    )?;
    let r = out.remove(1);
    let l = out.remove(0);
    Ok((l, r, s))
}

/// The standard normals that a capture with (seed, view) draws, shaped `shape`.
#[pyfunction]
#[pyo3(signature = (shape, seed=0, view=0))]
fn standard_normal<'py>(py: Python<'py>, shape: Vec<usize>, seed: u64, view: u64) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let n = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
    let n = match n {
        Some(n) if n <= (1usize << 30) => n,
        _ => return Err(core_err(py, CoreError::value("shape", "at most 2^30 elements (4 GiB of float32)", format!("{shape:?}")))),
    };
    let v = py.detach(|| pooled(|| dualexpo_core::rng::standard_normal(n, seed, view)));
    let a = ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&shape), v)
        .map_err(|e| core_err(py, CoreError::shape("shape", "a valid shape", e.to_string())))?;
    Ok(a.into_pyarray(py))
}

// ---------------------------------------------------------------------------------------------
// Ray casting (the synthetic videos' geometry).

fn rays3<'py>(py: Python<'py>, arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<Vec<[f32; 3]>> {
    let a: numpy::PyReadonlyArray2<f32> = obj
        .extract()
        .map_err(|_| dtype_err(py, arg, "a float32 array of shape (N, 3)", obj))?;
    let v = a.as_array();
    if v.ncols() != 3 {
        return Err(core_err(py, CoreError::shape(arg, "(N, 3)", format!("{:?}", v.shape()))));
    }
    Ok(v.outer_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

fn boxes6<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>) -> PyResult<Vec<dualexpo_core::raycast::Aabb>> {
    let a: numpy::PyReadonlyArray2<f32> = obj
        .extract()
        .map_err(|_| dtype_err(py, "boxes", "a float32 array of shape (M, 6): lo xyz, hi xyz", obj))?;
    let v = a.as_array();
    if v.ncols() != 6 {
        return Err(core_err(py, CoreError::shape("boxes", "(M, 6)", format!("{:?}", v.shape()))));
    }
    Ok(v.outer_iter()
        .map(|r| dualexpo_core::raycast::Aabb { lo: [r[0], r[1], r[2]], hi: [r[3], r[4], r[5]] })
        .collect())
}

/// Nearest hits: (t, id, face) arrays; id -1 = miss, M = the plane.
#[pyfunction]
#[pyo3(signature = (origins, dirs, boxes, plane_y=None, t_min=1e-4))]
fn cast_first<'py>(
    py: Python<'py>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    boxes: &Bound<'py, PyAny>,
    plane_y: Option<f32>,
    t_min: f32,
) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<i32>>, Bound<'py, PyArray1<u8>>)> {
    let (o, d, b) = (rays3(py, "origins", origins)?, rays3(py, "dirs", dirs)?, boxes6(py, boxes)?);
    let hits = py
        .detach(|| pooled(|| dualexpo_core::raycast::cast_first(&o, &d, &b, plane_y, t_min)))
        .or_raise(py, "origins")?;
    let t: Vec<f32> = hits.iter().map(|h| h.t).collect();
    let id: Vec<i32> = hits.iter().map(|h| h.id).collect();
    let face: Vec<u8> = hits.iter().map(|h| h.face).collect();
    Ok((t.into_pyarray(py), id.into_pyarray(py), face.into_pyarray(py)))
}

/// Whether each segment o + t d, t_min < t < t_max, meets a box.
#[pyfunction]
#[pyo3(signature = (origins, dirs, t_max, boxes, t_min=1e-4))]
fn cast_any<'py>(
    py: Python<'py>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    t_max: &Bound<'py, PyAny>,
    boxes: &Bound<'py, PyAny>,
    t_min: f32,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let (o, d, b) = (rays3(py, "origins", origins)?, rays3(py, "dirs", dirs)?, boxes6(py, boxes)?);
    let tm: PyReadonlyArray1<f32> = t_max
        .extract()
        .map_err(|_| dtype_err(py, "t_max", "a float32 array of shape (N,)", t_max))?;
    let tm = tm.as_array().to_vec();
    let hit = py
        .detach(|| pooled(|| dualexpo_core::raycast::cast_any(&o, &d, &tm, &b, t_min)))
        .or_raise(py, "origins")?;
    Ok(hit.into_pyarray(py))
}

// ---------------------------------------------------------------------------------------------
// Correlation volume (RAFT-Stereo's 1D correlation on the disparity band), float32 or float64.

use dualexpo_core::correlation as corr;

fn arr_f<'py, F: Element + Copy>(py: Python<'py>, arg: &str, obj: &Bound<'py, PyAny>, ndim: usize) -> PyResult<(Vec<usize>, PyReadonlyArrayDyn<'py, F>)> {
    let a: PyReadonlyArrayDyn<'py, F> = obj
        .extract()
        .map_err(|_| dtype_err(py, arg, &format!("a {ndim}-D float array (all arguments one dtype)"), obj))?;
    let shape = a.shape().to_vec();
    if shape.len() != ndim {
        return Err(core_err(py, CoreError::shape(arg, format!("{ndim} dimensions"), format!("{shape:?}"))));
    }
    Ok((shape, a))
}

fn slice_of<'a, F: Element + Copy>(a: &'a PyReadonlyArrayDyn<'_, F>) -> std::borrow::Cow<'a, [F]> {
    match a.as_slice() {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => std::borrow::Cow::Owned(a.as_array().iter().cloned().collect()),
    }
}

fn to_py_arr<'py, F: Element>(py: Python<'py>, v: Vec<F>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let a = ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(shape), v)
        .map_err(|e| core_err(py, CoreError::shape("out", "a valid shape", e.to_string())))?;
    Ok(a.into_pyarray(py).into_any())
}

macro_rules! float_dispatch {
    ($py:expr, $probe:expr, $f:ident => $body:expr) => {{
        if $probe.extract::<PyReadonlyArrayDyn<f32>>().is_ok() {
            type $f = f32;
            $body
        } else if $probe.extract::<PyReadonlyArrayDyn<f64>>().is_ok() {
            type $f = f64;
            $body
        } else {
            Err(dtype_err($py, "fmap1", "a float32 or float64 array", $probe))
        }
    }};
}

/// Band correlation volume (B, H, W, D) of channels-last features (B, H, W, C), or of channels-first
/// ones (B, C, H, W) with `channels_first` (torch's layout: no transpose needed before the call).
#[pyfunction]
#[pyo3(signature = (fmap1, fmap2, max_disp, channels_first = false))]
fn corr_volume<'py>(py: Python<'py>, fmap1: &Bound<'py, PyAny>, fmap2: &Bound<'py, PyAny>, max_disp: usize,
                    channels_first: bool) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, fmap1, F => {
        let (s, a) = arr_f::<F>(py, "fmap1", fmap1, 4)?;
        let (s2, b) = arr_f::<F>(py, "fmap2", fmap2, 4)?;
        if s != s2 {
            return Err(core_err(py, CoreError::shape("fmap2", format!("fmap1's shape {s:?}"), format!("{s2:?}"))));
        }
        let d = feature_dims(&s, channels_first);
        let (va, vb) = (slice_of(&a), slice_of(&b));
        let v = py.detach(|| pooled(|| if channels_first {
            corr::volume_nchw::<F>(&va, &vb, d, max_disp)
        } else {
            corr::volume::<F>(&va, &vb, d, max_disp)
        })).or_raise(py, "fmap1")?;
        to_py_arr(py, v, &[d.b, d.h, d.w, max_disp])
    })
}

fn feature_dims(s: &[usize], channels_first: bool) -> corr::Dims {
    if channels_first {
        corr::Dims { b: s[0], c: s[1], h: s[2], w: s[3] }
    } else {
        corr::Dims { b: s[0], h: s[1], w: s[2], c: s[3] }
    }
}

/// Gradients (dfmap1, dfmap2) of the band volume, in the features' layout.
#[pyfunction]
#[pyo3(signature = (fmap1, fmap2, grad, max_disp, channels_first = false))]
fn corr_volume_backward<'py>(py: Python<'py>, fmap1: &Bound<'py, PyAny>, fmap2: &Bound<'py, PyAny>, grad: &Bound<'py, PyAny>,
                             max_disp: usize, channels_first: bool) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    float_dispatch!(py, fmap1, F => {
        let (s, a) = arr_f::<F>(py, "fmap1", fmap1, 4)?;
        let (s2, b) = arr_f::<F>(py, "fmap2", fmap2, 4)?;
        if s != s2 {
            return Err(core_err(py, CoreError::shape("fmap2", format!("fmap1's shape {s:?}"), format!("{s2:?}"))));
        }
        let (_, g) = arr_f::<F>(py, "grad", grad, 4)?;
        let d = feature_dims(&s, channels_first);
        let (va, vb, vg) = (slice_of(&a), slice_of(&b), slice_of(&g));
        let (g1, g2) = py.detach(|| pooled(|| if channels_first {
            corr::volume_backward_nchw::<F>(&va, &vb, &vg, d, max_disp)
        } else {
            corr::volume_backward::<F>(&va, &vb, &vg, d, max_disp)
        })).or_raise(py, "fmap1")?;
        Ok((to_py_arr(py, g1, &s)?, to_py_arr(py, g2, &s)?))
    })
}

/// One pyramid level: (B, H, W, D) -> (B, H, W, D // 2), means of disparity pairs.
#[pyfunction]
fn corr_pool<'py>(py: Python<'py>, volume: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, volume, F => {
        let (s, v) = arr_f::<F>(py, "volume", volume, 4)?;
        let vv = slice_of(&v);
        let n = s[0] * s[1] * s[2];
        let out = py.detach(|| pooled(|| corr::pool_pairs::<F>(&vv, n, s[3]))).or_raise(py, "volume")?;
        to_py_arr(py, out, &[s[0], s[1], s[2], s[3] / 2])
    })
}

/// Gradient of corr_pool back to a level of `disp` disparities.
#[pyfunction]
fn corr_pool_backward<'py>(py: Python<'py>, grad: &Bound<'py, PyAny>, disp: usize) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, grad, F => {
        let (s, g) = arr_f::<F>(py, "grad", grad, 4)?;
        let gg = slice_of(&g);
        let n = s[0] * s[1] * s[2];
        let out = py.detach(|| pooled(|| corr::pool_pairs_backward::<F>(&gg, n, disp))).or_raise(py, "grad")?;
        to_py_arr(py, out, &[s[0], s[1], s[2], disp])
    })
}

/// Radius-r lookup of every level at disparity (B, H, W) (level-0 feature px): (B, L (2r + 1), H, W),
/// or with `channels_last` (B, H, W, L (2r + 1)) (no transpose: the faster one).
#[pyfunction]
#[pyo3(signature = (volumes, disparity, radius, channels_last = false))]
fn corr_lookup<'py>(py: Python<'py>, volumes: Vec<Bound<'py, PyAny>>, disparity: &Bound<'py, PyAny>, radius: usize,
                    channels_last: bool) -> PyResult<Bound<'py, PyAny>> {
    if volumes.is_empty() {
        return Err(core_err(py, CoreError::shape("volumes", "at least one pyramid level", "none")));
    }
    float_dispatch!(py, disparity, F => {
        let (ds, dv) = arr_f::<F>(py, "disparity", disparity, 3)?;
        let levels = volumes
            .iter()
            .map(|v| arr_f::<F>(py, "volumes", v, 4))
            .collect::<PyResult<Vec<_>>>()?;
        let taps = 2 * radius + 1;
        let channels = taps * levels.len();
        let (b, h, w) = (ds[0], ds[1], ds[2]);
        let dsl = slice_of(&dv);
        let vols: Vec<(usize, std::borrow::Cow<[F]>)> = levels.iter().map(|(s, a)| (s[3], slice_of(a))).collect();
        for (s, _) in &levels {
            if s[..3] != ds[..] {
                return Err(core_err(py, CoreError::shape("volumes", format!("(B, H, W) = {ds:?} as the disparity"), format!("{s:?}"))));
            }
        }
        let refs: Vec<(&[F], usize)> = vols.iter().map(|(dl, v)| (&v[..], *dl)).collect();
        if channels_last {
            let out = py.detach(|| pooled(|| corr::lookup_nhwc::<F>(&refs, &dsl, b, h, w, radius))).or_raise(py, "volumes")?;
            return to_py_arr(py, out, &[b, h, w, channels]);
        }
        let out = py.detach(|| pooled(|| corr::lookup::<F>(&refs, &dsl, b, h, w, radius))).or_raise(py, "volumes")?;
        to_py_arr(py, out, &[b, channels, h, w])
    })
}

/// Gradients of corr_lookup with respect to each level's volume; `grad` in the lookup's layout.
#[pyfunction]
#[pyo3(signature = (grad, disparity, disps, radius, channels_last = false))]
fn corr_lookup_backward<'py>(py: Python<'py>, grad: &Bound<'py, PyAny>, disparity: &Bound<'py, PyAny>, disps: Vec<usize>,
                             radius: usize, channels_last: bool) -> PyResult<Vec<Bound<'py, PyAny>>> {
    float_dispatch!(py, grad, F => {
        let (gs, g) = arr_f::<F>(py, "grad", grad, 4)?;
        let (ds, dv) = arr_f::<F>(py, "disparity", disparity, 3)?;
        let (b, channels, h, w) = if channels_last { (gs[0], gs[3], gs[1], gs[2]) } else { (gs[0], gs[1], gs[2], gs[3]) };
        let taps = 2 * radius + 1;
        if channels != taps * disps.len() || ds != [b, h, w] {
            return Err(core_err(py, CoreError::shape("grad", format!("(B, {} , H, W) with disparity (B, H, W)", taps * disps.len()), format!("{gs:?}, {ds:?}"))));
        }
        let (gg, dd) = (slice_of(&g), slice_of(&dv));
        let grads = py.detach(|| pooled(|| {
            disps.iter().enumerate()
                .map(|(l, &dl)| if channels_last {
                    corr::lookup_backward_nhwc::<F>(&gg, dl, &dd, b, h, w, l as u32, radius, channels, l * taps)
                } else {
                    corr::lookup_backward::<F>(&gg, dl, &dd, b, h, w, l as u32, radius, channels, l * taps)
                })
                .collect::<dualexpo_core::Result<Vec<_>>>()
        })).or_raise(py, "grad")?;
        grads.into_iter().zip(&disps).map(|(v, &dl)| to_py_arr(py, v, &[b, h, w, dl])).collect()
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_after_fork_in_child, m)?)?;
    m.add_function(wrap_pyfunction!(histogram, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_from_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(adec_step_images, m)?)?;
    m.add_function(wrap_pyfunction!(adec_step_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(capture, m)?)?;
    m.add_function(wrap_pyfunction!(capture_stereo, m)?)?;
    m.add_function(wrap_pyfunction!(standard_normal, m)?)?;
    m.add_function(wrap_pyfunction!(cast_first, m)?)?;
    m.add_function(wrap_pyfunction!(corr_volume, m)?)?;
    m.add_function(wrap_pyfunction!(corr_volume_backward, m)?)?;
    m.add_function(wrap_pyfunction!(corr_pool, m)?)?;
    m.add_function(wrap_pyfunction!(corr_pool_backward, m)?)?;
    m.add_function(wrap_pyfunction!(corr_lookup, m)?)?;
    m.add_function(wrap_pyfunction!(corr_lookup_backward, m)?)?;
    m.add_function(wrap_pyfunction!(cast_any, m)?)?;
    m.add_class::<PyAdec>()?;
    m.add_class::<PyAverage>()?;
    m.add_class::<PyGradient>()?;
    m.add_class::<PyFixed>()?;
    m.add_class::<PyCamera>()?;
    Ok(())
}
