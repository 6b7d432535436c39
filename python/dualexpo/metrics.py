"""Histogram metrics of ADEC (paper Eq. 2-3), computed in the Rust core.

Images are numpy ``uint8`` or ``uint16`` arrays, gray ``(H, W)`` or RGB ``(H, W, 3)`` (reduced to
Rec. 709 luminance in the same pass), any strides. ``bits`` is the camera's bit depth
(K = 2^bits - 1; default: the dtype's, so pass ``bits=12`` for a 12-bit camera in ``uint16``).
``roi = (y, x, height, width)`` and ``stride`` (in both axes) select the pixels counted.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Tuple

import numpy as np

from . import _native

__all__ = ["Metrics", "histogram", "metrics", "metrics_from_histogram"]

Roi = Tuple[int, int, int, int]


class Metrics(NamedTuple):
    """Per-frame statistics: S (skewness about K/2, in [-1, 1]), L and H (fractions of pixels at or
    below T_low / at or above T_high), the mean level as a fraction of K, and N pixels counted."""

    S: float
    L: float
    H: float
    mean: float
    n: int


def histogram(img: np.ndarray, bits: Optional[int] = None, roi: Optional[Roi] = None, stride: int = 1) -> np.ndarray:
    """Histogram h(j), j = 0..K, as a ``uint64`` array of 2^bits bins."""
    return _native.histogram(img, bits, roi, stride)


def metrics(
    img: np.ndarray,
    bits: Optional[int] = None,
    roi: Optional[Roi] = None,
    stride: int = 1,
    low_threshold: float = _native.PAPER["low_threshold"],
    high_threshold: float = _native.PAPER["high_threshold"],
) -> Metrics:
    """S, L, H of one image; T_low = floor(low_threshold K), T_high = floor(high_threshold K)."""
    return Metrics(*_native.metrics(img, bits, roi, stride, low_threshold, high_threshold))


def metrics_from_histogram(
    hist: np.ndarray,
    low_threshold: float = _native.PAPER["low_threshold"],
    high_threshold: float = _native.PAPER["high_threshold"],
) -> Metrics:
    """S, L, H from a histogram of 2^bits bins (``uint64``)."""
    return Metrics(*_native.metrics_from_histogram(np.asarray(hist, dtype=np.uint64), low_threshold, high_threshold))
