"""Which settings should DualExposureSGM ship with? A coordinate search on the declared validation
scenes only (``dualexpo.data.middlebury.VALIDATION``, original images, one exposure), minimising the
mean EPE (bad-2 reported beside it): from ``--start`` (default: SGMConfig's), each setting in turn
takes the value of its candidates that lowers the mean EPE by more than ``--min-gain`` px, for
``--rounds`` rounds. Each scene is searched over the range SGBM searches in clean_middlebury.py (its
largest ground-truth disparity, rounded up to 16). The test scenes are never read.

    .venv/bin/python experiments/sgm_settings.py [--rounds 2] [--out experiments/results/sgm_settings.json]
"""

import argparse
import json
import time

import numpy as np

from dualexpo.data.middlebury import VALIDATION, load_scene
from dualexpo.evaluation.metrics import image_values
from dualexpo.stereo import DualExposureSGM, SGMConfig
from stamp import write_result

# The candidates of each setting, in the order they are searched.
GRID = {
    "census": [(5, 5), (7, 5), (7, 7), (9, 7), (7, 9)],
    "blur": [0, 1, 2],
    "p1": [4, 7, 10, 15, 20],
    "p2": [60, 90, 120, 160, 220],
    "p2_gradient": [0.0, 8.0, 16.0, 32.0],
    "paths": [4, 8],
    "uniqueness": [0, 5, 10, 15],
    "lr_max_diff": [None, 1, 2],
    "subpixel": ["parabola", "equiangular"],
    "speckle_size": [0, 50, 100, 200, 400],
    "speckle_range": [1.0, 2.0, 4.0],
    "median": [0, 3, 5],
}


def search_range(gt: np.ndarray) -> int:
    return int(np.ceil(np.ceil(np.nanmax(gt)) / 16) * 16)


def evaluate(cfg: SGMConfig, scenes) -> dict:
    epe, bad2, secs = [], [], 0.0
    for left, right, gt in scenes:
        m = DualExposureSGM(cfg.variant(max_disp=search_range(gt)))
        t = time.perf_counter()
        d = m(left, right)
        secs += time.perf_counter() - t
        v = image_values(d, gt, np.isfinite(gt))
        epe.append(v["epe_px"])
        bad2.append(v["bad2"])
    return {
        "epe_px": round(float(np.mean(epe)), 4),
        "bad2": round(float(np.mean(bad2)), 4),
        "per_scene_epe": [round(float(e), 4) for e in epe],
        "seconds_per_pair": round(secs / len(scenes), 4),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--min-gain", type=float, default=0.005, help="px of mean EPE a change must win")
    ap.add_argument("--start", default="{}", help="SGMConfig fields to start from, as JSON")
    ap.add_argument("--out", default="experiments/results/sgm_settings.json")
    a = ap.parse_args()
    scenes = []
    for name in VALIDATION:
        left, right, gt, _ = load_scene(name)
        scenes.append((left, right, gt))
    cfg = SGMConfig().variant(**json.loads(a.start))
    best = evaluate(cfg, scenes)
    print("start", best["epe_px"], best["bad2"], flush=True)
    trials = [{"settings": {}, **best}]
    for rnd in range(a.rounds):
        changed = False
        for name, values in GRID.items():
            for v in values:
                if v == getattr(cfg, name):
                    continue
                trial = cfg.variant(**{name: v})
                r = evaluate(trial, scenes)
                trials.append({"round": rnd, "settings": {name: v}, **r})
                print(f"round {rnd} {name}={v}: EPE {r['epe_px']:.4f} bad-2 {r['bad2']:.2f}", flush=True)
                if r["epe_px"] < best["epe_px"] - a.min_gain:
                    cfg, best, changed = trial, r, True
                    print(f"  -> {name}={v}", flush=True)
        if not changed:
            break
    chosen = {k: v for k, v in cfg.as_dict().items() if v != SGMConfig().as_dict()[k]}
    res = {
        "scenes": list(VALIDATION),
        "objective": "mean EPE over the validation scenes, original images, one exposure",
        "chosen_changes": chosen,
        "chosen": best,
        "defaults_before": trials[0],
        "trials": trials,
    }
    print("chosen", chosen, best["epe_px"], best["bad2"])
    write_result(a.out, res)


if __name__ == "__main__":
    main()
