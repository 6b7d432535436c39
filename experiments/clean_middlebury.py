"""How good is the single-exposure path on clean real images? The shipped model on the original
images of the Middlebury scenes in ../shared (no relighting, no motion) against OpenCV's SGBM (searching
up to the scene's largest ground-truth disparity) on the same pixels (finite ground truth of the left
view): EPE and bad-2 per scene, their means, and the
model minus SGBM with a 95% interval from resampling scenes.

    .venv/bin/python experiments/clean_middlebury.py [--weights CKPT] [--out experiments/results/clean_middlebury.json]
"""

import argparse

import numpy as np

from dualexpo.data.middlebury import load_scene, scene_names
from dualexpo.evaluation.metrics import image_values
from dualexpo.evaluation.paired import paired_difference
from dualexpo.evaluation.sgbm import sgbm
from dualexpo.stereo import DualExposureStereo
from stamp import write_result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    ap.add_argument("--out", default="experiments/results/clean_middlebury.json")
    a = ap.parse_args()
    names = scene_names()
    if not names:
        raise SystemExit("clean_middlebury: no Middlebury scenes under ../shared/data")
    model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
    rows = {}
    for name in names:
        left, right, gt, _ = load_scene(name)
        valid = np.isfinite(gt)
        rows[name] = {
            m: {k: round(v, 4) for k, v in image_values(d, gt, valid).items() if k in ("epe_px", "bad2")}
            for m, d in (("model", model(left, right)), ("sgbm", sgbm(left, right, int(np.ceil(np.nanmax(gt))))))
        }
        print(name, rows[name])
    mean = {
        m: {k: round(float(np.mean([r[m][k] for r in rows.values()])), 4) for k in ("epe_px", "bad2")}
        for m in ("model", "sgbm")
    }
    diff = {
        k: paired_difference([r["model"][k] - r["sgbm"][k] for r in rows.values()], list(rows))
        for k in ("epe_px", "bad2")
    }
    res = {"scenes": len(rows), "mean": mean, "model_minus_sgbm": diff, "per_scene": rows}
    print(mean, diff)
    write_result(a.out, res, a.weights)


if __name__ == "__main__":
    main()
