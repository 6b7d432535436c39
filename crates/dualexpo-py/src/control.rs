//! Exposure control: the pure ADEC step and the four controllers (ADEC, AverageAE, GradientAE, a
//! fixed pair), which share one Python surface through the core's `Controller` trait.

use crate::errors::OrRaise;
use crate::image::{extract_image, from_mtuple, metrics_config, mtuple, MetricsTuple};
use crate::with_image;
use dualexpo_core::control::{
    adec_step, AdecController, AdecParams, AverageAe, AverageParams, Controller, Domain, EvBounds,
    FixedDual, FrameUpdate, GradientAe, GradientParams, Metrics,
};
use dualexpo_core::metrics::{self as cm, MetricsConfig};
use dualexpo_core::paper::{ALPHA, EV_MAX, EV_MIN, GAP_EV, HIGH_THRESHOLD, LOW_THRESHOLD, TAU_H};
use pyo3::prelude::*;

fn adec_params(
    alpha: f64,
    tau_h: f64,
    gap: f64,
    ev_min: f64,
    ev_max: f64,
    domain: &str,
) -> PyResult<AdecParams> {
    Ok(AdecParams {
        alpha,
        tau_h,
        gap,
        bounds: EvBounds {
            min: ev_min,
            max: ev_max,
        },
        domain: Domain::parse(domain).or_raise("domain")?,
    })
}

/// The metrics settings of the baselines: the sampled pixels, the paper's thresholds.
fn sampling(
    bits: Option<u32>,
    roi: Option<(usize, usize, usize, usize)>,
    stride: usize,
) -> MetricsConfig {
    metrics_config(bits, roi, stride, LOW_THRESHOLD, HIGH_THRESHOLD)
}

type StepTuple = (f64, f64, &'static str);

/// One ADEC step from two images: (e1, e2, branch, metrics1, metrics2).
#[pyfunction]
#[pyo3(signature = (e1, e2, img1, img2, alpha=ALPHA, tau_h=TAU_H, gap=GAP_EV, ev_min=EV_MIN, ev_max=EV_MAX,
                    domain="ev", bits=None, roi=None, stride=1, low_threshold=LOW_THRESHOLD, high_threshold=HIGH_THRESHOLD))]
#[allow(clippy::too_many_arguments)]
pub fn adec_step_images(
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
    domain: &str,
    #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
    #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
    #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
    low_threshold: f64,
    high_threshold: f64,
) -> PyResult<(f64, f64, &'static str, MetricsTuple, MetricsTuple)> {
    let p = adec_params(alpha, tau_h, gap, ev_min, ev_max, domain)?;
    py.detach(|| p.validate()).or_raise("params")?;
    let cfg = metrics_config(bits, roi, stride, low_threshold, high_threshold);
    let a1 = extract_image("img1", img1)?;
    let a2 = extract_image("img2", img2)?;
    let m1 = with_image!(py, a1, "img1", |im| cm::metrics(&im, &cfg))?;
    let m2 = with_image!(py, a2, "img2", |im| cm::metrics(&im, &cfg))?;
    let s = adec_step(e1, e2, &m1, &m2, &p).or_raise("e")?;
    Ok((s.e1, s.e2, s.branch.name(), mtuple(&m1), mtuple(&m2)))
}

/// One ADEC step from metrics (S, L, H) of the two frames: (e1, e2, branch).
#[pyfunction]
#[pyo3(signature = (e1, e2, m1, m2, alpha=ALPHA, tau_h=TAU_H, gap=GAP_EV, ev_min=EV_MIN, ev_max=EV_MAX, domain="ev"))]
#[allow(clippy::too_many_arguments)]
pub fn adec_step_metrics(
    e1: f64,
    e2: f64,
    m1: (f64, f64, f64),
    m2: (f64, f64, f64),
    alpha: f64,
    tau_h: f64,
    gap: f64,
    ev_min: f64,
    ev_max: f64,
    domain: &str,
) -> PyResult<StepTuple> {
    let p = adec_params(alpha, tau_h, gap, ev_min, ev_max, domain)?;
    let s = adec_step(e1, e2, &from_mtuple(m1), &from_mtuple(m2), &p).or_raise("m")?;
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

/// A controller's state, locked with the GIL released (a thread that holds the lock may need the
/// GIL to finish, so waiting for the lock while holding the GIL could deadlock): one controller
/// shared by several threads serialises their updates instead of raising "Already borrowed".
fn lock<'a, T: Send>(py: Python<'_>, m: &'a std::sync::Mutex<T>) -> std::sync::MutexGuard<'a, T> {
    use std::sync::TryLockError;
    loop {
        match m.try_lock() {
            Ok(g) => return g,
            Err(TryLockError::Poisoned(e)) => return e.into_inner(),
            // Busy: wait for the holder without the GIL, then try again with it.
            Err(TryLockError::WouldBlock) => py.detach(|| drop(m.lock())),
        }
    }
}

/// Controllers share one Python surface; the macro writes it once for each core type.
macro_rules! controller_methods {
    ($ty:ident) => {
        #[pymethods]
        impl $ty {
            /// The exposure (EV) to capture the next frame with.
            fn exposure_for_next_frame(&self, py: Python<'_>) -> f64 {
                lock(py, &self.inner).exposure_for_next_frame()
            }

            /// Observes one captured image: (frame, exposure_ev, metrics, next_exposure_ev, step).
            #[pyo3(signature = (img, exposure_ev=None))]
            fn update(
                &self,
                py: Python<'_>,
                img: &Bound<'_, PyAny>,
                exposure_ev: Option<f64>,
            ) -> PyResult<UpdateTuple> {
                let any = extract_image("img", img)?;
                let mut guard = lock(py, &self.inner);
                let inner = &mut *guard;
                let u = with_image!(py, any, "img", |im| inner.update(&im, exposure_ev))?;
                Ok(utuple(&u))
            }
        }
    };
}

#[pyclass(name = "AdecController", module = "dualexpo._native", frozen)]
pub struct PyAdec {
    inner: std::sync::Mutex<AdecController>,
}

#[pymethods]
impl PyAdec {
    #[new]
    #[pyo3(signature = (e1=0.0, e2=0.0, alpha=ALPHA, tau_h=TAU_H, gap=GAP_EV, ev_min=EV_MIN, ev_max=EV_MAX, domain="ev",
                        bits=None, roi=None, stride=1, low_threshold=LOW_THRESHOLD, high_threshold=HIGH_THRESHOLD))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        e1: f64,
        e2: f64,
        alpha: f64,
        tau_h: f64,
        gap: f64,
        ev_min: f64,
        ev_max: f64,
        domain: &str,
        #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
        #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
        #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
        low_threshold: f64,
        high_threshold: f64,
    ) -> PyResult<Self> {
        let inner = AdecController::new(
            e1,
            e2,
            adec_params(alpha, tau_h, gap, ev_min, ev_max, domain)?,
            metrics_config(bits, roi, stride, low_threshold, high_threshold),
        )
        .or_raise("params")?;
        Ok(PyAdec {
            inner: std::sync::Mutex::new(inner),
        })
    }

    /// The current dual exposure (e1, e2), EV.
    fn exposures(&self, py: Python<'_>) -> (f64, f64) {
        lock(py, &self.inner).exposures()
    }

    /// Updates from the full metrics (S, L, H, mean, N) of a frame computed elsewhere: they are
    /// reported back in the update, so none may be made up here.
    #[pyo3(signature = (m, exposure_ev=None))]
    fn update_metrics(
        &self,
        py: Python<'_>,
        m: MetricsTuple,
        exposure_ev: Option<f64>,
    ) -> PyResult<UpdateTuple> {
        let m = Metrics {
            skewness: m.0,
            low_ratio: m.1,
            high_ratio: m.2,
            mean: m.3,
            n: m.4,
        };
        let u = lock(py, &self.inner)
            .update_metrics(m, exposure_ev)
            .or_raise("m")?;
        Ok(utuple(&u))
    }
}
controller_methods!(PyAdec);

#[pyclass(name = "AverageAe", module = "dualexpo._native", frozen)]
pub struct PyAverage {
    inner: std::sync::Mutex<AverageAe>,
}

#[pymethods]
impl PyAverage {
    #[new]
    #[pyo3(signature = (exposure_ev=0.0, target=0.5, k=0.5, ev_min=EV_MIN, ev_max=EV_MAX,
                        bits=None, roi=None, stride=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        exposure_ev: f64,
        target: f64,
        k: f64,
        ev_min: f64,
        ev_max: f64,
        #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
        #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
        #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
    ) -> PyResult<Self> {
        let p = AverageParams {
            target,
            k,
            bounds: EvBounds {
                min: ev_min,
                max: ev_max,
            },
        };
        let inner =
            AverageAe::new(exposure_ev, p, sampling(bits, roi, stride)).or_raise("params")?;
        Ok(PyAverage {
            inner: std::sync::Mutex::new(inner),
        })
    }
}
controller_methods!(PyAverage);

#[pyclass(name = "GradientAe", module = "dualexpo._native", frozen)]
pub struct PyGradient {
    inner: std::sync::Mutex<GradientAe>,
}

#[pymethods]
impl PyGradient {
    #[new]
    #[pyo3(signature = (exposure_ev=0.0, anchors=None, lam=1e3, delta=0.02, kp=0.2, d=0.75,
                        ev_min=EV_MIN, ev_max=EV_MAX, bits=None, roi=None, stride=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        exposure_ev: f64,
        anchors: Option<Vec<f64>>,
        lam: f64,
        delta: f64,
        kp: f64,
        d: f64,
        ev_min: f64,
        ev_max: f64,
        #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
        #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
        #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
    ) -> PyResult<Self> {
        let p = GradientParams {
            anchors: anchors.unwrap_or_else(|| GradientParams::default().anchors),
            lambda: lam,
            delta,
            kp,
            d,
            bounds: EvBounds {
                min: ev_min,
                max: ev_max,
            },
        };
        let inner =
            GradientAe::new(exposure_ev, p, sampling(bits, roi, stride)).or_raise("params")?;
        Ok(PyGradient {
            inner: std::sync::Mutex::new(inner),
        })
    }

    /// gamma_hat of the last frame (None where it had no gradient information).
    #[getter]
    fn last_gamma(&self, py: Python<'_>) -> Option<f64> {
        lock(py, &self.inner).last_gamma
    }
}
controller_methods!(PyGradient);

#[pyclass(name = "FixedDual", module = "dualexpo._native", frozen)]
pub struct PyFixed {
    inner: std::sync::Mutex<FixedDual>,
}

#[pymethods]
impl PyFixed {
    #[new]
    #[pyo3(signature = (e1, e2, bits=None, roi=None, stride=1))]
    fn new(
        e1: f64,
        e2: f64,
        #[pyo3(from_py_with = crate::errors::bits_arg)] bits: Option<u32>,
        #[pyo3(from_py_with = crate::errors::roi_arg)] roi: Option<(usize, usize, usize, usize)>,
        #[pyo3(from_py_with = crate::errors::stride_arg)] stride: usize,
    ) -> PyResult<Self> {
        let inner = FixedDual::new(e1, e2, sampling(bits, roi, stride)).or_raise("params")?;
        Ok(PyFixed {
            inner: std::sync::Mutex::new(inner),
        })
    }
}
controller_methods!(PyFixed);
