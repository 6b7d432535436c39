"""Ray-cast renderer of rectified stereo video: boxes and a ground plane under sun, sky, lamps and
headlights, with exact ground truth (disparity, depth, occlusion, optical flow) from the geometry.

Coordinates: x right, y down, z forward (camera and world alike); the ground is the plane
y = ``ground_y``. The left camera is the reference; the right one sits ``baseline_m`` to its right.
Geometry (the nearest hits, shadow and visibility rays) runs in the Rust core
(``dualexpo._native.cast_first`` / ``cast_any``); shading is numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _native

__all__ = ["Rig", "Box", "PointLight", "Sky", "Scene", "Pose", "render_view", "render_frame"]


@dataclass(frozen=True)
class Rig:
    """A rectified pinhole stereo pair (defaults: the paper's CARLA rig)."""

    width: int = 1280
    height: int = 384
    hfov_deg: float = 75.0
    baseline_m: float = 0.4
    fps: float = 10.0

    @property
    def focal_px(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    def calib(self) -> Dict:
        return {
            "width": self.width,
            "height": self.height,
            "focal_px": self.focal_px,
            "cx": self.cx,
            "cy": self.cy,
            "baseline_m": self.baseline_m,
            "hfov_deg": self.hfov_deg,
            "fps": self.fps,
        }


@dataclass
class Box:
    """An axis-aligned box [lo, hi] (m) moving at ``velocity`` (m per frame), with an albedo texture
    (index into the scene's bank, ``tex_scale_m`` metres per repeat), uniform ``emission``
    (radiance, e.g. a lamp or a headlight), emissive windows (radiance where the texture is darker
    than 0.07) and a specular coefficient ``gloss`` for glints."""

    lo: Sequence[float]
    hi: Sequence[float]
    texture: int = 0
    tex_scale_m: float = 4.0
    velocity: Sequence[float] = (0.0, 0.0, 0.0)
    emission: Sequence[float] = (0.0, 0.0, 0.0)
    window_emission: float = 0.0
    gloss: float = 0.0
    kind: str = "building"


@dataclass
class PointLight:
    """A point light of ``intensity`` (radiance x m^2); a spot if ``direction`` is given (cosine
    falloff to ``cos_cutoff``). Moves with box ``attached_to`` if set. No shadows (see notes)."""

    position: Sequence[float]
    intensity: Sequence[float]
    direction: Optional[Sequence[float]] = None
    cos_cutoff: float = 0.0
    attached_to: Optional[int] = None
    # Position and direction relative to the left camera (the ego car's headlights).
    ego: bool = False


@dataclass
class Sky:
    """Sun and sky: ``sun_dir`` points towards the sun; irradiance ``sun`` on a surface facing it,
    ambient ``ambient`` from the sky, sky radiance ``horizon``..``zenith``, a sun disk of radiance
    ``disk`` and angular radius ``disk_rad``."""

    sun_dir: Sequence[float] = (0.3, -0.8, 0.5)
    sun: Sequence[float] = (30.0, 29.0, 27.0)
    ambient: Sequence[float] = (5.0, 5.5, 6.5)
    horizon: Sequence[float] = (4.0, 4.5, 5.0)
    zenith: Sequence[float] = (1.5, 2.5, 5.0)
    disk: Sequence[float] = (2.0e4, 1.9e4, 1.7e4)
    disk_rad: float = 0.0093


@dataclass
class Scene:
    boxes: List[Box]
    sky: Sky
    lights: List[PointLight] = field(default_factory=list)
    ground_y: float = 1.5
    ground_texture: int = 0
    road_half_width: float = 4.0
    # Interior volumes (tunnels) where the sky's ambient light is blocked: (lo, hi, factor).
    shelters: List[Tuple[Sequence[float], Sequence[float], float]] = field(default_factory=list)
    textures: List[np.ndarray] = field(default_factory=list)

    def boxes_at(self, frame: int) -> np.ndarray:
        """(M, 6) float32 [lo, hi] of every box at ``frame``."""
        if not self.boxes:
            return np.zeros((0, 6), np.float32)
        lo = np.array([b.lo for b in self.boxes], np.float64)
        hi = np.array([b.hi for b in self.boxes], np.float64)
        v = np.array([b.velocity for b in self.boxes], np.float64)
        return np.concatenate([lo + frame * v, hi + frame * v], axis=1).astype(np.float32)


@dataclass(frozen=True)
class Pose:
    """The left camera's centre (m) and yaw (rad, about y) in the world."""

    position: Tuple[float, float, float]
    yaw: float = 0.0

    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # camera -> world


def _pixel_rays(rig: Rig) -> np.ndarray:
    """Camera-frame ray directions (H, W, 3) through pixel centres, z = 1."""
    v, u = np.mgrid[0 : rig.height, 0 : rig.width].astype(np.float64)
    return np.stack([(u - rig.cx) / rig.focal_px, (v - rig.cy) / rig.focal_px, np.ones_like(u)], axis=2)


def _project(rig: Rig, pose: Pose, offset_x: float, pts: np.ndarray, at_infinity: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points (or of directions where ``at_infinity``)."""
    r = pose.rotation()
    c = np.asarray(pose.position) + r @ np.array([offset_x, 0.0, 0.0])
    rel = np.where(at_infinity[:, None], pts, pts - c)
    cam = rel @ r  # world -> camera: R^T x
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = rig.focal_px * cam[:, 0] / z + rig.cx
        v = rig.focal_px * cam[:, 1] / z + rig.cy
    return np.stack([u, v], axis=1)


_MIPS: Dict[int, List[np.ndarray]] = {}


def _mips(tex: np.ndarray) -> List[np.ndarray]:
    """A mip pyramid of a texture (each level half the size, box-filtered), cached per array."""
    key = id(tex)
    if key not in _MIPS or _MIPS[key][0] is not tex:
        levels = [tex]
        while min(levels[-1].shape[:2]) > 4:
            a = levels[-1]
            h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2
            levels.append(a[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)).astype(np.float32))
        if len(_MIPS) > 256:
            _MIPS.clear()
        _MIPS[key] = levels
    return _MIPS[key]


def _sample_mip(tex: np.ndarray, s: np.ndarray, t: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Texture lookup with the mip level of each sample's footprint (in repeats per pixel), so that
    a far or slanted surface shows its texture's average instead of aliasing: the two views and
    successive frames then see the same radiance on the same surface point."""
    levels = _mips(tex)
    lod = np.log2(np.maximum(footprint * tex.shape[1], 1.0))
    lvl = np.clip(np.round(lod).astype(np.int64), 0, len(levels) - 1)
    out = np.empty((len(s), tex.shape[2]), np.float64)
    for k in np.unique(lvl):
        sel = lvl == k
        out[sel] = _sample(levels[k], s[sel], t[sel])
    return out


def _sample(tex: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bilinear, wrapped texture lookup at texture coordinates (s, t) in repeats."""
    h, w = tex.shape[:2]
    x = (s % 1.0) * w - 0.5
    y = (t % 1.0) * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0, x1, y1 = x0 % w, y0 % h, (x0 + 1) % w, (y0 + 1) % h
    return (tex[y0, x0] * (1 - fx) + tex[y0, x1] * fx) * (1 - fy) + (tex[y1, x0] * (1 - fx) + tex[y1, x1] * fx) * fy


def _ground_albedo(scene: Scene, p: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
    """Asphalt with lane marks on the road, a textured pavement beyond it."""
    x, z = p[:, 0], p[:, 2]
    tex = scene.textures[scene.ground_texture]
    alb = _sample_mip(tex, x / 3.0, z / 3.0, footprint_m / 3.0) * 0.35 + 0.03
    half = scene.road_half_width
    side = np.abs(x) > half
    alb[side] = _sample_mip(
        scene.textures[(scene.ground_texture + 1) % len(scene.textures)],
        x[side] / 2.0,
        z[side] / 2.0,
        footprint_m[side] / 2.0,
    )
    centre = (np.abs(x) < 0.08) & ((z % 6.0) < 3.0)
    edge = np.abs(np.abs(x) - (half - 0.2)) < 0.08
    alb[centre | edge] = 0.8
    return alb


def _face_uv(p: np.ndarray, lo: np.ndarray, face: np.ndarray, scale: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    axis = face // 2
    rel = p - lo
    # The two axes spanning each face (x-faces: z, y; y-faces: x, z; z-faces: x, y).
    a = np.choose(axis, [2, 0, 0])
    b = np.choose(axis, [1, 2, 1])
    idx = np.arange(len(p))
    return rel[idx, a] / scale, rel[idx, b] / scale


def render_view(
    scene: Scene,
    rig: Rig,
    pose: Pose,
    frame: int,
    offset_x: float = 0.0,
    shadows: bool = True,
    ego_pose: Optional[Pose] = None,
) -> Dict[str, np.ndarray]:
    """One view (``offset_x`` = 0 left, = baseline right) at ``frame``: radiance (H, W, 3) float32,
    depth z (H, W) [m, inf for sky], hit ids, world points and the object each pixel sees."""
    r = pose.rotation()
    centre = np.asarray(pose.position, np.float64) + r @ np.array([offset_x, 0.0, 0.0])
    rays_cam = _pixel_rays(rig).reshape(-1, 3)
    dirs = rays_cam @ r.T  # camera -> world
    boxes = scene.boxes_at(frame)
    t, ids, face = _native.cast_first(
        centre[None].astype(np.float32), dirs.astype(np.float32), boxes, float(scene.ground_y), 1e-4
    )
    t = t.astype(np.float64)
    miss = ids < 0
    n_boxes = len(scene.boxes)
    pts = centre + t[:, None] * dirs
    pts[miss] = dirs[miss]  # directions for the sky
    # Normals from the face code: axis * 2 + (normal > 0).
    normal = np.zeros_like(pts)
    hit = ~miss
    ax = (face // 2).astype(np.int64)
    sign = np.where(face % 2 == 1, 1.0, -1.0)
    normal[hit, ax[hit]] = sign[hit]

    rad = np.zeros_like(pts)
    albedo = np.zeros_like(pts)
    emission = np.zeros_like(pts)
    gloss = np.zeros(len(pts))
    shade = np.ones(len(pts))
    # A pixel's footprint on the surface [m]: distance / focal length, stretched by the slant.
    dist = t * np.linalg.norm(dirs, axis=1)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    slant = np.maximum(np.abs((normal * unit).sum(axis=1)), 0.05)
    footprint = dist / rig.focal_px / slant
    ground = ids == n_boxes
    if ground.any():
        albedo[ground] = _ground_albedo(scene, pts[ground], footprint[ground])
    for k, b in enumerate(scene.boxes):
        sel = ids == k
        if not sel.any():
            continue
        lo = boxes[k, :3].astype(np.float64)
        s, tt = _face_uv(pts[sel], lo, face[sel].astype(np.int64), b.tex_scale_m)
        alb = _sample_mip(scene.textures[b.texture % len(scene.textures)], s, tt, footprint[sel] / b.tex_scale_m)
        albedo[sel] = alb
        em = np.asarray(b.emission, np.float64)
        if b.kind == "building":
            # Dark texels of a facade are window openings onto dim interiors: they get a twentieth of
            # the light outside (and glow with the interior's lamps at night).
            dark = alb.mean(axis=1) < 0.07
            shade[np.nonzero(sel)[0][dark]] = 0.05
            if b.window_emission > 0:
                em = em + b.window_emission * dark[:, None] * np.array([1.0, 0.85, 0.6])
        emission[sel] = em
        gloss[sel] = b.gloss

    sky = scene.sky
    sun_dir = np.asarray(sky.sun_dir, np.float64)
    sun_dir = sun_dir / np.linalg.norm(sun_dir)
    # Direct sun with hard shadows (shadow rays from a point lifted off its surface).
    lit = np.clip(normal @ sun_dir, 0.0, None) * hit
    if shadows and np.any(np.asarray(sky.sun) > 0) and lit.any():
        cand = np.nonzero(lit > 0)[0]
        o = (pts[cand] + 1e-3 * normal[cand]).astype(np.float32)
        d = np.broadcast_to(sun_dir.astype(np.float32), o.shape).copy()
        blocked = _native.cast_any(o, d, np.full(len(cand), np.inf, np.float32), boxes, 1e-4)
        lit[cand[blocked]] = 0.0
    irr = lit[:, None] * np.asarray(sky.sun)
    # Sky ambient: more on up-facing surfaces (-y is up), blocked inside shelters.
    amb = (0.6 + 0.4 * np.clip(-normal[:, 1], 0.0, 1.0))[:, None] * np.asarray(sky.ambient)
    for lo_s, hi_s, factor in scene.shelters:
        inside = hit & np.all((pts >= np.asarray(lo_s) - 1e-3) & (pts <= np.asarray(hi_s) + 1e-3), axis=1)
        amb[inside] *= factor
    irr = irr + amb * hit[:, None]
    # Lamps and headlights (cosine law, inverse square, spot cones).
    ego = ego_pose or pose
    for light in scene.lights:
        lp = np.asarray(light.position, np.float64)
        ldir_spot = None if light.direction is None else np.asarray(light.direction, np.float64)
        if light.attached_to is not None:
            lp = lp + frame * np.asarray(scene.boxes[light.attached_to].velocity)
        if light.ego:
            er = ego.rotation()
            lp = np.asarray(ego.position) + er @ lp
            ldir_spot = None if ldir_spot is None else er @ ldir_spot
        vec = lp - pts
        dist2 = np.maximum((vec**2).sum(axis=1), 0.05)
        ldir = vec / np.sqrt(dist2)[:, None]
        cosn = np.clip((normal * ldir).sum(axis=1), 0.0, None) * hit
        if ldir_spot is not None:
            sd = ldir_spot / np.linalg.norm(ldir_spot)
            cs = (-ldir) @ sd
            cosn *= np.clip((cs - light.cos_cutoff) / max(1e-6, 1 - light.cos_cutoff), 0.0, 1.0) ** 2
        irr += (cosn / dist2)[:, None] * np.asarray(light.intensity)
    rad = albedo / math.pi * irr * shade[:, None] + emission
    # Specular glints of the sun (Blinn-Phong) on glossy boxes.
    if np.any(gloss > 0):
        view = -dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        hv = view + sun_dir
        hv /= np.linalg.norm(hv, axis=1, keepdims=True)
        spec = gloss * np.clip((normal * hv).sum(axis=1), 0.0, None) ** 300 * (lit > 0)
        rad += spec[:, None] * np.asarray(sky.sun) * 40.0
    # Sky: a gradient, the sun disk and its glow.
    if miss.any():
        dn = dirs[miss] / np.linalg.norm(dirs[miss], axis=1, keepdims=True)
        elev = np.clip(-dn[:, 1], 0.0, 1.0)[:, None]
        col = np.asarray(sky.horizon) * (1 - elev) + np.asarray(sky.zenith) * elev
        ang = np.arccos(np.clip(dn @ sun_dir, -1.0, 1.0))[:, None]
        col = col + np.asarray(sky.disk) * (ang < sky.disk_rad) + np.asarray(sky.disk) * 2e-3 * np.exp(-ang / 0.06)
        rad[miss] = col
    # The camera-frame rays have z = 1, so the distance along them is the depth z.
    z = np.where(hit, t, np.inf)
    h, w = rig.height, rig.width
    return {
        "radiance": rad.reshape(h, w, 3).astype(np.float32),
        "depth": z.reshape(h, w),
        "ids": ids,
        "points": pts,
        "dirs": dirs,
        "miss": miss,
        "centre": centre,
    }


def _visible_from(scene: Scene, frame: int, view: Dict, other_centre: np.ndarray) -> np.ndarray:
    """Whether the point each pixel of ``view`` sees is unoccluded from ``other_centre``."""
    boxes = scene.boxes_at(frame)
    pts, miss = view["points"], view["miss"]
    seg = np.where(miss[:, None], pts, pts - other_centre)
    tmax = np.where(miss, np.inf, 1.0 - 1e-4)
    # The ground plane occludes nothing: cameras are above it and every point is on or above it.
    blocked = _native.cast_any(
        other_centre[None].astype(np.float32), seg.astype(np.float32), tmax.astype(np.float32), boxes, 1e-4
    )
    return ~blocked


def _flow(scene: Scene, rig: Rig, view: Dict, pose_next: Pose, offset_x: float, frame: int) -> np.ndarray:
    """Optical flow (H, W, 2) from this frame to the next of the same camera: where the point each
    pixel sees (moving with its object) projects one frame later; and the moved points."""
    pts = view["points"].copy()
    ids, miss = view["ids"], view["miss"]
    for k, b in enumerate(scene.boxes):
        v = np.asarray(b.velocity, np.float64)
        if np.any(v != 0):
            pts[ids == k] += v
    uv_next = _project(rig, pose_next, offset_x, pts, miss)
    v, u = np.mgrid[0 : rig.height, 0 : rig.width]
    uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    return (uv_next - uv).reshape(rig.height, rig.width, 2).astype(np.float32), pts


def render_frame(
    scene: Scene, rig: Rig, pose: Pose, pose_next: Pose, frame: int, shadows: bool = True
) -> Dict[str, np.ndarray]:
    """Both views of one frame with their ground truth: radiance, disparity (px, f B / z; 0 for the
    sky), depth (m), occlusion (True where the other camera cannot see the point) and flow to the next
    frame."""
    out = {}
    views = {}
    for name, off in (("left", 0.0), ("right", rig.baseline_m)):
        views[name] = render_view(scene, rig, pose, frame, off, shadows, ego_pose=pose)
    for name, other in (("left", "right"), ("right", "left")):
        vw = views[name]
        depth = vw["depth"]
        with np.errstate(divide="ignore"):
            disp = np.where(np.isfinite(depth), rig.focal_px * rig.baseline_m / depth, 0.0)
        vis = _visible_from(scene, frame, vw, views[other]["centre"])
        # A point that projects outside the other image is occluded too.
        u = np.arange(rig.width)[None, :].repeat(rig.height, 0).ravel()
        u_other = u - disp.ravel() if name == "left" else u + disp.ravel()
        vis &= (u_other > -0.5) & (u_other < rig.width - 0.5)
        out[f"radiance_{name}"] = vw["radiance"]
        out[f"depth_{name}"] = depth.astype(np.float32)
        out[f"disparity_{name}"] = disp.astype(np.float32)
        out[f"occlusion_{name}"] = (~vis).reshape(rig.height, rig.width)
        off = 0.0 if name == "left" else rig.baseline_m
        flow, moved = _flow(scene, rig, vw, pose_next, off, frame)
        out[f"flow_{name}"] = flow
        # Where the point is hidden (or out of view) one frame later, the flow has no match to warp.
        nxt = {"points": moved, "miss": vw["miss"]}
        r = pose_next.rotation()
        centre_next = np.asarray(pose_next.position, np.float64) + r @ np.array([off, 0.0, 0.0])
        seen = _visible_from(scene, frame + 1, nxt, centre_next)
        fu = u + flow[..., 0].ravel()
        fv = np.arange(rig.height)[:, None].repeat(rig.width, 1).ravel() + flow[..., 1].ravel()
        seen &= (fu > -0.5) & (fu < rig.width - 0.5) & (fv > -0.5) & (fv < rig.height - 0.5)
        out[f"flow_occlusion_{name}"] = (~seen).reshape(rig.height, rig.width)
    return out
