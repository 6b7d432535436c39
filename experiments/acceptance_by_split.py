"""The relit Middlebury half of an evaluation run split into the declared validation scenes and the
test scenes: per method its mean MAE, the paired difference to ADEC + fusion (95%, resampling
scenes) and the recovery (single - dual) / (single - unrelit), from the run's cache folder.

    .venv/bin/python experiments/acceptance_by_split.py EVAL_OUT [--out experiments/results/acceptance_by_split.json]
"""

import argparse
import glob
import json
from pathlib import Path

import numpy as np

from dualexpo.data.middlebury import VALIDATION
from dualexpo.evaluation.metrics import row_values
from dualexpo.evaluation.paired import paired_difference

from stamp import write_result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("eval_out", help="a `dualexpo eval` output folder (its cache/ is read)")
    ap.add_argument("--out", default="experiments/results/acceptance_by_split.json")
    a = ap.parse_args()
    rows = {}
    for p in sorted(glob.glob(str(Path(a.eval_out) / "cache" / "middlebury_*.json"))):
        r = json.loads(Path(p).read_text())
        rows[r["id"].split("_", 1)[1]] = {m: [row_values(x)["mae_px"] for x in v if x] for m, v in r["rows"].items()}
    if not rows:
        raise SystemExit(f"acceptance_by_split: no Middlebury results under {a.eval_out}/cache")
    res = {"eval_out": str(a.eval_out), "config": json.loads((Path(a.eval_out) / "results.json").read_text())["config"]}
    for part, names in (
        ("test", [s for s in rows if s not in VALIDATION]),
        ("validation", [s for s in rows if s in VALIDATION]),
        ("all", list(rows)),
    ):
        methods = list(rows[names[0]])
        mean = {m: round(float(np.mean([np.mean(rows[s][m]) for s in names])), 4) for m in methods}
        minus = {}
        for m in methods:
            if m == "adec":
                continue
            d, g = [], []
            for s in names:
                for x, y in zip(rows[s][m], rows[s]["adec"]):
                    d.append(x - y)
                    g.append(s)
            minus[f"{m} - adec"] = paired_difference(d, g)
        out = {"scenes": names, "mean_mae_px": mean, "minus_adec": minus}
        if {"average", "adec", "unrelit"} <= set(mean):
            s1, d1, u = mean["average"], mean["adec"], mean["unrelit"]
            out["recovery"] = round((s1 - d1) / (s1 - u), 4) if s1 != u else None
            out["dual_over_single"] = round(d1 / s1, 4)
        res[part] = out
        print(part, mean, out.get("recovery"))
    write_result(a.out, res)


if __name__ == "__main__":
    main()
