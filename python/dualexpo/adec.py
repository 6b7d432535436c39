"""ADEC, auto dual exposure control (paper Sec. 4, Algorithm 1), run by the Rust core.

Exposures are in EV: log2 of the exposure relative to the camera's reference exposure (see
``dualexpo.formation.CameraModel``); the paper's steps (alpha L, alpha S) and gap 2.5 are log
quantities. Parameters, with the paper's values as defaults:

* ``alpha = 0.5``: step size; ``tau_h = 0.05``: extreme-pixel threshold of the wide-DR test;
  ``gap = 2.5``: tau_de, the largest gap |e1 - e2| from which exposures still diverge;
* ``ev_min = -10``, ``ev_max = 10``: bounds the exposures are clamped to (a camera's own:
  ``CameraModel.ev_bounds()``);
* ``domain = "ev"``: the steps and the gap in EV; ``"linear"`` is the paper's literal form, on the
  linear exposure e = 2^EV (e' = e + alpha L, gap |e1 - e2| <= tau_de in units of the reference
  exposure), with exposures still given and returned in EV (docs/departures.md);
* metrics: ``bits``, ``roi``, ``stride``, ``low_threshold = 0.05``, ``high_threshold = 0.95``
  (see ``dualexpo.metrics``).

Branches: ``"diverge"`` (L > tau_h and H > tau_h in some frame, gap <= tau_de), ``"hold"`` (same
test, gap > tau_de: no change), ``"skewness"`` (otherwise: e_i <- e_i - alpha S_i).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from . import _native
from .metrics import Metrics

__all__ = ["Step", "Update", "step", "step_from_metrics", "ADEC", "BRANCHES"]

BRANCHES = ("diverge", "hold", "skewness")

_STEP_KEYS = ("alpha", "tau_h", "gap", "ev_min", "ev_max", "domain")
_METRIC_KEYS = ("bits", "roi", "stride", "low_threshold", "high_threshold")


def _check_keys(params: dict, allowed: tuple) -> None:
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise TypeError(f"unexpected parameter(s) {unknown}; expected some of {list(allowed)}")


@dataclass(frozen=True)
class Step:
    """One ADEC update: the next exposures (EV), the branch taken, and the two frames' metrics."""

    e1: float
    e2: float
    branch: str
    m1: Optional[Metrics] = None
    m2: Optional[Metrics] = None

    @property
    def gap(self) -> float:
        """|e1 - e2| after the step, EV."""
        return abs(self.e1 - self.e2)


@dataclass(frozen=True)
class Update:
    """What a controller did with one frame (the same for ADEC and every baseline)."""

    frame: int
    exposure_ev: float
    metrics: Metrics
    next_exposure_ev: float
    branch: Optional[str] = None
    step: Optional[Step] = None


def step(e1: float, e2: float, img1: np.ndarray, img2: np.ndarray, **params: Any) -> Step:
    """One ADEC update from the two latest left images, captured at ``e1`` and ``e2`` (EV)."""
    _check_keys(params, _STEP_KEYS + _METRIC_KEYS)
    n1, n2, branch, m1, m2 = _native.adec_step_images(e1, e2, img1, img2, **params)
    return Step(n1, n2, branch, Metrics(*m1), Metrics(*m2))


def step_from_metrics(e1: float, e2: float, m1: Metrics, m2: Metrics, **params: Any) -> Step:
    """One ADEC update from metrics computed elsewhere (only S, L, H are used)."""
    _check_keys(params, _STEP_KEYS)
    n1, n2, branch = _native.adec_step_metrics(e1, e2, tuple(m1[:3]), tuple(m2[:3]), **params)
    return Step(n1, n2, branch, Metrics(*m1) if len(m1) == 5 else None, Metrics(*m2) if len(m2) == 5 else None)


def _update(raw: tuple, kind: Optional[str], first: Optional[Metrics] = None) -> Update:
    frame, ev, m, nxt, st = raw
    metrics = Metrics(*m)
    # A step completes a pair: `first` is the metrics of its e1 frame, this frame is its e2 frame.
    s = Step(st[0], st[1], st[2], first, metrics) if st is not None else None
    return Update(frame, ev, metrics, nxt, s.branch if s else kind, s)


class ADEC:
    """ADEC for one camera stream. Even frames are captured at e1, odd frames at e2; each completed
    pair (frames 2k, 2k + 1) drives one step of Algorithm 1, whose exposures the next pair uses.

    >>> ctl = ADEC(e1=0.0, e2=0.0)
    >>> ev = ctl.exposure_for_next_frame()   # capture the left image at ev, then:
    >>> # upd = ctl.update(left_image)       # -> Update(next_exposure_ev=..., step=Step(...))
    """

    name = "adec"
    dual = True

    def __init__(self, e1: float = 0.0, e2: float = 0.0, **params: Any) -> None:
        _check_keys(params, _STEP_KEYS + _METRIC_KEYS)
        self.params = dict(params)
        self._native = _native.AdecController(e1, e2, **params)
        self._first: Optional[Metrics] = None
        # The native controller serialises its own updates; this lock also keeps the pair's first
        # metrics (``_first``) with the update that made them when threads share the controller.
        self._lock = threading.Lock()

    def exposure_for_next_frame(self) -> float:
        """The exposure (EV) to capture the next frame with."""
        return self._native.exposure_for_next_frame()

    @property
    def exposures(self) -> tuple:
        """The current dual exposure (e1, e2), EV."""
        return self._native.exposures()

    def update(self, img: np.ndarray, exposure_ev: Optional[float] = None) -> Update:
        """Observes the left image of the frame just captured. ``exposure_ev``: what the camera
        really applied, if it differs from what this controller set."""
        with self._lock:
            raw = self._native.update(img, exposure_ev)
            u = _update(raw, None, self._first)
            self._first = u.metrics if u.frame % 2 == 0 else None
        return u

    def __repr__(self) -> str:
        e1, e2 = self.exposures
        return f"ADEC(e1={e1:.3f}, e2={e2:.3f}, params={self.params})"
