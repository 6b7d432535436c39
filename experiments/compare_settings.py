"""Two inference settings of one set of weights, ADEC + fusion on the same closed-loop images (the
pairs ``compare`` scores, same seeds): B's MAE minus A's, image by image, with a 95% interval from
resampling whole videos (real scenes for the Middlebury-based ones; ``paired_difference``).

    .venv/bin/python experiments/compare_settings.py --a '{"flow_confidence": 0}' --b '{"flow_confidence": 0.5}' \\
        --seed 2 --data .val40fx48 --videos 48 --frames 40 --warmup 20 --middlebury 0
    .venv/bin/python experiments/compare_settings.py --a '{"flow_confidence": 0}' --b '{"flow_confidence": 0.5}' \\
        --videos 0 --middlebury 15 --middlebury-seeds 100-103     # the Middlebury validation videos

Settings are ``DualExposureStereo.from_pretrained`` keyword arguments (JSON)."""

import argparse
import json
from pathlib import Path

import numpy as np

from dualexpo._progress import track
from dualexpo.formation import CameraModel
from dualexpo.stereo import DualExposureStereo

from _split import add_split_arguments, middlebury_videos, split_videos
from probes import _closed_loop, metrics, paired_difference, resample_unit
from stamp import write_result


def settings(text: str) -> dict:
    try:
        kw = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(
            f"expected a JSON object of from_pretrained arguments, got {text!r} ({e})"
        ) from None
    if not isinstance(kw, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object of from_pretrained arguments, got {text!r}")
    return kw


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=2, data_dir=".val_data", middlebury=0)
    ap.add_argument("--a", type=settings, required=True, help="setting A (JSON from_pretrained arguments)")
    ap.add_argument("--b", type=settings, required=True, help="setting B")
    ap.add_argument("--warmup", type=int, default=4, help="first scored frame of the synthetic videos")
    ap.add_argument("--out", default=None, help="JSON file for the result (printed in any case)")
    a = ap.parse_args()
    models = [DualExposureStereo.from_pretrained("compact", weights=a.weights, **kw) for kw in (a.a, a.b)]
    cam = CameraModel()
    res = {"a": a.a, "b": a.b, "weights": a.weights or "shipped"}
    for part, vids, warm in (
        ("synthetic", split_videos(a) if a.videos else [], a.warmup),
        ("middlebury", middlebury_videos(a), a.middlebury_warmup),
    ):
        if not vids:
            continue
        mae, groups = ([], []), []
        for vi, v in track(list(enumerate(vids)), True, desc=part, unit="video"):
            for t, f, valid, gt, dual, single, _ in _closed_loop(v, cam, vi, warm):
                args = (dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1])
                ev = dict(ev1=dual.exposure_ev[t], ev2=dual.exposure_ev[t + 1])
                rows = [metrics(m(*args, **ev), gt, valid) for m in models]
                if rows[0]:
                    for k in (0, 1):
                        mae[k].append(rows[k]["mae_px"])
                    groups.append(resample_unit(v, vi))
        res[part] = {
            "videos": len(vids),
            "a_mae_px": round(float(np.mean(mae[0])), 4),
            "b_mae_px": round(float(np.mean(mae[1])), 4),
            "b_minus_a": paired_difference(np.subtract(mae[1], mae[0]), groups),
        }
        if part == "synthetic":
            res[part].update(seed=a.seed, data=a.data, frames=a.frames, warmup=warm)
        else:
            res[part].update(seeds=a.middlebury_seeds, frames=a.middlebury_frames, warmup=warm)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        write_result(a.out, res, a.weights)
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
