"""Stereo-video data with exact ground truth: a synthetic HDR driving-scene renderer, scenes from
real Middlebury stereo pairs, and the on-disk format and loader (``open_dataset``).

``dualexpo.data.io`` documents the file layout; ``dualexpo.data.torch`` has the training Dataset."""

from .dataset import SPLITS, Calib, Dataset, Frame, Video, open_dataset, write_video
from .generation import generate
from .io import DataFormatError

__all__ = [
    "SPLITS",
    "Calib",
    "Dataset",
    "Frame",
    "Video",
    "generate",
    "open_dataset",
    "write_video",
    "DataFormatError",
    "synthetic_video",
    "middlebury_videos",
]


def synthetic_video(seed, frames, size=(1280, 384), name="", furniture=True):
    """The synthetic video of ``seed`` in memory (see ``dualexpo.data.synthetic``; ``furniture=False``:
    the scenes without street furniture, generator version 2's)."""
    from .videogen import synthetic_video as _sv

    return _sv(seed, frames, size, name, furniture=furniture)


def middlebury_videos(root=None, frames=20, seed=0, scenes=None, lighting="hdr"):
    """Videos from the Middlebury 2006 pairs in ``shared/data`` (see ``dualexpo.data.middlebury``)."""
    from .middlebury import middlebury_videos as _mv

    return _mv(root=root, frames=frames, seed=seed, scenes=scenes, lighting=lighting)
