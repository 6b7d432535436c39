"""On-disk format of dualexpo's stereo videos, and its reader.

One folder per video::

    video_00042/
        calib.json        {"width", "height", "focal_px", "cx", "cy", "baseline_m", "hfov_deg", "fps"}
        labels.json       {"seed", "time_of_day", "furniture", "events": [{"type", "frame"}], "dr_db": [...], ...}
        000000/           one folder per frame
            radiance_left.npy, radiance_right.npy   float16 (H, W, 3) scene-linear RGB
            disparity_left.pfm, disparity_right.pfm  float32 (H, W) px, Middlebury PFM (bottom-up rows,
                                                     little-endian); 0 = at infinity (sky), inf = unknown
            flow_left.npy, flow_right.npy            float32 (H, W, 2) px, frame t -> t+1 (x, y)
            occlusion_left.png, occlusion_right.png  uint8 (H, W), 255 where the other view cannot see
            flow_occlusion_left.png, ..._right.png   uint8, 255 where the flow's target is hidden at t+1
        done.json         written last: the video is complete (generation resumes past it); it records
                          the generator version, size, seed and whether the scenes have street furniture

Every file is written under a temporary name and renamed, so a killed run leaves no partial file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import tokenize
from pathlib import Path
from typing import Any, Dict

import numpy as np

from ..errors import DataFormatError, InvalidValueError, ShapeError  # DataFormatError: also named here

__all__ = [
    "DataFormatError",
    "write_pfm",
    "read_pfm",
    "write_json",
    "read_json",
    "write_npy",
    "read_npy",
    "write_mask",
    "read_mask",
    "atomic_path",
    "read_exr",
    "write_exr",
    "MAX_ELEMENTS",
    "file_sha256",
    "write_png",
]


def file_sha256(path: "str | os.PathLike") -> str:
    """SHA-256 of a file's bytes (hex), read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class atomic_path:
    """Context manager giving a temporary path beside ``path``, renamed onto it on success."""

    def __init__(self, path: "str | os.PathLike") -> None:
        self.path = Path(path)

    @staticmethod
    def remove_stale(folder: "str | os.PathLike") -> None:
        """Removes the temporaries in ``folder`` that a process killed between their creation and
        the rename left behind (never a complete file). Call it only where no other writer is busy."""
        for p in Path(folder).glob(".*.tmp*"):
            p.unlink(missing_ok=True)

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp" + self.path.suffix, dir=self.path.parent)
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            # mkstemp makes the file 0600; give it the permissions a plain open() would have.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def write_pfm(path: "str | os.PathLike", img: np.ndarray) -> None:
    """A float32 (H, W) map as PFM ('Pf', bottom-to-top rows, negative scale = little-endian)."""
    a = np.asarray(img, dtype="<f4")
    if a.ndim != 2:
        raise ShapeError(f"img: expected an (H, W) map for PFM, got shape {a.shape}")
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(b"Pf\n%d %d\n-1.0\n" % (a.shape[1], a.shape[0]))
        f.write(np.ascontiguousarray(a[::-1]).tobytes())


def read_pfm(path: "str | os.PathLike") -> np.ndarray:
    """A PFM file ('Pf' gray or 'PF' colour) as float32, rows top to bottom."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            kind = f.readline().strip()
            if kind not in (b"Pf", b"PF"):
                raise DataFormatError(f"{p}: not a PFM file (header {kind[:8]!r})")
            dims = f.readline().split()
            scale = float(f.readline().strip())
            # The scale's sign is the byte order; 0 or NaN says neither (a damaged header).
            if not (math.isfinite(scale) and scale != 0.0):
                raise DataFormatError(
                    f"{p}: PFM scale {scale} (expected a finite non-zero number: its sign is the byte order)"
                )
            w, h = int(dims[0]), int(dims[1])
            c = 3 if kind == b"PF" else 1
            if not (0 < w <= 1 << 16 and 0 < h <= 1 << 16):
                raise DataFormatError(f"{p}: implausible PFM size {w}x{h}")
            data = f.read()
    except (OSError, ValueError, IndexError) as e:
        if isinstance(e, DataFormatError):
            raise
        raise DataFormatError(f"{p}: unreadable PFM ({e})") from None
    n = w * h * c * 4
    if len(data) < n:
        raise DataFormatError(f"{p}: truncated PFM: {len(data)} of {n} data bytes")
    a = (
        np.frombuffer(data[:n], dtype="<f4" if scale < 0 else ">f4").reshape(h, w, c)
        if c == 3
        else np.frombuffer(data[:n], dtype="<f4" if scale < 0 else ">f4").reshape(h, w)
    )
    return np.ascontiguousarray(a[::-1]).astype(np.float32)


def write_json(path: "str | os.PathLike", obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1))


def read_json(path: "str | os.PathLike") -> Dict:
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise DataFormatError(f"{p}: missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataFormatError(f"{p}: corrupt JSON ({e})") from None


def write_npy(path: "str | os.PathLike", a: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, a, allow_pickle=False)


# The largest array a reader will allocate for one file (elements); a header that claims more is
# refused before any allocation.
MAX_ELEMENTS = 1 << 30


def read_npy(path: "str | os.PathLike") -> np.ndarray:
    """A .npy array (no pickles); the header's shape is checked against the file's size and
    ``MAX_ELEMENTS`` before the data is read."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version in ((2, 0), (3, 0)):  # 3.0 differs only in utf-8 field names
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise DataFormatError(f"{p}: unknown .npy format version {version}")
            if dtype.hasobject:
                raise DataFormatError(f"{p}: .npy holds Python objects (refused: no pickles)")
            n = int(np.prod(shape, dtype=np.float64))
            if n > MAX_ELEMENTS:
                raise DataFormatError(f"{p}: .npy header claims {shape} ({n:.3g} elements; at most {MAX_ELEMENTS})")
            need = f.tell() + n * dtype.itemsize
        if p.stat().st_size < need:
            raise DataFormatError(f"{p}: truncated .npy: {p.stat().st_size} of {need} bytes")
        return np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise DataFormatError(f"{p}: missing") from None
    except (ValueError, OSError, EOFError, SyntaxError, TypeError, tokenize.TokenError) as e:
        # numpy parses the header with Python's tokenizer: a damaged one raises TokenError.
        raise DataFormatError(f"{p}: corrupt or truncated .npy ({e})") from None


def write_exr(path: "str | os.PathLike", img: np.ndarray) -> None:
    """A float32 (H, W, 3) RGB or (H, W) map as OpenEXR (ZIP compression), through the OpenEXR package."""
    import OpenEXR

    a = np.ascontiguousarray(img, dtype=np.float32)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3) or a.size == 0:
        raise ShapeError(f"img: expected a non-empty (H, W) or (H, W, 3) map, got {a.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGB" if a.ndim == 3 else "Y": a}) as f:
            f.write(str(tmp))


def read_exr(path: "str | os.PathLike") -> np.ndarray:
    """An OpenEXR file as float32: (H, W, 3) from R, G, B channels, (H, W) from one channel. The size
    in the header is checked against ``MAX_ELEMENTS`` before the pixels are decoded."""
    try:
        import OpenEXR
    except ImportError:
        raise InvalidValueError("path: reading .exr needs the OpenEXR package (pip install OpenEXR)") from None
    p = Path(path)
    if not p.is_file():
        raise DataFormatError(f"{p}: missing")
    try:
        with OpenEXR.File(str(p), header_only=True) as f:
            (x0, y0), (x1, y1) = (tuple(int(v) for v in c) for c in f.header()["dataWindow"])
    except Exception as e:  # the binding raises RuntimeError for anything it cannot parse
        raise DataFormatError(f"{p}: not a readable OpenEXR file ({e})") from None
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if not (0 < w and 0 < h and w * h * 4 <= MAX_ELEMENTS):
        raise DataFormatError(f"{p}: implausible OpenEXR size {w}x{h}")
    try:
        with OpenEXR.File(str(p), separate_channels=True) as f:
            ch = {k: v.pixels for k, v in f.channels().items()}
    except Exception as e:
        raise DataFormatError(f"{p}: corrupt or truncated OpenEXR ({e})") from None
    names = [c for c in ("R", "G", "B") if c in ch]
    if len(names) == 3:
        out = np.stack([ch[c] for c in names], axis=-1)
    elif len(ch) == 1:
        out = next(iter(ch.values()))
    else:
        raise DataFormatError(f"{p}: expected R, G, B channels or a single channel, got {sorted(ch)}")
    out = np.asarray(out, dtype=np.float32)
    if out.shape[:2] != (h, w):
        raise DataFormatError(f"{p}: pixels {out.shape} do not match the header's {w}x{h}")
    return np.ascontiguousarray(out)


def write_png(path: "str | os.PathLike", img: np.ndarray) -> None:
    """``img`` (uint8 or uint16; gray, or 3 channels in OpenCV's BGR order) as a PNG, written
    atomically. Encoded by OpenCV and written by Python, so that a full disk, a read-only file system
    or a missing permission is an OSError with its reason (``cv2.imwrite`` only returns False)."""
    import cv2

    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise InvalidValueError(f"path: OpenCV could not encode a {img.dtype} {img.shape} image as PNG for {path}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(png.tobytes())


def write_mask(path: "str | os.PathLike", mask: np.ndarray) -> None:
    write_png(path, np.where(mask, 255, 0).astype(np.uint8))


def read_mask(path: "str | os.PathLike") -> np.ndarray:
    import cv2

    p = Path(path)
    if not p.is_file():
        raise DataFormatError(f"{p}: missing")
    m = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if m is None or m.ndim != 2:
        raise DataFormatError(f"{p}: corrupt mask PNG")
    return m > 127
