"""Measures the shipped stereo model for its model card: closed-loop accuracy on the held-out
synthetic test split (seed 1) and the Middlebury-based videos, and speed at 640x384 and 1280x384.

    .venv/bin/python scripts/eval_stereo.py [--videos 12] [--frames 10] [--size 320x96] [--camera physical|paper] [--out docs/stereo_eval.json]
    .venv/bin/python scripts/eval_stereo.py --frames 40 --data .test40 --middlebury 0 --warmup 20   # ADEC's steady state
    .venv/bin/python scripts/eval_stereo.py --videos 0 --middlebury-seeds 0-4   # 5 lightings of each Middlebury scene
    .venv/bin/python scripts/eval_stereo.py --config realtime --weights train_out/realtime/dual/final.pt   # other weights

ADEC's mean exposure gap on the scored pairs is ``gap_ev`` of ``adec_dual``: on 10-frame videos ADEC
has barely opened it (0.4-0.5 EV); from t = 20 of 40-frame videos it has (1.4-2 EV).
"""

import argparse
import json
import time
from pathlib import Path

from _split import add_split_arguments, middlebury_videos, split_videos
from dualexpo.evaluation.runner import ContrastVideo
from dualexpo.formation import CameraModel
from dualexpo.stereo import DualExposureStereo
from dualexpo.stereo.api import FUSIONS, WARP
from dualexpo.stereo.config import CONFIGS, NOMATCH_FILLS, WARPS
from dualexpo.stereo.evaluate import compare, speed


def main():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=1, data_dir=".test_data", middlebury=15)
    ap.add_argument("--config", default="compact", choices=sorted(CONFIGS),
                    help="network configuration (only compact ships weights: give others with --weights)")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--precision", default="float32", choices=["float32", "bfloat16", "auto"])
    ap.add_argument("--flow-preset", type=int, default=None, help="OpenCV DIS preset (default: the model's)")
    ap.add_argument("--flow-check", type=int, default=None, choices=[0, 1], help="forward-backward check (default: the model's)")
    ap.add_argument("--flow-min-width", type=int, default=None,
                    help="DIS on images enlarged to at least this width (default: the model's, 640; 0: as they are)")
    ap.add_argument("--camera", default="physical", choices=["physical", "paper"],
                    help="image formation: the physical model, or the supplement's recipe (r = 8) at unity gain")
    ap.add_argument("--widen", default=None, metavar="MODE:K",
                    help="widen the synthetic videos' DR by K (MODE power or illumination: scenes.WIDEN), e.g. illumination:3")
    ap.add_argument("--fusion", default="feature", choices=FUSIONS, help="fusion of the dual-exposure rows")
    ap.add_argument("--warp", default=WARP, choices=WARPS,
                    help="feature fusion's motion compensation: warp frame 2's images before encoding (the API's "
                         "default) or resample its features (the paper)")
    ap.add_argument("--nomatch-fill", default=None, choices=NOMATCH_FILLS,
                    help="what the warped frame 2 holds where it has no match (default: as the weights were trained)")
    ap.add_argument("--flow-confidence", type=float, default=None,
                    help="frame 2's weight times exp(-|flow gradient| / tau), tau in px/px (0: off; default: the weights' own, 0.5 for the shipped ones)")
    ap.add_argument("--motion-gate", type=float, default=None, metavar="PX",
                    help="fuse a pair with frame 2 unwarped where both views' 95th percentile of |flow| is below PX "
                         "(default: the API's, off)")
    ap.add_argument("--weight-floor", type=float, default=None,
                    help="fusion weights f + (1 - f) W (0: Eq. 10 itself; default: as the weights were trained)")
    ap.add_argument("--warmup", type=int, default=4,
                    help="first scored frame of the synthetic videos: pairs (t, t + 1) for t = warmup, warmup + 2, ... "
                         "(ADEC opens its gap over ~30 frames; the 8-frame Middlebury videos keep 4)")
    ap.add_argument("--every", action="store_true",
                    help="score every pair (t, t + 1) of the synthetic videos, not every other one (frame 1 then "
                         "alternates between ADEC's darker and brighter exposure, as in the video mode)")
    ap.add_argument("--out", default="docs/stereo_eval.json")
    a = ap.parse_args()
    camera = CameraModel.paper(unity_gain=True) if a.camera == "paper" else CameraModel()
    kw = {} if a.flow_preset is None else {"flow_preset": a.flow_preset}
    kw.update({} if a.flow_check is None else {"flow_check": bool(a.flow_check)})
    kw.update({} if a.flow_min_width is None else {"flow_min_width": a.flow_min_width})
    kw.update({} if a.motion_gate is None else {"motion_gate": a.motion_gate})
    model = DualExposureStereo.from_pretrained(a.config, weights=a.weights, precision=a.precision, fusion=a.fusion, warp=a.warp,
                                             nomatch_fill=a.nomatch_fill, weight_floor=a.weight_floor,
                                             flow_confidence=a.flow_confidence, **kw)
    res = {}
    vids = split_videos(a) if a.videos else []
    if a.widen:
        mode, _, k = a.widen.partition(":")
        vids = [ContrastVideo(v, float(k), mode=mode) for v in vids]
        res["widen"] = a.widen
    t = time.time()
    res["config"], res["camera"], res["fusion"], res["warp"] = a.config, a.camera, a.fusion, a.warp
    res["nomatch_fill"], res["weight_floor"] = model.cfg.nomatch_fill, model.cfg.weight_floor
    res["flow_confidence"] = model.cfg.flow_confidence
    res["frames"], res["warmup"], res["size"] = a.frames, a.warmup, a.size
    res["flows"] = {"preset": model.flow_preset, "check": model.flow_check, "min_width": model.flow_min_width,
                    "motion_gate": model.motion_gate}
    res["every"] = a.every
    res["furniture"], res["weights"] = bool(a.furniture), a.weights or "shipped"
    if vids:
        res["synthetic_test"] = compare(vids, model, camera=camera, warmup=a.warmup, progress=True, every=a.every)
        res["synthetic_test"]["videos"] = len(vids)
        res["synthetic_test"]["seconds"] = round(time.time() - t, 1)
    mv = middlebury_videos(a)
    if mv:
        t = time.time()
        res["middlebury"] = compare(mv, model, camera=camera, warmup=a.middlebury_warmup, sgbm=True, progress=True)
        res["middlebury"]["videos"], res["middlebury"]["seeds"] = len(mv), a.middlebury_seeds
        res["middlebury"]["frames"], res["middlebury"]["warmup"] = a.middlebury_frames, a.middlebury_warmup
        res["middlebury"]["seconds"] = round(time.time() - t, 1)
    if a.speed:
        res["pairs_per_s"] = {f"{c}@{w}x{h}" + ("" if p == "float32" else f"/{p}"): round(speed(c, w, h, precision=p), 3)
                              for p in ("float32", "bfloat16") for c in ("compact", "realtime", "default")
                              for (w, h) in ((640, 384), (1280, 384))}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
