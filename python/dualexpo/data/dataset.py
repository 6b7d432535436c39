"""Stereo videos with ground truth: the in-memory types, the loader, and split generation."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InvalidValueError
from . import io

__all__ = ["Calib", "Frame", "Video", "Dataset", "open_dataset", "write_video", "generate", "SPLITS", "parse_size"]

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
        except (KeyError, TypeError, ValueError) as e:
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


def _scenes_made(done: Dict) -> Optional[bool]:
    """Whether the scenes a ``done.json`` describes have street furniture; None for a renderer whose
    scenes differ from both of this version's (version 2's are this version's without furniture)."""
    if done.get("generator") == GENERATOR_VERSION:
        return done.get("furniture")
    return False if done.get("generator") == 2 else None


def _is_current(done: Dict, seed: int, frames: int, size, furniture: bool, world: str = "driving") -> bool:
    """Whether a finished video's ``done.json`` is the one these settings render."""
    if world in THINGS_LIGHTING or done.get("world", "driving") != "driving":
        from .things import VERSION

        return (
            done.get("world") == world
            and done.get("generator") == VERSION
            and done.get("size") == list(size)
            and done.get("seed", seed) == seed
        )
    return (
        _scenes_made(done) is furniture
        and done.get("frames") == frames
        and done.get("size") == list(size)
        and done.get("seed", seed) == seed
    )


def _check_finished(root: Path, jobs, overwrite: bool) -> None:
    """Finished videos that these settings would render again (other frames, size, scenes or
    renderer) are deleted only with ``overwrite``; otherwise a named error lists them."""
    if overwrite:
        return
    stale = []
    for _, index, seed, frames, size, furniture, world in jobs:
        p = root / f"video_{index:05d}" / "done.json"
        if p.exists():
            try:
                done = io.read_json(p)
            except io.DataFormatError:
                continue  # a damaged record marks no finished work
            if not _is_current(done, seed, frames, size, furniture, world):
                stale.append(f"{p.parent.name} ({done.get('frames')} frames at {done.get('size')})")
    if stale:
        raise InvalidValueError(
            f"out: {root} holds {len(stale)} finished videos rendered with other settings ({', '.join(stale[:3])}"
            f"{', ...' if len(stale) > 3 else ''}); rendering would delete them: pass overwrite (--overwrite) or "
            f"render into another folder"
        )


def _make_one(args) -> Tuple[int, float, int]:
    """Worker: renders and writes one synthetic video (skipped if already complete)."""
    from .videogen import synthetic_video

    out, index, seed, frames, size, furniture, world = args
    d = Path(out) / f"video_{index:05d}"
    if (d / "done.json").exists():
        try:
            done = io.read_json(d / "done.json")
        except io.DataFormatError:
            done = {}
        # Renders from before the seed was recorded carry none: ``generate`` checks the split's seed.
        if _is_current(done, seed, frames, size, furniture, world):
            return index, 0.0, 0
    if d.exists():  # unfinished, or made by another renderer version, scenes, length or size: render again
        import shutil

        shutil.rmtree(d)
    t = time.perf_counter()
    if world in THINGS_LIGHTING:
        from .things import VERSION, things_video

        video = things_video(seed, size, name=d.name, lighting=THINGS_LIGHTING[world])
        record = {"generator": VERSION, "world": world, "size": list(size), "seed": seed}
    else:
        video = synthetic_video(seed, frames, size, name=d.name, furniture=furniture)
        record = {"generator": GENERATOR_VERSION, "size": list(size), "seed": seed, "furniture": furniture}
    write_video(d, video, generator=record)
    nbytes = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
    return index, time.perf_counter() - t, nbytes


def _check_split_seed(root: Path, seed: int) -> None:
    """A folder that holds a split rendered with another seed is refused (its finished videos would
    otherwise be taken for this seed's, or deleted to render them again): a named error instead."""
    g = root / "generation.json"
    if not g.exists() or not any(root.glob("video_*/done.json")):
        return
    try:
        before = io.read_json(g).get("seed")
    except io.DataFormatError:
        return
    if before is not None and int(before) != seed:
        raise InvalidValueError(
            f"seed: {root} holds videos rendered with seed {before}, not {seed}; "
            f"render seed {seed} into another folder (or delete that one)"
        )


def generate(
    out: "str | os.PathLike",
    split: str = "train",
    videos: Optional[int] = None,
    frames: Optional[int] = None,
    size: Tuple[int, int] = (1280, 384),
    seed: Optional[int] = None,
    workers: Optional[int] = None,
    progress: bool = True,
    furniture: bool = True,
    overwrite: bool = False,
    world: Optional[str] = None,
) -> Dict:
    """Renders a split into ``out/<split>/video_NNNNN``: deterministic per (seed, index), resumable
    (finished videos are skipped), parallel over videos. Finished videos of other settings (frames,
    size, scenes) are rendered again only with ``overwrite``; without it that is a named error.
    ``furniture=False`` renders the scenes without street furniture (generator version 2's).
    ``world``: "driving" (the street videos, default), "things" (``things.py``'s two-frame scenes;
    the default of split "things") or "things_moderate" (the same scenes under moderate light; the
    default of split "things_moderate"). Returns timing and size statistics."""
    if split not in SPLITS:
        raise InvalidValueError(f"split: expected one of {sorted(SPLITS)}, got {split!r}")
    world = world or (split if split in THINGS_LIGHTING else "driving")
    if world not in WORLDS:
        raise InvalidValueError(f"world: expected one of {list(WORLDS)}, got {world!r}")
    cfg = SPLITS[split]
    videos = cfg["videos"] if videos is None else int(videos)
    frames = cfg["frames"] if frames is None else int(frames)
    seed = cfg["seed"] if seed is None else int(seed)
    if videos < 1 or frames < 1:
        raise InvalidValueError(f"videos, frames: expected >= 1, got {videos}, {frames}")
    if seed < 0:
        raise InvalidValueError(f"seed: expected an integer >= 0, got {seed}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidValueError(f"workers: expected an integer >= 1 (None: every CPU), got {workers!r}")
    if world in THINGS_LIGHTING and frames != 2:
        raise InvalidValueError(f"frames: the things world renders scenes of 2 frames, got {frames}")
    if len(size) != 2 or not all(16 <= int(s) <= 8192 for s in size):
        raise InvalidValueError(f"size: expected (width, height) of 16..8192 pixels each, got {tuple(size)}")
    if not isinstance(furniture, (bool, np.bool_)):
        raise InvalidValueError(f"furniture: expected True or False, got {furniture!r}")
    root = Path(out) / split
    root.mkdir(parents=True, exist_ok=True)
    _check_split_seed(root, seed)
    jobs = [(str(root), i, _video_seed(seed, i), frames, size, bool(furniture), world) for i in range(videos)]
    _check_finished(root, jobs, overwrite)
    workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    t0 = time.perf_counter()
    done = []
    it: Iterator
    if workers == 1:
        it = map(_make_one, jobs)
    else:
        import multiprocessing as mp

        from .._procs import quiet_worker

        pool = mp.get_context("fork" if hasattr(os, "fork") else "spawn").Pool(workers, initializer=quiet_worker)
        it = pool.imap_unordered(_make_one, jobs)
    ok = False
    try:
        if progress:
            try:
                from tqdm import tqdm

                it = tqdm(it, total=len(jobs), desc=f"dataset {split}", unit="video")
            except ImportError:
                pass
        for r in it:
            done.append(r)
        ok = True
    finally:
        if workers != 1:
            # Interrupted (Ctrl-C) or failed: the workers stop now, the finished videos stay (each is
            # complete once its done.json is written; an unfinished one is rendered again on resume).
            pool.close() if ok else pool.terminate()
            pool.join()
    made = [r for r in done if r[1] > 0]
    n_frames = len(made) * frames
    wall = time.perf_counter() - t0
    stats = {
        "split": split,
        "videos": videos,
        "frames_per_video": frames,
        "size": list(size),
        "seed": seed,
        "furniture": bool(furniture),
        "world": world,
        "rendered_videos": len(made),
        "skipped_videos": len(done) - len(made),
        "wall_s": round(wall, 2),
        "frames_per_s": round(n_frames / wall, 3) if made else None,
        "bytes_per_frame": int(sum(r[2] for r in made) / n_frames) if made else None,
    }
    io.write_json(root / "generation.json", stats)
    return stats
