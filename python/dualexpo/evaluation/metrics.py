"""Disparity and depth error metrics on valid pixels, with both aggregations.

Per image, on pixels where ``valid`` is True (finite ground truth, not occluded where masks exist):

* ``mae_px``: mean |d_pred - d_gt|. ``epe_px``: the end-point error, which for a 1-D disparity is the
  same number (kept as its own key because stereo benchmarks report it under that name);
* ``bad1``/``bad2``/``bad3``: % of pixels with |error| > 1 / 2 / 3 px;
* ``d1``: % of pixels with |error| > 3 px **and** > 5% of d_gt (KITTI 2015's D1);
* ``depth_mae_m`` (with a calibration): mean |f B / d_pred - f B / d_gt| over valid pixels with
  d_gt > 0, the prediction clamped to [``min_disp_px``, inf) so that a zero prediction is a finite
  (far) depth rather than an infinite one.

A row keeps the sums and counts, so ``aggregate`` can give both the mean of per-image values
("per_image", what the paper's tables use) and the pooled value over all pixels ("pooled").
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import numpy as np

from ..errors import InvalidValueError, ShapeError

__all__ = ["image_row", "image_values", "row_values", "aggregate", "KEYS"]

KEYS = ("mae_px", "epe_px", "bad1", "bad2", "bad3", "d1")


def image_row(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: Optional[np.ndarray] = None,
    focal_px: Optional[float] = None,
    baseline_m: Optional[float] = None,
    min_disp_px: float = 1.0,
) -> Dict[str, float]:
    """Sums and counts of one image (see the module doc); empty dict if no pixel is valid."""
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ShapeError(f"pred: expected the ground truth's shape {gt.shape}, got {pred.shape}")
    v = np.isfinite(gt) if valid is None else (np.asarray(valid, dtype=bool) & np.isfinite(gt))
    if v.shape != gt.shape:
        raise ShapeError(f"valid: expected shape {gt.shape}, got {v.shape}")
    if not np.isfinite(pred[v]).all():
        raise InvalidValueError("pred: expected finite disparities on the valid pixels")
    e = np.abs(pred[v] - gt[v])
    n = int(e.size)
    if n == 0:
        return {}
    row = {
        "n": n,
        "sum_abs": float(e.sum()),
        "n_bad1": int((e > 1).sum()),
        "n_bad2": int((e > 2).sum()),
        "n_bad3": int((e > 3).sum()),
        "n_d1": int(((e > 3) & (e > 0.05 * np.abs(gt[v]))).sum()),
    }
    if focal_px is not None and baseline_m is not None:
        g = v & (gt > 0)
        fb = float(focal_px) * float(baseline_m)
        zd = np.abs(fb / np.maximum(pred[g], min_disp_px) - fb / gt[g])
        row.update(n_depth=int(zd.size), sum_abs_depth=float(zd.sum()))
    return row


def row_values(r: Dict[str, float]) -> Dict[str, float]:
    """The metrics of one ``image_row`` (its sums as values)."""
    n = r["n"]
    out = {
        "mae_px": r["sum_abs"] / n,
        "epe_px": r["sum_abs"] / n,
        "bad1": 100.0 * r["n_bad1"] / n,
        "bad2": 100.0 * r["n_bad2"] / n,
        "bad3": 100.0 * r["n_bad3"] / n,
        "d1": 100.0 * r["n_d1"] / n,
    }
    if r.get("n_depth"):
        out["depth_mae_m"] = r["sum_abs_depth"] / r["n_depth"]
    return out


def image_values(pred: np.ndarray, gt: np.ndarray, valid: Optional[np.ndarray] = None, **depth) -> Dict[str, float]:
    """The metrics of one image (``image_row``'s sums as values); empty dict if no pixel is valid."""
    r = image_row(pred, gt, valid, **depth)
    return row_values(r) if r else {}


def aggregate(rows: Sequence[Dict[str, float]], digits: int = 4) -> Dict[str, Dict[str, float]]:
    """{"per_image": mean of per-image values, "pooled": over all pixels, "images": count}."""
    rows = [r for r in rows if r]
    if not rows:
        return {"per_image": {}, "pooled": {}, "images": 0}
    vals: List[Dict[str, float]] = [row_values(r) for r in rows]
    keys = sorted(set().union(*vals), key=lambda k: (k not in KEYS, k))
    per_image = {k: round(float(np.mean([v[k] for v in vals if k in v])), digits) for k in keys}
    tot = {
        k: sum(r.get(k, 0) for r in rows)
        for k in ("n", "sum_abs", "n_bad1", "n_bad2", "n_bad3", "n_d1", "n_depth", "sum_abs_depth")
    }
    pooled = {k: round(float(v), digits) for k, v in row_values(tot).items()}
    return {"per_image": per_image, "pooled": pooled, "images": len(rows)}
