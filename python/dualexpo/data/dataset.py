"""Stereo videos with ground truth: the in-memory types, the loader, and split generation."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InvalidValueError
from . import io

__all__ = ["Calib", "Frame", "Video", "Dataset", "open_dataset", "write_video", "SPLITS", "parse_size"]

# Paper sizes (supplement): 1000 training videos of 20 frames, 200 test videos of 100 frames.
SPLITS = {"train": {"videos": 1000, "frames": 20, "seed": 0}, "test": {"videos": 200, "frames": 100, "seed": 1}}
# The FlyingThings-style world (``things.py``): two-frame scenes for training the backbone. Not the
# paper's (its training data are CARLA driving videos); seeds apart from the driving splits'.
SPLITS["things"] = {"videos": 2000, "frames": 2, "seed": 20}
# The same scenes under moderate light (``things.sample_scene(lighting="moderate")``): the
# single-exposure pretraining's world.
SPLITS["things_moderate"] = {"videos": 2000, "frames": 2, "seed": 20}
# The things worlds and their lighting (``things.LIGHTINGS``); every world a split can be rendered in.
THINGS_LIGHTING = {"things": "hdr", "things_moderate": "moderate"}
WORLDS = ("driving", *THINGS_LIGHTING)
# Each world's default frame size (width, height): the paper's 1280x384 for the driving videos, the
# things scenes' 448x320 (``generate``'s default and the command line's, stated here once).
WORLD_SIZE = {"driving": (1280, 384), **{w: (448, 320) for w in THINGS_LIGHTING}}


@dataclass(frozen=True)
class Calib:
    """Rectified stereo calibration: depth [m] = focal_px * baseline_m / disparity [px]."""

    width: int
    height: int
    focal_px: float
    baseline_m: float
    cx: float
    cy: float
    fps: float = 10.0
    hfov_deg: Optional[float] = None

    @classmethod
    def from_dict(cls, d: Dict, where: str = "calib") -> "Calib":
        try:
            c = cls(
                width=int(d["width"]),
                height=int(d["height"]),
                focal_px=float(d["focal_px"]),
                baseline_m=float(d["baseline_m"]),
                cx=float(d["cx"]),
                cy=float(d["cy"]),
                fps=float(d.get("fps", 10.0)),
                hfov_deg=d.get("hfov_deg"),
            )
        except (KeyError, TypeError, ValueError, OverflowError) as e:  # OverflowError: int(inf)
            raise io.DataFormatError(f"{where}: expected width, height, focal_px, baseline_m, cx, cy ({e})") from None
        vals = (c.width, c.height, c.focal_px, c.baseline_m, c.cx, c.cy, c.fps)
        if not (all(np.isfinite(vals)) and c.width > 0 and c.height > 0 and c.focal_px > 0 and c.baseline_m > 0):
            raise io.DataFormatError(
                f"{where}: expected finite values and positive width, height, focal_px and baseline_m, got {d}"
            )
        return c

    def as_dict(self) -> Dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}

    def depth(self, disparity: np.ndarray) -> np.ndarray:
        """Depth [m] from disparity [px]: inf where the disparity is 0 (at infinity) or unknown."""
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.focal_px * self.baseline_m / disparity
        return np.where(np.isfinite(disparity) & (disparity > 0), z, np.inf).astype(np.float32)


@dataclass
class Frame:
    """One stereo frame: radiance (H, W, 3) float32, disparity (H, W) px, flow (H, W, 2) px to the
    next frame, occlusion masks (True where the other view / the next frame cannot see the point)."""

    radiance_left: np.ndarray
    radiance_right: np.ndarray
    disparity_left: np.ndarray
    disparity_right: np.ndarray
    flow_left: np.ndarray
    flow_right: np.ndarray
    calib: Calib
    occlusion_left: Optional[np.ndarray] = None
    occlusion_right: Optional[np.ndarray] = None
    flow_occlusion_left: Optional[np.ndarray] = None
    flow_occlusion_right: Optional[np.ndarray] = None
    index: int = 0

    @property
    def depth_left(self) -> np.ndarray:
        return self.calib.depth(self.disparity_left)

    @property
    def depth_right(self) -> np.ndarray:
        return self.calib.depth(self.disparity_right)

    def valid_left(self) -> np.ndarray:
        """Pixels with usable disparity ground truth: finite and not occluded in the right view."""
        v = np.isfinite(self.disparity_left) & (self.disparity_left >= 0)  # a negative disparity is no match
        if self.occlusion_left is not None:
            v &= ~self.occlusion_left
        return v


def _read_frame(d: Path, calib: Calib, index: int) -> Frame:
    hw = (calib.height, calib.width)

    def read(name: str, ext: str, shape: tuple) -> np.ndarray:
        p = d / f"{name}.{ext}"
        a = io.read_pfm(p) if ext == "pfm" else io.read_npy(p)
        if a.shape != shape:
            raise io.DataFormatError(f"{p}: expected shape {shape}, got {a.shape}")
        # Real numbers only: a bool, integer-coded, complex, date or string array is not radiance.
        if a.dtype.kind != "f":
            raise io.DataFormatError(f"{p}: expected a float16/32/64 array, got dtype {a.dtype}")
        return a.astype(np.float32)

    def mask(name: str) -> Optional[np.ndarray]:
        p = d / f"{name}.png"
        if not p.exists():
            return None
        m = io.read_mask(p)
        if m.shape != hw:  # a (1, W) mask would broadcast over every row
            raise io.DataFormatError(f"{p}: expected a {hw[1]}x{hw[0]} mask, got {m.shape[1]}x{m.shape[0]}")
        return m

    v = {
        f"{k}_{s}": read(f"{k}_{s}", ext, hw + tail)
        for k, ext, tail in (("radiance", "npy", (3,)), ("disparity", "pfm", ()), ("flow", "npy", (2,)))
        for s in ("left", "right")
    }
    m = {f"{k}_{s}": mask(f"{k}_{s}") for k in ("occlusion", "flow_occlusion") for s in ("left", "right")}
    return Frame(calib=calib, index=index, **v, **m)


class Video(Sequence[Frame]):
    """A stereo video: a sequence of Frames (read lazily from disk, or held in memory), its calib and
    labels."""

    def __init__(
        self,
        calib: Calib,
        labels: Dict,
        frames: Optional[List[Frame]] = None,
        path: Optional[Path] = None,
        n_frames: Optional[int] = None,
    ) -> None:
        self.calib, self.labels, self.path = calib, labels, path
        self._frames = frames
        self._n = len(frames) if frames is not None else int(n_frames or 0)

    @classmethod
    def open(cls, path: "str | os.PathLike") -> "Video":
        p = Path(path)
        if not p.is_dir():
            raise InvalidValueError(f"path: expected a video folder, got {str(p)!r}")
        if not (p / "done.json").exists():
            raise io.DataFormatError(f"{p}: incomplete video (no done.json): generation did not finish")
        calib = Calib.from_dict(io.read_json(p / "calib.json"), str(p / "calib.json"))
        labels = io.read_json(p / "labels.json")
        n = len([q for q in p.iterdir() if q.is_dir() and q.name.isdigit()])
        if n == 0:
            raise io.DataFormatError(f"{p}: no frame folders")
        want = io.read_json(p / "done.json").get("frames")
        if isinstance(want, int) and want != n:
            raise io.DataFormatError(f"{p}: done.json records {want} frames, the folder holds {n}")
        return cls(calib, labels, path=p, n_frames=n)

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if not -self._n <= i < self._n:
            raise IndexError(f"frame {i} of a {self._n}-frame video")
        i %= self._n
        if self._frames is not None:
            return self._frames[i]
        return _read_frame(self.path / f"{i:06d}", self.calib, i)

    def __repr__(self) -> str:
        return f"Video({self.labels.get('name', self.path)}, {self._n} frames, {self.calib.width}x{self.calib.height})"


class Dataset(Sequence[Video]):
    """The videos of one split folder."""

    def __init__(self, videos: List[Video], path: Optional[Path] = None) -> None:
        self.videos, self.path = videos, path

    def __len__(self) -> int:
        return len(self.videos)

    def __getitem__(self, i):  # type: ignore[override]
        return self.videos[i]

    def __iter__(self) -> Iterator[Video]:
        return iter(self.videos)


def open_dataset(path: "str | os.PathLike", split: Optional[str] = None) -> Dataset:
    """The videos under ``path`` (a split folder of ``video_*`` folders, or its parent with ``split``).
    Incomplete videos (a generation still running or killed) are skipped."""
    p = Path(path)
    if split is not None:
        p = p / split
    if not p.is_dir():
        raise InvalidValueError(f"path: expected a dataset folder, got {str(p)!r}")
    dirs = sorted(q for q in p.iterdir() if q.is_dir() and q.name.startswith("video_"))
    if not dirs:
        raise InvalidValueError(f"path: no video_* folders in {str(p)!r}")
    return Dataset([Video.open(q) for q in dirs if (q / "done.json").exists()], p)


# Bumped when the renderer's output for a seed changes (2: cars in the ego lane stay ahead; 3: street
# furniture, `generate(furniture=False)` still renders version 2's scenes), so that `generate`
# re-renders videos made by an older version instead of resuming past them.
GENERATOR_VERSION = 3


def write_video(path: "str | os.PathLike", video: Video, generator: Optional[Dict] = None) -> None:
    """Writes a video in the documented format; done.json last."""
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    io.write_json(p / "calib.json", video.calib.as_dict())
    io.write_json(p / "labels.json", video.labels)
    for i in range(len(video)):
        _write_frame(p / f"{i:06d}", video[i])
    io.write_json(p / "done.json", {"frames": len(video), **(generator or {})})


def _write_frame(d: Path, f: Frame) -> None:
    d.mkdir(parents=True, exist_ok=True)
    io.write_npy(d / "radiance_left.npy", f.radiance_left.astype(np.float16))
    io.write_npy(d / "radiance_right.npy", f.radiance_right.astype(np.float16))
    io.write_pfm(d / "disparity_left.pfm", f.disparity_left)
    io.write_pfm(d / "disparity_right.pfm", f.disparity_right)
    io.write_npy(d / "flow_left.npy", f.flow_left.astype(np.float32))
    io.write_npy(d / "flow_right.npy", f.flow_right.astype(np.float32))
    for name in ("occlusion_left", "occlusion_right", "flow_occlusion_left", "flow_occlusion_right"):
        m = getattr(f, name)
        if m is not None:
            io.write_mask(d / f"{name}.png", m)


def parse_size(s: str) -> Tuple[int, int]:
    """'1280x384' -> (1280, 384)."""
    try:
        w, h = (int(v) for v in s.lower().split("x"))
    except ValueError:
        raise InvalidValueError(f"size: expected WIDTHxHEIGHT such as 1280x384, got {s!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InvalidValueError(f"size: expected 16..8192 pixels per side, got {s!r}")
    return w, h


def _video_seed(split_seed: int, index: int) -> int:
    return int(np.random.SeedSequence([split_seed, index]).generate_state(1, np.uint64)[0] >> 1)
