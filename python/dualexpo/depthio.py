"""What a stereo user reads and writes around a disparity map: images of 8 to 16 bits, stereo
calibrations (Middlebury ``calib.txt``, KITTI ``calib_cam_to_cam.txt``, OpenCV YAML/JSON; parsed in
``dualexpo.calib``, whose ``StereoCalib`` and ``read_calib`` this module re-exports), depth in metres,
and outputs chosen by extension: PFM, KITTI 16-bit PNG, ``.npy``, PLY point clouds, and a picture with
a colour bar.

Depth: Z = f B / (d + doffs) (``doffs``: Middlebury's difference of the two principal points, 0
elsewhere); a point X = (u - cx) Z / f, Y = (v - cy) Z / f, with metres as the unit of B.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from .calib import StereoCalib, read_calib
from .data.io import DataFormatError, atomic_path, write_npy, write_pfm, write_png
from .errors import InvalidValueError

__all__ = [
    "StereoCalib",
    "read_calib",
    "read_image",
    "depth_m",
    "write_disparity",
    "write_kitti_png",
    "read_kitti_png",
    "write_ply",
    "save_picture",
    "OUTPUTS",
]

# The outputs ``write_disparity`` writes, by extension.
OUTPUTS = {
    ".pfm": "disparity, float32 PFM (px)",
    ".png": "KITTI 16-bit PNG: round(disparity x 256), 0 = no disparity",
    ".npy": "disparity, float32 .npy (px)",
    ".ply": "coloured point cloud in metres (needs a calibration)",
}


def read_image(path: "str | os.PathLike", bits: Optional[int] = None) -> np.ndarray:
    """An image as the stereo model takes it: uint8, RGB (H, W, 3) or gray (H, W). 16-bit files are
    brought to 8 bits by dropping the low bits: ``bits`` is the camera's depth, 8..16 (default 16; a
    12-bit camera's values 0..4095 need ``bits=12``); a 16-bit file whose values all fit in 12 bits, read
    with the default, warns (``UserWarning``) that it comes out dark. 8-bit files are returned as they
    are, with ``bits`` None or 1..8. ``bits`` outside 1..16, or beyond the file's own depth, is an
    ``InvalidValueError``."""
    import cv2

    if bits is not None and (
        isinstance(bits, (bool, np.bool_)) or not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 16
    ):
        raise InvalidValueError(f"bits: expected None or an integer 1..16 (the camera's bit depth), got {bits!r}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InvalidValueError(f"image: OpenCV could not read {str(path)!r} (missing, or not an image)")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if img.dtype == np.uint16:
        b = 16 if bits is None else int(bits)
        if not 8 <= b <= 16:
            raise InvalidValueError(f"bits: expected 8..16 for a 16-bit image, got {bits!r} for {str(path)!r}")
        top = int(img.max(initial=0))
        if top >= 1 << b:
            raise InvalidValueError(f"bits: {str(path)!r} has values up to {top}, beyond {b} bits")
        if b == 16 and top < 1 << 12:
            # Such files are 8- to 12-bit data in a 16-bit container; read as 16 bits they are near black.
            warnings.warn(
                f"image: {str(path)!r} is a 16-bit file whose maximum value is {top}, so read as 16 bits "
                f"(bits={bits!r}) it comes out at most {top >> 8} of 255; if the camera has fewer bits, give "
                f"them (--bits / bits={max(8, top.bit_length())})",
                UserWarning,
                stacklevel=2,
            )
        img = (img >> (b - 8)).astype(np.uint8)
    elif img.dtype == np.uint8:
        if bits is not None and bits > 8:
            raise InvalidValueError(f"bits: {str(path)!r} is an 8-bit image: expected None or 1..8, got {bits!r}")
    else:
        raise InvalidValueError(f"image: expected an 8- or 16-bit image, got {img.dtype} in {str(path)!r}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return np.ascontiguousarray(img[..., ::-1]) if img.ndim == 3 else img


def depth_m(disp: np.ndarray, calib: StereoCalib) -> np.ndarray:
    """Depth in metres, float32; NaN where d + doffs <= 0 or d is not finite."""
    d = np.asarray(disp, np.float64) + calib.doffs
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(np.isfinite(d) & (d > 0), calib.focal_px * calib.baseline_m / d, np.nan)
    return z.astype(np.float32)


def write_kitti_png(path: "str | os.PathLike", disp: np.ndarray) -> None:
    """KITTI's 16-bit disparity PNG: round(d x 256); 0 where d <= 0 or not finite (no disparity);
    values beyond 255.996 px are clipped to 65535."""
    d = np.asarray(disp, np.float64)
    v = np.where(np.isfinite(d) & (d > 0), np.clip(np.round(d * 256.0), 1, 65535), 0).astype(np.uint16)
    write_png(path, v)


def read_kitti_png(path: "str | os.PathLike") -> np.ndarray:
    """A KITTI 16-bit disparity PNG as float32 px, NaN where 0 (no disparity)."""
    import cv2

    v = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if v is None or v.dtype != np.uint16 or v.ndim != 2:
        raise DataFormatError(f"{path}: expected a 16-bit single-channel KITTI disparity PNG")
    return np.where(v > 0, v.astype(np.float32) / 256.0, np.nan).astype(np.float32)


def write_ply(
    path: "str | os.PathLike", disp: np.ndarray, image: Optional[np.ndarray], calib: StereoCalib, max_depth_m=None
) -> int:
    """A binary little-endian PLY of the points with a finite depth (below ``max_depth_m`` where
    given), coloured from ``image`` (RGB or gray, the left view) where given. Returns the count."""
    z = depth_m(disp, calib)
    h, w = z.shape
    keep = np.isfinite(z) & ((z < max_depth_m) if max_depth_m else True)
    v, u = np.nonzero(keep)
    zz = z[keep].astype(np.float64)
    pts = np.stack([(u - calib.cx) * zz / calib.focal_px, (v - calib.cy) * zz / calib.focal_px, zz], 1)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if image is not None:
        img = np.asarray(image)
        if img.shape[:2] != (h, w):
            raise InvalidValueError(f"image: expected the disparity's size {h}x{w} for the colours, got {img.shape}")
        rgb = np.repeat(img[..., None], 3, 2) if img.ndim == 2 else img[..., :3]
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.empty(len(zz), dtype=fields)
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if image is not None:
        c = rgb[keep]
        rec["red"], rec["green"], rec["blue"] = c[:, 0], c[:, 1], c[:, 2]
    names = {"<f4": "float", "u1": "uchar"}
    header = "ply\nformat binary_little_endian 1.0\ncomment dualexpo depth (metres)\n"
    header += f"element vertex {len(rec)}\n" + "".join(f"property {names[t]} {n}\n" for n, t in fields)
    header += "end_header\n"
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(rec.tobytes())
    return len(rec)


def write_disparity(
    path: "str | os.PathLike",
    disp: np.ndarray,
    image: Optional[np.ndarray] = None,
    calib: Optional[StereoCalib] = None,
) -> None:
    """``disp`` written as ``path``'s extension says (``OUTPUTS``)."""
    ext = Path(path).suffix.lower()
    if ext not in OUTPUTS:
        raise InvalidValueError(f"out: {str(path)!r}: expected one of {sorted(OUTPUTS)} ({OUTPUTS})")
    if ext == ".pfm":
        write_pfm(path, np.asarray(disp, np.float32))
    elif ext == ".npy":
        write_npy(path, np.asarray(disp, np.float32))
    elif ext == ".png":
        write_kitti_png(path, disp)
    else:
        if calib is None:
            raise InvalidValueError(f"out: {str(path)!r}: a point cloud needs a calibration (--calib)")
        write_ply(path, disp, image, calib)


def save_picture(
    path: "str | os.PathLike",
    disp: np.ndarray,
    calib: Optional[StereoCalib] = None,
    value_range: Optional[Tuple[float, float]] = None,
    title: Optional[str] = None,
) -> Tuple[float, float]:
    """The disparity (or, with ``calib``, the depth in m) as a picture with a colour bar in its unit,
    over ``value_range`` (default: the 1st to 99th percentile). Returns the range used."""
    from .data.viz import check_figure_path
    from .figures import pyplot

    check_figure_path("path", path)
    plt = pyplot()
    if calib is not None:
        v, unit, cmap = depth_m(disp, calib), "depth (m)", "viridis_r"
    else:
        v, unit, cmap = np.asarray(disp, np.float32), "disparity (px)", "magma"
    fin = v[np.isfinite(v)]
    if value_range is None:
        lo, hi = (float(np.percentile(fin, 1)), float(np.percentile(fin, 99))) if fin.size else (0.0, 1.0)
    else:
        lo, hi = (float(x) for x in value_range)
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        lo, hi = (lo, lo + 1.0) if np.isfinite(lo) else (0.0, 1.0)
    h, w = v.shape
    fig, ax = plt.subplots(figsize=(max(4.0, 6.0 * w / max(h, 1) * 0.75), 4.0), dpi=120)
    im = ax.imshow(np.ma.masked_invalid(v), cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label=unit, fraction=0.046, pad=0.03)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".").lower() or "png")
    plt.close(fig)
    return lo, hi
