//! Image formation (paper Eq. 1): the camera model, captures of one view or a stereo pair, and the
//! seeded standard normals a capture draws.

use crate::errors::{core_err, dtype_err, OrRaise};
use crate::pool::pooled;
use dualexpo_core::formation::{capture_many, CameraModel, ExposureSplit, Noise, Recipe};
use dualexpo_core::Error as CoreError;
use ndarray::ArrayViewD;
use numpy::{Element, IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

#[pyclass(name = "Camera", module = "dualexpo._native", frozen)]
#[derive(Clone)]
pub struct PyCamera {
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
        recipe: &str,
        #[pyo3(from_py_with = crate::errors::bits_required_arg)] bits: u32,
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
                return Err(core_err(CoreError::value(
                    "camera.recipe",
                    "'physical' or 'paper'",
                    format!("{other:?}"),
                )))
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
        inner.validate().or_raise("camera")?;
        Ok(PyCamera { inner })
    }

    /// (exposure_ev applied, exposure_s, shutter_s, gain, clamped) for an exposure in EV.
    fn split(&self, exposure_ev: f64) -> PyResult<SplitTuple> {
        Ok(stuple(
            &self.inner.split(exposure_ev).or_raise("exposure_ev")?,
        ))
    }

    /// (min, max) exposure in EV that the camera can realise.
    fn ev_bounds(&self) -> (f64, f64) {
        self.inner.ev_bounds()
    }

    /// The EV (unclamped) at which radiance `phi` lands at `level` of full scale (paper recipe: of
    /// the clip window that `phi_max` gives).
    fn ev_for_level(&self, phi: f64, phi_max: f64, level: f64) -> PyResult<f64> {
        self.inner
            .ev_for_level(phi, phi_max, level)
            .map_err(core_err)
    }
}

fn extract_radiance<'py>(
    arg: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    obj.extract::<PyReadonlyArrayDyn<'py, f32>>()
        .map_err(|_| dtype_err(arg, "a numpy float32 radiance map (H, W) or (H, W, 3)", obj))
}

fn extract_noise<'py>(
    arg: &str,
    obj: Option<&Bound<'py, PyAny>>,
) -> PyResult<Option<PyReadonlyArrayDyn<'py, f32>>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => o
            .extract::<PyReadonlyArrayDyn<'py, f32>>()
            .map(Some)
            .map_err(|_| {
                dtype_err(
                    arg,
                    "a numpy float32 array of standard normals shaped like the radiance",
                    o,
                )
            }),
    }
}

fn levels_to_py<'py, L: Element>(
    py: Python<'py>,
    arrays: Vec<ndarray::ArrayD<L>>,
) -> Vec<Bound<'py, PyAny>> {
    arrays
        .into_iter()
        .map(|a| a.into_pyarray(py).into_any())
        .collect()
}

/// Captured views: 16-bit levels (cameras over 8 bits) or 8-bit ones, and the exposure split.
type Levels = (
    Vec<ndarray::ArrayD<u16>>,
    Vec<ndarray::ArrayD<u8>>,
    ExposureSplit,
);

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
        .map(|(v, n)| extract_radiance(n, v))
        .collect::<PyResult<Vec<_>>>()?;
    let zs = noises
        .iter()
        .zip(names)
        .map(|(z, n)| extract_noise(&format!("noise_{n}"), *z))
        .collect::<PyResult<Vec<_>>>()?;
    for (z, (r, n)) in zs.iter().zip(rs.iter().zip(names)) {
        if let Some(z) = z {
            if z.shape() != r.shape() {
                return Err(core_err(CoreError::shape(
                    &format!("noise_{n}"),
                    format!("the radiance's shape {:?}", r.shape()),
                    format!("{:?}", z.shape()),
                )));
            }
        }
    }
    let rviews: Vec<ArrayViewD<f32>> = rs.iter().map(|r| r.as_array()).collect();
    let zviews: Vec<Option<ArrayViewD<f32>>> = zs
        .iter()
        .map(|z| z.as_ref().map(|z| z.as_array()))
        .collect();
    let cam = camera.inner;
    let bits = cam.bits;
    let name = names[0];
    let run = || -> dualexpo_core::Result<Levels> {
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
        core_err(e)
    })?;
    let out = if bits <= 8 {
        levels_to_py(py, o8)
    } else {
        levels_to_py(py, o16)
    };
    Ok((out, stuple(&s)))
}

/// One capture (paper Eq. 1): (levels, split).
#[pyfunction]
#[pyo3(signature = (radiance, exposure_ev, camera, seed=0, view=0, noise=None, noiseless=false))]
#[allow(clippy::too_many_arguments)]
pub fn capture<'py>(
    py: Python<'py>,
    radiance: &Bound<'py, PyAny>,
    exposure_ev: f64,
    camera: &PyCamera,
    #[pyo3(from_py_with = crate::errors::seed_arg)] seed: u64,
    #[pyo3(from_py_with = crate::errors::view_arg)] view: u64,
    noise: Option<&Bound<'py, PyAny>>,
    noiseless: bool,
) -> PyResult<(Bound<'py, PyAny>, SplitTuple)> {
    let (mut out, s) = capture_views(
        py,
        &["radiance"],
        &[radiance],
        &[noise],
        exposure_ev,
        camera,
        seed,
        view,
        noiseless,
    )?;
    Ok((out.remove(0), s))
}

/// A stereo pair at one exposure: (left levels, right levels, split); views 0 and 1 of the seed.
#[pyfunction]
#[pyo3(signature = (left, right, exposure_ev, camera, seed=0, noise_left=None, noise_right=None, noiseless=false))]
#[allow(clippy::too_many_arguments)]
pub fn capture_stereo<'py>(
    py: Python<'py>,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
    exposure_ev: f64,
    camera: &PyCamera,
    #[pyo3(from_py_with = crate::errors::seed_arg)] seed: u64,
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
pub fn standard_normal<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = crate::errors::shape_arg)] shape: Vec<usize>,
    #[pyo3(from_py_with = crate::errors::seed_arg)] seed: u64,
    #[pyo3(from_py_with = crate::errors::view_arg)] view: u64,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let n = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b));
    let n = match n {
        Some(n) if n <= (1usize << 30) => n,
        _ => {
            return Err(core_err(CoreError::value(
                "shape",
                "at most 2^30 elements (4 GiB of float32)",
                format!("{shape:?}"),
            )))
        }
    };
    let v = py
        .detach(|| pooled(|| dualexpo_core::rng::standard_normal(n, seed, view)))
        .or_raise("shape")?;
    let a = ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&shape), v)
        .map_err(|e| core_err(CoreError::shape("shape", "a valid shape", e.to_string())))?;
    Ok(a.into_pyarray(py))
}
