"""Closed-loop capture: a controller exposes a stereo video frame by frame through the camera model.

Frame t is captured with the exposure the controller set for it (alternating e1, e2 for the
dual-exposure controllers); the controller sees only the captured left image, as on a real camera,
and is told the exposure the camera really applied (after clamping to its range). Both views use the
same exposure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from ._progress import track
from .adec import Update
from .formation import CameraModel, capture_stereo

__all__ = ["Captured", "run", "run_many"]


@dataclass
class Captured:
    """The result of one closed-loop run: per frame the 8-bit (or 16-bit) stereo pair, the exposure
    (EV, shutter, gain), the controller's branch and its full update."""

    left: List[np.ndarray] = field(default_factory=list)
    right: List[np.ndarray] = field(default_factory=list)
    exposure_ev: List[float] = field(default_factory=list)
    shutter_s: List[float] = field(default_factory=list)
    gain: List[float] = field(default_factory=list)
    branch: List[Optional[str]] = field(default_factory=list)
    updates: List[Update] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.left)

    def table(self) -> List[dict]:
        """One row per frame (for logs and JSON)."""
        return [
            {
                "frame": i,
                "exposure_ev": self.exposure_ev[i],
                "shutter_s": self.shutter_s[i],
                "gain": self.gain[i],
                "branch": self.branch[i],
                "S": self.updates[i].metrics.S,
                "L": self.updates[i].metrics.L,
                "H": self.updates[i].metrics.H,
            }
            for i in range(len(self))
        ]


def run(
    video: Sequence,
    controller,
    camera: Optional[CameraModel] = None,
    seed: int = 0,
    progress: bool = False,
    keep_images: bool = True,
) -> Captured:
    """Runs ``controller`` (any of ``dualexpo.control``) over ``video`` (a sequence of Frames)."""
    return run_many(video, {"": controller}, camera, seed, progress, keep_images)[""]


def run_many(
    video: Sequence,
    controllers: Dict[str, Any],
    camera: Optional[CameraModel] = None,
    seed: int = 0,
    progress: bool = False,
    keep_images: bool = True,
) -> Dict[str, Captured]:
    """Runs several controllers over ``video`` in one pass: each frame is read once and every
    controller captures it at its own exposure (the same noise streams as ``run`` gives each alone)."""
    cam = camera or CameraModel()
    out = {name: Captured() for name in controllers}
    it = track(range(len(video)), progress, desc="capture", unit="frame")
    for t in it:
        frame = video[t]
        for name, controller in controllers.items():
            o = out[name]
            ev = controller.exposure_for_next_frame()
            split = cam.split(ev)
            left, right = capture_stereo(
                frame.radiance_left, frame.radiance_right, split.exposure_ev, cam, seed=seed * 1_000_003 + t
            )
            upd = controller.update(left, exposure_ev=split.exposure_ev)
            if keep_images:
                o.left.append(left)
                o.right.append(right)
            else:
                o.left.append(np.empty((0,), left.dtype))
                o.right.append(np.empty((0,), right.dtype))
            o.exposure_ev.append(split.exposure_ev)
            o.shutter_s.append(split.shutter_s)
            o.gain.append(split.gain)
            o.branch.append(upd.branch)
            o.updates.append(upd)
    return out
