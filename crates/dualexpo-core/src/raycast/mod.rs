//! Ray casting against axis-aligned boxes and a ground plane: the exact geometry behind the synthetic
//! stereo videos' ground truth (depth, occlusion, shadows). Rays are independent, so the work is
//! parallel over rays and its result does not depend on the thread count.

/// Rays against general primitives through a BVH; this module casts against axis-aligned boxes.
pub mod prims;

use crate::error::{Error, Result};
use rayon::prelude::*;

/// An axis-aligned box [lo, hi].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
}

/// The nearest hit of one ray: distance along the (unnormalised) direction, what was hit
/// (`MISS`, a box index, or `plane_id` for the ground plane) and the face: axis * 2 + (normal > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub id: i32,
    pub face: u8,
}

pub const MISS: i32 = -1;

/// Slab test: (t_near, t_far, axis of t_near).
#[inline(always)]
fn slab(o: &[f32; 3], inv: &[f32; 3], b: &Aabb) -> (f32, f32, usize) {
    let (tn, tf, axis, _) = prims::slab(o, inv, &b.lo, &b.hi);
    (tn, tf, axis)
}

fn check(arg: &str, n: usize, got: usize) -> Result<()> {
    if got != n {
        return Err(Error::shape(arg, format!("{n} rays"), format!("{got}")));
    }
    Ok(())
}

/// Origins are one per ray, or a single one shared by all rays (a camera's centre).
pub(crate) fn origin_of(
    origins: &[[f32; 3]],
    n: usize,
) -> Result<impl Fn(usize) -> [f32; 3] + Sync + '_> {
    if origins.len() != 1 && origins.len() != n {
        return Err(Error::shape(
            "origins",
            format!("1 or {n} origins"),
            format!("{}", origins.len()),
        ));
    }
    let shared = origins.len() == 1;
    Ok(move |i: usize| if shared { origins[0] } else { origins[i] })
}

/// Nearest hit of each ray `o + t d` (t > `t_min`) among `boxes` and, if given, the plane y = plane_y
/// (hit from either side; its id is `boxes.len()`).
pub fn cast_first(
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    boxes: &[Aabb],
    plane_y: Option<f32>,
    t_min: f32,
) -> Result<Vec<Hit>> {
    let origin = origin_of(origins, dirs.len())?;
    let plane_id = boxes.len() as i32;
    Ok(dirs
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .map(|(i, d)| {
            let o = &origin(i);
            let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
            let mut best = Hit {
                t: f32::INFINITY,
                id: MISS,
                face: 0,
            };
            if let Some(py) = plane_y {
                let t = (py - o[1]) / d[1];
                if t > t_min && t.is_finite() {
                    best = Hit {
                        t,
                        id: plane_id,
                        face: if d[1] > 0.0 { 2 } else { 3 },
                    };
                }
            }
            for (i, b) in boxes.iter().enumerate() {
                let (tn, tf, axis) = slab(o, &inv, b);
                if tn <= tf && tn > t_min && tn < best.t {
                    // The face's outward normal opposes the ray along that axis.
                    let positive = d[axis] < 0.0;
                    best = Hit {
                        t: tn,
                        id: i as i32,
                        face: (axis * 2) as u8 + positive as u8,
                    };
                }
            }
            best
        })
        .collect())
}

/// Whether each segment `o + t d`, `t_min < t < t_max[i]` (t_max may be infinite), meets a box.
pub fn cast_any(
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    t_max: &[f32],
    boxes: &[Aabb],
    t_min: f32,
) -> Result<Vec<bool>> {
    let origin = origin_of(origins, dirs.len())?;
    check("t_max", dirs.len(), t_max.len())?;
    Ok(dirs
        .par_iter()
        .zip(t_max.par_iter())
        .enumerate()
        .with_min_len(1024)
        .map(|(i, (d, &tm))| {
            let o = &origin(i);
            let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
            boxes.iter().any(|b| {
                let (tn, tf, _) = slab(o, &inv, b);
                let enter = tn.max(t_min);
                tn <= tf && tf > t_min && enter < tm
            })
        })
        .collect())
}
