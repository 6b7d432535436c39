"""A synthetic stereo video in memory: the scene of a seed, rendered frame by frame."""

from __future__ import annotations

from typing import Tuple

import numpy as np

from .dataset import Calib, Frame, Video
from .render import Rig, render_frame
from .synthetic import build_scene, ego_pose, sample_spec

__all__ = ["synthetic_video", "dynamic_range_db", "frame_of"]


def dynamic_range_db(radiance: np.ndarray, lo_pct: float = 0.1, hi_pct: float = 99.9) -> float:
    """Scene dynamic range in dB (20 log10) between luminance percentiles of the visible radiance."""
    y = radiance @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    y = y[y > 0]
    if y.size == 0:
        return 0.0
    lo, hi = np.percentile(y, [lo_pct, hi_pct])
    return float(20 * np.log10(hi / lo))


def frame_of(r, calib: Calib, index: int) -> Frame:
    """A ``Frame`` from a renderer's output dict (``render.render_frame``, ``things.render_scene``)."""
    keys = ("radiance", "disparity", "flow")
    views = {f"{k}_{s}": r[f"{k}_{s}"] for k in keys for s in ("left", "right")}
    masks = {f"{k}_{s}": r[f"{k}_{s}"] for k in ("occlusion", "flow_occlusion") for s in ("left", "right")}
    return Frame(calib=calib, index=index, **views, **masks)


def synthetic_video(
    seed: int, frames: int, size: Tuple[int, int] = (1280, 384), name: str = "", furniture: bool = True
) -> Video:
    """Renders the video of ``seed``: ``frames`` frames at ``size`` = (width, height); ``furniture``
    adds the street furniture (``synthetic.street_furniture``; False: generator version 2's scenes)."""
    from ..errors import InvalidValueError

    if len(size) != 2 or not all(16 <= int(s) <= 8192 for s in size):
        raise InvalidValueError(f"size: expected (width, height) of 16..8192 pixels each, got {tuple(size)}")
    if int(frames) < 1:
        raise InvalidValueError(f"frames: expected >= 1, got {frames}")
    rig = Rig(width=size[0], height=size[1])
    spec = sample_spec(seed, frames, rig.fps)
    scene = build_scene(spec, rig, furniture=bool(furniture))
    c = rig.calib()
    calib = Calib(c["width"], c["height"], c["focal_px"], c["baseline_m"], c["cx"], c["cy"], c["fps"], c["hfov_deg"])
    out = [
        frame_of(render_frame(scene, rig, ego_pose(spec, f), ego_pose(spec, f + 1), f), calib, f) for f in range(frames)
    ]
    labels = {
        "name": name,
        "seed": int(seed),
        "source": "synthetic",
        "time_of_day": spec.time_of_day,
        "furniture": bool(furniture),
        "events": [{"type": t, "frame": f} for t, f in spec.events],
        "speed_mps": round(spec.speed_m_per_frame * rig.fps, 3),
        "dr_db": [round(dynamic_range_db(fr.radiance_left), 2) for fr in out],
    }
    return Video(calib, labels, frames=out)
