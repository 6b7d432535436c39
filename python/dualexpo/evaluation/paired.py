"""Paired comparisons: the mean of per-image differences between two methods scored on the same
images, with a 95% interval from a cluster bootstrap over videos (or real scenes), and the verdict a
report may state from it."""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np

__all__ = ["paired_difference", "verdict"]


def paired_difference(
    diff: Sequence[float], groups: Sequence[int], n_boot: int = 2000, seed: int = 0, level: float = 0.95
) -> Dict[str, float]:
    """The mean of per-image differences ``diff`` (another method's MAE minus ADEC + fusion's on the
    same image: > 0 where ADEC + fusion is better) and its ``level`` confidence interval by a seeded
    cluster bootstrap: ``n_boot`` resamples of whole groups (videos; the images of one video are not
    independent), each the mean over the images of the groups drawn. A difference whose interval
    holds 0 is one these images cannot tell from none."""
    from ..errors import InvalidValueError

    d = np.asarray(diff, np.float64)
    g = np.asarray(groups)
    if d.ndim != 1 or d.shape != g.shape or d.size == 0:
        raise InvalidValueError(
            f"diff, groups: expected two non-empty 1-D sequences of one length, got shapes {d.shape} and {g.shape}"
        )
    names, idx = np.unique(g, return_inverse=True)
    sums, counts = np.bincount(idx, weights=d), np.bincount(idx).astype(np.float64)
    draws = np.random.default_rng(seed).integers(0, len(names), size=(n_boot, len(names)))
    means = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return {
        "mean": round(float(d.mean()), 4),
        "lo": round(float(lo), 4),
        "hi": round(float(hi), 4),
        "images": int(d.size),
        "groups": int(len(names)),
    }


def verdict(d: Dict[str, float]) -> str:
    """ "better", "worse" or "level" for a ``paired_difference`` of another method minus the
    reference: better or worse only where the interval excludes 0."""
    if d["lo"] > 0:
        return "worse"
    if d["hi"] < 0:
        return "better"
    return "level"
