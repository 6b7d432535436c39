//! Ray casting against transformed primitives (boxes, spheres, cylinders, tori) through a bounding
//! volume hierarchy: the geometry of the FlyingThings-style training world. Each primitive is a unit
//! shape in its own frame and an affine map world -> local (any rotation, non-uniform scale and
//! translation: slabs, rods, ellipsoids, flat rings). An affine map keeps the ray parameter t, so a
//! hit's t in the local frame is its t in the world. Rays are independent: the work is parallel over
//! rays and its result does not depend on the thread count.

use super::origin_of;
use crate::error::{Error, Result};
use rayon::prelude::*;

/// The unit shapes, in their local frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// The cube [-1, 1]^3. Part: the face, axis * 2 + (outward normal > 0).
    Box,
    /// The sphere |p| = 1. Part 0.
    Sphere,
    /// The solid cylinder x^2 + z^2 <= 1, |y| <= 1. Part 0: the side; 1: the cap y = +1; 2: y = -1.
    Cylinder,
    /// The torus about the y axis: major radius 1, minor radius `param` in (0, 1). Part 0.
    Torus,
}

impl Shape {
    /// The shape of a code 0..=3 (Box, Sphere, Cylinder, Torus).
    pub fn from_code(code: u8) -> Result<Shape> {
        match code {
            0 => Ok(Shape::Box),
            1 => Ok(Shape::Sphere),
            2 => Ok(Shape::Cylinder),
            3 => Ok(Shape::Torus),
            _ => Err(Error::value(
                "kinds",
                "0 (box), 1 (sphere), 2 (cylinder) or 3 (torus)",
                code,
            )),
        }
    }
}

/// One primitive: its shape, its world -> local affine map (row-major 3x4: local = A world + b) and
/// the torus's minor radius (unused by the other shapes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prim {
    pub shape: Shape,
    pub to_local: [[f32; 4]; 3],
    pub param: f32,
}

/// The nearest hit of one ray: t along the (unnormalised) direction, the primitive's index (`MISS`
/// for none) and the part of it that was hit (see [`Shape`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub id: i32,
    pub part: u8,
}

pub const MISS: i32 = -1;

const NO_HIT: Hit = Hit {
    t: f32::INFINITY,
    id: MISS,
    part: 0,
};

#[inline(always)]
fn apply(m: &[[f32; 4]; 3], p: &[f32; 3], w: f32) -> [f32; 3] {
    let r = |k: usize| m[k][0] * p[0] + m[k][1] * p[1] + m[k][2] * p[2] + w * m[k][3];
    [r(0), r(1), r(2)]
}

#[inline(always)]
fn dot(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Slab test against [lo, hi]: (t_near, t_far, axis of t_near, axis of t_far).
#[inline(always)]
pub(crate) fn slab(
    o: &[f32; 3],
    inv: &[f32; 3],
    lo: &[f32; 3],
    hi: &[f32; 3],
) -> (f32, f32, usize, usize) {
    let (mut tn, mut tf) = (f32::NEG_INFINITY, f32::INFINITY);
    let (mut an, mut af) = (0, 0);
    for k in 0..3 {
        let t1 = (lo[k] - o[k]) * inv[k];
        let t2 = (hi[k] - o[k]) * inv[k];
        // NaN (an origin on a slab plane with a parallel ray) never wins the comparisons.
        let (a, c) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
        if a > tn {
            tn = a;
            an = k;
        }
        if c < tf {
            tf = c;
            af = k;
        }
    }
    (tn, tf, an, af)
}

/// Both roots (smaller first) of a t^2 + b t + c (a > 0), in f64 (grazing rays).
#[inline(always)]
fn quadratic(a: f32, b: f32, c: f32) -> Option<(f32, f32)> {
    let (a, b, c) = (a as f64, b as f64, c as f64);
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 || a <= 0.0 {
        return None;
    }
    let s = disc.sqrt();
    // The numerically stable pair of roots.
    let q = -0.5 * (b + if b >= 0.0 { s } else { -s });
    let (mut t0, mut t1) = (q / a, if q != 0.0 { c / q } else { -b / (2.0 * a) });
    if t0 > t1 {
        std::mem::swap(&mut t0, &mut t1);
    }
    Some((t0 as f32, t1 as f32))
}

/// The torus's signed distance in its frame (a lower bound of the distance to its surface).
#[inline(always)]
fn torus_sdf(p: &[f32; 3], minor: f32) -> f32 {
    let q = (p[0] * p[0] + p[2] * p[2]).sqrt() - 1.0;
    (q * q + p[1] * p[1]).sqrt() - minor
}

/// The nearest hit (t > t_min, t < t_max) of a local ray with a unit shape: (t, part).
fn hit_local(
    shape: Shape,
    param: f32,
    o: &[f32; 3],
    d: &[f32; 3],
    t_min: f32,
    t_max: f32,
) -> Option<(f32, u8)> {
    let ok = |t: f32| t > t_min && t < t_max;
    match shape {
        Shape::Box => {
            let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
            let (tn, tf, an, af) = slab(o, &inv, &[-1.0; 3], &[1.0; 3]);
            if tn > tf {
                return None;
            }
            // From outside the entry face, from inside (a room) the exit face: in both the face's
            // normal on the ray's side opposes the ray along that axis.
            let (t, axis) = if ok(tn) { (tn, an) } else { (tf, af) };
            ok(t).then(|| (t, (axis * 2) as u8 + (d[axis] < 0.0) as u8))
        }
        Shape::Sphere => {
            let (t0, t1) = quadratic(dot(d, d), 2.0 * dot(o, d), dot(o, o) - 1.0)?;
            [t0, t1].into_iter().find(|&t| ok(t)).map(|t| (t, 0))
        }
        Shape::Cylinder => {
            let mut best: Option<(f32, u8)> = None;
            let mut take = |t: f32, part: u8| {
                if ok(t) && best.map_or(true, |(b, _)| t < b) {
                    best = Some((t, part));
                }
            };
            let a = d[0] * d[0] + d[2] * d[2];
            if a > 0.0 {
                let b = 2.0 * (o[0] * d[0] + o[2] * d[2]);
                let c = o[0] * o[0] + o[2] * o[2] - 1.0;
                if let Some((t0, t1)) = quadratic(a, b, c) {
                    for t in [t0, t1] {
                        if (o[1] + t * d[1]).abs() <= 1.0 {
                            take(t, 0);
                        }
                    }
                }
            }
            if d[1] != 0.0 {
                for (y, part) in [(1.0f32, 1u8), (-1.0, 2)] {
                    let t = (y - o[1]) / d[1];
                    let (x, z) = (o[0] + t * d[0], o[2] + t * d[2]);
                    if x * x + z * z <= 1.0 {
                        take(t, part);
                    }
                }
            }
            best
        }
        Shape::Torus => {
            // Sphere tracing inside the torus's bounding box; the local direction is not unit, so a
            // step of sdf / |d| in t moves at most sdf along the ray.
            let r = 1.0 + param;
            let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
            let (tn, tf, _, _) = slab(o, &inv, &[-r, -param, -r], &[r, param, r]);
            if tn > tf {
                return None;
            }
            let len = dot(d, d).sqrt();
            let end = tf.min(t_max);
            let mut t = tn.max(t_min);
            // A ray leaving the surface (a shadow ray) would stop at once: it steps off it first.
            let eps = 1e-5 * r;
            let p = |t: f32| [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            if tn <= t_min {
                while torus_sdf(&p(t), param).abs() < eps && t < end {
                    t += eps / len;
                }
            }
            for _ in 0..256 {
                if t >= end {
                    return None;
                }
                let s = torus_sdf(&p(t), param);
                if s < eps {
                    return ok(t).then_some((t, 0));
                }
                t += s / len;
            }
            None
        }
    }
}

/// The local bounding box of a unit shape.
fn local_bounds(p: &Prim) -> ([f32; 3], [f32; 3]) {
    match p.shape {
        Shape::Torus => {
            let r = 1.0 + p.param;
            ([-r, -p.param, -r], [r, p.param, r])
        }
        _ => ([-1.0; 3], [1.0; 3]),
    }
}

/// The local -> world map of an affine world -> local map.
fn invert(m: &[[f32; 4]; 3]) -> Option<[[f32; 4]; 3]> {
    let a = |i: usize, j: usize| m[i][j] as f64;
    let det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1))
        - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    if !det.is_finite() || det.abs() < 1e-18 {
        return None;
    }
    let inv = [
        [
            a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1),
            a(0, 2) * a(2, 1) - a(0, 1) * a(2, 2),
            a(0, 1) * a(1, 2) - a(0, 2) * a(1, 1),
        ],
        [
            a(1, 2) * a(2, 0) - a(1, 0) * a(2, 2),
            a(0, 0) * a(2, 2) - a(0, 2) * a(2, 0),
            a(0, 2) * a(1, 0) - a(0, 0) * a(1, 2),
        ],
        [
            a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0),
            a(0, 1) * a(2, 0) - a(0, 0) * a(2, 1),
            a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0),
        ],
    ];
    let mut out = [[0.0f32; 4]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (inv[i][j] / det) as f32;
        }
    }
    for i in 0..3 {
        out[i][3] = -(0..3).map(|j| inv[i][j] / det * a(j, 3)).sum::<f64>() as f32;
    }
    Some(out)
}

/// A primitive's world-space bounding box (its local box's eight corners mapped to the world).
fn world_bounds(p: &Prim, arg: &str, index: usize) -> Result<([f32; 3], [f32; 3])> {
    let to_world = invert(&p.to_local).ok_or_else(|| {
        Error::value(
            arg,
            "an invertible affine map (non-zero scale on every axis)",
            format!("a singular map for primitive {index}"),
        )
    })?;
    let (lo, hi) = local_bounds(p);
    let (mut wlo, mut whi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for corner in 0..8 {
        let c = [
            if corner & 1 == 0 { lo[0] } else { hi[0] },
            if corner & 2 == 0 { lo[1] } else { hi[1] },
            if corner & 4 == 0 { lo[2] } else { hi[2] },
        ];
        let w = apply(&to_world, &c, 1.0);
        for k in 0..3 {
            wlo[k] = wlo[k].min(w[k]);
            whi[k] = whi[k].max(w[k]);
        }
    }
    if !(wlo.iter().chain(&whi).all(|v| v.is_finite())) {
        return Err(Error::value(
            arg,
            "finite maps",
            format!("a non-finite map for primitive {index}"),
        ));
    }
    Ok((wlo, whi))
}

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: the first of `count` primitives in `order`; inner: the right child (the left is next).
    index: u32,
    count: u32,
}

/// A bounding volume hierarchy over primitives (median split on the widest axis of the centroids).
pub struct Bvh {
    prims: Vec<Prim>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

const LEAF_SIZE: usize = 2;

impl Bvh {
    /// Builds the hierarchy; a named error for a singular or non-finite map.
    pub fn new(prims: Vec<Prim>) -> Result<Bvh> {
        let bounds: Vec<([f32; 3], [f32; 3])> = prims
            .iter()
            .enumerate()
            .map(|(i, p)| world_bounds(p, "xforms", i))
            .collect::<Result<_>>()?;
        for (i, p) in prims.iter().enumerate() {
            if p.shape == Shape::Torus && !(p.param > 0.0 && p.param < 1.0) {
                return Err(Error::value(
                    "params",
                    "a torus's minor radius in (0, 1)",
                    format!("{} for primitive {i}", p.param),
                ));
            }
        }
        let mut order: Vec<u32> = (0..prims.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * prims.len().max(1));
        if !prims.is_empty() {
            build(&bounds, &mut order[..], 0, &mut nodes);
        }
        Ok(Bvh {
            prims,
            order,
            nodes,
        })
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// The nearest hit of o + t d with t_min < t < t_max.
    pub fn first(&self, o: &[f32; 3], d: &[f32; 3], t_min: f32, t_max: f32) -> Hit {
        let mut best = NO_HIT;
        self.walk(o, d, t_min, t_max, |id, p, t_lim| {
            let lo = apply(&p.to_local, o, 1.0);
            let ld = apply(&p.to_local, d, 0.0);
            if let Some((t, part)) = hit_local(p.shape, p.param, &lo, &ld, t_min, t_lim) {
                best = Hit {
                    t,
                    id: id as i32,
                    part,
                };
                return Some(t);
            }
            None
        });
        if best.id == MISS {
            NO_HIT
        } else {
            best
        }
    }

    /// Whether o + t d meets a primitive for some t_min < t < t_max.
    pub fn any(&self, o: &[f32; 3], d: &[f32; 3], t_min: f32, t_max: f32) -> bool {
        let mut found = false;
        self.walk(o, d, t_min, t_max, |_, p, t_lim| {
            if found {
                return Some(f32::NEG_INFINITY);
            }
            let lo = apply(&p.to_local, o, 1.0);
            let ld = apply(&p.to_local, d, 0.0);
            if hit_local(p.shape, p.param, &lo, &ld, t_min, t_lim).is_some() {
                found = true;
                return Some(f32::NEG_INFINITY); // ends the walk
            }
            None
        });
        found
    }

    /// Visits the primitives whose boxes the ray meets before the current limit, nearest node
    /// first; `visit` returns a new limit when it found a closer hit.
    fn walk(
        &self,
        o: &[f32; 3],
        d: &[f32; 3],
        t_min: f32,
        t_max: f32,
        mut visit: impl FnMut(usize, &Prim, f32) -> Option<f32>,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
        let mut limit = t_max;
        let enters = |n: &Node, limit: f32| {
            let (tn, tf, _, _) = slab(o, &inv, &n.lo, &n.hi);
            (tn <= tf && tf > t_min && tn < limit).then_some(tn)
        };
        // Depth is at most about log2(n) + a few: a fixed stack, grown only if ever needed.
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        if enters(&self.nodes[0], limit).is_some() {
            stack.push(0);
        }
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i as usize];
            if enters(n, limit).is_none() {
                continue;
            }
            if n.count > 0 {
                for &k in &self.order[n.index as usize..(n.index + n.count) as usize] {
                    if let Some(t) = visit(k as usize, &self.prims[k as usize], limit) {
                        if t == f32::NEG_INFINITY {
                            return;
                        }
                        limit = t;
                    }
                }
            } else {
                let (l, r) = (i + 1, n.index);
                let tl = enters(&self.nodes[l as usize], limit);
                let tr = enters(&self.nodes[r as usize], limit);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        // The nearer child is visited first: pushed last.
                        let (near, far) = if a <= b { (l, r) } else { (r, l) };
                        stack.push(far);
                        stack.push(near);
                    }
                    (Some(_), None) => stack.push(l),
                    (None, Some(_)) => stack.push(r),
                    (None, None) => {}
                }
            }
        }
    }
}

fn build(
    bounds: &[([f32; 3], [f32; 3])],
    order: &mut [u32],
    offset: u32,
    nodes: &mut Vec<Node>,
) -> u32 {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    let (mut clo, mut chi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    let centre = |k: u32, a: usize| 0.5 * (bounds[k as usize].0[a] + bounds[k as usize].1[a]);
    for &k in order.iter() {
        let (l, h) = bounds[k as usize];
        for a in 0..3 {
            lo[a] = lo[a].min(l[a]);
            hi[a] = hi[a].max(h[a]);
            clo[a] = clo[a].min(centre(k, a));
            chi[a] = chi[a].max(centre(k, a));
        }
    }
    let me = nodes.len() as u32;
    nodes.push(Node {
        lo,
        hi,
        index: offset,
        count: order.len() as u32,
    });
    if order.len() <= LEAF_SIZE {
        return me;
    }
    let axis = (0..3)
        .max_by(|&a, &b| (chi[a] - clo[a]).total_cmp(&(chi[b] - clo[b])))
        .unwrap_or(0);
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| centre(a, axis).total_cmp(&centre(b, axis)));
    let (left, right) = order.split_at_mut(mid);
    build(bounds, left, offset, nodes);
    let r = build(bounds, right, offset + mid as u32, nodes);
    nodes[me as usize].index = r;
    nodes[me as usize].count = 0;
    me
}

/// The nearest hit of each ray (one origin for all, or one per ray) with t > t_min.
pub fn cast_first(
    bvh: &Bvh,
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    t_min: f32,
) -> Result<Vec<Hit>> {
    let origin = origin_of(origins, dirs.len())?;
    Ok(dirs
        .par_iter()
        .enumerate()
        .with_min_len(512)
        .map(|(i, d)| bvh.first(&origin(i), d, t_min, f32::INFINITY))
        .collect())
}

/// Whether each segment o + t d, t_min < t < t_max[i] (t_max may be infinite), meets a primitive.
pub fn cast_any(
    bvh: &Bvh,
    origins: &[[f32; 3]],
    dirs: &[[f32; 3]],
    t_max: &[f32],
    t_min: f32,
) -> Result<Vec<bool>> {
    let origin = origin_of(origins, dirs.len())?;
    if t_max.len() != dirs.len() {
        return Err(Error::shape(
            "t_max",
            format!("{} rays", dirs.len()),
            format!("{}", t_max.len()),
        ));
    }
    Ok(dirs
        .par_iter()
        .zip(t_max.par_iter())
        .enumerate()
        .with_min_len(512)
        .map(|(i, (d, &tm))| bvh.any(&origin(i), d, t_min, tm))
        .collect())
}

/// The nearest hit by testing every primitive (the reference the hierarchy must agree with).
pub fn first_brute(prims: &[Prim], o: &[f32; 3], d: &[f32; 3], t_min: f32) -> Hit {
    let mut best = NO_HIT;
    for (i, p) in prims.iter().enumerate() {
        let lo = apply(&p.to_local, o, 1.0);
        let ld = apply(&p.to_local, d, 0.0);
        if let Some((t, part)) = hit_local(p.shape, p.param, &lo, &ld, t_min, best.t) {
            best = Hit {
                t,
                id: i as i32,
                part,
            };
        }
    }
    best
}
