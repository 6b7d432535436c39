"""Which settings should DualExposureSGM ship with? A coordinate search on the declared validation
scenes only (``dualexpo.data.middlebury.VALIDATION``; the test scenes are never read), minimising
the mean EPE over the conditions of ``--objective`` (default: all three):

* ``clean``: the original images, one exposure, searched over SGBM's range in clean_middlebury.py
  (the largest ground-truth disparity, rounded up to 16);
* ``unrelit``: each scene captured by the project's camera under one uniform light (AverageAE in
  closed loop, the evaluation's Middlebury videos of ``--seed``, scored from frame 8);
* ``relit``: the same videos under their HDR light, ADEC's two exposures fused (and AverageAE's
  single exposure, reported, not in the objective).

The captures and the flows between the frames do not depend on the matcher's settings: they are made
once. From ``--start`` (default: SGMConfig's), each setting in turn takes the value of its
candidates that lowers the objective by more than ``--min-gain`` px, for ``--rounds`` rounds.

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
    "p2_gradient": [0.0, 8.0, 16.0, 32.0, 64.0],
    "blur": [0, 1, 2],
    "census": [(5, 5), (7, 5), (7, 7), (9, 7), (7, 9)],
    "p1": [4, 7, 10, 15, 20],
    "p2": [60, 90, 120, 160, 220],
    "paths": [4, 8],
    "uniqueness": [0, 5, 10, 15],
    "lr_max_diff": [None, 1, 2],
    "subpixel": ["parabola", "equiangular"],
    "speckle_size": [0, 50, 100, 200, 400],
    "speckle_range": [1.0, 2.0, 4.0],
    "median": [0, 3, 5],
    "weight_smooth": [1, 5, 9, 15],
}


def search_range(gt: np.ndarray) -> int:
    return int(np.ceil(np.ceil(np.nanmax(gt)) / 16) * 16)


def evaluate(cfg: SGMConfig, scenes, captures=None, objective=("clean",)) -> dict:
    """Mean EPE of each condition over the validation scenes, and their mean over ``objective``."""
    epe, bad2, secs, n = [], [], 0.0, 0
    for left, right, gt in scenes:
        m = DualExposureSGM(cfg.variant(max_disp=search_range(gt)))
        t = time.perf_counter()
        d = m(left, right)
        secs += time.perf_counter() - t
        n += 1
        v = image_values(d, gt, np.isfinite(gt))
        epe.append(v["epe_px"])
        bad2.append(v["bad2"])
    out = {
        "clean": round(float(np.mean(epe)), 4),
        "clean_bad2": round(float(np.mean(bad2)), 4),
        "per_scene_epe": [round(float(e), 4) for e in epe],
    }
    if captures:
        m = DualExposureSGM(cfg)
        per = {"unrelit": [], "relit_single": [], "relit_dual": []}
        for scene in captures:
            for cond, items in scene.items():
                errs = []
                for imgs, kw, gt, valid in items:
                    t = time.perf_counter()
                    d = m(*imgs, **kw)
                    secs += time.perf_counter() - t
                    n += 1
                    errs.append(image_values(d, gt, valid)["epe_px"])
                per[cond].append(float(np.mean(errs)))
        out.update({k: round(float(np.mean(v)), 4) for k, v in per.items()})
    out["objective"] = round(float(np.mean([out[k if k != "relit" else "relit_dual"] for k in objective])), 4)
    out["seconds_per_pair"] = round(secs / n, 4)
    return out


def make_captures(seed: int, frames: int = 16, warmup: int = 8):
    """Per validation scene: the scored frames (t = warmup, warmup + 2, ...) of AverageAE under one
    uniform light, and of AverageAE and ADEC (with the flows between ADEC's frames) under the HDR
    light, as (images, call keywords, ground truth, valid)."""
    from dualexpo.data import middlebury_videos
    from dualexpo.evaluation.closed_loop import run_controllers, scored_frames
    from dualexpo.formation import CameraModel

    flows_of = DualExposureSGM()  # the flows depend on the flow settings only
    out = []
    for k, name in enumerate(VALIDATION):
        scene = {"unrelit": [], "relit_single": [], "relit_dual": []}
        for lighting in ("uniform", "hdr"):
            v = middlebury_videos(frames=frames, seed=seed, scenes=[name], lighting=lighting)[0]
            names = ("average",) if lighting == "uniform" else ("average", "adec")
            _, caps = run_controllers(v, names, CameraModel(), 1000 + k, 1.25)
            for t in scored_frames(len(v), warmup, 2):
                f = v[t]
                gt, valid = f.disparity_left, f.valid_left() & np.isfinite(f.disparity_left)
                a = caps["average"]
                scene["unrelit" if lighting == "uniform" else "relit_single"].append(
                    ((a.left[t], a.right[t]), {}, gt, valid)
                )
                if lighting == "hdr":
                    c = caps["adec"]
                    imgs = (c.left[t], c.right[t], c.left[t + 1], c.right[t + 1])
                    kw = {"ev1": c.exposure_ev[t], "ev2": c.exposure_ev[t + 1]}
                    kw["flows"] = flows_of.flows(*imgs, **kw)
                    scene["relit_dual"].append((imgs, kw, gt, valid))
        out.append(scene)
        print("captured", name, flush=True)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--min-gain", type=float, default=0.005, help="px of mean EPE a change must win")
    ap.add_argument("--start", default="{}", help="SGMConfig fields to start from, as JSON")
    ap.add_argument("--objective", default="clean,unrelit,relit", help="conditions averaged (comma-separated)")
    ap.add_argument("--seed", type=int, default=100, help="the Middlebury videos' seed (100-103: validation)")
    ap.add_argument("--out", default="experiments/results/sgm_settings.json")
    a = ap.parse_args()
    objective = tuple(a.objective.split(","))
    scenes = []
    for name in VALIDATION:
        left, right, gt, _ = load_scene(name)
        scenes.append((left, right, gt))
    captures = make_captures(a.seed) if set(objective) - {"clean"} else None
    cfg = SGMConfig().variant(**json.loads(a.start))
    ev = lambda c: evaluate(c, scenes, captures, objective)  # noqa: E731
    best = ev(cfg)
    print("start", best, flush=True)
    trials = [{"settings": {}, **best}]
    for rnd in range(a.rounds):
        changed = False
        for name, values in GRID.items():
            for v in values:
                if v == getattr(cfg, name):
                    continue
                trial = cfg.variant(**{name: v})
                r = ev(trial)
                trials.append({"round": rnd, "settings": {name: v}, **r})
                print(f"round {rnd} {name}={v}: {r}", flush=True)
                if r["objective"] < best["objective"] - a.min_gain:
                    cfg, best, changed = trial, r, True
                    print(f"  -> {name}={v}", flush=True)
        if not changed:
            break
    chosen = {k: v for k, v in cfg.as_dict().items() if v != SGMConfig().as_dict()[k]}
    res = {
        "scenes": list(VALIDATION),
        "objective": f"mean EPE over the validation scenes of the conditions {list(objective)}",
        "seed": a.seed,
        "chosen_changes": chosen,
        "chosen": best,
        "defaults_before": trials[0],
        "trials": trials,
    }
    print("chosen", chosen, best)
    write_result(a.out, res)


if __name__ == "__main__":
    main()
