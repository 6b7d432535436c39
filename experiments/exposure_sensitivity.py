"""Does exposure matter on this data, for this model? (``probes.exposure_sensitivity``): the
same frames without motion, captured at the scene's 18% exposure b and b +- 1..3 EV, through the
single-exposure path, and aligned brackets fused at feature level (the paper) and at image level; on a
synthetic split (validation by default: seed 2), its DR widened by the power law or by illumination
only, and on the Middlebury-based videos. Run it before training for the dual-exposure ordering: the
paper's gain needs data where a bracket beats the best single exposure.

    .venv/bin/python experiments/exposure_sensitivity.py [--seed 2] [--videos 12] [--middlebury 8]
        [--expansions power:1,power:2.5,illumination:2,illumination:3]
"""

import argparse
from pathlib import Path

from dualexpo.stereo import DualExposureStereo

from _split import add_split_arguments, middlebury_videos, split_videos
from probes import exposure_sensitivity
from stamp import write_result

OFFSETS = (-3, -2, -1, 0, 1, 2, 3)
BRACKETS = ((-1, 1), (-2, 2), (0, 2))
FUSIONS = ("feature", "image")


def table(res) -> str:
    cols = [f"single_{o:+g}" for o in OFFSETS] + [f"bracket_{a:+g}/{b:+g}_{f}" for a, b in BRACKETS for f in FUSIONS]
    names = [
        c.replace("single_", "b").replace("bracket_", "").replace("_feature", " feat").replace("_image", " img")
        for c in cols
    ]
    lines = [
        "| data: images | dark / clipped % at b | " + " | ".join(names) + " |",
        "| " + " | ".join(["---"] * (len(cols) + 2)) + " |",
    ]
    for key, r in res.items():
        if r["images"]:
            lines.append(
                f"| {key}: {r['images']} | {r['dark_%_+0']:.1f} / {r['clipped_%_+0']:.1f} | "
                + " | ".join(f"{r[c]:.3f}" for c in cols)
                + " |"
            )
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=2, data_dir=".val_data", middlebury=8)
    ap.add_argument(
        "--expansions",
        default="power:1,power:2.5,illumination:2,illumination:3",
        help="mode:k pairs, mode power (scenes.scale_contrast) or illumination (scenes.expand_illumination)",
    )
    ap.add_argument("--out", default="experiments/results/exposure_sensitivity.json")
    a = ap.parse_args()
    exps = []
    for item in a.expansions.split(","):
        mode, _, k = item.partition(":")
        exps.append((mode, float(k or 1.0)))
    model = DualExposureStereo.from_pretrained("compact", weights=a.weights, precision="float32")
    vids = split_videos(a)
    kw = dict(offsets=OFFSETS, brackets=BRACKETS, fusions=FUSIONS, progress=True)
    res = {
        "synthetic": exposure_sensitivity(vids, model, exps, **kw),
        "seed": a.seed,
        "videos": len(vids),
        "furniture": bool(a.furniture),
    }
    print(f"synthetic (seed {a.seed}, {len(vids)} videos)\n" + table(res["synthetic"]))
    mv = middlebury_videos(a)
    if mv:
        res["middlebury"] = exposure_sensitivity(mv, model, (("power", 1.0),), frames=(4, 6), **kw)
        print(f"\nMiddlebury ({len(mv)} videos)\n" + table(res["middlebury"]))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    write_result(a.out, res, a.weights)


if __name__ == "__main__":
    main()
