"""Where the dual-exposure model gains or loses against a single exposure (``probes.decompose``):
the closed-loop result split into what motion, flow and the second exposure each contribute, by ADEC's
exposure gap, on a synthetic split (validation by default: seed 2) and the Middlebury-based videos;
with ``--regions``, also by pixel class: where frame 1 is badly exposed, where frame 2 only is, where
both are well exposed (``probes.by_exposure_region``).

    .venv/bin/python experiments/diagnose_fusion.py [--seed 2] [--videos 12] [--contrasts 1,1.5,2,2.5] [--middlebury 8]
        [--frames 40 --warmup 20 --regions]
"""

import argparse
from pathlib import Path

from dualexpo.stereo import DualExposureStereo

from _split import add_split_arguments, middlebury_videos, split_videos
from probes import REGIONS, by_exposure_region, decompose
from stamp import write_result

COLUMNS = (
    ("adec_dual", "ADEC + fusion"),
    ("adec_gt_flow", "same, GT flow"),
    ("adec_same_frame", "frame 1 + itself at e2"),
    ("adec_frame1", "ADEC frame 1 alone"),
    ("average_single", "AverageAE single"),
    ("single_b", "single at b"),
    ("bracket_b-1_b+1", "bracket b-1/b+1"),
)


def table(res) -> str:
    head = "| images | ADEC gap EV | " + " | ".join(name for _, name in COLUMNS) + " |"
    lines = [head, "| " + " | ".join(["---"] * (len(COLUMNS) + 2)) + " |"]
    rows = (
        [("all", res["all"])]
        + [(f"gap {k} EV", v) for k, v in res["by_gap"].items()]
        + [(f"contrast {k}", v) for k, v in res["by_contrast"].items()]
    )
    for name, r in rows:
        if r["images"]:
            cells = [f"{r[k]:.3f}" if k in r else "-" for k, _ in COLUMNS]
            lines.append(f"| {name}: {r['images']} | {r['gap_ev']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines).replace("| images |", "| subset: images |")


REGION_COLUMNS = ("adec_dual", "no_weights", "adec_gt_flow", "no_weights_gt_flow", "average_single")


def region_table(res) -> str:
    lines = [
        "| pixels | share | " + " | ".join(REGION_COLUMNS) + " |",
        "| " + " | ".join(["---"] * (len(REGION_COLUMNS) + 2)) + " |",
    ]
    for r in REGIONS + ("all",):
        cells = [f"{res[r][k]:.3f}" if res[r].get(k) is not None else "-" for k in REGION_COLUMNS]
        lines.append(f"| {r} | {100 * res[r]['fraction']:.1f}% | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=2, data_dir=".val_data", middlebury=8)
    ap.add_argument("--contrasts", default="1,1.5,2,2.5")
    ap.add_argument("--warmup", type=int, default=4, help="first scored frame (ADEC opens its gap over ~30 frames)")
    ap.add_argument(
        "--regions", action="store_true", help="also the errors by pixel class (frame 1 / frame 2 badly exposed)"
    )
    ap.add_argument("--out", default="experiments/results/fusion_diagnosis.json")
    a = ap.parse_args()
    model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
    contrasts = [float(c) for c in a.contrasts.split(",")]
    vids = split_videos(a)
    res = {"synthetic": decompose(vids, model, contrasts, warmup=a.warmup, progress=True), "warmup": a.warmup}
    res["synthetic"].update(seed=a.seed, videos=len(vids), furniture=bool(a.furniture))
    print(f"synthetic (seed {a.seed}, {len(vids)} videos, contrasts {contrasts})\n" + table(res["synthetic"]))
    if a.regions:
        res["synthetic_regions"] = by_exposure_region(vids, model, warmup=a.warmup, progress=True)
        print("\nsynthetic by pixel class, absolute error px\n" + region_table(res["synthetic_regions"]))
    mv = middlebury_videos(a)
    if mv:
        res["middlebury"] = decompose(mv, model, (1.0,), progress=True)
        res["middlebury"]["videos"] = len(mv)
        print(f"\nMiddlebury ({len(mv)} videos)\n" + table(res["middlebury"]))
        if a.regions:
            res["middlebury_regions"] = by_exposure_region(mv, model, progress=True)
            print("\nMiddlebury by pixel class, absolute error px\n" + region_table(res["middlebury_regions"]))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    write_result(a.out, res, a.weights)


if __name__ == "__main__":
    main()
