"""What the evaluation scripts share: the arguments of the synthetic split they render (or reuse) and
of the Middlebury-based videos, and those videos."""

import argparse

from dualexpo import data
from dualexpo.data.dataset import parse_size


def add_split_arguments(ap, seed: int, data_dir: str, middlebury: int) -> None:
    ap.add_argument("--seed", type=int, default=seed, help="split seed (1: the test split; 2: validation)")
    ap.add_argument("--videos", type=int, default=12)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--size", default="320x96")
    ap.add_argument("--data", default=data_dir, help="where the split is rendered (resumable) or found")
    ap.add_argument("--middlebury", type=int, default=middlebury, help="Middlebury scenes (0: none)")
    ap.add_argument(
        "--middlebury-seeds",
        default="0",
        type=parse_seeds,
        metavar="SEEDS",
        help="seeds of the Middlebury-based videos, e.g. 0 (the test videos), 0-4, 100-103: each seed "
        "lights and moves every scene anew (the intervals resample scenes, not videos)",
    )
    ap.add_argument(
        "--middlebury-frames",
        type=int,
        default=8,
        help="frames of each Middlebury-based video (its window switches on at the middle one)",
    )
    ap.add_argument(
        "--middlebury-warmup",
        type=int,
        default=4,
        help="first scored frame of the Middlebury-based videos (pairs t, t + 1 for t = warmup, warmup + 2, ...)",
    )
    ap.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    ap.add_argument(
        "--furniture",
        type=int,
        default=1,
        choices=[0, 1],
        help="1: scenes with street furniture (generator version 3, the default); 0: without (version 2)",
    )


def parse_seeds(text: str):
    """ "0", "1,3", "100-103" -> [0], [1, 3], [100, 101, 102, 103]."""
    out = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected seeds as 0, 1,3 or 100-103, got {text!r}") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"expected one or more seeds >= 0, got {text!r}")
    return out


def split_videos(a):
    """The synthetic split's videos (rendered into ``a.data`` first where missing)."""
    data.generate(
        a.data,
        "test",
        videos=a.videos,
        frames=a.frames,
        size=parse_size(a.size),
        seed=a.seed,
        progress=False,
        furniture=bool(a.furniture),
    )
    return list(data.open_dataset(a.data, "test"))[: a.videos]


def middlebury_videos(a):
    """The first ``a.middlebury`` Middlebury-based videos of each of ``a.middlebury_seeds`` (none where
    the data is absent)."""
    if not a.middlebury:
        return []
    return [
        v
        for s in a.middlebury_seeds
        for v in data.middlebury_videos(frames=a.middlebury_frames, seed=s)[: a.middlebury]
    ]
