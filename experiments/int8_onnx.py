"""Issue 24: does an int8 ONNX graph of the shipped weights (static QDQ quantisation of the
convolutions, ONNX Runtime) keep the accuracy within 2 %, and how much faster is it?

Calibration: the graph's own inputs, recorded through the API (`runtime="onnxruntime"`), on frames of
the training split (seed 0). Scored on rendered validation videos (seed 2): per frame, the single
pair at the exposure that puts the median at 18 % and the dual-exposure pair 2.5 EV apart around it
(pairs t, t + 1), EPE on valid pixels against the ground truth; the int8 - float32 difference with a
95 % interval from resampling videos. Speed: both graphs timed in the same run.

    .venv/bin/python experiments/int8_onnx.py --size 640x384 --videos 6 --frames 3
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from dualexpo.data import synthetic_video
from dualexpo.data.dataset import _video_seed, parse_size
from dualexpo.evaluation.paired import paired_difference
from dualexpo.formation import CameraModel, capture
from dualexpo.scenes import base_ev
from dualexpo.stereo import DualExposureStereo

from stamp import write_result


class Recorder:
    """A session that records every feed it runs (the calibration set) and forwards it."""

    def __init__(self, sess, log):
        self.sess, self.log = sess, log

    def run(self, out, feeds):
        self.log.append({k: v.copy() for k, v in feeds.items()})
        return self.sess.run(out, feeds)


def frames_of(split_seed: int, videos: int, frames: int, size, cam, first: int = 0):
    """(video, t, left/right captures at the two exposures and the base one, ground truth)."""
    for i in range(first, first + videos):
        vid = synthetic_video(_video_seed(split_seed, i), frames + 1, size, name=f"video_{i:05d}")
        for t in range(frames):
            f1, f2 = vid[t], vid[t + 1]
            ev = base_ev(f1.radiance_left, cam)
            cap = lambda f, e, s: (  # noqa: E731
                capture(f.radiance_left, e, cam, seed=s),
                capture(f.radiance_right, e, cam, seed=s, view=1),
            )
            yield i, t, cap(f1, ev, 7 * t), cap(f1, ev - 1.25, 7 * t + 1), cap(f2, ev + 1.25, 7 * t + 2), ev, f1


def epe(d, f):
    gt = f.disparity_left
    ok = np.isfinite(gt) & (gt > 0)
    return float(np.abs(d - gt)[ok].mean())


def quantised_session(path: Path, feeds, out: Path):
    import onnxruntime as ort
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.it = iter(feeds)

        def get_next(self):
            return next(self.it, None)

    pre = out.with_suffix(".pre.onnx")
    # Both tools write temporaries into the working folder: run them in the graphs' own.
    cwd = os.getcwd()
    os.chdir(out.parent)
    try:
        quant_pre_process(str(path), str(pre), skip_symbolic_shape=True)
        quantize_static(
            str(pre),
            str(out),
            Reader(),
            quant_format=QuantFormat.QDQ,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            op_types_to_quantize=["Conv"],
            per_channel=True,
        )
    finally:
        os.chdir(cwd)
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(out), so, providers=["CPUExecutionProvider"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x384", type=parse_size)
    ap.add_argument("--videos", type=int, default=6, help="validation videos (seed 2)")
    ap.add_argument("--frames", type=int, default=3, help="scored frames per video")
    ap.add_argument("--calib", type=int, default=2, help="training-split videos (seed 0) to calibrate on")
    ap.add_argument("--work", default="/tmp/dualexpo_int8", help="where the graphs are written")
    ap.add_argument("--out", default="experiments/results/int8_onnx.json")
    args = ap.parse_args()
    cam = CameraModel()
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    os.environ["DUALEXPO_CACHE"] = str(work)
    model = DualExposureStereo.from_pretrained("compact", runtime="onnxruntime")
    eng = model._onnx
    # Calibration: run the API on training frames with recording sessions.
    logs = {False: [], True: []}
    for _, _, base, lo, hi, ev, _ in frames_of(0, args.calib, 2, args.size, cam):
        model(*base)  # exports and opens the sessions on first use
        model(lo[0], lo[1], hi[0], hi[1], ev1=ev - 1.25, ev2=ev + 1.25)
        for k, (sess, names) in list(eng.sessions.items()):
            if not isinstance(sess, Recorder):
                eng.sessions[k] = (Recorder(sess, logs[k[2]]), names)
        model(*base)
        model(lo[0], lo[1], hi[0], hi[1], ev1=ev - 1.25, ev2=ev + 1.25)
    fp32 = {k: (s.sess, n) for k, (s, n) in eng.sessions.items()}
    int8 = {}
    for k, (sess, names) in fp32.items():
        w, h, dual = k[1], k[0], k[2]
        src = next(work.glob(f"onnx/*_{w}x{h}_{'dual' if dual else 'single'}_*.onnx"))
        int8[k] = (quantised_session(src, logs[dual], work / f"int8_{'dual' if dual else 'single'}.onnx"), names)
    rows = []
    for vi, t, base, lo, hi, ev, f in frames_of(2, args.videos, args.frames, args.size, cam):
        row = {"video": vi, "t": t}
        for tag, sessions in (("fp32", fp32), ("int8", int8)):
            eng.sessions = dict(sessions)
            t0 = time.perf_counter()
            row[f"single_{tag}"] = epe(model(*base), f)
            t1 = time.perf_counter()
            row[f"dual_{tag}"] = epe(model(lo[0], lo[1], hi[0], hi[1], ev1=ev - 1.25, ev2=ev + 1.25), f)
            t2 = time.perf_counter()
            row[f"single_{tag}_s"], row[f"dual_{tag}_s"] = t1 - t0, t2 - t1
        rows.append(row)
        print({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    res = {"size": list(args.size), "rows": rows}
    for what in ("single", "dual"):
        a = np.array([r[f"{what}_fp32"] for r in rows])
        b = np.array([r[f"{what}_int8"] for r in rows])
        diff = paired_difference(b - a, [r["video"] for r in rows])
        rel = {k: round(diff[k] / a.mean() * 100, 2) for k in ("mean", "lo", "hi")}
        speed = np.median([r[f"{what}_fp32_s"] for r in rows]) / np.median([r[f"{what}_int8_s"] for r in rows])
        res[what] = {
            "epe_fp32": round(float(a.mean()), 4),
            "epe_int8": round(float(b.mean()), 4),
            "int8_minus_fp32": diff,
            "relative_percent": rel,
            "pairs_per_s_fp32": round(1 / np.median([r[f"{what}_fp32_s"] for r in rows]), 3),
            "pairs_per_s_int8": round(1 / np.median([r[f"{what}_int8_s"] for r in rows]), 3),
            "speedup": round(float(speed), 3),
        }
        print(what, res[what], flush=True)
    write_result(args.out, res)


if __name__ == "__main__":
    main()
