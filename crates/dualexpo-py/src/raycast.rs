//! Ray casting against axis-aligned boxes and a ground plane (the synthetic videos' geometry).

use crate::errors::{core_err, dtype_err, OrRaise};
use crate::pool::pooled;
use dualexpo_core::Error as CoreError;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

fn rays3<'py>(arg: &str, obj: &Bound<'py, PyAny>) -> PyResult<Vec<[f32; 3]>> {
    let a: numpy::PyReadonlyArray2<f32> = obj
        .extract()
        .map_err(|_| dtype_err(arg, "a float32 array of shape (N, 3)", obj))?;
    let v = a.as_array();
    if v.ncols() != 3 {
        return Err(core_err(CoreError::shape(
            arg,
            "(N, 3)",
            format!("{:?}", v.shape()),
        )));
    }
    Ok(v.outer_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

fn boxes6<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Vec<dualexpo_core::raycast::Aabb>> {
    let a: numpy::PyReadonlyArray2<f32> = obj.extract().map_err(|_| {
        dtype_err(
            "boxes",
            "a float32 array of shape (M, 6): lo xyz, hi xyz",
            obj,
        )
    })?;
    let v = a.as_array();
    if v.ncols() != 6 {
        return Err(core_err(CoreError::shape(
            "boxes",
            "(M, 6)",
            format!("{:?}", v.shape()),
        )));
    }
    Ok(v.outer_iter()
        .map(|r| dualexpo_core::raycast::Aabb {
            lo: [r[0], r[1], r[2]],
            hi: [r[3], r[4], r[5]],
        })
        .collect())
}

/// (t, id, face) per ray.
type Hits<'py> = (
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyArray1<u8>>,
);

/// The segments' ends `t_max` (float32, (N,)).
fn t_max_of(t_max: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
    let tm: PyReadonlyArray1<f32> = t_max
        .extract()
        .map_err(|_| dtype_err("t_max", "a float32 array of shape (N,)", t_max))?;
    Ok(tm.as_array().to_vec())
}

/// (t, id, face or part) per ray as three numpy arrays.
fn hits_to_py<'py>(py: Python<'py>, hits: impl Iterator<Item = (f32, i32, u8)>) -> Hits<'py> {
    let (mut t, mut id, mut part) = (Vec::new(), Vec::new(), Vec::new());
    for (a, b, c) in hits {
        t.push(a);
        id.push(b);
        part.push(c);
    }
    (
        t.into_pyarray(py),
        id.into_pyarray(py),
        part.into_pyarray(py),
    )
}

/// Nearest hits: (t, id, face) arrays; id -1 = miss, M = the plane.
#[pyfunction]
#[pyo3(signature = (origins, dirs, boxes, plane_y=None, t_min=1e-4))]
pub fn cast_first<'py>(
    py: Python<'py>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    boxes: &Bound<'py, PyAny>,
    plane_y: Option<f32>,
    t_min: f32,
) -> PyResult<Hits<'py>> {
    let (o, d, b) = (
        rays3("origins", origins)?,
        rays3("dirs", dirs)?,
        boxes6(boxes)?,
    );
    let hits = py
        .detach(|| pooled(|| dualexpo_core::raycast::cast_first(&o, &d, &b, plane_y, t_min)))
        .or_raise("origins")?;
    Ok(hits_to_py(py, hits.iter().map(|h| (h.t, h.id, h.face))))
}

/// Whether each segment o + t d, t_min < t < t_max, meets a box.
#[pyfunction]
#[pyo3(signature = (origins, dirs, t_max, boxes, t_min=1e-4))]
pub fn cast_any<'py>(
    py: Python<'py>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    t_max: &Bound<'py, PyAny>,
    boxes: &Bound<'py, PyAny>,
    t_min: f32,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let (o, d, b) = (
        rays3("origins", origins)?,
        rays3("dirs", dirs)?,
        boxes6(boxes)?,
    );
    let tm = t_max_of(t_max)?;
    let hit = py
        .detach(|| pooled(|| dualexpo_core::raycast::cast_any(&o, &d, &tm, &b, t_min)))
        .or_raise("origins")?;
    Ok(hit.into_pyarray(py))
}

/// The primitives of `kinds` (uint8 codes), `xforms` (float32 (M, 3, 4), world -> local) and
/// `params` (float32 (M,), a torus's minor radius) in a hierarchy.
fn bvh_of<'py>(
    kinds: &Bound<'py, PyAny>,
    xforms: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
) -> PyResult<dualexpo_core::prims::Bvh> {
    use dualexpo_core::prims::{Bvh, Prim, Shape};
    let k: PyReadonlyArray1<u8> = kinds
        .extract()
        .map_err(|_| dtype_err("kinds", "a uint8 array of shape (M,)", kinds))?;
    let x: numpy::PyReadonlyArray3<f32> = xforms
        .extract()
        .map_err(|_| dtype_err("xforms", "a float32 array of shape (M, 3, 4)", xforms))?;
    let p: PyReadonlyArray1<f32> = params
        .extract()
        .map_err(|_| dtype_err("params", "a float32 array of shape (M,)", params))?;
    let (k, x, p) = (k.as_array(), x.as_array(), p.as_array());
    let m = k.len();
    if x.shape() != [m, 3, 4] {
        return Err(core_err(CoreError::shape(
            "xforms",
            format!("({m}, 3, 4)"),
            format!("{:?}", x.shape()),
        )));
    }
    if p.len() != m {
        return Err(core_err(CoreError::shape(
            "params",
            format!("({m},)"),
            format!("({},)", p.len()),
        )));
    }
    let mut prims = Vec::with_capacity(m);
    for i in 0..m {
        let mut to_local = [[0.0f32; 4]; 3];
        for (r, row) in to_local.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = x[[i, r, c]];
            }
        }
        prims.push(Prim {
            shape: Shape::from_code(k[i]).map_err(core_err)?,
            to_local,
            param: p[i],
        });
    }
    Bvh::new(prims).map_err(core_err)
}

/// Nearest hits among transformed primitives: (t, id, part) arrays; id -1 = miss.
#[pyfunction]
#[pyo3(signature = (kinds, xforms, params, origins, dirs, t_min=1e-4))]
pub fn cast_prims_first<'py>(
    py: Python<'py>,
    kinds: &Bound<'py, PyAny>,
    xforms: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    t_min: f32,
) -> PyResult<Hits<'py>> {
    let bvh = bvh_of(kinds, xforms, params)?;
    let (o, d) = (rays3("origins", origins)?, rays3("dirs", dirs)?);
    let hits = py
        .detach(|| pooled(|| dualexpo_core::prims::cast_first(&bvh, &o, &d, t_min)))
        .or_raise("origins")?;
    Ok(hits_to_py(py, hits.iter().map(|h| (h.t, h.id, h.part))))
}

/// Whether each segment o + t d, t_min < t < t_max, meets one of the primitives.
#[pyfunction]
#[pyo3(signature = (kinds, xforms, params, origins, dirs, t_max, t_min=1e-4))]
#[allow(clippy::too_many_arguments)]
pub fn cast_prims_any<'py>(
    py: Python<'py>,
    kinds: &Bound<'py, PyAny>,
    xforms: &Bound<'py, PyAny>,
    params: &Bound<'py, PyAny>,
    origins: &Bound<'py, PyAny>,
    dirs: &Bound<'py, PyAny>,
    t_max: &Bound<'py, PyAny>,
    t_min: f32,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let bvh = bvh_of(kinds, xforms, params)?;
    let (o, d) = (rays3("origins", origins)?, rays3("dirs", dirs)?);
    let tm = t_max_of(t_max)?;
    let hit = py
        .detach(|| pooled(|| dualexpo_core::prims::cast_any(&bvh, &o, &d, &tm, t_min)))
        .or_raise("origins")?;
    Ok(hit.into_pyarray(py))
}
