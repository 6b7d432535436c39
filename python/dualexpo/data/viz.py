"""Pictures of the data: tone-mapped radiance, colour-coded disparity and flow, contact sheets."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np

__all__ = ["tonemap", "colour_disparity", "colour_flow", "contact_sheet"]


def tonemap(radiance: np.ndarray, stops: float = 14.0) -> np.ndarray:
    """Log tone mapping of linear radiance to [0, 1] RGB over ``stops`` below the 99.9th percentile."""
    y = radiance.mean(axis=2) if radiance.ndim == 3 else radiance
    top = float(np.percentile(y[np.isfinite(y)], 99.9)) or 1.0
    v = np.log2(np.maximum(radiance, top * 2.0**-stops) / top) / stops + 1.0
    return np.clip(v, 0.0, 1.0)


def colour_disparity(disp: np.ndarray, vmax: Optional[float] = None) -> np.ndarray:
    import matplotlib

    d = np.where(np.isfinite(disp), disp, 0.0)
    vmax = vmax or float(np.percentile(d, 99)) or 1.0
    return matplotlib.colormaps["magma"](np.clip(d / vmax, 0, 1))[..., :3]


def colour_flow(flow: np.ndarray, vmax: Optional[float] = None) -> np.ndarray:
    """Middlebury-style flow colours: hue = direction, saturation = magnitude."""
    import matplotlib.colors as mc

    u, v = flow[..., 0], flow[..., 1]
    mag = np.hypot(u, v)
    vmax = vmax or float(np.percentile(mag, 99)) or 1.0
    hsv = np.stack([(np.arctan2(-v, -u) / np.pi + 1) / 2, np.clip(mag / vmax, 0, 1), np.ones_like(u)], axis=2)
    return mc.hsv_to_rgb(hsv)


# The picture files the figures are written as (matplotlib's writers, by the name's suffix).
FIGURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pdf", ".svg")


def check_figure_path(arg: str, path: "str | Path") -> None:
    """A named error unless ``path`` is a picture name (``FIGURE_SUFFIXES``) in a folder that exists."""
    from ..errors import InvalidValueError

    if Path(path).suffix.lower() not in FIGURE_SUFFIXES:
        raise InvalidValueError(f"{arg}: {str(path)!r}: expected a .png, .jpg, .pdf or .svg name")
    if not Path(path).resolve().parent.is_dir():
        raise InvalidValueError(f"{arg}: the folder of {str(path)!r} does not exist")


def contact_sheet(
    rows: Sequence[Sequence[np.ndarray]], titles: Sequence[Sequence[str]], path: "str | Path", suptitle: str = ""
) -> None:
    """A grid of images (RGB float [0, 1], uint8, or 2-D) saved as ``path`` (``check_figure_path``)."""
    check_figure_path("path", path)
    from ..figures import pyplot

    plt = pyplot()

    nr, nc = len(rows), max(len(r) for r in rows)
    h, w = rows[0][0].shape[:2]
    fig, axes = plt.subplots(nr, nc, figsize=(3.2 * nc, 3.2 * nc * h / w * nr / nc + 0.4 * nr), squeeze=False)
    for i in range(nr):
        for j in range(nc):
            ax = axes[i][j]
            ax.axis("off")
            if j < len(rows[i]):
                img = rows[i][j]
                ax.imshow(img, cmap="gray" if img.ndim == 2 else None)
                ax.set_title(titles[i][j], fontsize=7)
    if suptitle:
        fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
