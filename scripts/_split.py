"""What the evaluation scripts share: the arguments of the synthetic split they render (or reuse) and
of the Middlebury-based videos, and those videos."""

from dualexpo import data
from dualexpo.data.dataset import parse_size


def add_split_arguments(ap, seed: int, data_dir: str, middlebury: int) -> None:
    ap.add_argument("--seed", type=int, default=seed, help="split seed (1: the test split; 2: validation)")
    ap.add_argument("--videos", type=int, default=12)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--size", default="320x96")
    ap.add_argument("--data", default=data_dir, help="where the split is rendered (resumable) or found")
    ap.add_argument("--middlebury", type=int, default=middlebury, help="Middlebury scenes (0: none)")
    ap.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    ap.add_argument("--furniture", type=int, default=1, choices=[0, 1],
                    help="1: scenes with street furniture (generator version 3, the default); 0: without (version 2)")


def split_videos(a):
    """The synthetic split's videos (rendered into ``a.data`` first where missing)."""
    data.generate(a.data, "test", videos=a.videos, frames=a.frames, size=parse_size(a.size), seed=a.seed, progress=False,
                  furniture=bool(a.furniture))
    return list(data.open_dataset(a.data, "test"))[: a.videos]


def middlebury_videos(a):
    """The first ``a.middlebury`` Middlebury-based videos (none where the data is absent)."""
    return data.middlebury_videos(frames=8)[: a.middlebury] if a.middlebury else []
