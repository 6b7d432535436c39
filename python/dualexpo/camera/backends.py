"""The two backends: ``sim`` (the image-formation model over a stereo video) and ``aravis``."""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import numpy as np

from ..formation import CameraModel, capture_stereo
from .base import CameraError, Commanded, StereoCamera, gain_db

__all__ = ["SimStereo", "AravisStereo"]


class SimStereo(StereoCamera):
    """A simulated pair over a stereo video (looped): frame t is captured with Eq. 1 at the exposure
    set before it. ``exposure_step_us`` quantises the exposure the simulated camera applies (real
    cameras round to their clock), so read-backs can differ from commands."""

    def __init__(
        self, video: Sequence, model: Optional[CameraModel] = None, seed: int = 0, exposure_step_us: float = 0.0
    ) -> None:
        if len(video) == 0:
            raise CameraError("video: expected at least one frame")
        self.video, self.model, self.seed = video, model or CameraModel(), seed
        self.step_us = exposure_step_us
        self.t = 0
        self._applied_ev = 0.0
        self.closed = False

    def set_exposure(self, exposure_ev: float) -> Commanded:
        if self.closed:
            raise CameraError("sim: the camera is closed")
        s = self.model.split(exposure_ev)
        us = s.shutter_s * 1e6
        got = us if self.step_us <= 0 else max(self.step_us, round(us / self.step_us) * self.step_us)
        self._applied_ev = math.log2(got * 1e-6 * s.gain / self.model.exposure_ref_s)
        g = gain_db(s.gain)
        return Commanded(s.exposure_ev, us, g, (got, got), (g, g), s.clamped)

    def grab(self) -> Tuple[np.ndarray, np.ndarray]:
        if self.closed:
            raise CameraError("sim: the camera is closed")
        f = self.video[self.t % len(self.video)]
        left, right = capture_stereo(
            f.radiance_left, f.radiance_right, self._applied_ev, self.model, seed=self.seed * 1_000_003 + self.t
        )
        self.t += 1
        return left, right

    def close(self) -> None:
        self.closed = True


class AravisStereo(StereoCamera):
    """Two GenICam cameras through Aravis, software-triggered together. Exposure bounds come from the
    cameras (the tighter of the two); ``shutter_max_s`` caps the shutter (frame-rate budget), beyond
    which gain is used, as the paper's split does. The gain is commanded in dB (cameras exposing only a
    raw gain register get the same number in their raw unit: calibrate ``gain_db_per_unit`` if needed)."""

    def __init__(
        self,
        left_id: str,
        right_id: str,
        exposure_ref_s: float = 5e-3,
        shutter_max_s: float = 1 / 30,
        timeout_s: float = 2.0,
        gain_db_per_unit: float = 1.0,
    ) -> None:
        from .aravis import AravisCamera

        self.cams = []
        try:
            self.cams = [AravisCamera(left_id, timeout_s=timeout_s), AravisCamera(right_id, timeout_s=timeout_s)]
        except Exception:
            for c in self.cams:
                c.close()
            raise
        ebounds = [c.exposure_bounds_us() for c in self.cams]
        gbounds = [c.gain_bounds() for c in self.cams]
        t_lo = max(b[0] for b in ebounds) * 1e-6
        t_hi = min(min(b[1] for b in ebounds) * 1e-6, shutter_max_s)
        self.gain_lo = max(b[0] for b in gbounds)
        self.gain_hi = min(b[1] for b in gbounds)
        self.db_per_unit = gain_db_per_unit
        # The core splits exposure above the camera's lowest gain: gain_max spans the gain range.
        self.model = CameraModel(
            exposure_ref_s=exposure_ref_s,
            shutter_min_s=t_lo,
            shutter_max_s=max(t_hi, t_lo),
            gain_max=10 ** ((self.gain_hi - self.gain_lo) * gain_db_per_unit / 20),
        )
        self.ids = (left_id, right_id)

    def set_exposure(self, exposure_ev: float) -> Commanded:
        s = self.model.split(exposure_ev)
        us = s.shutter_s * 1e6
        g_db = gain_db(s.gain)
        unit = self.gain_lo + g_db / self.db_per_unit
        back = [c.set_exposure(us, unit) for c in self.cams]
        return Commanded(
            s.exposure_ev,
            us,
            g_db,
            tuple(b[0] for b in back),
            tuple((b[1] - self.gain_lo) * self.db_per_unit for b in back),
            s.clamped,
        )

    def grab(self) -> Tuple[np.ndarray, np.ndarray]:
        for c in self.cams:
            c.drain()
        for c in self.cams:
            c.trigger()
        left, right = (c.pop() for c in self.cams)
        return left, right

    def close(self) -> None:
        for c in self.cams:
            c.close()
        self.cams = []
