"""Accuracy of the stereo model in closed loop with the exposure controllers, and its speed.

``compare(videos, model)``: for each video, ADEC drives dual exposures through the image-formation
model and the dual-exposure network estimates frame 2k's disparity from frames (2k, 2k + 1);
AverageAE drives a single exposure and the same backbone sees frame 2k alone; the ablations reuse
ADEC's captures with the fusion switches changed (no weights, no motion compensation). Metrics on
pixels with finite ground truth that the right view also sees: MAE (= EPE for disparity), bad-1/2/3
(% of pixels off by more than 1/2/3 px), per-image mean then averaged. ``sgbm=True`` adds OpenCV's
StereoSGBM on Mertens-fused exposures (what a user would otherwise do).
"""

from __future__ import annotations

import time
from typing import Dict, List, Optional, Sequence

import numpy as np

from .._progress import track
from .. import capture, control
from ..formation import CameraModel
from ..scenes import base_ev

__all__ = ["metrics", "compare", "speed", "speed_inputs"]


def metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> Dict[str, float]:
    """MAE, EPE, bad-1/2/3 and D1 of one image (``dualexpo.evaluation.metrics``)."""
    from ..evaluation.metrics import image_values

    return image_values(pred, gt, valid)


def _sgbm_mertens(l1, r1, l2, r2, max_disp: int) -> np.ndarray:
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


def compare(videos: Sequence, model, camera: Optional[CameraModel] = None, warmup: int = 4, sgbm: bool = False,
            seed: int = 0, progress: bool = False) -> Dict[str, Dict[str, float]]:
    """Mean metrics per method: adec_dual (the paper), average_single, no_weights, no_motion
    (+ sgbm_mertens)."""
    camera = camera or CameraModel()
    variants = {"no_weights": model.with_variant(weighted=False), "no_motion": model.with_variant(motion=False)}
    rows: Dict[str, List[Dict]] = {k: [] for k in ("adec_dual", "average_single", "no_weights", "no_motion")}
    if sgbm:
        rows["sgbm_mertens"] = []
    it = track(list(enumerate(videos)), progress, desc="evaluate", unit="video")
    for vi, video in it:
        b = base_ev(video[0].radiance_left, camera)
        # Both controllers start from the same exposure: the scene's 18% exposure, as a camera's
        # auto exposure would have left it.
        dual = capture.run(video, control.ADEC(e1=b, e2=b), camera, seed=seed + vi)
        single = capture.run(video, control.AverageAE(exposure_ev=b), camera, seed=seed + vi)
        for t in range(warmup - warmup % 2, len(video) - 1, 2):
            f = video[t]
            valid = f.valid_left()
            gt = np.where(valid, f.disparity_left, 0.0)
            l1, r1, l2, r2 = dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1]
            e1, e2 = dual.exposure_ev[t], dual.exposure_ev[t + 1]
            rows["adec_dual"].append(metrics(model(l1, r1, l2, r2, ev1=e1, ev2=e2), gt, valid))
            for k, m in variants.items():
                rows[k].append(metrics(m(l1, r1, l2, r2, ev1=e1, ev2=e2), gt, valid))
            rows["average_single"].append(metrics(model(single.left[t], single.right[t]), gt, valid))
            if sgbm:
                rows["sgbm_mertens"].append(metrics(_sgbm_mertens(l1, r1, l2, r2, model.cfg.max_disp_px), gt, valid))
    out = {}
    for k, rs in rows.items():
        rs = [r for r in rs if r]
        out[k] = {m: round(float(np.mean([r[m] for r in rs])), 4) for m in rs[0]} if rs else {}
        out[k]["images"] = len(rs)
    return out


def speed_inputs(width: int, height: int):
    """The timing pair: a textured scene (left, right at 8 px) and the same scene 2 EV darker and
    3 px to the left as the second frame, uint8 (H, W, 3) x 4."""
    rng = np.random.default_rng(0)
    l1 = rng.integers(30, 220, (height, width, 3), dtype=np.uint8)
    r1 = np.roll(l1, -8, axis=1)
    l2, r2 = (np.roll(x, -3, axis=1) // 4 for x in (l1, r1))
    return l1, r1, l2, r2


def speed(config: str, width: int, height: int, runs: int = 3, precision: str = "float32") -> float:
    """Pairs per second of a dual-exposure pair through the API on this machine (DIS flows included):
    the shipped weights for compact, random ones (same speed) for the others."""
    import torch

    from .api import DualExposureStereo, weights_path
    from .config import get_config
    from .model import RAFTStereo

    if weights_path(config).exists():
        model = DualExposureStereo.from_pretrained(config, precision=precision)
    else:
        torch.manual_seed(0)
        model = DualExposureStereo(RAFTStereo(get_config(config)), precision=precision)
    l1, r1, l2, r2 = speed_inputs(width, height)
    model(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)
    t0 = time.perf_counter()
    for _ in range(runs):
        model(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)
    return runs / (time.perf_counter() - t0)
