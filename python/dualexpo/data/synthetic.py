"""Synthetic HDR stereo videos: driving scenes (a street of buildings, cars, lamps, tunnels) at
night, day and dusk, with lighting events that change the scene's dynamic range within a video.

A video is fully determined by its seed. The mix follows the paper's CARLA data: about 50% night,
30% day, 20% dusk. Events (labelled per video with the frame they happen at):

* ``tunnel_entry`` / ``tunnel_exit`` (day, dusk): the sun and most of the sky's light are blocked
  inside; the portal frames a bright outside;
* ``oncoming_headlights`` (night, dusk): cars in the other lane with headlights (spot lights and
  emissive lamps) approach and pass;
* ``street_lamps`` (night): lamps on poles light pools of the road;
* ``low_sun`` (dusk): the sun disk near the horizon ahead, in view;
* ``glints`` (day): glossy cars reflect the sun.

Street furniture (``furniture=True``, the default since generator version 3): bollards, bins,
pedestrians, sign posts, hedges and kiosks along both kerbs (|x| = 3.3-5.6 m, the ego lane at x = 1.8),
in front of the facades, so that the dark stretches between lamp pools, the shadows and the tunnels hold depth
structure of their own (edges that only an exposure which lifts them out of the noise shows). Before,
a black region was a facade or the road, whose depth follows from its outline, and no exposure could
change a depth map much (``experiments/exposure_sensitivity.py``). The furniture is drawn from a random
stream of its own, so the rest of a seed's scene is unchanged by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from . import textures
from .render import Box, PointLight, Pose, Rig, Scene, Sky

__all__ = ["VideoSpec", "sample_spec", "build_scene", "ego_pose", "street_furniture", "TIMES"]

TIMES = (("night", 0.5), ("day", 0.3), ("dusk", 0.2))


@dataclass(frozen=True)
class VideoSpec:
    """Everything random about one video, drawn from its seed."""

    seed: int
    frames: int
    time_of_day: str
    speed_m_per_frame: float
    yaw_rate: float
    events: Tuple[Tuple[str, int], ...]


def sample_spec(seed: int, frames: int, fps: float = 10.0) -> VideoSpec:
    rng = np.random.default_rng([seed, 7])
    r = rng.random()
    tod = "night" if r < 0.5 else ("day" if r < 0.8 else "dusk")
    speed = float(rng.uniform(4.0, 12.0)) / fps
    yaw_rate = float(rng.normal(0.0, 0.002))
    mid = max(1, frames // 2)
    events: List[Tuple[str, int]] = []
    if tod in ("day", "dusk") and rng.random() < 0.6:
        events.append(
            (
                ("tunnel_entry", "tunnel_exit")[int(rng.integers(2))],
                int(rng.integers(max(1, frames // 4), max(2, 3 * frames // 4))),
            )
        )
    if tod in ("night", "dusk"):
        events.append(("oncoming_headlights", int(rng.integers(0, mid + 1))))
    if tod == "night":
        events.append(("street_lamps", 0))
    if tod == "dusk":
        events.append(("low_sun", 0))
    if tod == "day" and rng.random() < 0.7:
        events.append(("glints", 0))
    return VideoSpec(seed, frames, tod, speed, yaw_rate, tuple(events))


def ego_pose(spec: VideoSpec, frame: int) -> Pose:
    yaw = spec.yaw_rate * frame
    # Integrate the heading so a small yaw rate bends the path gently.
    z = spec.speed_m_per_frame * frame
    x = -0.5 * spec.speed_m_per_frame * spec.yaw_rate * frame**2 + 1.8  # right-hand lane
    return Pose((x, 0.0, z), yaw)


def _sky(tod: str, rng: np.random.Generator) -> Sky:
    if tod == "day":
        el, az = math.radians(rng.uniform(25, 65)), rng.uniform(-math.pi, math.pi)
        sun = np.array([30.0, 29.0, 27.0]) * rng.uniform(0.7, 1.3)
        return Sky(
            sun_dir=(math.cos(el) * math.sin(az), -math.sin(el), math.cos(el) * math.cos(az)),
            sun=tuple(sun),
            ambient=(5.0, 5.5, 6.5),
            horizon=(5.0, 5.5, 6.0),
            zenith=(2.0, 3.0, 6.0),
        )
    if tod == "dusk":
        el, az = math.radians(rng.uniform(2, 8)), rng.uniform(-0.35, 0.35)
        return Sky(
            sun_dir=(math.cos(el) * math.sin(az), -math.sin(el), math.cos(el) * math.cos(az)),
            sun=(9.0, 5.0, 2.0),
            ambient=(0.6, 0.45, 0.4),
            horizon=(2.0, 1.0, 0.5),
            zenith=(0.2, 0.25, 0.5),
            disk=(8e3, 5e3, 2e3),
        )
    return Sky(
        sun_dir=(0.0, -1.0, 0.0),
        sun=(0.0, 0.0, 0.0),
        ambient=(0.003, 0.003, 0.004),
        horizon=(0.004, 0.004, 0.006),
        zenith=(0.001, 0.001, 0.002),
        disk=(0.0, 0.0, 0.0),
    )


# Street furniture: (kind, width x, height y, depth z) ranges in metres, and how often each is drawn.
_FURNITURE = (
    ("bollard", (0.15, 0.3), (0.7, 1.1), (0.15, 0.3), 0.25),
    ("bin", (0.5, 0.8), (0.8, 1.2), (0.5, 0.8), 0.15),
    ("pedestrian", (0.4, 0.6), (1.5, 1.9), (0.3, 0.45), 0.25),
    ("sign", (0.06, 0.1), (2.2, 3.0), (0.06, 0.1), 0.15),
    ("hedge", (0.4, 0.8), (0.6, 1.3), (1.5, 4.0), 0.12),
    ("kiosk", (1.0, 1.6), (2.0, 2.6), (1.0, 2.0), 0.08),
)


def street_furniture(spec: VideoSpec, length: float, n_textures: int) -> List[Box]:
    """Objects along both kerbs (|x| = 3.3..5.6 m, one every 1.5-5 m of street), from their own
    random stream ``[seed, 13]``; about a fifth of the pedestrians walk along the street."""
    rng = np.random.default_rng([spec.seed, 13])
    kinds = [k[0] for k in _FURNITURE]
    probs = np.array([k[4] for k in _FURNITURE])
    probs = probs / probs.sum()
    out: List[Box] = []
    ground = 1.5
    for side in (-1.0, 1.0):
        z = float(rng.uniform(2.0, 6.0))
        while z < length:
            k = int(rng.choice(len(kinds), p=probs))
            _, wx, hy, dz, _ = _FURNITURE[k]
            w, h, d = (float(rng.uniform(*r)) for r in (wx, hy, dz))
            x = side * float(rng.uniform(3.3, 5.6))
            lo = [x - w / 2, ground - h, z]
            hi = [x + w / 2, ground, z + d]
            v = 0.0
            if kinds[k] == "pedestrian" and rng.random() < 0.2:
                v = float(rng.uniform(0.8, 1.8)) / 10.0 * (1 if rng.random() < 0.5 else -1)
            tex = int(rng.integers(0, n_textures))
            out.append(
                Box(
                    lo,
                    hi,
                    texture=tex,
                    tex_scale_m=float(rng.uniform(0.5, 2.0)),
                    velocity=(0.0, 0.0, v),
                    gloss=0.05,
                    kind=kinds[k],
                )
            )
            if kinds[k] == "sign":  # the plate on top of the post
                pw = float(rng.uniform(0.5, 0.9))
                out.append(
                    Box(
                        [x - pw / 2, ground - h - pw, z - 0.02],
                        [x + pw / 2, ground - h + 0.05, z + 0.06],
                        texture=int(rng.integers(0, n_textures)),
                        tex_scale_m=0.8,
                        kind="sign",
                    )
                )
            z += d + float(rng.uniform(1.5, 5.0))
    return out


def build_scene(spec: VideoSpec, rig: Rig, furniture: bool = True) -> Scene:
    """The 3D scene of one video (``furniture=False``: the scenes of generator versions 1-2, without
    the street furniture)."""
    rng = np.random.default_rng([spec.seed, 11])
    bank = textures.bank(spec.seed)
    n_proc = len(textures.PROCEDURAL) * 3
    length = spec.speed_m_per_frame * spec.frames + 120.0
    night = spec.time_of_day == "night"
    boxes: List[Box] = []
    lights: List[PointLight] = []
    shelters = []
    events = dict(spec.events)
    # Buildings on both sides, facades at |x| = 6..9 m.
    for side in (-1.0, 1.0):
        z = -10.0
        while z < length:
            depth = float(rng.uniform(6, 20))
            gap = float(rng.uniform(0.0, 6.0))
            x0 = float(rng.uniform(6.0, 9.0))
            height = float(rng.uniform(5, 25))
            w = float(rng.uniform(6, 14))
            lo = [x0, 1.5 - height, z] if side > 0 else [-x0 - w, 1.5 - height, z]
            hi = [x0 + w, 1.5, z + depth] if side > 0 else [-x0, 1.5, z + depth]
            # Facades with windows (lit at night), bricks, or posters from natural images.
            r = rng.random()
            if r < 0.45:
                tex = 4 * 3 + int(rng.integers(3))  # windows
            elif r < 0.75 or len(bank) == n_proc:
                tex = int(rng.integers(0, n_proc))
            else:
                tex = int(rng.integers(n_proc, len(bank)))
            boxes.append(
                Box(
                    lo,
                    hi,
                    texture=tex,
                    tex_scale_m=float(rng.uniform(3, 8)),
                    window_emission=float(rng.uniform(0.3, 3.0)) if night else 0.0,
                    kind="building",
                )
            )
            z += depth + gap
    # Parked and moving cars.
    for _ in range(int(rng.integers(3, 8))):
        lane = float(rng.choice([-5.0, 5.0, 1.8, -1.8]))
        z = float(rng.uniform(8, length - 20))
        w, h, l = 1.8, float(rng.uniform(1.4, 1.9)), float(rng.uniform(3.8, 4.8))
        v = 0.0 if abs(lane) > 4 else (rng.uniform(0.3, 1.0) * spec.speed_m_per_frame * (1 if lane > 0 else -1))
        if lane == 1.8:
            # A slower car in the ego lane stays at least 8 m ahead for the whole video (before, the
            # ego car could drive into it, filling the view with a box 1 m away).
            z = max(z, 8.0 + (spec.speed_m_per_frame - v) * spec.frames)
        boxes.append(
            Box(
                [lane - w / 2, 1.5 - h, z],
                [lane + w / 2, 1.5 - 0.25, z + l],
                texture=int(rng.integers(0, n_proc)),
                tex_scale_m=2.0,
                velocity=(0.0, 0.0, float(v)),
                gloss=0.6 if "glints" in events else 0.05,
                kind="car",
            )
        )
        if night and lane == 1.8:  # tail lights
            for dx in (-0.7, 0.6):
                boxes.append(
                    Box(
                        [lane + dx, 0.6, z - 0.02],
                        [lane + dx + 0.1, 0.7, z],
                        emission=(60.0, 4.0, 3.0),
                        velocity=(0.0, 0.0, float(v)),
                        kind="tail_light",
                    )
                )
    if "oncoming_headlights" in events:
        # Cars in the other lane that pass the ego car around the event frame.
        for j in range(int(rng.integers(1, 4))):
            speed = float(rng.uniform(0.6, 1.4)) * spec.speed_m_per_frame + 0.3
            meet = events["oncoming_headlights"] + 4 * j
            z_meet = spec.speed_m_per_frame * meet
            z0 = z_meet + speed * meet + 6.0
            x = -1.8
            car = len(boxes)
            boxes.append(
                Box(
                    [x - 0.9, -0.1, z0],
                    [x + 0.9, 1.25, z0 + 4.5],
                    texture=int(rng.integers(0, n_proc)),
                    tex_scale_m=2.0,
                    velocity=(0.0, 0.0, -speed),
                    kind="car",
                )
            )
            for dx in (-0.65, 0.45):
                boxes.append(
                    Box(
                        [x + dx, 0.55, z0 - 0.03],
                        [x + dx + 0.2, 0.72, z0],
                        emission=(3000.0, 2900.0, 2600.0),
                        velocity=(0.0, 0.0, -speed),
                        kind="headlight",
                    )
                )
                lights.append(
                    PointLight(
                        (x + dx + 0.1, 0.6, z0 - 0.1),
                        (2500.0, 2400.0, 2200.0),
                        direction=(0.0, 0.08, -1.0),
                        cos_cutoff=0.85,
                        attached_to=car,
                    )
                )
    if "street_lamps" in events:
        for z in np.arange(float(rng.uniform(5, 15)), length, float(rng.uniform(18, 30))):
            for side in (-1.0, 1.0):
                x = side * 5.0
                boxes.append(
                    Box([x - 0.08, -4.0, z - 0.08], [x + 0.08, 1.5, z + 0.08], texture=0, tex_scale_m=1.0, kind="pole")
                )
                boxes.append(
                    Box(
                        [x - 0.3, -4.2, z - 0.2], [x + 0.3, -4.05, z + 0.2], emission=(400.0, 330.0, 200.0), kind="lamp"
                    )
                )
                lights.append(
                    PointLight((x, -3.95, z), (220.0, 180.0, 110.0), direction=(0.0, 1.0, 0.0), cos_cutoff=0.2)
                )
    if night or spec.time_of_day == "dusk":
        # The ego car's headlights.
        for dx in (-0.7, 0.7):
            lights.append(
                PointLight(
                    (dx - 0.0, 0.8, 1.0), (1500.0, 1450.0, 1350.0), direction=(0.0, 0.12, 1.0), cos_cutoff=0.8, ego=True
                )
            )
    for kind in ("tunnel_entry", "tunnel_exit"):
        if kind in events:
            f = events[kind]
            z_cross = spec.speed_m_per_frame * f + 1.0
            if kind == "tunnel_entry":
                z0, z1 = z_cross, z_cross + 400.0
            else:
                z0, z1 = -200.0, z_cross
            # Walls, ceiling and a portal facade above the opening.
            tex = int(rng.integers(0, n_proc))
            boxes.append(Box([-6.0, -4.0, z0], [-5.5, 1.5, z1], texture=tex, tex_scale_m=3.0, kind="tunnel"))
            boxes.append(Box([5.5, -4.0, z0], [6.0, 1.5, z1], texture=tex, tex_scale_m=3.0, kind="tunnel"))
            boxes.append(Box([-6.0, -4.5, z0], [6.0, -4.0, z1], texture=tex, tex_scale_m=3.0, kind="tunnel"))
            boxes.append(Box([-14.0, -12.0, z0 - 1.0], [14.0, -4.0, z0], texture=tex, tex_scale_m=4.0, kind="tunnel"))
            shelters.append(([-5.5, -4.0, z0 + 1.0], [5.5, 1.5, z1 - 1.0], 0.01))
            for z in np.arange(z0 + 4.0, min(z1, z0 + 400.0), 8.0):
                boxes.append(Box([-0.4, -3.99, z], [0.4, -3.95, z + 0.3], emission=(150.0, 140.0, 110.0), kind="lamp"))
                # Dim next to daylight, as real tunnels are (tens of lux against tens of thousands).
                lights.append(PointLight((0.0, -3.9, z), (6.0, 5.7, 4.5)))
    if furniture:
        boxes.extend(street_furniture(spec, length, n_proc))
    # Buildings that would stand inside a tunnel are dropped.
    if shelters:
        keep = []
        for b in boxes:
            inside = any(
                b.kind == "building" and b.lo[2] < hi[2] and b.hi[2] > lo[2] and abs(b.lo[0] + b.hi[0]) / 2 < 15
                for lo, hi, _ in shelters
            )
            if not inside:
                keep.append(b)
        # Lights index boxes: remap attachments.
        remap = {id(b): i for i, b in enumerate(keep)}
        for light in lights:
            if light.attached_to is not None:
                light.attached_to = remap[id(boxes[light.attached_to])]
        boxes = keep
    sky = _sky(spec.time_of_day, rng)
    return Scene(
        boxes=boxes,
        sky=sky,
        lights=lights,
        ground_y=1.5,
        ground_texture=int(rng.integers(0, n_proc)),
        shelters=shelters,
        textures=bank,
    )
