"""Speed of dual-exposure SGM against OpenCV's StereoSGBM in the same process, on the same images.

For each size (640x384 and 1280x384) and thread count (1 and 2; OpenCV's and rayon's pools both
set), with 128 disparities: OpenCV's 3-way, SGBM (5 paths) and HH (8 paths) modes (5x5 blocks, its
own left-right check: disp12MaxDiff 1) on one exposure; ``DualExposureSGM`` with its defaults on one
exposure, on two exposures without flows (``motion=False``), and on two with the flows computed (DIS,
motion compensation). The images: the Middlebury scene Baby1 resized (or, without ../shared, a
generated texture), frame 2 one stop darker. Prints pairs/s, ms and the ratio against each OpenCV mode.

    .venv/bin/python benches/bench_sgm.py [--quick]

Threads: the rayon pool is sized once per process (RAYON_NUM_THREADS), so each thread count runs in a
child process of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

from _timing import bench

SIZES = ((640, 384), (1280, 384))
DISPARITIES = 128


def images(w: int, h: int):
    import cv2

    from dualexpo.data.middlebury import load_scene, scene_names

    if "Baby1" in scene_names():
        left, right, _, _ = load_scene("Baby1")
        left, right = (cv2.resize(a, (w, h), interpolation=cv2.INTER_AREA) for a in (left, right))
    else:
        rng = np.random.default_rng(0)
        t = cv2.blur(rng.integers(0, 256, (h, w + 32, 3), dtype=np.uint8), (3, 3))
        left, right = t[:, 32:].copy(), t[:, 16 : w + 16].copy()
    darker = lambda a: (a // 2).astype(np.uint8)  # noqa: E731
    return left, right, darker(left), darker(right)


def child(threads: int, quick: bool) -> dict:
    import cv2

    from dualexpo.stereo import DualExposureSGM

    cv2.setNumThreads(threads)
    out = {}
    t = 0.3 if quick else 1.5
    for w, h in SIZES[:1] if quick else SIZES:
        l1, r1, l2, r2 = images(w, h)
        g1, g2 = (cv2.cvtColor(a, cv2.COLOR_RGB2GRAY) for a in (l1, r1))
        row = {}
        for name, mode in (
            ("opencv_3way", cv2.STEREO_SGBM_MODE_SGBM_3WAY),
            ("opencv_sgbm", cv2.STEREO_SGBM_MODE_SGBM),
            ("opencv_hh", cv2.STEREO_SGBM_MODE_HH),
        ):
            m = cv2.StereoSGBM_create(0, DISPARITIES, 5, 8 * 25, 32 * 25, 1, 0, 5, 50, 2, mode)
            row[name] = bench(lambda: m.compute(g1, g2), t)
        sgm = DualExposureSGM(max_disp=DISPARITIES)
        still = sgm.with_variant(motion=False)
        row["sgm_single"] = bench(lambda: sgm(l1, r1), t)
        row["sgm_dual_no_flows"] = bench(lambda: still(l1, r1, l2, r2, ev1=0.0, ev2=-1.0), t)
        row["sgm_dual_flows"] = bench(lambda: sgm(l1, r1, l2, r2, ev1=0.0, ev2=-1.0), t)
        out[f"{w}x{h}"] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        print(json.dumps(child(a.child, a.quick)))
        return
    import platform

    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    print(f"CPU: {cpu} ({os.cpu_count()} cores, {platform.machine()}); {DISPARITIES} disparities")
    for threads in (1, 2):
        env = dict(os.environ, RAYON_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
        cmd = [sys.executable, __file__, "--child", str(threads)] + (["--quick"] if a.quick else [])
        res = json.loads(subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout)
        for size, row in res.items():
            print(f"\n{size}, {threads} thread(s): seconds per pair -> pairs/s")
            for k, v in row.items():
                print(f"  {k:>18}: {1 / v:7.1f} pairs/s ({1e3 * v:7.1f} ms)")
            for k in ("sgm_single", "sgm_dual_no_flows", "sgm_dual_flows"):
                ratios = ", ".join(
                    f"{row[m] / row[k]:.2f}x {m[7:]}" for m in ("opencv_3way", "opencv_sgbm", "opencv_hh")
                )
                print(f"  {k} speed against OpenCV: {ratios}")


if __name__ == "__main__":
    main()
