"""OpenCV's StereoSGBM, on one exposure or on Mertens-fused exposures: what a user without dualexpo
would run."""

from __future__ import annotations

import numpy as np

__all__ = ["sgbm", "sgbm_mertens", "mertens_pair"]


def sgbm(left: np.ndarray, right: np.ndarray, max_disp: int) -> np.ndarray:
    """Disparity (H, W) float32 px of an RGB uint8 pair: semi-global matching (3-way, 5x5 blocks) over
    disparities 0 .. ``max_disp`` (rounded up to a multiple of 16: give it the rig's range, as a user
    would; a range far wider than the scene's leaves the leftmost columns without a match). Pixels
    SGBM leaves unmatched take the nearest matched disparity to their left in the row (those before
    the first match, the first match), so every pixel is scored."""
    import cv2

    nd = int(np.ceil(max(int(max_disp), 1) / 16) * 16)
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=nd,
        blockSize=5,
        P1=8 * 3 * 25,
        P2=32 * 3 * 25,
        uniquenessRatio=5,
        speckleWindowSize=50,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    d = matcher.compute(cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY))
    d = d.astype(np.float32) / 16
    bad = d < 0
    if bad.any():
        cols = np.arange(d.shape[1])[None, :]
        first = np.where(bad.all(axis=1), 0, np.argmax(~bad, axis=1))[:, None]  # each row's first match
        idx = np.where(~bad, cols, first)
        np.maximum.accumulate(idx, axis=1, out=idx)
        d = np.take_along_axis(np.where(bad, 0, d), idx, axis=1)
    return d


def mertens_pair(l1, r1, l2, r2):
    """(left, right) uint8 RGB: the two exposures of each view fused by Mertens' exposure fusion
    (OpenCV's MergeMertens), the image-level fusion a user without dualexpo would try."""
    import cv2

    merge = cv2.createMergeMertens()

    def fused(a, b):
        m = merge.process([a[..., ::-1].copy(), b[..., ::-1].copy()])
        return np.ascontiguousarray(np.clip(m * 255, 0, 255).astype(np.uint8)[..., ::-1])

    return fused(l1, l2), fused(r1, r2)


def sgbm_mertens(l1, r1, l2, r2, max_disp: int) -> np.ndarray:
    """``sgbm`` on the two exposures of each view fused by Mertens' exposure fusion."""
    return sgbm(*mertens_pair(l1, r1, l2, r2), max_disp)
