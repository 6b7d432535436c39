//! Correlation volume (RAFT-Stereo's 1D correlation on the disparity band), float32 or float64:
//! the volume, its pyramid, the radius lookup and their backward passes.

use crate::errors::{core_err, dtype_err, OrRaise};
use crate::pool::pooled;
use dualexpo_core::correlation as corr;
use dualexpo_core::Error as CoreError;
use numpy::{Element, IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

fn arr_f<'py, F: Element + Copy>(
    arg: &str,
    obj: &Bound<'py, PyAny>,
    ndim: usize,
) -> PyResult<(Vec<usize>, PyReadonlyArrayDyn<'py, F>)> {
    let a: PyReadonlyArrayDyn<'py, F> = obj.extract().map_err(|_| {
        dtype_err(
            arg,
            &format!("a {ndim}-D float array (all arguments one dtype)"),
            obj,
        )
    })?;
    let shape = a.shape().to_vec();
    if shape.len() != ndim {
        return Err(core_err(CoreError::shape(
            arg,
            format!("{ndim} dimensions"),
            format!("{shape:?}"),
        )));
    }
    Ok((shape, a))
}

fn slice_of<'a, F: Element + Copy>(a: &'a PyReadonlyArrayDyn<'_, F>) -> std::borrow::Cow<'a, [F]> {
    match a.as_slice() {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => std::borrow::Cow::Owned(a.as_array().iter().cloned().collect()),
    }
}

fn to_py_arr<'py, F: Element>(
    py: Python<'py>,
    v: Vec<F>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(shape), v)
        .map_err(|e| core_err(CoreError::shape("out", "a valid shape", e.to_string())))?;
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
            Err(dtype_err("fmap1", "a float32 or float64 array", $probe))
        }
    }};
}

/// Band correlation volume (B, H, W, D) of channels-last features (B, H, W, C), or of channels-first
/// ones (B, C, H, W) with `channels_first` (torch's layout: no transpose needed before the call).
#[pyfunction]
#[pyo3(signature = (fmap1, fmap2, max_disp, channels_first = false))]
pub fn corr_volume<'py>(
    py: Python<'py>,
    fmap1: &Bound<'py, PyAny>,
    fmap2: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::errors::max_disp_arg)] max_disp: usize,
    channels_first: bool,
) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, fmap1, F => {
        let (s, a) = arr_f::<F>("fmap1", fmap1, 4)?;
        let (s2, b) = arr_f::<F>("fmap2", fmap2, 4)?;
        if s != s2 {
            return Err(core_err(CoreError::shape("fmap2", format!("fmap1's shape {s:?}"), format!("{s2:?}"))));
        }
        let d = feature_dims(&s, channels_first);
        let (va, vb) = (slice_of(&a), slice_of(&b));
        let v = py.detach(|| pooled(|| if channels_first {
            corr::volume_nchw::<F>(&va, &vb, d, max_disp)
        } else {
            corr::volume::<F>(&va, &vb, d, max_disp)
        })).or_raise("fmap1")?;
        to_py_arr(py, v, &[d.b, d.h, d.w, max_disp])
    })
}

fn feature_dims(s: &[usize], channels_first: bool) -> corr::Dims {
    if channels_first {
        corr::Dims {
            b: s[0],
            c: s[1],
            h: s[2],
            w: s[3],
        }
    } else {
        corr::Dims {
            b: s[0],
            h: s[1],
            w: s[2],
            c: s[3],
        }
    }
}

/// Gradients (dfmap1, dfmap2) of the band volume, in the features' layout.
#[pyfunction]
#[pyo3(signature = (fmap1, fmap2, grad, max_disp, channels_first = false))]
pub fn corr_volume_backward<'py>(
    py: Python<'py>,
    fmap1: &Bound<'py, PyAny>,
    fmap2: &Bound<'py, PyAny>,
    grad: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::errors::max_disp_arg)] max_disp: usize,
    channels_first: bool,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    float_dispatch!(py, fmap1, F => {
        let (s, a) = arr_f::<F>("fmap1", fmap1, 4)?;
        let (s2, b) = arr_f::<F>("fmap2", fmap2, 4)?;
        if s != s2 {
            return Err(core_err(CoreError::shape("fmap2", format!("fmap1's shape {s:?}"), format!("{s2:?}"))));
        }
        let (_, g) = arr_f::<F>("grad", grad, 4)?;
        let d = feature_dims(&s, channels_first);
        let (va, vb, vg) = (slice_of(&a), slice_of(&b), slice_of(&g));
        let (g1, g2) = py.detach(|| pooled(|| if channels_first {
            corr::volume_backward_nchw::<F>(&va, &vb, &vg, d, max_disp)
        } else {
            corr::volume_backward::<F>(&va, &vb, &vg, d, max_disp)
        })).or_raise("fmap1")?;
        Ok((to_py_arr(py, g1, &s)?, to_py_arr(py, g2, &s)?))
    })
}

/// One pyramid level: (B, H, W, D) -> (B, H, W, D // 2), means of disparity pairs.
#[pyfunction]
pub fn corr_pool<'py>(py: Python<'py>, volume: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, volume, F => {
        let (s, v) = arr_f::<F>("volume", volume, 4)?;
        let vv = slice_of(&v);
        let n = s[0] * s[1] * s[2];
        let out = py.detach(|| pooled(|| corr::pool_pairs::<F>(&vv, n, s[3]))).or_raise("volume")?;
        to_py_arr(py, out, &[s[0], s[1], s[2], s[3] / 2])
    })
}

/// Gradient of corr_pool back to a level of `disp` disparities.
#[pyfunction]
pub fn corr_pool_backward<'py>(
    py: Python<'py>,
    grad: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::errors::disp_arg)] disp: usize,
) -> PyResult<Bound<'py, PyAny>> {
    float_dispatch!(py, grad, F => {
        let (s, g) = arr_f::<F>("grad", grad, 4)?;
        let gg = slice_of(&g);
        let n = s[0] * s[1] * s[2];
        let out = py.detach(|| pooled(|| corr::pool_pairs_backward::<F>(&gg, n, disp))).or_raise("grad")?;
        to_py_arr(py, out, &[s[0], s[1], s[2], disp])
    })
}

/// Radius-r lookup of every level at disparity (B, H, W) (level-0 feature px): (B, L (2r + 1), H, W),
/// or with `channels_last` (B, H, W, L (2r + 1)) (no transpose: the faster one).
#[pyfunction]
#[pyo3(signature = (volumes, disparity, radius, channels_last = false))]
pub fn corr_lookup<'py>(
    py: Python<'py>,
    volumes: Vec<Bound<'py, PyAny>>,
    disparity: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = crate::errors::radius_arg)] radius: usize,
    channels_last: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if volumes.is_empty() {
        return Err(core_err(CoreError::shape(
            "volumes",
            "at least one pyramid level",
            "none",
        )));
    }
    float_dispatch!(py, disparity, F => {
        let (ds, dv) = arr_f::<F>("disparity", disparity, 3)?;
        let levels = volumes
            .iter()
            .map(|v| arr_f::<F>("volumes", v, 4))
            .collect::<PyResult<Vec<_>>>()?;
        let taps = 2 * radius + 1;
        let channels = taps * levels.len();
        let (b, h, w) = (ds[0], ds[1], ds[2]);
        let dsl = slice_of(&dv);
        let vols: Vec<(usize, std::borrow::Cow<[F]>)> = levels.iter().map(|(s, a)| (s[3], slice_of(a))).collect();
        for (s, _) in &levels {
            if s[..3] != ds[..] {
                return Err(core_err(CoreError::shape("volumes", format!("(B, H, W) = {ds:?} as the disparity"), format!("{s:?}"))));
            }
        }
        let refs: Vec<(&[F], usize)> = vols.iter().map(|(dl, v)| (&v[..], *dl)).collect();
        if channels_last {
            let out = py.detach(|| pooled(|| corr::lookup_nhwc::<F>(&refs, &dsl, b, h, w, radius))).or_raise("volumes")?;
            return to_py_arr(py, out, &[b, h, w, channels]);
        }
        let out = py.detach(|| pooled(|| corr::lookup::<F>(&refs, &dsl, b, h, w, radius))).or_raise("volumes")?;
        to_py_arr(py, out, &[b, channels, h, w])
    })
}

/// Gradients of corr_lookup with respect to each level's volume; `grad` in the lookup's layout.
#[pyfunction]
#[pyo3(signature = (grad, disparity, disps, radius, channels_last = false))]
pub fn corr_lookup_backward<'py>(
    py: Python<'py>,
    grad: &Bound<'py, PyAny>,
    disparity: &Bound<'py, PyAny>,
    disps: Vec<usize>,
    #[pyo3(from_py_with = crate::errors::radius_arg)] radius: usize,
    channels_last: bool,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    float_dispatch!(py, grad, F => {
        let (gs, g) = arr_f::<F>("grad", grad, 4)?;
        let (ds, dv) = arr_f::<F>("disparity", disparity, 3)?;
        let (b, channels, h, w) = if channels_last { (gs[0], gs[3], gs[1], gs[2]) } else { (gs[0], gs[1], gs[2], gs[3]) };
        let taps = 2 * radius + 1;
        if channels != taps * disps.len() || ds != [b, h, w] {
            return Err(core_err(CoreError::shape("grad", format!("(B, {} , H, W) with disparity (B, H, W)", taps * disps.len()), format!("{gs:?}, {ds:?}"))));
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
        })).or_raise("grad")?;
        grads.into_iter().zip(&disps).map(|(v, &dl)| to_py_arr(py, v, &[b, h, w, dl])).collect()
    })
}
