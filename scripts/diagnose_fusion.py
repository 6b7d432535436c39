"""Where the dual-exposure model gains or loses against a single exposure (``stereo.evaluate.decompose``):
the closed-loop result split into what motion, flow and the second exposure each contribute, by ADEC's
exposure gap, on a synthetic split (validation by default: seed 2) and the Middlebury-based videos.

    .venv/bin/python scripts/diagnose_fusion.py [--seed 2] [--videos 12] [--contrasts 1,1.5,2,2.5] [--middlebury 8]
"""

import argparse
import json
from pathlib import Path

from _split import add_split_arguments, middlebury_videos, split_videos
from dualexpo.stereo import DualExposureStereo
from dualexpo.stereo.evaluate import decompose

COLUMNS = (("adec_dual", "ADEC + fusion"), ("adec_gt_flow", "same, GT flow"), ("adec_same_frame", "frame 1 + itself at e2"),
           ("adec_frame1", "ADEC frame 1 alone"), ("average_single", "AverageAE single"), ("single_b", "single at b"),
           ("bracket_b-1_b+1", "bracket b-1/b+1"))


def table(res) -> str:
    head = "| images | ADEC gap EV | " + " | ".join(name for _, name in COLUMNS) + " |"
    lines = [head, "| " + " | ".join(["---"] * (len(COLUMNS) + 2)) + " |"]
    rows = [("all", res["all"])] + [(f"gap {k} EV", v) for k, v in res["by_gap"].items()] + \
           [(f"contrast {k}", v) for k, v in res["by_contrast"].items()]
    for name, r in rows:
        if r["images"]:
            cells = [f"{r[k]:.3f}" if k in r else "-" for k, _ in COLUMNS]
            lines.append(f"| {name}: {r['images']} | {r['gap_ev']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines).replace("| images |", "| subset: images |")


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=2, data_dir=".val_data", middlebury=8)
    ap.add_argument("--contrasts", default="1,1.5,2,2.5")
    ap.add_argument("--out", default="docs/fusion_diagnosis.json")
    a = ap.parse_args()
    model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
    contrasts = [float(c) for c in a.contrasts.split(",")]
    vids = split_videos(a)
    res = {"synthetic": decompose(vids, model, contrasts, progress=True)}
    res["synthetic"].update(seed=a.seed, videos=len(vids))
    print(f"synthetic (seed {a.seed}, {len(vids)} videos, contrasts {contrasts})\n" + table(res["synthetic"]))
    mv = middlebury_videos(a)
    if mv:
        res["middlebury"] = decompose(mv, model, (1.0,), progress=True)
        res["middlebury"]["videos"] = len(mv)
        print(f"\nMiddlebury ({len(mv)} videos)\n" + table(res["middlebury"]))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
