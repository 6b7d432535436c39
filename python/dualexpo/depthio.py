"""What a stereo user reads and writes around a disparity map: images of 8 to 16 bits, stereo
calibrations (Middlebury ``calib.txt``, KITTI ``calib_cam_to_cam.txt``, OpenCV YAML/JSON), depth in
metres, and outputs chosen by extension: PFM, KITTI 16-bit PNG, ``.npy``, PLY point clouds, and a
picture with a colour bar.

Depth: Z = f B / (d + doffs) (``doffs``: Middlebury's difference of the two principal points, 0
elsewhere); a point X = (u - cx) Z / f, Y = (v - cy) Z / f, with metres as the unit of B.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from .data.io import DataFormatError, atomic_path, write_npy, write_pfm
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


@dataclass(frozen=True)
class StereoCalib:
    """A rectified pair: focal length and principal point (px), baseline (m), ``doffs`` (px)."""

    focal_px: float
    baseline_m: float
    cx: float
    cy: float
    doffs: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("focal_px", "baseline_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidValueError(f"calib: {name} must be a finite number > 0, got {v!r} ({self.source})")
        for name in ("cx", "cy", "doffs"):
            if not np.isfinite(getattr(self, name)):
                raise InvalidValueError(f"calib: {name} must be finite, got {getattr(self, name)!r} ({self.source})")


def _numbers(text: str):
    return [float(x) for x in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)]


def _middlebury(text: str, path: str) -> StereoCalib:
    """Middlebury 2014 ``calib.txt``: cam0=[f 0 cx; 0 f cy; 0 0 1], doffs, baseline (mm)."""
    kv = dict(line.split("=", 1) for line in text.splitlines() if "=" in line)
    cam0 = _numbers(kv.get("cam0", ""))
    if len(cam0) != 9 or "baseline" not in kv:
        raise DataFormatError(f"calib: {path} has no cam0=[3x3] and baseline= lines (Middlebury calib.txt)")
    doffs = _numbers(kv.get("doffs", "0"))
    return StereoCalib(
        cam0[0], _numbers(kv["baseline"])[0] / 1000.0, cam0[2], cam0[5], doffs[0] if doffs else 0.0, path
    )


def _kitti(text: str, path: str) -> StereoCalib:
    """KITTI ``calib_cam_to_cam.txt`` (P_rect_02 / P_rect_03) or an object-benchmark calib (P2 / P3):
    B = (P2[0, 3] - P3[0, 3]) / f (m)."""
    rows = {}
    for line in text.splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            rows[k.strip()] = _numbers(v)
    for a, b in (("P_rect_02", "P_rect_03"), ("P2", "P3")):
        if len(rows.get(a, [])) == 12 and len(rows.get(b, [])) == 12:
            p2, p3 = rows[a], rows[b]
            f = p2[0]
            return StereoCalib(f, (p2[3] - p3[3]) / f if f else float("nan"), p2[2], p2[6], 0.0, path)
    raise DataFormatError(f"calib: {path} has no P_rect_02/P_rect_03 (or P2/P3) rows of 12 numbers (KITTI)")


def _opencv(path: str) -> StereoCalib:
    """OpenCV FileStorage (YAML or JSON): ``focal_px`` (or ``fx``, or a 3x3 ``K`` / ``camera_matrix``
    / ``M1``), ``baseline_m`` (or ``baseline``, m; or ``T``, the stereo translation, whose norm is
    taken in the unit ``T_unit_m`` says, default 1 m), optional ``cx``, ``cy``, ``doffs``."""
    import cv2

    try:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_AUTO)
    except cv2.error as e:
        raise DataFormatError(f"calib: OpenCV cannot read {path} as YAML or JSON ({str(e).strip()[:120]})") from None
    try:

        def num(*names):
            for n in names:
                node = fs.getNode(n)
                if not node.empty() and (node.isReal() or node.isInt()):
                    return float(node.real())
            return None

        def mat(*names):
            for n in names:
                node = fs.getNode(n)
                if not node.empty():
                    m = node.mat()
                    if m is not None:
                        return np.asarray(m, np.float64)
            return None

        k = mat("K", "camera_matrix", "M1")
        f, cx, cy = num("focal_px", "fx"), num("cx"), num("cy")
        if k is not None and k.shape == (3, 3):
            f, cx, cy = f or k[0, 0], cx if cx is not None else k[0, 2], cy if cy is not None else k[1, 2]
        b = num("baseline_m", "baseline")
        if b is None:
            t = mat("T")
            if t is not None and t.size == 3:
                b = float(np.linalg.norm(t)) * (num("T_unit_m") or 1.0)
        if f is None or b is None or cx is None or cy is None:
            raise DataFormatError(
                f"calib: {path} needs focal_px (or fx or K), cx, cy (or K) and baseline_m (or T) (OpenCV YAML/JSON)"
            )
        return StereoCalib(f, b, cx, cy, num("doffs") or 0.0, path)
    finally:
        fs.release()


def read_calib(path: "str | os.PathLike") -> StereoCalib:
    """A stereo calibration from a Middlebury ``calib.txt``, a KITTI calibration file or an OpenCV
    YAML/JSON file (by content: ``cam0=``, ``P_rect_02:`` / ``P2:``, else OpenCV FileStorage)."""
    path = str(path)
    try:
        text = Path(path).read_text(errors="replace")
    except FileNotFoundError:
        raise InvalidValueError(f"calib: {path!r} does not exist") from None
    except IsADirectoryError:
        raise InvalidValueError(f"calib: {path!r} is a folder, not a calibration file") from None
    if re.search(r"^\s*cam0\s*=", text, flags=re.M):
        return _middlebury(text, path)
    if re.search(r"^\s*(P_rect_02|P2)\s*:", text, flags=re.M):
        return _kitti(text, path)
    if path.lower().endswith((".yml", ".yaml", ".json", ".xml")) or text.lstrip().startswith(("%YAML", "{")):
        return _opencv(path)
    raise DataFormatError(
        f"calib: {path} is not a Middlebury calib.txt, a KITTI calibration or an OpenCV YAML/JSON file"
    )


def read_image(path: "str | os.PathLike", bits: Optional[int] = None) -> np.ndarray:
    """An image as the stereo model takes it: uint8, RGB (H, W, 3) or gray (H, W). 16-bit files are
    brought to 8 bits by dropping the low bits: ``bits`` is the camera's depth (default 16; a 12-bit
    camera's values 0..4095 need ``bits=12``)."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InvalidValueError(f"image: OpenCV could not read {str(path)!r} (missing, or not an image)")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if img.dtype == np.uint16:
        b = 16 if bits is None else int(bits)
        if not 9 <= b <= 16:
            raise InvalidValueError(f"bits: expected 9..16 for a 16-bit image, got {bits!r}")
        if int(img.max(initial=0)) >= 1 << b:
            raise InvalidValueError(f"bits: {str(path)!r} has values up to {int(img.max())}, beyond {b} bits")
        img = (img >> (b - 8)).astype(np.uint8)
    elif img.dtype != np.uint8:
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
    import cv2

    d = np.asarray(disp, np.float64)
    v = np.where(np.isfinite(d) & (d > 0), np.clip(np.round(d * 256.0), 1, 65535), 0).astype(np.uint16)
    with atomic_path(path) as tmp:  # the temporary keeps the .png that OpenCV picks the format by
        if not cv2.imwrite(str(tmp), v):
            raise InvalidValueError(f"out: could not write {str(path)!r}")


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
    from .evaluation.report import _plt

    check_figure_path("path", path)
    plt = _plt()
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
