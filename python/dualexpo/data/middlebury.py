"""HDR stereo videos built from real Middlebury 2006 pairs with real ground truth.

Each scene (``shared/data/middlebury2006_thirdsize/<Scene>``: view1/view5 and disp1/disp5, disparity
= value / 3, 0 unknown) becomes a video:

1. the 8-bit images are linearised (inverse sRGB) and taken as albedo-like reflectance;
2. a high-DR illumination is applied (documented below, 10-16 stops with the reflectance): a dim
   ambient level, 2-3 spotlights (Gaussian pools 2^5-2^8 above ambient), a shadow band (2^-3), and a
   bright window (2^11-2^12), which switches on at the middle frame (event ``window_on``). The map is
   defined on the left view; the right view's illumination at x_r is the left's at x_r + d_r, so both
   views see the same light on the same surface point;
3. camera motion is a common integer image shift per frame (a smooth random walk within +-8 px):
   both views are cropped at the same moving window, so disparity stays exact and the optical flow is
   the constant shift between crops.

Calibration: focal length 3740 / 3 px and baseline 0.16 m (Middlebury 2006 at third size); depth is
f B / d without the datasets' disparity offset, a proxy that keeps depth errors comparable across
methods. Cite Scharstein & Pal (CVPR 2007) and Hirschmueller & Scharstein (CVPR 2007).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..errors import InvalidValueError
from ..scenes import shared_data_dir
from .dataset import Calib, Frame, Video
from .videogen import dynamic_range_db

__all__ = ["middlebury_videos", "scene_names", "load_scene", "MARGIN", "VALIDATION"]

# The declared validation subset of the 15 scenes in ../shared (every third by name, from the
# first): choices (checkpoints, settings) are made on these; the other ten are only tested on.
VALIDATION = ("Baby1", "Bowling1", "Cloth2", "Lampshade1", "Plastic")

MARGIN = 8
FOCAL_PX = 3740.0 / 3.0
BASELINE_M = 0.16


def _root(root) -> Optional[Path]:
    if root is not None:
        return Path(root)
    d = shared_data_dir()
    return None if d is None else d / "middlebury2006_thirdsize"


def scene_names(root=None) -> List[str]:
    r = _root(root)
    if r is None or not r.is_dir():
        return []
    return sorted(p.name for p in r.iterdir() if (p / "view1.png").exists())


def _linear(img8: np.ndarray) -> np.ndarray:
    x = img8.astype(np.float32) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _fill_rows(d: np.ndarray) -> np.ndarray:
    """Unknown disparities (NaN) filled from the nearest known one to the left in the row, else right."""
    out = d.copy()
    h, w = d.shape
    idx = np.where(np.isfinite(d), np.arange(w)[None, :], 0)
    np.maximum.accumulate(idx, axis=1, out=idx)
    out = np.take_along_axis(np.nan_to_num(d, nan=0.0), idx, axis=1)
    first = np.isfinite(d).argmax(axis=1)
    lead = np.arange(w)[None, :] < first[:, None]
    fill = np.take_along_axis(np.nan_to_num(d, nan=0.0), first[:, None], axis=1)
    return np.where(lead, fill, out)


def _illumination(
    h: int, w: int, rng: np.random.Generator, window_on: bool, xs: np.ndarray, ys: np.ndarray, params: dict
) -> np.ndarray:
    """The illumination at left-view coordinates (xs, ys)."""
    light = np.full(xs.shape, params["ambient"], np.float32)
    for cx, cy, sigma, gain in params["spots"]:
        light += params["ambient"] * gain * np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma**2))
    y0, y1 = params["shadow"]
    light *= np.where((ys > y0) & (ys < y1), 2.0**-3, 1.0)
    if window_on:
        x0, x1, wy0, wy1, gain = params["window"]
        light = np.where((xs > x0) & (xs < x1) & (ys > wy0) & (ys < wy1), params["ambient"] * gain, light)
    return light.astype(np.float32)


def _window(rng: np.random.Generator, w: int, h: int) -> tuple:
    """A bright window covering 8-18% of the view in its upper half: (x0, x1, y0, y1, gain)."""
    ww, wh = rng.uniform(0.25, 0.4) * w, rng.uniform(0.3, 0.45) * h
    x0, y0 = rng.uniform(0, w - ww), rng.uniform(0, h / 2 - wh / 2)
    return (x0, x0 + ww, y0, y0 + wh, 2.0 ** rng.uniform(11, 12))


def load_scene(name: str, root=None):
    """One scene as stored: (left, right) 8-bit RGB (H, W, 3) and the ground truth (disp1, disp5) in
    px, float32 with NaN where unknown (stored value / 3, 0 = unknown)."""
    import cv2

    r = _root(root)
    path = None if r is None else r / name
    if path is None or not path.is_dir():
        raise InvalidValueError(f"scenes: {name!r} is not under {r}")

    def img(file):
        a = cv2.imread(str(path / file), cv2.IMREAD_UNCHANGED)
        if a is None:
            raise InvalidValueError(f"root: could not read {path / file}")
        return a

    left = np.ascontiguousarray(img("view1.png")[..., ::-1])
    right = np.ascontiguousarray(img("view5.png")[..., ::-1])
    d1 = img("disp1.png").astype(np.float32)
    d5 = img("disp5.png").astype(np.float32)
    d1 = np.where(d1 > 0, d1 / 3.0, np.nan)
    d5 = np.where(d5 > 0, d5 / 3.0, np.nan)
    if left.shape != right.shape or d1.shape != left.shape[:2] or d5.shape != left.shape[:2]:
        raise InvalidValueError(f"root: mismatched image and disparity sizes in {path}")
    return left, right, d1, d5


# ``middlebury_videos(lighting=...)``: the HDR illumination below, or one uniform light at its
# spotlights' level (the same scenes, camera motion and seeds: the scene evenly and well lit).
LIGHTINGS = ("hdr", "uniform")


def middlebury_videos(
    root=None, frames: int = 20, seed: int = 0, scenes: Optional[Sequence[str]] = None, lighting: str = "hdr"
) -> List[Video]:
    """One video per scene (all scenes by default); [] where the data is absent."""
    if lighting not in LIGHTINGS:
        raise InvalidValueError(f"lighting: expected one of {LIGHTINGS}, got {lighting!r}")
    names = scene_names(root) if scenes is None else list(scenes)
    out = []
    for k, name in enumerate(names):
        out.append(_video(name, root, frames, _scene_seed(seed, k), lighting))
    return out


def _scene_seed(seed: int, k: int) -> int:
    """The seed of scene ``k`` (in ``scene_names`` order) of the videos of ``seed``."""
    return int(seed) * 1000 + k


# What a stored Middlebury-based video's done.json records, besides its frames.
WORLD = "middlebury"


def generate_middlebury(
    out: "str | Path",
    frames: int = 20,
    seed: int = 0,
    videos: Optional[int] = None,
    root=None,
    overwrite: bool = False,
    progress: bool = True,
) -> Dict:
    """Writes the Middlebury-based videos (the first ``videos`` scenes; all by default) into
    ``out/middlebury/video_<Scene>``, one scene at a time. Resumable: a finished video of the same
    frames and seed is kept; finished videos of other settings (or of a version that did not record
    them) are rendered again only with ``overwrite``, otherwise a named error lists them. Returns
    {"rendered", "skipped", "out"}; raises a named error where the data is absent."""
    import shutil

    from . import io
    from .dataset import write_video

    for name, v, lo in (("frames", frames, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise InvalidValueError(f"{name}: expected an integer >= {lo}, got {v!r}")
    names = scene_names(root)
    if not names:
        raise InvalidValueError(
            "split: the Middlebury-based videos need shared/data/middlebury2006_thirdsize, absent here"
        )
    if videos is not None:
        if isinstance(videos, bool) or not isinstance(videos, (int, np.integer)) or not 1 <= videos <= len(names):
            raise InvalidValueError(f"videos: expected an integer in [1, {len(names)}] (the scenes), got {videos!r}")
        names = names[: int(videos)]
    dest = Path(out) / WORLD
    record = lambda k: {"world": WORLD, "seed": int(seed), "scene_seed": _scene_seed(seed, k)}  # noqa: E731
    todo, stale = [], []
    for k, name in enumerate(names):
        d = dest / f"video_{name}"
        done = None
        if (d / "done.json").exists():
            try:
                done = io.read_json(d / "done.json")
            except io.DataFormatError:
                done = None  # a damaged record marks no finished work
        if done is not None and done == {"frames": int(frames), **record(k)}:
            continue
        if done is not None and not overwrite:
            stale.append(f"{d.name} ({done.get('frames')} frames, seed {done.get('seed', 'not recorded')})")
        todo.append((k, name, d))
    if stale:
        raise InvalidValueError(
            f"out: {dest} holds {len(stale)} finished videos made with other settings ({', '.join(stale[:3])}"
            f"{', ...' if len(stale) > 3 else ''}); rendering would replace them: pass overwrite (--overwrite) or "
            f"write into another folder"
        )
    from tqdm import tqdm

    for k, name, d in tqdm(todo, desc="middlebury", unit="video", disable=not progress):
        if d.exists():  # unfinished, or replaced with overwrite: no frame of the old one stays
            shutil.rmtree(d)
        write_video(d, _video(name, root, int(frames), _scene_seed(seed, k)), generator=record(k))
    return {"rendered": len(todo), "skipped": len(names) - len(todo), "out": str(dest)}


def _video(name: str, root, frames: int, seed: int, lighting: str = "hdr") -> Video:
    if frames < 1:
        raise InvalidValueError(f"frames: expected >= 1, got {frames}")
    rng = np.random.default_rng([seed, 3])
    left8, right8, d1, d5 = load_scene(name, root)
    left, right = _linear(left8), _linear(right8)
    h, w = d1.shape
    params = {
        "ambient": 0.02,
        "spots": [
            (rng.uniform(0, w), rng.uniform(0, h), rng.uniform(0.08, 0.2) * w, 2.0 ** rng.uniform(5, 8))
            for _ in range(int(rng.integers(2, 4)))
        ],
        "shadow": tuple(sorted(rng.uniform(0, h, 2))),
        "window": _window(rng, w, h),
    }
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    xr_to_l = xs + _fill_rows(d5)  # right pixel -> left coordinate of the same surface point
    # A smooth random walk of the crop offset within the margin.
    steps = rng.integers(-2, 3, size=(frames + 1, 2))
    off = np.clip(np.cumsum(steps, axis=0), -MARGIN, MARGIN)
    ch, cw = h - 2 * MARGIN, w - 2 * MARGIN
    calib = Calib(cw, ch, FOCAL_PX, BASELINE_M, (cw - 1) / 2, (ch - 1) / 2, 10.0)
    out = []
    # "uniform": the light of the scene's own spotlights (their mean peak) everywhere, so that the
    # camera runs without gain as it does on the spotlit surfaces of the relit scene (at the ambient
    # level alone it needs ~50x gain, and its noise, not the lighting, sets the error).
    uniform = params["ambient"] * (1.0 + float(np.mean([g for *_, g in params["spots"]])))
    for t in range(frames):
        on = t >= frames // 2
        if lighting == "uniform":
            il = ir = np.full((h, w), uniform, np.float32)
        else:
            il = _illumination(h, w, rng, on, xs, ys, params)
            ir = _illumination(h, w, rng, on, xr_to_l, ys, params)
        rl, rr = left * il[..., None], right * ir[..., None]
        dy, dx = MARGIN + off[t, 0], MARGIN + off[t, 1]
        crop = (slice(dy, dy + ch), slice(dx, dx + cw))
        flow = np.empty((ch, cw, 2), np.float32)
        flow[..., 0] = off[t, 1] - off[t + 1, 1]
        flow[..., 1] = off[t, 0] - off[t + 1, 0]
        dl, dr = d1[crop], d5[crop]
        u = np.arange(cw)[None, :]
        occ_l = ~np.isfinite(dl) | (u - np.nan_to_num(dl) < -0.5)
        occ_r = ~np.isfinite(dr) | (u + np.nan_to_num(dr) > cw - 0.5)
        vv, uu = np.mgrid[0:ch, 0:cw]
        gone = (
            (uu + flow[..., 0] < 0)
            | (uu + flow[..., 0] > cw - 1)
            | (vv + flow[..., 1] < 0)
            | (vv + flow[..., 1] > ch - 1)
        )
        out.append(
            Frame(
                np.ascontiguousarray(rl[crop]),
                np.ascontiguousarray(rr[crop]),
                np.where(np.isfinite(dl), dl, np.inf).astype(np.float32),
                np.where(np.isfinite(dr), dr, np.inf).astype(np.float32),
                flow,
                flow.copy(),
                calib,
                occ_l,
                occ_r,
                gone,
                gone.copy(),
                t,
            )
        )
    labels = {
        "name": f"middlebury_{name}",
        "seed": int(seed),
        "source": "middlebury2006",
        "scene": name,
        "time_of_day": "indoor",
        "events": [{"type": "window_on", "frame": frames // 2}] if lighting == "hdr" else [],
        "lighting": lighting,
        "illumination": {k: (np.asarray(v).tolist()) for k, v in params.items()},
        "dr_db": [round(dynamic_range_db(f.radiance_left), 2) for f in out],
    }
    return Video(calib, labels, frames=out)
