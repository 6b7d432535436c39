"""HDR scenes for the control loop: real radiance maps from ``shared/data/hdr`` where present, and a
generated one (no data needed). Radiance is float32 scene-linear RGB ``(H, W, 3)``, >= 0."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Optional

import numpy as np

from .errors import InvalidValueError, ShapeError

__all__ = [
    "shared_data_dir",
    "load_radiance",
    "memorial",
    "generated",
    "luminance",
    "dynamic_range_stops",
    "scale_to_median",
    "scale_contrast",
    "expand_illumination",
    "WIDEN",
    "base_ev",
]


def shared_data_dir() -> Optional[Path]:
    """The project's read-only data folder: ``$DUALEXPO_DATA``, else ``shared/data`` beside (or above)
    the working directory or this package's checkout; None where absent."""
    env = os.environ.get("DUALEXPO_DATA")
    if env:
        p = Path(env)
        return p if p.is_dir() else None
    starts = [Path.cwd(), Path(__file__).resolve().parent]
    for start in starts:
        for d in [start, *start.parents]:
            for cand in (d / "shared" / "data", d.parent / "shared" / "data"):
                if cand.is_dir():
                    return cand
    return None


def load_radiance(path: "str | os.PathLike") -> np.ndarray:
    """A radiance map as float32 RGB: Radiance ``.hdr`` (through OpenCV; a header that does not start
    with the ``#?`` magic, as in Debevec's files, is accepted), OpenEXR ``.exr`` (the OpenEXR
    package), ``.pfm`` or ``.npy``."""
    p = Path(path)
    if not p.is_file():
        raise InvalidValueError(f"path: expected an existing radiance file, got {str(p)!r}")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        from .data.io import read_npy

        img = read_npy(p)
    elif suffix == ".exr":
        from .data.io import read_exr

        img = read_exr(p)
    elif suffix in (".hdr", ".pic", ".pfm"):
        import cv2

        buf = p.read_bytes()
        magic = buf.find(b"#?")
        if suffix != ".pfm" and magic > 0:
            buf = buf[magic:]
        try:
            img = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED) if buf else None
        except cv2.error as e:  # an empty file, or a header claiming an image beyond OpenCV's limits
            raise InvalidValueError(
                f"path: OpenCV could not decode {str(p)!r} ({str(e).strip().splitlines()[-1][:120]})"
            ) from None
        if img is None:
            raise InvalidValueError(f"path: OpenCV could not decode {str(p)!r} as {suffix}")
        if img.ndim == 3:
            img = img[..., ::-1]  # BGR -> RGB
    else:
        raise InvalidValueError(f"path: expected a .hdr, .exr, .pfm or .npy radiance map, got {p.suffix!r}")
    if not (np.issubdtype(img.dtype, np.floating) or np.issubdtype(img.dtype, np.integer)) or img.dtype == np.bool_:
        raise InvalidValueError(f"path: expected numbers in {str(p)!r}, got dtype {img.dtype}")
    img = np.ascontiguousarray(img, dtype=np.float32)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ShapeError(f"path: expected an (H, W, 3) radiance map, got shape {img.shape}")
    if not np.isfinite(img).all() or (img < 0).any():
        raise InvalidValueError(f"path: radiance in {str(p)!r} has negative or non-finite values")
    return img


def luminance(radiance: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of linear RGB ``(H, W, 3)`` (or the map itself if gray)."""
    if radiance.ndim == 2:
        return radiance
    return radiance @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def dynamic_range_stops(radiance: np.ndarray, lo_pct: float = 0.1, hi_pct: float = 99.9) -> float:
    """Scene dynamic range in stops between two luminance percentiles (robust to outliers)."""
    y = luminance(radiance).ravel()
    y = y[y > 0]
    if y.size == 0:
        return 0.0
    lo, hi = np.percentile(y, [lo_pct, hi_pct])
    return float(np.log2(hi / lo))


def scale_contrast(radiance: np.ndarray, k: float, median: float) -> np.ndarray:
    """Luminance contrast about ``median`` raised to the power ``k`` (Y' = median (Y / median)^k,
    colours kept): the scene's DR in dB (or stops) is multiplied by ``k``."""
    y = np.maximum(luminance(radiance), 1e-12)
    return (radiance * ((y / median) ** (k - 1.0))[..., None]).astype(np.float32)


def expand_illumination(
    radiance: np.ndarray, k: float, median: float, sigma_px: float = 8.0, sigma_stops: float = 1.2
) -> np.ndarray:
    """The scene's large-scale contrast about ``median`` raised to the power ``k``, its texture kept
    (``scale_contrast`` raises both). Log2 luminance is split into a base layer, OpenCV's bilateral
    filter (``sigma_px`` spatial, ``sigma_stops`` range), and the detail over it (Durand & Dorsey's
    decomposition); the base is scaled by ``k`` about log2 ``median``, colours kept. So regions lit
    differently move ``k`` times further apart (a tunnel's interior against the daylight outside)
    while a texture keeps its contrast: DR beyond the camera's that a single exposure cannot hold,
    without turning textures into binary patterns that any exposure still matches."""
    import cv2

    if not (math.isfinite(k) and 0.0 < k <= 10.0):
        raise InvalidValueError(f"k: expected a factor in (0, 10], got {k!r}")
    if not (math.isfinite(median) and median > 0.0):
        raise InvalidValueError(f"median: expected a positive luminance, got {median!r}")
    if not (sigma_px > 0.0 and sigma_stops > 0.0):
        raise InvalidValueError(f"sigma_px, sigma_stops: expected positive values, got {sigma_px!r}, {sigma_stops!r}")
    rad = np.asarray(radiance, np.float32)
    if rad.ndim not in (2, 3) or (rad.ndim == 3 and rad.shape[2] != 3):
        raise ShapeError(f"radiance: expected (H, W) or (H, W, 3), got {rad.shape}")
    if not np.isfinite(rad).all() or (rad < 0).any():
        raise InvalidValueError("radiance: expected finite values >= 0")
    ly = np.log2(np.maximum(luminance(rad), 1e-12)).astype(np.float32)
    base = cv2.bilateralFilter(ly, d=-1, sigmaColor=float(sigma_stops), sigmaSpace=float(sigma_px))
    gain = np.exp2((k - 1.0) * (base - math.log2(median)))
    return (rad * (gain[..., None] if rad.ndim == 3 else gain)).astype(np.float32)


# The ways to widen a scene's DR by a factor k about its median (training augmentation, evaluation):
# "power" raises luminance to the power k (texture contrast too), "illumination" only the base layer.
WIDEN = {"power": scale_contrast, "illumination": expand_illumination}


def scale_to_median(radiance: np.ndarray, median: float) -> np.ndarray:
    """The map scaled so that its median luminance is ``median``."""
    m = float(np.median(luminance(radiance)))
    if not m > 0:
        raise InvalidValueError("radiance: expected a positive median luminance to scale by")
    return (radiance * np.float32(median / m)).astype(np.float32)


def base_ev(radiance: np.ndarray, camera) -> float:
    """The EV at which ``camera`` puts the scene's median luminance at 18% of full scale: where a
    camera's auto exposure would leave it (``CameraModel.ev_for_level``; for the supplement's recipe
    within the clip window of this radiance's maximum, which the formation takes over both views)."""
    med = max(float(np.median(luminance(radiance))), 1e-9)
    return camera.ev_for_level(med, 0.18, phi_max=max(float(np.max(radiance)), 1e-9))


def memorial() -> Optional[np.ndarray]:
    """Debevec's Memorial Church radiance map (about 15 stops), or None where the data is absent."""
    d = shared_data_dir()
    if d is None:
        return None
    p = d / "hdr" / "memorial_debevec" / "memorial.hdr"
    return load_radiance(p) if p.is_file() else None


def generated(height: int = 384, width: int = 512, stops: float = 14.0, seed: int = 0) -> np.ndarray:
    """A generated indoor scene: a dim textured room, a bright window with structure and a lamp,
    spanning about ``stops`` stops. Deterministic per seed."""
    if height < 16 or width < 16:
        raise ShapeError(f"height, width: expected at least 16 pixels each, got {height}x{width}")
    if height > 8192 or width > 8192:
        raise ShapeError(f"height, width: expected at most 8192 pixels each, got {height}x{width}")
    if not (2.0 <= stops <= 30.0):
        raise InvalidValueError(f"stops: expected a dynamic range in [2, 30] stops, got {stops}")
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    u, v = xx / width, yy / height
    # Room: a multi-scale texture over about 8 stops with a falloff, so dark corners sink below a
    # camera's noise floor when the window is exposed for.
    tex = np.zeros((height, width), np.float32)
    for scale in (4, 16, 64):
        small = rng.random((height // scale + 2, width // scale + 2)).astype(np.float32)
        rep = np.kron(small, np.ones((scale, scale), np.float32))[:height, :width]
        tex += rep / 3.0
    tex = (tex - tex.min()) / max(float(tex.max() - tex.min()), 1e-6)
    room = np.exp2(8.0 * (tex - 1.0)) * (0.25 + 0.75 * (1.0 - v) * (0.4 + 0.6 * u))
    rad = np.stack([room * 0.9, room, room * 1.1], axis=2)
    # Window: bright sky and a cross-shaped frame, the top of the range.
    bright = np.float32(2.0 ** (stops - 9.0))
    win = (u > 0.55) & (u < 0.9) & (v > 0.15) & (v < 0.55)
    frame = win & ((np.abs(u - 0.725) < 0.01) | (np.abs(v - 0.35) < 0.012))
    sky = bright * (0.6 + 0.4 * v[win]) * (0.8 + 0.2 * tex[win])
    rad[win] = np.stack([sky * 0.8, sky * 0.9, sky * 1.0], axis=1)
    rad[frame] = 0.05
    # Lamp: a small hot spot with a soft halo.
    r2 = ((u - 0.2) * width) ** 2 + ((v - 0.3) * height) ** 2
    lamp = bright * 0.5 * np.exp(-r2 / (2 * (0.02 * width) ** 2)).astype(np.float32)
    rad += lamp[..., None] * np.array([1.0, 0.85, 0.6], np.float32)
    return np.ascontiguousarray(rad, dtype=np.float32)
