"""OpenCV's StereoSGBM on Mertens-fused exposures: what a user without dualexpo would run."""

from __future__ import annotations

import numpy as np

__all__ = ["sgbm_mertens"]


def sgbm_mertens(l1, r1, l2, r2, max_disp: int) -> np.ndarray:
    import cv2

    merge = cv2.createMergeMertens()

    def fused(a, b):
        m = merge.process([a[..., ::-1].copy(), b[..., ::-1].copy()])
        return np.clip(m * 255, 0, 255).astype(np.uint8)

    fl, fr = fused(l1, l2), fused(r1, r2)
    nd = int(np.ceil(max_disp / 16) * 16)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=nd, blockSize=5, P1=8 * 3 * 25, P2=32 * 3 * 25,
                                 uniquenessRatio=5, speckleWindowSize=50, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    d = sgbm.compute(cv2.cvtColor(fl, cv2.COLOR_RGB2GRAY), cv2.cvtColor(fr, cv2.COLOR_RGB2GRAY)).astype(np.float32) / 16
    # Pixels SGBM leaves unmatched get the nearest valid disparity in the row (scored, not dropped).
    bad = d < 0
    if bad.any():
        idx = np.where(~bad, np.arange(d.shape[1])[None, :], 0)
        np.maximum.accumulate(idx, axis=1, out=idx)
        d = np.take_along_axis(np.where(bad, 0, d), idx, axis=1)
    return d


