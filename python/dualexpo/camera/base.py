"""The camera interface of the live loop: a synchronised stereo pair whose exposure is set per frame."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from ..errors import CameraError  # defined with the other errors, importable from here too
from ..formation import CameraModel

__all__ = ["CameraError", "Commanded", "StereoCamera"]


@dataclass(frozen=True)
class Commanded:
    """An exposure as commanded and as read back from both cameras."""

    exposure_ev: float
    exposure_us: float
    gain_db: float
    readback_us: Tuple[float, float]
    readback_gain_db: Tuple[float, float]
    clamped: bool

    def matches(self, rel_tol: float = 0.01, abs_us: float = 1.0, abs_db: float = 0.05) -> bool:
        """Whether both cameras report the commanded exposure (within the tolerances)."""
        ok_t = all(abs(r - self.exposure_us) <= max(abs_us, rel_tol * self.exposure_us) for r in self.readback_us)
        ok_g = all(abs(r - self.gain_db) <= abs_db for r in self.readback_gain_db)
        return ok_t and ok_g


def gain_db(gain: float) -> float:
    return 20.0 * math.log10(gain)


class StereoCamera:
    """A synchronised stereo pair. ``model`` holds the exposure bounds (from the cameras) and the
    reference exposure that EV 0 means; ``set_exposure`` commands both cameras and reads back;
    ``grab`` triggers both and returns the pair."""

    model: CameraModel

    def ev_bounds(self) -> Tuple[float, float]:
        return self.model.ev_bounds()

    def set_exposure(self, exposure_ev: float) -> Commanded:
        raise NotImplementedError

    def grab(self) -> Tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> "StereoCamera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
