"""Image formation (paper Eq. 1): I = quant(clip(g (Phi t + n_pre) + n_post)), run by the Rust core.

An exposure in EV is e = exposure_ref_s * 2^EV (shutter x gain, seconds at unit gain), split as in the
paper: g = max(1, e / t_max), t = e / g, after clamping e to what the camera can do.

Recipes (``CameraModel.recipe``):

* ``"physical"`` (default, ``CameraModel.physical()``): radiance 1.0 gives ``electrons_per_unit``
  electrons at EV 0; shot noise (Gaussian, variance = signal) and read noise ``sigma_pre`` [e-]
  before the gain, ``sigma_post`` [e-] after it; clip to [0, full well]; levels
  ``black_level + x (K - black_level) / full_well_e``, rounded (half to even).
* ``"paper"`` (``CameraModel.paper()``, supplement Sec. 1.2): clip to
  [Phi_mid - interval, Phi_mid + interval], Phi_mid = max(Phi)/2, interval = Phi_mid (r-1)/(r+1)
  with r = ``dr_range`` = 8; min-max normalise; round(x K). ``sigma_pre``/``sigma_post`` are
  fractions of the upper bound. For stereo pairs the bounds and normalisation span both views.

Noise: g n_pre + n_post of independent Gaussians is one Gaussian of variance
g^2 (sigma_pre^2 + shot) + sigma_post^2, so one standard normal z per element is drawn (counter-based:
the same for any thread count) and scaled. ``standard_normal`` returns the z a seed gives;
``capture_torch`` takes z to mirror ``capture`` exactly.

Radiance: ``float32`` numpy ``(H, W)`` or ``(H, W, 3)``, finite and >= 0. Output: ``uint8`` levels for
bits <= 8, else ``uint16``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from . import _native

__all__ = ["CameraModel", "ExposureSplit", "capture", "capture_stereo", "standard_normal", "capture_torch"]


@dataclass(frozen=True)
class ExposureSplit:
    """Camera settings that realise an exposure: the EV actually applied, e = shutter x gain [s],
    shutter [s], linear gain (>= 1) and whether the request was clamped to the camera's range."""

    exposure_ev: float
    exposure_s: float
    shutter_s: float
    gain: float
    clamped: bool

    @property
    def gain_db(self) -> float:
        return 20.0 * math.log10(self.gain)


@dataclass(frozen=True)
class CameraModel:
    """A camera's exposure limits, noise, range and bit depth (the fields a recipe ignores are
    listed in the module doc). Default: an 8-bit machine-vision camera with 10k e- full well, 3 e-
    read noise, t_max = 1/30 s, 36 dB of gain, EV 0 = 5 ms."""

    recipe: str = "physical"
    bits: int = 8
    exposure_ref_s: float = 5e-3
    shutter_min_s: float = 1e-5
    shutter_max_s: float = 1.0 / 30.0
    gain_max: float = 64.0
    sigma_pre: float = 3.0
    sigma_post: float = 2.0
    shot_noise: bool = True
    full_well_e: float = 10_000.0
    electrons_per_unit: float = 2_000.0
    black_level: float = 0.0
    dr_range: float = 8.0

    def __post_init__(self) -> None:
        self._native  # validates every field (raises InvalidValueError naming it)

    @classmethod
    def physical(cls, **overrides: Any) -> "CameraModel":
        return cls(**overrides)

    @classmethod
    def paper(cls, unity_gain: bool = False, **overrides: Any) -> "CameraModel":
        """The supplement's recipe: r = 8, 8 bits, e = 2^EV, t_max = 5 (the authors' code).

        ``unity_gain``: shutter times up to 1e6 s, so that the gain stays 1 at any exposure. The
        authors' exposures (2^-2..2^2 of a normalised radiance) never reach their t_max; with this
        project's absolute EVs a night scene's 18% exposure needs 2^10 or more, and the recipe's noise
        (a fraction of the upper bound, before the gain) would then swamp the image."""
        base = dict(
            recipe="paper",
            bits=8,
            exposure_ref_s=1.0,
            shutter_min_s=1e-4,
            shutter_max_s=1e6 if unity_gain else 5.0,
            gain_max=1e4,
            sigma_pre=1e-3,
            sigma_post=1e-3,
            shot_noise=False,
        )
        base.update(overrides)
        return cls(**base)

    @cached_property
    def _native(self) -> Any:
        d = asdict(self)
        return _native.Camera(**d)

    @property
    def max_level(self) -> int:
        """K = 2^bits - 1."""
        return (1 << self.bits) - 1

    @property
    def dtype(self) -> type:
        return np.uint8 if self.bits <= 8 else np.uint16

    def split(self, exposure_ev: float) -> ExposureSplit:
        """Shutter and gain for an exposure in EV."""
        return ExposureSplit(*self._native.split(float(exposure_ev)))

    def ev_bounds(self) -> Tuple[float, float]:
        """The (min, max) exposure in EV this camera can realise."""
        return self._native.ev_bounds()

    def ev_for_level(self, phi: float, level: float, phi_max: Optional[float] = None) -> float:
        """The EV (not clamped to the camera) at which radiance ``phi`` lands at the fraction ``level``
        of full scale, without noise: the physical recipe's full well above its black level, or the
        supplement's recipe's clip window for a scene whose largest radiance is ``phi_max``."""
        return self._native.ev_for_level(float(phi), float(0.0 if phi_max is None else phi_max), float(level))


_DEFAULT = None


def _camera(camera: Optional[CameraModel]) -> CameraModel:
    global _DEFAULT
    if camera is None:
        if _DEFAULT is None:
            _DEFAULT = CameraModel()
        return _DEFAULT
    if not isinstance(camera, CameraModel):
        from .errors import DTypeError

        raise DTypeError(f"camera: expected a dualexpo.formation.CameraModel, got {type(camera).__name__}")
    return camera


def capture(
    radiance: np.ndarray,
    exposure_ev: float,
    camera: Optional[CameraModel] = None,
    seed: int = 0,
    *,
    view: int = 0,
    noise: Optional[np.ndarray] = None,
    noiseless: bool = False,
) -> np.ndarray:
    """One capture of ``radiance`` at ``exposure_ev``: integer levels in the radiance's shape.
    ``seed``/``view`` pick the noise stream; ``noise`` gives the standard normals instead;
    ``noiseless`` turns noise off. ``camera.split(exposure_ev)`` tells the shutter and gain used."""
    cam = _camera(camera)
    img, _ = _native.capture(radiance, float(exposure_ev), cam._native, int(seed), int(view), noise, bool(noiseless))
    return img


def capture_stereo(
    left: np.ndarray,
    right: np.ndarray,
    exposure_ev: float,
    camera: Optional[CameraModel] = None,
    seed: int = 0,
    *,
    noise_left: Optional[np.ndarray] = None,
    noise_right: Optional[np.ndarray] = None,
    noiseless: bool = False,
) -> Tuple[np.ndarray, np.ndarray]:
    """Both views of a rectified pair at one exposure (noise streams: views 0 and 1 of ``seed``)."""
    cam = _camera(camera)
    l, r, _ = _native.capture_stereo(
        left, right, float(exposure_ev), cam._native, int(seed), noise_left, noise_right, bool(noiseless)
    )
    return l, r


def standard_normal(shape: Sequence[int], seed: int = 0, view: int = 0) -> np.ndarray:
    """The float32 standard normals ``capture(..., seed=seed, view=view)`` draws for this shape."""
    return _native.standard_normal([int(s) for s in shape], int(seed), int(view))


def capture_torch(
    radiance: "Any",
    exposure_ev: "Any",
    camera: Optional[CameraModel] = None,
    noise: "Any" = None,
    generator: "Any" = None,
    noiseless: bool = False,
) -> "Any":
    """Differentiable mirror of ``capture`` for training (torch): the same Eq. 1 and recipe, levels
    divided by K (float in [0, 1]), rounding with a straight-through gradient.

    ``radiance``: a float tensor, ``(H, W)``, ``(H, W, 3)`` or batched ``(B, C, H, W)``;
    ``exposure_ev``: a float or a tensor broadcastable to it (e.g. ``(B, 1, 1, 1)``). ``noise``:
    standard normals shaped like the radiance (from ``standard_normal`` for parity with the Rust
    capture); else drawn with ``generator``; ``noiseless`` turns noise off. With the paper recipe
    the bounds and min-max normalisation are per sample for 4-D input, over everything otherwise.
    """
    import torch

    cam = _camera(camera)
    phi = radiance
    if not torch.is_tensor(phi) or not phi.is_floating_point():
        from .errors import DTypeError

        raise DTypeError("radiance: expected a floating-point torch tensor")
    with torch.no_grad():  # what ``capture`` refuses, refused here too (not a NaN level)
        bad = phi.numel() and not (bool(torch.isfinite(phi).all()) and float(phi.min()) >= 0.0)
    if bad:
        from .errors import InvalidValueError

        raise InvalidValueError("radiance: expected finite values >= 0")
    ev = torch.as_tensor(exposure_ev, dtype=phi.dtype, device=phi.device)
    if not bool(torch.isfinite(ev).all()):
        from .errors import InvalidValueError

        raise InvalidValueError("exposure_ev: expected finite values")
    e = (cam.exposure_ref_s * torch.exp2(ev)).clamp(cam.shutter_min_s, cam.shutter_max_s * cam.gain_max)
    g = torch.clamp(e / cam.shutter_max_s, min=1.0)
    t = e / g
    if noiseless:
        z = torch.zeros_like(phi)
    elif noise is not None:
        z = torch.as_tensor(noise, dtype=phi.dtype, device=phi.device)
        if z.shape != phi.shape:
            from .errors import ShapeError

            raise ShapeError(f"noise: expected the radiance's shape {tuple(phi.shape)}, got {tuple(z.shape)}")
        if not bool(torch.isfinite(z).all()):
            from .errors import InvalidValueError

            raise InvalidValueError("noise: expected finite standard normals")
    else:
        z = torch.randn(phi.shape, generator=generator, dtype=phi.dtype, device=phi.device)
    k = float(cam.max_level)
    if cam.recipe == "physical":
        s = phi * (cam.electrons_per_unit * t / cam.exposure_ref_s)
        var = g * g * cam.sigma_pre**2 + cam.sigma_post**2
        if cam.shot_noise:
            var = var + g * g * s
        # NaN (inf - inf of a signal beyond float32) saturates, as in ``capture``.
        x = torch.nan_to_num(g * s + torch.sqrt(var) * z, nan=cam.full_well_e).clamp(0.0, cam.full_well_e)
        level = cam.black_level + x * ((k - cam.black_level) / cam.full_well_e)
    else:
        dims = tuple(range(1, phi.ndim)) if phi.ndim == 4 else tuple(range(phi.ndim))
        phi_max = phi.detach().amax(dim=dims, keepdim=True)
        mid = phi_max / 2.0
        interval = mid * ((cam.dr_range - 1.0) / (cam.dr_range + 1.0))  # no overflow near float32 max
        lo, hi = mid - interval, mid + interval
        rel = g * g * cam.sigma_pre**2 + cam.sigma_post**2
        sd = torch.sqrt(rel * hi * hi)
        sd = torch.where(torch.isfinite(sd), sd, torch.sqrt(rel) * hi)  # hi^2 beyond float32
        x = g * (phi * t) + sd * z
        x = torch.maximum(torch.minimum(torch.where(torch.isnan(x), hi, x), hi), lo)
        mn = x.amin(dim=dims, keepdim=True)
        mx = x.amax(dim=dims, keepdim=True)
        span = mx - mn
        u = torch.where(span > 0, (x - mn) / torch.where(span > 0, span, torch.ones_like(span)), torch.zeros_like(x))
        level = u * k
    level = level.clamp(0.0, k)
    q = level + (torch.round(level) - level).detach()
    return q / k
