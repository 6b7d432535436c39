"""A figure of the warp probes (``experiments/diagnose_warp.py``): each probe's MAE minus ADEC + fusion with
DIS, with its 95% interval (videos, or real scenes, resampled), one panel per result file.

    .venv/bin/python experiments/plot_warp_probes.py [--out experiments/results/warp_probes.png] [FILE ...]
"""

import argparse
import json
from pathlib import Path

DEFAULT = [
    "experiments/results/warp_diagnosis_middlebury_validation.json",
    "experiments/results/warp_diagnosis_middlebury_validation_24_frames.json",
    "experiments/results/warp_diagnosis_furniture_tau05.json",
]
# The probes drawn, in this order, with their labels.
PROBES = [
    ("no_motion", "frame 2 unwarped (no motion)"),
    ("no_motion_dis_mask", "unwarped, DIS's no-match mask"),
    ("dis_minus_common_shift", "DIS minus the common shift, all weighted"),
    ("gt", "ground-truth flow"),
    ("aligned", "aligned recapture (frame 1 at e2)"),
    ("dis_fill", "DIS, no-match filled from frame 1"),
    ("no_weights", "no weights (W = 1)"),
    ("frame1", "frame 1 alone"),
    ("single", "single exposure (AverageAE)"),
]


def panels(files):
    """(title, [(label, mean, lo, hi)]) for each file's result sets."""
    out = []
    for f in files:
        res = json.loads(Path(f).read_text())
        for key in ("synthetic", "middlebury"):
            if key not in res:
                continue
            r = res[key]
            d = r["paired_vs_dis"]
            what = "Middlebury" if key == "middlebury" else "renders"
            frames, warmup = (r["frames"], r["warmup"]) if key == "middlebury" else (res["frames"], res["warmup"])
            when = f"{frames} frames from t = {warmup}"
            title = f"{what}, {when} ({r['images']} images; DIS {r['mean']['dis']:.4f} px)"
            out.append((title, [(lab, d[k]["mean"], d[k]["lo"], d[k]["hi"]) for k, lab in PROBES if k in d]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="*", default=DEFAULT)
    ap.add_argument("--out", default="experiments/results/warp_probes.png")
    a = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = panels(a.files)
    fig, axes = plt.subplots(len(ps), 1, figsize=(8, 2.6 * len(ps)), squeeze=False)
    for ax, (title, rows) in zip(axes[:, 0], ps):
        y = list(range(len(rows)))[::-1]
        for yi, (lab, m, lo, hi) in zip(y, rows):
            ax.errorbar(
                m,
                yi,
                xerr=[[m - lo], [hi - m]],
                fmt="o",
                color="C3" if lo > 0 else ("C2" if hi < 0 else "C0"),
                capsize=3,
            )
        ax.axvline(0, color="k", lw=0.8)
        ax.set_yticks(y)
        ax.set_yticklabels([r[0] for r in rows], fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("MAE minus ADEC + fusion with DIS [px], 95% interval (green: better, red: worse)", fontsize=8)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
