"""Rendering a split: ``generate`` renders the driving videos (``videogen``) or the things world's scenes
(``things``) into the dataset format (``dataset``): deterministic per (seed, index), resumable, parallel
over videos. Kept apart from the format module, which the renderers import."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Dict, Iterator, Optional, Tuple

import numpy as np

from ..errors import InvalidValueError
from . import io
from .dataset import GENERATOR_VERSION, SPLITS, THINGS_LIGHTING, WORLD_SIZE, WORLDS, _video_seed, write_video

__all__ = ["generate"]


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
    size: Optional[Tuple[int, int]] = None,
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
    size = WORLD_SIZE[world] if size is None else size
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
