"""What the warp of a moving frame 2 costs, probe by probe, on ADEC's closed-loop pairs (the frames
``compare`` scores): the same weights with frame 2 warped by DIS or by the ground-truth flow, the
image warp's resampling bilinear (the model's), bicubic or nearest, against frame 1 fused with itself
re-captured at ADEC's second exposure (aligned: what the second exposure is worth without motion),
with and without the ground-truth no-match mask; the moving and the aligned pair also without the
intensity weights (W = 1); frame 2 fused unwarped (no motion), also with DIS's no-match pixels
without weight (what the check costs where nothing is warped); and frame 2 warped by DIS's flow
minus the translation both views share (their median flow), every pixel weighted (the part of the
motion that is not a common shift compensated, the shift left as it is). Each column's paired difference to
ADEC + fusion (DIS) has a 95% interval by resampling videos, or real scenes for the Middlebury-based
ones (``probes.paired_difference``).

    .venv/bin/python experiments/diagnose_warp.py --frames 40 --data .val40f --warmup 20 [--middlebury 8]
    .venv/bin/python experiments/diagnose_warp.py --videos 0 --middlebury 15 --middlebury-seeds 100-103
    .venv/bin/python experiments/diagnose_warp.py --videos 0 --middlebury 15 --middlebury-seeds 100-101 \
        --middlebury-frames 24 --middlebury-warmup 14
"""

import argparse
import contextlib
import json
from pathlib import Path

import numpy as np

from dualexpo._progress import track
from dualexpo.formation import CameraModel
from dualexpo.stereo import DualExposureStereo, fusion
from dualexpo.stereo import model as model_module

from _split import add_split_arguments, middlebury_videos, split_videos
from probes import _closed_loop, _gt_flow, _recapture, metrics, paired_difference, resample_unit
from stamp import write_result


@contextlib.contextmanager
def resampling(mode: str):
    """The model's frame-2 warp with grid_sample ``mode`` instead of bilinear, for this probe only.
    Images (with their weight map: at most 4 channels) are clamped to [0, 1], as bicubic overshoots;
    features (instance-normed, signed) are not: clamping them, as this probe did before 2026-12-18,
    destroyed frame 2's features in every call and made bicubic and nearest look 0.05 px worse (from the
    review 01bb50f, after docs/warp_diagnosis_furniture.json was measured, until 2026-12-18)."""

    def warp(x, flow):
        out, valid = fusion.warp(x, flow, mode=mode)
        return (out.clamp(0.0, 1.0) if x.shape[1] <= 4 else out), valid

    saved = model_module.warp
    model_module.warp = warp if mode != "bilinear" else saved
    try:
        yield
    finally:
        model_module.warp = saved


def without_common_shift(flows):
    """The flows minus the median flow of both views' matched pixels (the translation they share),
    no-match pixels as 0 (weighted; frame 2 there sampled at the shift)."""
    both = np.concatenate([f.reshape(-1, 2) for f in flows])
    both = both[np.isfinite(both).all(axis=1)]
    shift = np.median(both, axis=0) if len(both) else np.zeros(2)
    return tuple(np.where(np.isfinite(f), f - shift.astype(np.float32), 0.0).astype(np.float32) for f in flows)


def probe(videos, model, warmup: int, resample: bool, progress: bool):
    cam = CameraModel()
    still = model.with_variant(motion=False)
    unweighted, still_unweighted = model.with_variant(weighted=False), model.with_variant(motion=False, weighted=False)
    rows, groups = [], []
    for vi, video in track(list(enumerate(videos)), progress, desc="warp probes", unit="video"):
        for t, f, valid, gt, dual, single, _ in _closed_loop(video, cam, vi, warmup):
            if not valid.any():
                continue
            l1, r1, l2, r2 = dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1]
            kw = dict(ev1=dual.exposure_ev[t], ev2=dual.exposure_ev[t + 1])

            def mae(pred):
                return metrics(pred, gt, valid)["mae_px"]

            gt_flows = (_gt_flow(f, "left"), _gt_flow(f, "right"))
            s1, s2 = _recapture(f, kw["ev2"], cam, 0, vi, t, 1)
            mask = tuple(np.where(np.isfinite(g), 0.0, np.nan).astype(np.float32) for g in gt_flows)
            dis = model.flows(l1, r1, l2, r2, **kw)
            dis_mask = tuple(np.where(np.isfinite(g), 0.0, np.nan).astype(np.float32) for g in dis)
            row = {
                "dis": mae(model(l1, r1, l2, r2, **kw)),
                "no_motion": mae(still(l1, r1, l2, r2, **kw)),
                "no_motion_dis_mask": mae(model(l1, r1, l2, r2, flows=dis_mask, **kw)),
                "dis_minus_common_shift": mae(model(l1, r1, l2, r2, flows=without_common_shift(dis), **kw)),
                "gt": mae(model(l1, r1, l2, r2, flows=gt_flows, **kw)),
                "no_weights": mae(unweighted(l1, r1, l2, r2, **kw)),
                "aligned": mae(still(l1, r1, s1, s2, **kw)),
                "aligned_no_weights": mae(still_unweighted(l1, r1, s1, s2, **kw)),
                "aligned_gt_mask": mae(model(l1, r1, s1, s2, flows=mask, **kw)),
                "frame1": mae(model(l1, r1)),
                "single": mae(model(single.left[t], single.right[t])),
                "no_match_share": float(np.mean(~np.isfinite(gt_flows[0][..., 0]))),
            }
            if resample:
                for mode in ("bicubic", "nearest"):
                    with resampling(mode):
                        row[f"gt_{mode}"] = mae(model(l1, r1, l2, r2, flows=gt_flows, **kw))
            rows.append(row)
            groups.append(resample_unit(video, vi))
    out = {"images": len(rows), "videos": len(videos)}
    out["mean"] = {k: round(float(np.mean([r[k] for r in rows])), 4) for k in rows[0]}
    out["paired_vs_dis"] = {
        k: paired_difference([r[k] - r["dis"] for r in rows], groups)
        for k in rows[0]
        if k not in ("dis", "no_match_share")
    }
    # What the intensity weights are worth (W = 1 minus Eq. 10's), with the moving and the aligned frame 2.
    out["weights_worth"] = {
        "moving": paired_difference([r["no_weights"] - r["dis"] for r in rows], groups),
        "aligned": paired_difference([r["aligned_no_weights"] - r["aligned"] for r in rows], groups),
    }
    # What DIS's no-match mask costs frame 2 unwarped (with the mask minus without), and what the warp
    # costs given that mask (DIS minus unwarped with DIS's mask).
    out["dis_mask_worth"] = {
        "unwarped": paired_difference([r["no_motion_dis_mask"] - r["no_motion"] for r in rows], groups),
        "warp_given_the_mask": paired_difference([r["dis"] - r["no_motion_dis_mask"] for r in rows], groups),
    }
    return out


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=2, data_dir=".val_data", middlebury=0)
    ap.add_argument("--warmup", type=int, default=4, help="first scored frame of the synthetic videos")
    ap.add_argument("--out", default="experiments/results/warp_diagnosis.json")
    a = ap.parse_args()
    model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
    res = {
        "weights": a.weights or "shipped",
        "warmup": a.warmup,
        "furniture": bool(a.furniture),
        "frames": a.frames,
        "flow_confidence": model.cfg.flow_confidence,
    }
    if a.videos:
        res["synthetic"] = probe(split_videos(a), model, a.warmup, resample=True, progress=True)
        print(json.dumps(res["synthetic"], indent=1))
    mv = middlebury_videos(a)
    if mv:
        res["middlebury"] = probe(mv, model, a.middlebury_warmup, resample=False, progress=True)
        res["middlebury"]["seeds"] = a.middlebury_seeds
        res["middlebury"]["frames"], res["middlebury"]["warmup"] = a.middlebury_frames, a.middlebury_warmup
        print(json.dumps(res["middlebury"], indent=1))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    write_result(a.out, res, a.weights)


if __name__ == "__main__":
    main()
