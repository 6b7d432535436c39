"""Probe (diagnostic, not an API feature): a per-pair motion gate. Where the 95th percentile of DIS's
|flow| over the matched pixels of both views is below C px, the pair is fused with frame 2 unwarped
(flow 0, every pixel a match: on Middlebury a frame 2 a pixel or two off is a second sampling for the
stride-8 encoder, worth more than alignment; docs/stereo_model.md). It runs scripts/eval_stereo.py with
the model's __call__ wrapped for this process only and adds the gate's counts to the JSON.

    .venv/bin/python scripts/probe_motion_gate.py 4 --videos 0 --middlebury 15 --middlebury-seeds 100-103 --out /tmp/gate.json
    .venv/bin/python scripts/probe_motion_gate.py 4 --seed 2 --data .val_data --middlebury 0 --out /tmp/gate_renders.json
"""
import json
import math
import sys
from pathlib import Path

import numpy as np

from dualexpo.stereo.api import DualExposureStereo, _exposure_ratio
from dualexpo.stereo.fusion import flow_between, flow_upsampling

try:
    C = float(sys.argv[1])
except (IndexError, ValueError):
    sys.exit("probe_motion_gate.py: the first argument is the gate C in px, e.g. 4")
stats = {"gated": 0, "all": 0}
orig = DualExposureStereo.__call__


def p95(f):
    ok = np.isfinite(f).all(-1)
    return float(np.quantile(np.hypot(f[ok, 0], f[ok, 1]), 0.95)) if ok.any() else 0.0


def call(self, left1, right1, left2=None, right2=None, ev1=None, ev2=None, iters=None, flows=None, _features=None):
    if left2 is None or flows is not None or not self.cfg.motion or not isinstance(left1, np.ndarray):
        return orig(self, left1, right1, left2, right2, ev1, ev2, iters, flows, _features)
    ratio = 2.0 ** (ev2 - ev1) if (ev1 is not None and ev2 is not None) else _exposure_ratio(left1, left2)
    de = math.log2(max(ratio, 1e-6))
    up = flow_upsampling(left1.shape[1], self.flow_min_width)
    fl = flow_between(left1, left2, 0.0, de, self.flow_preset, self.flow_check, upsample=up)
    fr = flow_between(right1, right2, 0.0, de, self.flow_preset, self.flow_check, upsample=up)
    stats["all"] += 1
    if max(p95(fl), p95(fr)) < C:
        stats["gated"] += 1
        fl, fr = np.zeros_like(fl), np.zeros_like(fr)
    return orig(self, left1, right1, left2, right2, ev1, ev2, iters, (fl, fr), _features)


DualExposureStereo.__call__ = call
if "--out" not in sys.argv:
    sys.exit("probe_motion_gate.py: give --out FILE (the eval_stereo.py JSON, with the gate's counts added)")
out = sys.argv[sys.argv.index("--out") + 1]
sys.argv = [sys.argv[0]] + sys.argv[2:]
sys.path.insert(0, str(Path(__file__).resolve().parent))
import runpy
try:
    runpy.run_path(str(Path(__file__).resolve().parent / "eval_stereo.py"), run_name="__main__")
finally:
    print("GATE", C, stats)
    r = json.load(open(out)); r["gate_stats"] = dict(stats, c=C); json.dump(r, open(out, "w"), indent=1)
