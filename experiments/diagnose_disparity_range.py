"""Does the training data cover the disparities the model is evaluated on? Prints the disparity
percentiles of training splits and of the Middlebury scenes, and the single-exposure MAE of a model on
the raw 8-bit Middlebury pairs (no image formation, no exposure) by ground-truth disparity, at full
size and downscaled (the disparities shrink with the image; the prediction is upscaled back).

    .venv/bin/python experiments/diagnose_disparity_range.py [--data .train_data .train_data2] [--weights W]
        [--scales 1,0.5] [--out experiments/results/disparity_range.json]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from dualexpo import data
from dualexpo.data import middlebury
from dualexpo.stereo import DualExposureStereo

from stamp import write_result

BINS = (0, 20, 30, 40, 50, 60, 80)
PCTS = (50, 90, 99, 99.9)


def percentiles(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    return {f"p{p}": round(float(np.percentile(v, p)), 1) for p in PCTS} | {
        "over_40_pct": round(100 * float((v > 40).mean()), 2),
        "over_60_pct": round(100 * float((v > 60).mean()), 2),
    }


def training_disparities(root: str, videos: int) -> dict:
    vids = list(data.open_dataset(root, "train"))[:videos]
    d = np.concatenate([v[t].disparity_left.ravel() for v in vids for t in range(0, len(v), 4)])
    return {"size": [vids[0].calib.width, vids[0].calib.height], "videos": len(vids)} | percentiles(d)


def middlebury_by_bin(model: DualExposureStereo, scales, scenes: int) -> dict:
    import cv2

    names = middlebury.scene_names()[:scenes]
    err = {s: np.zeros((len(BINS) - 1, 2)) for s in scales}
    maes = {s: [] for s in scales}
    gts = []
    for name in names:
        left, right, gt, _ = middlebury.load_scene(name)
        ok = np.isfinite(gt)
        gts.append(gt[ok])
        for s in scales:
            if s == 1.0:
                pred = model(left, right)
            else:
                small = [cv2.resize(x, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) for x in (left, right)]
                pred = cv2.resize(model(*small), (left.shape[1], left.shape[0]), interpolation=cv2.INTER_LINEAR) / s
            e = np.abs(pred - gt)
            maes[s].append(float(e[ok].mean()))
            for i in range(len(BINS) - 1):
                sel = ok & (gt >= BINS[i]) & (gt < BINS[i + 1])
                err[s][i] += (e[sel].sum(), sel.sum())
    return {
        "gt": percentiles(np.concatenate(gts)),
        "scenes": len(names),
        "scales": {
            str(s): {
                "mae_px": round(float(np.mean(maes[s])), 3),
                "mae_by_gt_px": {
                    f"{BINS[i]}-{BINS[i + 1]}": round(err[s][i, 0] / max(err[s][i, 1], 1), 2)
                    for i in range(len(BINS) - 1)
                },
            }
            for s in scales
        },
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="*", default=[".train_data", ".train_data2"], help="training dataset roots")
    ap.add_argument("--videos", type=int, default=30, help="videos per training root (frames 0, 4, ...)")
    ap.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    ap.add_argument("--scales", default="1,0.5")
    ap.add_argument("--middlebury", type=int, default=15)
    ap.add_argument("--out", default="experiments/results/disparity_range.json")
    a = ap.parse_args()
    res = {"training": {r: training_disparities(r, a.videos) for r in a.data if (Path(r) / "train").is_dir()}}
    if a.middlebury and middlebury.scene_names():
        model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
        res["middlebury_single_raw"] = middlebury_by_bin(model, [float(s) for s in a.scales.split(",")], a.middlebury)
    else:
        print("Middlebury data absent (../shared/data): training percentiles only")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    write_result(a.out, res, a.weights)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
