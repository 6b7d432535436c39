"""Exposure controllers with one interface: ``exposure_for_next_frame()`` gives the EV to capture the
next frame with, ``update(img, exposure_ev=None)`` observes that frame and returns an ``Update``.

* ``ADEC``: the paper's dual-exposure control (``dualexpo.adec``).
* ``AverageAE``: drives the mean level to ``target`` of full scale, e <- e + k log2(target / mean).
* ``GradientAE``: Shim et al. 2018, the exposure that maximises gradient information (method notes).
* ``FixedDual``: a constant pair of exposures, alternated (the ablation "without ADEC").
* ``NeuralAE``: Onzon et al. 2021, a small network on multi-scale histograms (``dualexpo.neural_ae``;
  torch, shipped weights).

All but NeuralAE run in the Rust core; ``make(name, **params)`` builds one by its evaluation name.
"""

from __future__ import annotations

from typing import Any, Optional, Protocol, Sequence

import numpy as np

from . import _native
from .adec import ADEC, Update, _check_keys, _update

__all__ = ["Controller", "ADEC", "AverageAE", "GradientAE", "FixedDual", "NeuralAE", "Update", "make", "NAMES"]

_METRIC_KEYS = ("bits", "roi", "stride")


class Controller(Protocol):
    name: str
    dual: bool

    def exposure_for_next_frame(self) -> float: ...

    def update(self, img: np.ndarray, exposure_ev: Optional[float] = None) -> Update: ...


class _Single:
    name = ""
    dual = False
    _native: Any

    def exposure_for_next_frame(self) -> float:
        """The exposure (EV) to capture the next frame with."""
        return self._native.exposure_for_next_frame()

    def update(self, img: np.ndarray, exposure_ev: Optional[float] = None) -> Update:
        """Observes the image of the frame just captured (at ``exposure_ev`` if given)."""
        return _update(self._native.update(img, exposure_ev), self.name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(exposure_ev={self.exposure_for_next_frame():.3f}, params={self.params})"


class AverageAE(_Single):
    """Mean-intensity auto exposure (camera products): e <- e + k log2(target / mean), with the mean
    level as a fraction of full scale (a black frame counts as half a level)."""

    name = "average"

    def __init__(
        self,
        exposure_ev: float = 0.0,
        target: float = 0.5,
        k: float = 0.5,
        ev_min: float = -10.0,
        ev_max: float = 10.0,
        **metric: Any,
    ) -> None:
        _check_keys(metric, _METRIC_KEYS)
        self.params = dict(target=target, k=k, ev_min=ev_min, ev_max=ev_max, **metric)
        self._native = _native.AverageAe(exposure_ev, target, k, ev_min, ev_max, **metric)


class GradientAE(_Single):
    """Gradient-based exposure control (Shim et al. 2018): M(gamma) = sum over Sobel magnitudes
    m >= delta (normalised by 4 sqrt 2, their maximum on [0, 1] images) of
    log(lambda (m - delta) + 1) / log(lambda (1 - delta) + 1), for gamma anchors
    {1/1.9 .. 1.9}; a 5th-order fit gives gamma_hat; E <- (1 + alpha K_p R) E with
    R = d tan((1 - gamma_hat) atan(1/d)), alpha = 1 if gamma_hat < 1 else 0.5. An image with no
    gradient above delta at any gamma leaves the exposure unchanged."""

    name = "gradient"

    def __init__(
        self,
        exposure_ev: float = 0.0,
        anchors: Optional[Sequence[float]] = None,
        lam: float = 1e3,
        delta: float = 0.02,
        kp: float = 0.2,
        d: float = 0.75,
        ev_min: float = -10.0,
        ev_max: float = 10.0,
        **metric: Any,
    ) -> None:
        _check_keys(metric, _METRIC_KEYS)
        anchors = None if anchors is None else [float(a) for a in anchors]
        self.params = dict(anchors=anchors, lam=lam, delta=delta, kp=kp, d=d, ev_min=ev_min, ev_max=ev_max, **metric)
        self._native = _native.GradientAe(exposure_ev, anchors, lam, delta, kp, d, ev_min, ev_max, **metric)

    @property
    def last_gamma(self) -> Optional[float]:
        """gamma_hat of the last frame (None if it carried no gradient information)."""
        return self._native.last_gamma


class FixedDual(_Single):
    """A constant dual exposure (e1 on even frames, e2 on odd frames)."""

    name = "fixed_dual"
    dual = True

    def __init__(self, e1: float = -1.25, e2: float = 1.25, **metric: Any) -> None:
        _check_keys(metric, _METRIC_KEYS)
        self.params = dict(e1=e1, e2=e2, **metric)
        self._native = _native.FixedDual(e1, e2, **metric)


def NeuralAE(*args: Any, **kwargs: Any):  # noqa: N802 - keeps torch an optional import
    """NeuralAE (Onzon et al. 2021) with the shipped weights: see ``dualexpo.neural_ae``."""
    from .neural_ae import NeuralAE as _N

    return _N(*args, **kwargs)


NAMES = {"adec": ADEC, "average": AverageAE, "gradient": GradientAE, "fixed_dual": FixedDual, "neural": NeuralAE}


def make(name: str, **params: Any) -> Controller:
    """A controller by its evaluation name: adec, average, gradient, fixed_dual, neural."""
    try:
        cls = NAMES[name]
    except KeyError:
        from .errors import InvalidValueError

        raise InvalidValueError(f"name: expected one of {sorted(NAMES)}, got {name!r}") from None
    return cls(**params)
