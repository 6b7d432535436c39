"""A FlyingThings-style training world (after SceneFlow, Mayer et al. 2016), lit over 10-20 stops.

Each scene is a textured room (back wall, floor, ceiling and side walls far away) in front of which
8-30 objects float at random poses and depths: rotated boxes, spheres, cylinders and tori, scaled on
each axis (slabs, rods, ellipsoids, flat rings; a quarter of them thin), so that depth has to be
matched on slanted and curved surfaces rather than read from outlines. Textures are procedural
and photographic (``textures.bank``), mapped in each object's own frame, so a surface point carries
its texture in both views and both frames. Light: a dim ambient, one to four spot or point lights
with hard shadows, a bright window on a wall, emissive objects; the intensities are drawn so that
the scene spans 10-20 stops and no single 8-bit exposure keeps texture everywhere.

A scene has two frames (the rig and every object move rigidly between them), rendered with exact
ground truth as ``render.render_frame`` gives for the driving videos: disparity, depth, occlusion,
the flow of each camera to the next frame and its occlusion. Geometry runs in the Rust core
(``_native.cast_prims_first`` / ``cast_prims_any``: a bounding volume hierarchy over the primitives);
shading is numpy. Every scene follows from its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _native
from ..errors import InvalidValueError
from . import textures
from .render import _sample_mip

__all__ = [
    "Thing",
    "Light",
    "ThingsScene",
    "sample_scene",
    "render_scene",
    "things_video",
    "SHAPES",
    "VERSION",
    "LIGHTINGS",
]

# Bumped when a seed's scene or its rendering changes, so that finished scenes are rendered again.
VERSION = 1
# ``sample_scene``'s lightings: the factor on the lights' levels above the ambient, in stops.
LIGHTINGS = {"hdr": 1.0, "moderate": 0.35}

SHAPES = {"box": 0, "sphere": 1, "cylinder": 2, "torus": 3}

# The largest radiance stored (float16's largest finite value).
RADIANCE_MAX = 65504.0


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about ``axis`` by ``angle`` (rad)."""
    a = np.asarray(axis, np.float64)
    n = np.linalg.norm(a)
    if n == 0 or angle == 0:
        return np.eye(3)
    x, y, z = a / n
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


@dataclass
class Thing:
    """One object: a unit ``shape`` scaled by ``scale`` (half sizes, m), rotated by ``rotation``
    (local -> world) and placed at ``centre``; its motion to the next frame is ``spin`` (a rotation
    about its centre) and ``shift`` (m). ``minor`` is a torus's tube radius (of a unit major radius).
    Albedo from texture ``texture`` of the scene's bank, ``tex_scale`` metres per repeat;
    ``emission`` radiance is added (lamps, screens)."""

    shape: str
    centre: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    texture: int = 0
    tex_scale: float = 1.0
    minor: float = 0.3
    emission: Sequence[float] = (0.0, 0.0, 0.0)
    spin: np.ndarray = field(default_factory=lambda: np.eye(3))
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def at(self, frame: int) -> Tuple[np.ndarray, np.ndarray]:
        """(rotation, centre) at ``frame`` (0 or 1)."""
        if frame == 0:
            return self.rotation, self.centre
        return self.spin @ self.rotation, self.centre + self.shift

    def to_local(self, frame: int) -> np.ndarray:
        """The 3x4 world -> local map at ``frame``: local = S^-1 R^T (world - c)."""
        r, c = self.at(frame)
        a = (r.T) / self.scale[:, None]
        return np.concatenate([a, -(a @ c)[:, None]], axis=1)


@dataclass
class Light:
    """A point light of ``intensity`` (radiance x m^2 per channel) at ``position``; a spot when
    ``direction`` is given (smooth falloff to ``cos_cutoff``). Casts hard shadows."""

    position: np.ndarray
    intensity: np.ndarray
    direction: Optional[np.ndarray] = None
    cos_cutoff: float = 0.8


@dataclass
class ThingsScene:
    """A scene: its objects (the room's walls among them, ``static`` ones do not move), lights,
    ambient irradiance, texture bank, and the rig: focal length, baseline, and the left camera's
    pose per frame (rotation camera -> world, centre)."""

    things: List[Thing]
    lights: List[Light]
    ambient: np.ndarray
    textures: List[np.ndarray]
    width: int
    height: int
    focal_px: float
    baseline_m: float
    poses: Tuple[Tuple[np.ndarray, np.ndarray], Tuple[np.ndarray, np.ndarray]]
    info: Dict = field(default_factory=dict)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    def arrays(self, frame: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(kinds, xforms, params) for the ray caster at ``frame``."""
        kinds = np.array([SHAPES[t.shape] for t in self.things], np.uint8)
        xf = np.stack([t.to_local(frame) for t in self.things]).astype(np.float32)
        params = np.array([t.minor if t.shape == "torus" else 0.0 for t in self.things], np.float32)
        return kinds, xf, params


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def sample_scene(seed: int, size: Tuple[int, int] = (448, 320), lighting: str = "hdr") -> ThingsScene:
    """The scene of ``seed`` at ``size`` = (width, height). ``lighting``: "hdr" (10-20 stops) or
    "moderate": the same scene (geometry, textures, motion, the lights' places) with every light's,
    the window's and the emitters' level above the ambient in stops times 0.35 (a scene of about 4-8
    stops, mostly kept by one 8-bit exposure: the single-exposure pretraining's world)."""
    w, h = int(size[0]), int(size[1])
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InvalidValueError(f"size: expected (width, height) of 16..8192 pixels each, got {tuple(size)}")
    if lighting not in LIGHTINGS:
        raise InvalidValueError(f"lighting: expected one of {list(LIGHTINGS)}, got {lighting!r}")
    k = LIGHTINGS[lighting]
    rng = np.random.default_rng([int(seed), 27])
    hfov = math.radians(rng.uniform(45.0, 70.0))
    f = (w / 2.0) / math.tan(hfov / 2.0)
    baseline = 1.0
    # Disparities of real close-range scenes: up to 10-25 % of the width (Middlebury: 18 %).
    d_max = rng.uniform(0.10, 0.25) * w
    d_min = max(1.0, rng.uniform(0.005, 0.03) * w)
    bank = textures.bank(int(rng.integers(1 << 31)), per_kind=2)
    n_tex = len(bank)
    things: List[Thing] = []
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0

    # The room: a box around the rig whose far wall sits at the smallest disparity.
    z_back = f * baseline / d_min
    half_w = z_back * math.tan(hfov / 2.0) * rng.uniform(1.1, 1.6)
    half_h = half_w * h / w * rng.uniform(1.0, 1.4)
    room_c = np.array([rng.uniform(-0.1, 0.1) * half_w, rng.uniform(-0.1, 0.1) * half_h, 0.0])
    yaw = rng.normal(0.0, 0.15)
    things.append(
        Thing(
            "box",
            room_c,
            _rotation(np.array([0.0, 1.0, 0.0]), yaw),
            np.array([half_w, half_h, z_back]),
            texture=int(rng.integers(n_tex)),
            tex_scale=z_back * rng.uniform(0.08, 0.3),
        )
    )
    # A bright window on the back wall: an emissive slab just in front of it.
    window = rng.random() < 0.7
    if window:
        wz = z_back * 0.995
        things.append(
            Thing(
                "box",
                np.array([rng.uniform(-0.6, 0.6) * half_w, rng.uniform(-0.6, 0.3) * half_h, wz]),
                np.eye(3),
                np.array([rng.uniform(0.1, 0.35) * half_w, rng.uniform(0.1, 0.35) * half_h, z_back * 0.002]),
                texture=int(rng.integers(n_tex)),
                tex_scale=z_back * 0.2,
                emission=tuple(2.0 ** (k * rng.uniform(6.0, 11.0)) * rng.uniform(0.8, 1.0, 3)),
            )
        )
    n = int(rng.integers(8, 31))
    for _ in range(n):
        d = rng.uniform(d_min * 1.5, d_max)
        z = f * baseline / d
        u, v = rng.uniform(-0.1 * w, 1.1 * w), rng.uniform(-0.1 * h, 1.1 * h)
        c = np.array([(u - cx) / f * z, (v - cy) / f * z, z])
        # Screen size 4-35 % of the width, thin on one or two axes for a quarter of them.
        s = z * rng.uniform(0.04, 0.35) * (w / f) / 2.0
        scale = s * rng.uniform(0.4, 1.0, 3)
        if rng.random() < 0.25:
            thin = rng.permutation(3)[: int(rng.integers(1, 3))]
            scale[thin] *= rng.uniform(0.04, 0.15, len(thin))
        # Keep an object's depth extent inside the room and in front of the cameras.
        scale = np.minimum(scale, 0.45 * z)
        shape = str(rng.choice(["box", "sphere", "cylinder", "torus"], p=[0.4, 0.2, 0.25, 0.15]))
        rot = _rotation(rng.normal(size=3), rng.uniform(0, math.pi))
        emission = (0.0, 0.0, 0.0)
        if rng.random() < 0.08:
            emission = tuple(2.0 ** (k * rng.uniform(3.0, 9.0)) * rng.uniform(0.6, 1.0, 3))
        spin = _rotation(rng.normal(size=3), math.radians(rng.normal(0.0, 4.0)))
        shift = rng.normal(0.0, 0.04, 3) * np.linalg.norm(scale) + np.array([0.0, 0.0, rng.normal(0.0, 0.01 * z)])
        things.append(
            Thing(
                shape,
                c,
                rot,
                scale,
                texture=int(rng.integers(n_tex)),
                tex_scale=float(np.max(scale)) * rng.uniform(0.3, 2.0),
                minor=float(rng.uniform(0.15, 0.5)),
                emission=emission,
                spin=spin,
                shift=shift,
            )
        )
    # Light over 10-20 stops: a dim ambient and strong, shadowing lights.
    ambient = np.full(3, 1.0) * rng.uniform(0.8, 1.0, 3)
    lights = []
    for _ in range(int(rng.integers(1, 5))):
        zl = rng.uniform(0.05, 0.7) * z_back
        pos = np.array([rng.uniform(-0.8, 0.8) * half_w, rng.uniform(-0.95, 0.2) * half_h, zl])
        # Irradiance at the scene's middle distance 2^U(5, 13) times the ambient's.
        stops = k * rng.uniform(5.0, 13.0)
        inten = (2.0**stops) * (0.5 * z_back) ** 2 * rng.uniform(0.7, 1.0, 3)
        direction, cut = None, 0.0
        if rng.random() < 0.6:
            target = np.array([rng.uniform(-0.5, 0.5) * half_w, rng.uniform(-0.5, 0.5) * half_h, z_back * 0.6])
            direction = _unit(target - pos)
            cut = math.cos(math.radians(rng.uniform(10.0, 35.0)))
        lights.append(Light(pos, inten, direction, cut))
    # The rig moves a little between the frames (and turns).
    r0 = np.eye(3)
    r1 = _rotation(rng.normal(size=3), math.radians(abs(rng.normal(0.0, 1.0))))
    c0 = np.zeros(3)
    c1 = rng.normal(0.0, 0.01, 3) * z_back
    info = {
        "n_objects": n,
        "window": bool(window),
        "lights": len(lights),
        "d_max": round(d_max, 2),
        "lighting": lighting,
    }
    return ThingsScene(things, lights, ambient, bank, w, h, f, baseline, ((r0, c0), (r1, c1)), info)


def _local_normal(shape: np.ndarray, part: np.ndarray, pl: np.ndarray, minor: np.ndarray) -> np.ndarray:
    """Normals in the unit shapes' frames at local points ``pl``."""
    n = np.zeros_like(pl)
    box = shape == 0
    if box.any():
        ax = (part[box] // 2).astype(np.int64)
        n[np.nonzero(box)[0], ax] = np.where(part[box] % 2 == 1, 1.0, -1.0)
    sph = shape == 1
    n[sph] = pl[sph]
    cyl = shape == 2
    side = cyl & (part == 0)
    n[side, 0], n[side, 2] = pl[side, 0], pl[side, 2]
    cap = cyl & (part > 0)
    n[cap, 1] = np.where(part[cap] == 1, 1.0, -1.0)
    tor = shape == 3
    if tor.any():
        q = pl[tor]
        ring = _unit(np.stack([q[:, 0], np.zeros(len(q)), q[:, 2]], axis=1))
        n[tor] = q - ring
    return n


def _texture_uv(pl: np.ndarray, n_local: np.ndarray, scale: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Tri-planar coordinates (m) in the object's frame: the two metric axes across the dominant
    axis of the local normal, so each point's texture moves with its object."""
    m = pl * scale
    ax = np.argmax(np.abs(n_local * scale), axis=1)
    a = np.choose(ax, [2, 0, 0])
    b = np.choose(ax, [1, 2, 1])
    idx = np.arange(len(pl))
    return m[idx, a], m[idx, b]


def _camera(scene: ThingsScene, frame: int, offset_x: float) -> Tuple[np.ndarray, np.ndarray]:
    r, c = scene.poses[frame]
    return r, c + r @ np.array([offset_x, 0.0, 0.0])


def _rays(scene: ThingsScene) -> np.ndarray:
    v, u = np.mgrid[0 : scene.height, 0 : scene.width].astype(np.float64)
    return np.stack([(u - scene.cx) / scene.focal_px, (v - scene.cy) / scene.focal_px, np.ones_like(u)], 2).reshape(
        -1, 3
    )


def _view(scene: ThingsScene, frame: int, offset_x: float) -> Dict[str, np.ndarray]:
    """Radiance, depth and hit record of one camera at ``frame``."""
    r, centre = _camera(scene, frame, offset_x)
    kinds, xf, params = scene.arrays(frame)
    dirs = _rays(scene) @ r.T
    t, ids, part = _native.cast_prims_first(
        kinds, xf, params, centre[None].astype(np.float32), dirs.astype(np.float32), 1e-4
    )
    if (ids < 0).any():  # the room encloses the rig: every ray must hit something
        raise RuntimeError(f"things: {int((ids < 0).sum())} rays left the room (scene {scene.info})")
    t = t.astype(np.float64)
    pts = centre + t[:, None] * dirs
    a = xf[ids].astype(np.float64)
    pl = np.einsum("nij,nj->ni", a[:, :, :3], pts) + a[:, :, 3]
    shape = kinds[ids]
    nl = _local_normal(shape, part, pl, params[ids])
    # World normal: A^T n (the inverse transpose of local -> world), facing the camera.
    normal = _unit(np.einsum("nji,nj->ni", a[:, :, :3], nl))
    unit = _unit(dirs)
    facing = (normal * unit).sum(1)
    normal[facing > 0] *= -1
    # Albedo from each object's texture, with the pixel's footprint for the mip level.
    dist = t * np.linalg.norm(dirs, axis=1)
    slant = np.maximum(np.abs((normal * unit).sum(1)), 0.05)
    footprint = dist / scene.focal_px / slant
    albedo = np.zeros_like(pts)
    emission = np.zeros_like(pts)
    for k, th in enumerate(scene.things):
        sel = ids == k
        if not sel.any():
            continue
        s, tt = _texture_uv(pl[sel], nl[sel], th.scale)
        tex = scene.textures[th.texture % len(scene.textures)]
        albedo[sel] = _sample_mip(tex, s / th.tex_scale, tt / th.tex_scale, footprint[sel] / th.tex_scale)
        emission[sel] = np.asarray(th.emission, np.float64)
    irr = np.broadcast_to(scene.ambient, pts.shape).copy()
    lift = pts + 1e-4 * dist[:, None] * normal
    for light in scene.lights:
        vec = light.position - lift
        d2 = np.maximum((vec**2).sum(1), 1e-6)
        ldir = vec / np.sqrt(d2)[:, None]
        cosn = np.clip((normal * ldir).sum(1), 0.0, None)
        if light.direction is not None:
            cs = (-ldir) @ light.direction
            cosn *= np.clip((cs - light.cos_cutoff) / max(1e-6, 1.0 - light.cos_cutoff), 0.0, 1.0) ** 2
        lit = np.nonzero(cosn > 0)[0]
        if len(lit):
            blocked = _native.cast_prims_any(
                kinds,
                xf,
                params,
                lift[lit].astype(np.float32),
                vec[lit].astype(np.float32),
                np.full(len(lit), 1.0 - 1e-4, np.float32),
                1e-4,
            )
            cosn[lit[blocked]] = 0.0
        irr += (cosn / d2)[:, None] * light.intensity
    # Bounded by float16's largest value, the dataset's storage (a surface next to a lamp would
    # otherwise be stored as inf): still far above what any exposure of the scene leaves unclipped.
    rad = np.minimum(albedo / math.pi * irr + emission, RADIANCE_MAX)
    # The camera-frame rays have z = 1: t is the depth.
    return {"radiance": rad, "depth": t, "ids": ids, "points": pts, "centre": centre}


def _visible(scene: ThingsScene, frame: int, pts: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Whether each world point is seen, unoccluded, from the camera centre ``centre`` at ``frame``."""
    kinds, xf, params = scene.arrays(frame)
    seg = pts - centre
    blocked = _native.cast_prims_any(
        kinds,
        xf,
        params,
        centre[None].astype(np.float32),
        seg.astype(np.float32),
        np.full(len(pts), 1.0 - 1e-4, np.float32),
        1e-4,
    )
    return ~blocked


def _project(scene: ThingsScene, frame: int, offset_x: float, pts: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) of world points in a camera at ``frame``, and their depth."""
    r, c = _camera(scene, frame, offset_x)
    cam = (pts - c) @ r
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([scene.focal_px * cam[:, 0] / z + scene.cx, scene.focal_px * cam[:, 1] / z + scene.cy], 1)
    return uv, z


def render_scene(scene: ThingsScene, frame: int = 0) -> Dict[str, np.ndarray]:
    """Both views of ``frame`` (0 or 1) with ground truth, as ``render.render_frame`` names them:
    radiance, disparity (f B / z), depth, occlusion, flow to frame 1 and its occlusion (for frame
    1: no flow, occlusion all True)."""
    h, w = scene.height, scene.width
    views = {"left": _view(scene, frame, 0.0), "right": _view(scene, frame, scene.baseline_m)}
    u = np.tile(np.arange(w), h).astype(np.float64)
    vv = np.repeat(np.arange(h), w).astype(np.float64)
    out: Dict[str, np.ndarray] = {}
    for name, other, off in (("left", "right", 0.0), ("right", "left", scene.baseline_m)):
        vw = views[name]
        disp = scene.focal_px * scene.baseline_m / vw["depth"]
        vis = _visible(scene, frame, vw["points"], views[other]["centre"])
        u_other = u - disp if name == "left" else u + disp
        vis &= (u_other > -0.5) & (u_other < w - 0.5)
        out[f"radiance_{name}"] = vw["radiance"].reshape(h, w, 3).astype(np.float32)
        out[f"depth_{name}"] = vw["depth"].reshape(h, w).astype(np.float32)
        out[f"disparity_{name}"] = disp.reshape(h, w).astype(np.float32)
        out[f"occlusion_{name}"] = (~vis).reshape(h, w)
        if frame == 0:
            # Each point moves with its object: local coordinates at frame 0, world at frame 1.
            ids = vw["ids"]
            moved = vw["points"].copy()
            for k, th in enumerate(scene.things):
                sel = ids == k
                if not sel.any():
                    continue
                r0, c0 = th.at(0)
                r1, c1 = th.at(1)
                moved[sel] = (moved[sel] - c0) @ r0 @ r1.T + c1
            uv1, z1 = _project(scene, 1, off, moved)
            flow = uv1 - np.stack([u, vv], 1)
            _, centre1 = _camera(scene, 1, off)
            seen = _visible(scene, 1, moved, centre1) & (z1 > 0)
            seen &= (uv1[:, 0] > -0.5) & (uv1[:, 0] < w - 0.5) & (uv1[:, 1] > -0.5) & (uv1[:, 1] < h - 0.5)
            out[f"flow_{name}"] = flow.reshape(h, w, 2).astype(np.float32)
            out[f"flow_occlusion_{name}"] = (~seen).reshape(h, w)
        else:
            out[f"flow_{name}"] = np.zeros((h, w, 2), np.float32)
            out[f"flow_occlusion_{name}"] = np.ones((h, w), bool)
    return out


def things_video(seed: int, size: Tuple[int, int] = (448, 320), name: str = "", lighting: str = "hdr"):
    """The two-frame stereo 'video' of scene ``seed`` (a ``dataset.Video``, ready for training);
    ``lighting`` as in ``sample_scene``."""
    from .dataset import Calib, Video
    from .videogen import dynamic_range_db, frame_of

    scene = sample_scene(seed, size, lighting)
    calib = Calib(scene.width, scene.height, scene.focal_px, scene.baseline_m, scene.cx, scene.cy)
    frames = [frame_of(render_scene(scene, fr), calib, fr) for fr in (0, 1)]
    labels = {
        "name": name,
        "seed": int(seed),
        "source": "things",
        **scene.info,
        "dr_db": [round(dynamic_range_db(f.radiance_left), 2) for f in frames],
    }
    return Video(calib, labels, frames=frames)
