"""How good is the single-exposure path on clean real images? Models on the original images of the
Middlebury scenes in ../shared (no relighting, no motion) against OpenCV's SGBM (searching up to the
scene's largest ground-truth disparity) on the same pixels (finite ground truth of the left view):
EPE and bad-2 per scene, their means on the declared validation subset
(``dualexpo.data.middlebury.VALIDATION``), on the other ten (the test scenes) and on all 15, and each
model minus SGBM (and minus the first model) with a 95% interval from resampling scenes.

    .venv/bin/python experiments/clean_middlebury.py [--model NAME=CONFIG[:CKPT] ...]
        [--sgm NAME[=JSON] ...] [--out experiments/results/clean_middlebury.json]

Default: the shipped compact weights. ``--model things4=compact4:train_out/things/single4/last.pt``
adds a checkpoint (any number of --model); ``--sgm sgm`` adds DualExposureSGM with its defaults,
``--sgm p4='{"paths": 4}'`` with SGMConfig fields changed, each searching SGBM's range;
``--refine NAME=CHECKPOINT`` adds SGM (defaults, SGBM's range) with that refinement on top
(``stereo.refine``). With --sgm or --refine and no --model, no network runs.
"""

import argparse
import json
import time

import numpy as np

from dualexpo.data.middlebury import VALIDATION, load_scene, scene_names
from dualexpo.evaluation.metrics import image_values
from dualexpo.evaluation.paired import paired_difference
from dualexpo.evaluation.sgbm import sgbm
from dualexpo.stereo import DualExposureSGM, DualExposureStereo, SGMConfig
from dualexpo.stereo.refine import RefinedSGM

from stamp import write_result

KEYS = ("epe_px", "bad2")


def parse_model(s: str):
    name, _, spec = s.partition("=")
    config, _, weights = spec.partition(":")
    if not name or not config:
        raise SystemExit(f"--model: expected NAME=CONFIG[:CHECKPOINT], got {s!r}")
    return name, config, weights or None


def summary(rows, names, methods, base):
    out = {"scenes": len(names), "mean": {}, "minus": {}}
    for m in methods:
        out["mean"][m] = {k: round(float(np.mean([rows[n][m][k] for n in names])), 4) for k in KEYS}
    for m in methods:
        for ref in (base, "sgbm"):
            if m == ref:
                continue
            out["minus"][f"{m} - {ref}"] = {
                k: paired_difference([rows[n][m][k] - rows[n][ref][k] for n in names], names) for k in KEYS
            }
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", action="append", default=None, help="NAME=CONFIG[:CHECKPOINT] (repeatable)")
    ap.add_argument("--sgm", action="append", default=[], help="NAME[=JSON of SGMConfig fields] (repeatable)")
    ap.add_argument("--refine", action="append", default=[], help="NAME=CHECKPOINT of a refinement (repeatable)")
    ap.add_argument("--out", default="experiments/results/clean_middlebury.json")
    a = ap.parse_args()
    specs = [parse_model(s) for s in (a.model or ([] if a.sgm or a.refine else ["shipped=compact"]))]
    refines = {}
    for spec in a.refine:
        name, _, ckpt = spec.partition("=")
        if not name or not ckpt:
            raise SystemExit(f"--refine: expected NAME=CHECKPOINT, got {spec!r}")
        refines[name] = RefinedSGM.from_pretrained(ckpt).net
    sgms = {}
    for spec in a.sgm:
        name, _, js = spec.partition("=")
        sgms[name] = SGMConfig().variant(**json.loads(js or "{}"))
    names = scene_names()
    if not names:
        raise SystemExit("clean_middlebury: no Middlebury scenes under ../shared/data")
    models = {n: DualExposureStereo.from_pretrained(c, weights=w, precision="float32") for n, c, w in specs}
    rows, seconds = {}, {n: 0.0 for n in models}
    for name in names:
        left, right, gt, _ = load_scene(name)
        valid = np.isfinite(gt)
        rows[name] = {}
        for m, model in models.items():
            t = time.perf_counter()
            d = model(left, right)
            seconds[m] += time.perf_counter() - t
            rows[name][m] = {k: round(v, 4) for k, v in image_values(d, gt, valid).items() if k in KEYS}
        top = int(np.ceil(np.nanmax(gt)))
        for m, cfg in sgms.items():
            model = DualExposureSGM(cfg.variant(max_disp=int(np.ceil(top / 16) * 16)))  # SGBM's range
            t = time.perf_counter()
            d = model(left, right)
            seconds[m] = seconds.get(m, 0.0) + time.perf_counter() - t
            rows[name][m] = {k: round(v, 4) for k, v in image_values(d, gt, valid).items() if k in KEYS}
        for m, net in refines.items():
            model = RefinedSGM(net, DualExposureSGM(SGMConfig(max_disp=int(np.ceil(top / 16) * 16))))
            t = time.perf_counter()
            d = model(left, right)
            seconds[m] = seconds.get(m, 0.0) + time.perf_counter() - t
            rows[name][m] = {k: round(v, 4) for k, v in image_values(d, gt, valid).items() if k in KEYS}
        d = sgbm(left, right, top)
        rows[name]["sgbm"] = {k: round(v, 4) for k, v in image_values(d, gt, valid).items() if k in KEYS}
        print(name, "(validation)" if name in VALIDATION else "(test)", rows[name], flush=True)
    methods = list(models) + list(sgms) + list(refines) + ["sgbm"]
    base = specs[0][0] if specs else list(sgms)[0]
    test = [n for n in names if n not in VALIDATION]
    val = [n for n in names if n in VALIDATION]
    res = {
        "models": {n: {"config": c, "weights": w or "shipped"} for n, c, w in specs},
        "sgm": {n: c.as_dict() for n, c in sgms.items()},
        "refine": {n: s.partition("=")[2] for n, s in zip(refines, a.refine)},
        "validation": summary(rows, val, methods, base),
        "test": summary(rows, test, methods, base),
        "all": summary(rows, names, methods, base),
        "seconds_per_pair": {m: round(s / len(names), 3) for m, s in seconds.items()},
        "per_scene": rows,
    }
    for part in ("validation", "test", "all"):
        print(part, res[part]["mean"])
        for k, v in res[part]["minus"].items():
            print(
                f"  {k}: " + ", ".join(f"{q} {d['mean']:+.3f} [{d['lo']:+.3f}, {d['hi']:+.3f}]" for q, d in v.items())
            )
    write_result(a.out, res, ";".join(w for _, _, w in specs if w) or None)


if __name__ == "__main__":
    main()
