"""A torch Dataset over stereo videos for training: clips of two consecutive frames (the dual-exposure
pair), as (C, H, W) float tensors, with optional random crops (seeded)."""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["StereoPairs"]


class StereoPairs:
    """Items: dict of ``radiance_left_1/2``, ``radiance_right_1/2`` (3, H, W), ``disparity`` (1, H, W)
    of frame 1 (inf where unknown), ``valid`` (1, H, W) bool (finite, not occluded), ``flow_21``
    (2, H, W): frame 1 -> 2 flow of the left camera, and ``calib`` numbers. Built on any sequence of
    Videos (``open_dataset``, ``middlebury_videos``)."""

    def __init__(self, videos: Sequence, crop: Optional[Tuple[int, int]] = None, seed: int = 0) -> None:
        import torch  # noqa: F401  (the Dataset is torch's)

        self.videos = list(videos)
        self.index: List[Tuple[int, int]] = [(v, t) for v, vid in enumerate(self.videos) for t in range(len(vid) - 1)]
        self.crop, self.seed = crop, seed

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> Dict:
        import torch

        v, t = self.index[i]
        vid = self.videos[v]
        f1, f2 = vid[t], vid[t + 1]
        arrays = {
            "radiance_left_1": f1.radiance_left,
            "radiance_right_1": f1.radiance_right,
            "radiance_left_2": f2.radiance_left,
            "radiance_right_2": f2.radiance_right,
            "disparity": f1.disparity_left[..., None],
            "valid": f1.valid_left()[..., None],
            "flow_12": f1.flow_left,
        }
        if self.crop is not None:
            ch, cw = self.crop
            h, w = f1.disparity_left.shape
            if ch > h or cw > w:
                from ..errors import InvalidValueError

                raise InvalidValueError(f"crop: expected at most the frame size {h}x{w}, got {ch}x{cw}")
            rng = np.random.default_rng([self.seed, i])
            y, x = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
            arrays = {k: a[y : y + ch, x : x + cw] for k, a in arrays.items()}
        out = {k: torch.from_numpy(np.ascontiguousarray(np.moveaxis(a, -1, 0))) for k, a in arrays.items()}
        out["focal_px"] = vid.calib.focal_px
        out["baseline_m"] = vid.calib.baseline_m
        return out
