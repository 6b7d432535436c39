"""Albedo textures: procedural (value noise, stripes, checkers, bricks, windows, text-like marks) and
natural photographs shipped inside scikit-image (no downloads at run time) where it is installed.

Each texture is a float32 ``(h, w, 3)`` albedo in [0.02, 0.95], seamless enough for tiling."""

from __future__ import annotations

from typing import Callable, Dict, List

import numpy as np

__all__ = ["PROCEDURAL", "natural", "make", "bank"]

SIZE = 256


def _noise(rng: np.random.Generator, size: int, octaves: int = 5) -> np.ndarray:
    """Multi-octave value noise in [0, 1], tileable (periodic bilinear interpolation)."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = 2 ** (o + 2)
        grid = rng.random((n, n)).astype(np.float32)
        x = np.arange(size, dtype=np.float32) * n / size
        i0 = np.floor(x).astype(int) % n
        i1 = (i0 + 1) % n
        fx = (x - np.floor(x))[None, :]
        fy = (x - np.floor(x))[:, None]
        a = grid[i0][:, i0] * (1 - fx) + grid[i0][:, i1] * fx
        b = grid[i1][:, i0] * (1 - fx) + grid[i1][:, i1] * fx
        out += amp * (a * (1 - fy) + b * fy)
        total += amp
        amp *= 0.55
    return out / total


def _tint(gray: np.ndarray, rng: np.random.Generator, lo: float = 0.05, hi: float = 0.85) -> np.ndarray:
    base = rng.uniform(0.4, 1.0, 3).astype(np.float32)
    g = lo + (hi - lo) * gray
    return np.clip(g[..., None] * base[None, None, :], 0.02, 0.95).astype(np.float32)


def noise(rng, size=SIZE):
    return _tint(_noise(rng, size), rng)


def stripes(rng, size=SIZE):
    k = rng.integers(4, 16)
    x = np.arange(size) * k / size
    s = (0.5 + 0.5 * np.sign(np.sin(2 * np.pi * x)))[None, :].repeat(size, 0)
    return _tint(0.7 * s + 0.3 * _noise(rng, size, 3), rng)


def checkers(rng, size=SIZE):
    k = rng.integers(4, 12)
    y, x = np.mgrid[0:size, 0:size] * k // size
    c = ((x + y) % 2).astype(np.float32)
    return _tint(0.75 * c + 0.25 * _noise(rng, size, 3), rng)


def bricks(rng, size=SIZE):
    rows = rng.integers(8, 16)
    h = size // rows
    y, x = np.mgrid[0:size, 0:size]
    off = (y // h % 2) * (2 * h) // 2
    mortar = ((y % h) < 2) | (((x + off) % (2 * h)) < 2)
    b = 0.55 + 0.45 * _noise(rng, size, 4)
    return _tint(np.where(mortar, 0.9, b * 0.6), rng)


def windows(rng, size=SIZE):
    """A facade: wall noise with a grid of dark windows (the synthetic renderer lights them at night)."""
    n = rng.integers(3, 7)
    y, x = np.mgrid[0:size, 0:size] * n / size
    win = ((x % 1) > 0.25) & ((x % 1) < 0.75) & ((y % 1) > 0.2) & ((y % 1) < 0.7)
    wall = 0.5 + 0.5 * _noise(rng, size, 4)
    return _tint(np.where(win, 0.05, wall), rng)


def marks(rng, size=SIZE):
    """Text-like marks: rows of short dark strokes on a light ground (signs, posters)."""
    g = np.full((size, size), 0.9, np.float32)
    for row in range(rng.integers(4, 10)):
        y0 = int((row + 0.3) * size / 10)
        x = int(rng.integers(4, 16))
        while x < size - 8:
            w = int(rng.integers(2, 9))
            h = int(rng.integers(6, 14))
            g[y0 : y0 + h, x : x + w] = 0.08
            x += w + int(rng.integers(2, 12))
    return _tint(0.8 * g + 0.2 * _noise(rng, size, 3), rng)


PROCEDURAL: Dict[str, Callable] = {
    "noise": noise,
    "stripes": stripes,
    "checkers": checkers,
    "bricks": bricks,
    "windows": windows,
    "marks": marks,
}

_NATURAL = ("brick", "grass", "gravel", "astronaut", "coffee", "chelsea", "rocket", "camera")


def natural() -> List[np.ndarray]:
    """Photographs shipped inside scikit-image, as linear albedo (inverse sRGB); [] if it is absent."""
    try:
        from skimage import data as skd
    except ImportError:
        return []
    out = []
    for name in _NATURAL:
        try:
            img = getattr(skd, name)()
        except Exception:  # a file this scikit-image build would have to download
            continue
        img = np.asarray(img, np.float32) / 255.0
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        img = img[..., :3]
        lin = np.where(img <= 0.04045, img / 12.92, ((img + 0.055) / 1.055) ** 2.4)
        import cv2

        lin = cv2.resize(lin, (SIZE, SIZE), interpolation=cv2.INTER_AREA)
        out.append(np.clip(lin, 0.02, 0.95).astype(np.float32))
    return out


def make(kind: str, rng: np.random.Generator) -> np.ndarray:
    return PROCEDURAL[kind](rng)


def bank(seed: int, per_kind: int = 3) -> List[np.ndarray]:
    """A fixed set of textures for one video: ``per_kind`` of each procedural kind plus the natural ones."""
    rng = np.random.default_rng(seed)
    out = [PROCEDURAL[k](rng) for k in PROCEDURAL for _ in range(per_kind)]
    return out + natural()
