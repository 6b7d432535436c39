"""The one closed loop every evaluation runs: exposure controllers driving the image-formation model
through a video from the scene's 18% exposure, and the frames that are scored.

Every controller starts from b, the exposure that puts the first left view's median at 18% of full
scale (where a camera's auto exposure would have left it), and captures each frame at the exposure
it set for it; all of them see the same noise streams (``capture.run_many``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InvalidValueError

__all__ = ["CONTROLLERS", "DUAL", "controllers", "run_controllers", "scored_frames", "resample_unit", "ContrastVideo"]

# Every controller an evaluation can run: the paper's Table 1, the fixed pair (its "w/o ADEC"), and the
# exposure-control ablations.
CONTROLLERS = (
    "average",
    "gradient",
    "neural",
    "fixed_dual",
    "adec",
    "adec_gap_1.5",
    "adec_reduced_rate",
    "adec_unequal_start",
)
# The controllers that alternate two exposures (scored through the dual-exposure path).
DUAL = frozenset({"adec", "fixed_dual", "adec_gap_1.5", "adec_reduced_rate", "adec_unequal_start"})


def controllers(b: float, half_gap: float) -> Dict[str, Callable[[], Any]]:
    """A factory per controller name, each starting at b (the fixed pair and the unequal start at
    b -/+ ``half_gap``)."""
    from .. import control

    return {
        "average": lambda: control.AverageAE(exposure_ev=b),
        "gradient": lambda: control.GradientAE(exposure_ev=b),
        "neural": lambda: control.NeuralAE(exposure_ev=b),
        "fixed_dual": lambda: control.FixedDual(e1=b - half_gap, e2=b + half_gap),
        "adec": lambda: control.ADEC(e1=b, e2=b),
        "adec_gap_1.5": lambda: control.ADEC(e1=b, e2=b, gap=1.5),
        "adec_reduced_rate": lambda: control.ADEC(e1=b, e2=b, alpha=0.25),
        "adec_unequal_start": lambda: control.ADEC(e1=b - half_gap, e2=b + half_gap),
    }


def run_controllers(video, names: Sequence[str], camera, seed: int, half_gap: float) -> Tuple[float, Dict[str, Any]]:
    """(b, {name: capture.Captured}): each named controller in closed loop through ``video``."""
    from .. import capture
    from ..scenes import base_ev

    b = base_ev(video[0].radiance_left, camera)
    make = controllers(b, half_gap)
    unknown = [n for n in names if n not in make]
    if unknown:
        raise InvalidValueError(f"controllers: expected names from {CONTROLLERS}, got {unknown[0]!r}")
    return b, capture.run_many(video, {n: make[n]() for n in names}, camera, seed=seed)


def scored_frames(n: int, warmup: int, step: int) -> List[int]:
    """First frames t of the scored pairs (t, t + 1): from the first even frame >= ``warmup`` (frame 1 is
    then ADEC's first exposure in every pair), every ``step`` frames, while t + 1 < n."""
    return list(range(warmup + warmup % 2, n - 1, step))


def resample_unit(video, index: int) -> str:
    """What the paired intervals resample for a video: its real scene where ``labels["scene"]`` names
    one (videos lit anew from one real scene are not independent), else the video itself."""
    return str(getattr(video, "labels", {}).get("scene", f"video {index}"))


class ContrastVideo:
    """A video whose DR about ``median`` (default: its first left view's luminance, at least 1e-9) is
    widened by ``k`` (``scenes.WIDEN[mode]``: "power", the luminance raised to the power k, as the DR
    sweep's scenes of wider dynamic range; "illumination", the base layer only, textures kept)."""

    def __init__(self, video, k: float, median: Optional[float] = None, mode: str = "power") -> None:
        from ..scenes import WIDEN, luminance

        if mode not in WIDEN:
            raise InvalidValueError(f"mode: expected one of {sorted(WIDEN)}, got {mode!r}")
        if median is None:
            median = max(float(np.median(luminance(video[0].radiance_left))), 1e-9)
        self.video, self.k, self.m, self.widen, self.mode = video, k, median, WIDEN[mode], mode

    @property
    def labels(self) -> dict:
        """The wrapped video's labels (its name, and its real scene where it has one: the paired
        intervals resample by it) with the widening added."""
        return dict(getattr(self.video, "labels", {}), contrast={"k": self.k, "mode": self.mode, "median": self.m})

    @property
    def calib(self):
        return self.video.calib

    def __len__(self) -> int:
        return len(self.video)

    def _map(self, rad: np.ndarray) -> np.ndarray:
        return self.widen(rad, self.k, self.m)

    def __getitem__(self, i):
        f = self.video[i]
        return replace(f, radiance_left=self._map(f.radiance_left), radiance_right=self._map(f.radiance_right))
