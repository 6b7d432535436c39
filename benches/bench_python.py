"""Speed of the Python API against references run in the same process (numpy, OpenCV, torch).

Prints ratios (reference time / dualexpo time): > 1 means dualexpo is faster. Run:
    python benches/bench_python.py [--quick]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import dualexpo
from dualexpo import adec, formation

from _timing import bench


def numpy_metrics(img: np.ndarray, k: int = 255, stride: int = 1):
    """Paper Eq. 2-3 with np.bincount: the plain numpy reference."""
    v = img[::stride, ::stride]
    h = np.bincount(v.ravel(), minlength=k + 1).astype(np.float64)
    n = h.sum()
    j = np.arange(k + 1)
    s = float((((j - k / 2) / (k / 2)) ** 3 * h).sum() / n)
    lo = h[: int(np.floor(0.05 * k)) + 1].sum() / n
    hi = h[int(np.floor(0.95 * k)) :].sum() / n
    return s, lo, hi


def numpy_adec(e1, e2, i1, i2, stride=1):
    m1, m2 = numpy_metrics(i1, stride=stride), numpy_metrics(i2, stride=stride)
    wide = (m1[1] > 0.05 and m1[2] > 0.05) or (m2[1] > 0.05 and m2[2] > 0.05)
    if wide:
        if abs(e1 - e2) <= 2.5:
            return (e1 + 0.5 * m1[1], e2 - 0.5 * m2[2]) if e1 > e2 else (e1 - 0.5 * m1[2], e2 + 0.5 * m2[1])
        return e1, e2
    return e1 - 0.5 * m1[0], e2 - 0.5 * m2[0]


def cv2_adec(e1, e2, i1, i2):
    import cv2

    hs = [cv2.calcHist([i], [0], None, [256], [0, 256]).ravel() for i in (i1, i2)]
    j = np.arange(256)
    out = []
    for h in hs:
        n = h.sum()
        out.append((float((((j - 127.5) / 127.5) ** 3 * h).sum() / n), h[:13].sum() / n, h[242:].sum() / n))
    return out


def numpy_capture(rad: np.ndarray, ev: float, cam: formation.CameraModel, rng: np.random.Generator) -> np.ndarray:
    """The physical recipe of Eq. 1 in plain numpy (float32), the reference for ``capture``."""
    sp = cam.split(ev)
    k = cam.max_level
    s = rad * np.float32(cam.electrons_per_unit * sp.shutter_s / cam.exposure_ref_s)
    g = np.float32(sp.gain)
    var = g * g * np.float32(cam.sigma_pre**2) + np.float32(cam.sigma_post**2) + g * g * s
    x = g * s + np.sqrt(var) * rng.standard_normal(rad.shape, dtype=np.float32)
    np.clip(x, 0, cam.full_well_e, out=x)
    return np.rint(x * np.float32(k / cam.full_well_e)).astype(np.uint8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter timing windows")
    args = ap.parse_args()
    t = 0.3 if args.quick else 1.0
    rng = np.random.default_rng(0)
    print(f"dualexpo {dualexpo.__version__}; {os.cpu_count()} CPUs; numpy {np.__version__}")

    print("\n== ADEC two-frame step (metrics of both frames + Algorithm 1), uint8 gray ==")
    for h, w in [(928, 1440), (384, 1280)]:
        i1 = rng.integers(0, 256, (h, w), dtype=np.uint8)
        i2 = np.clip(i1.astype(np.int16) + 60, 0, 255).astype(np.uint8)
        for stride in (1, 2):
            ours = bench(lambda: adec.step(0.0, 0.0, i1, i2, stride=stride), t)
            ref = bench(lambda: numpy_adec(0.0, 0.0, i1, i2, stride=stride), t)
            line = (
                f"{w}x{h} stride {stride}: dualexpo {1 / ours:8.0f} steps/s | numpy bincount {1 / ref:6.0f} steps/s"
                f" | ratio vs numpy {ref / ours:5.1f}x"
            )
            if stride == 1:
                cvt = bench(lambda: cv2_adec(0.0, 0.0, i1, i2), t)
                line += f" | cv2.calcHist {1 / cvt:5.0f} steps/s, ratio {cvt / ours:4.1f}x"
                # The memory bound: copying the same two frames (every byte read once, written once).
                o1, o2 = np.empty_like(i1), np.empty_like(i2)
                cp = bench(lambda: (np.copyto(o1, i1), np.copyto(o2, i2)), t)
                line += f" | copy of both frames {1 / cp:6.0f}/s, step/copy {cp / ours:4.2f}x"
            print(line)
    const = np.full((928, 1440), 255, np.uint8)
    ours = bench(lambda: adec.step(0.0, 0.0, const, const), t)
    ref = bench(lambda: numpy_adec(0.0, 0.0, const, const), t)
    print(
        f"1440x928 constant (clipped) frames: dualexpo {1 / ours:8.0f} steps/s | numpy {1 / ref:6.0f} steps/s"
        f" | ratio {ref / ours:5.1f}x"
    )
    rgb = rng.integers(0, 256, (928, 1440, 3), dtype=np.uint8)
    ours = bench(lambda: adec.step(0.0, 0.0, rgb, rgb), t)
    o = np.empty_like(rgb)
    cp = bench(lambda: (np.copyto(o, rgb), np.copyto(o, rgb)), t)
    print(
        f"1440x928 RGB (luminance in the same pass): dualexpo {1 / ours:8.0f} steps/s"
        f" | copy of both frames {1 / cp:6.0f}/s, step/copy {cp / ours:4.2f}x"
    )

    print("\n== capture (Eq. 1, physical recipe), float32 radiance -> uint8 ==")
    cam = formation.CameraModel()
    for shape in [(928, 1440, 3), (384, 1280, 3)]:
        rad = rng.uniform(0.0, 4.0, shape).astype(np.float32)
        ours = bench(lambda: formation.capture(rad, 0.5, cam, seed=1), t)
        nrng = np.random.default_rng(1)
        ref = bench(lambda: numpy_capture(rad, 0.5, cam, nrng), t)
        line = f"{shape}: dualexpo {ours * 1e3:6.1f} ms | numpy {ref * 1e3:6.1f} ms | ratio vs numpy {ref / ours:5.1f}x"
        try:
            import torch

            tr = torch.from_numpy(rad)
            gen = torch.Generator().manual_seed(1)
            tt = bench(lambda: formation.capture_torch(tr, 0.5, cam, generator=gen), t)
            line += f" | torch ({torch.get_num_threads()} threads) {tt * 1e3:6.1f} ms, ratio {tt / ours:5.1f}x"
        except ImportError:
            line += " | torch not installed"
        print(line)


if __name__ == "__main__":
    main()
