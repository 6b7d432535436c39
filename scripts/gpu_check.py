"""The CUDA path in one short run (issue 24 item 5), for a session that is lent a GPU:

1. the correlation's torch band (what CUDA tensors use) against the Rust kernel on the CPU: volume,
   pyramid, lookup and the gradients of a loss through them;
2. the full model on the device in float32 and bfloat16 against the CPU float32 path: largest
   disparity difference on a few dual-exposure pairs;
3. pairs/s at 640x384 and 1280x384 on the device (float32, bfloat16) and through ONNX Runtime's CUDA
   provider where onnxruntime-gpu is installed, against the CPU eager path in the same run;

and writes everything to OUT/gpu_check.json (OUT: $OUT, or --out). Runs on the CPU too
(``--device cpu``: the same checks, to test the script itself).

    python scripts/gpu_check.py [--device cuda] [--quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches"))
from bench_stereo import speed_inputs  # noqa: E402

from dualexpo.stereo import DualExposureStereo  # noqa: E402
from dualexpo.stereo.corr import CorrPyramid  # noqa: E402


def sync(dev):
    if dev.type == "cuda":
        torch.cuda.synchronize()


def rate(fn, dev, seconds: float) -> float:
    fn()
    sync(dev)
    n, t0 = 0, time.perf_counter()
    while n < 3 or time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    sync(dev)
    return n / (time.perf_counter() - t0)


def correlation_parity(dev) -> dict:
    g = torch.Generator().manual_seed(0)
    f1 = torch.randn(2, 64, 12, 40, generator=g)
    f2 = torch.randn(2, 64, 12, 40, generator=g)
    disp = 24 * torch.rand(2, 1, 12, 40, generator=g)
    out = {}
    res = {}
    for name, d in (("rust_cpu", torch.device("cpu")), ("torch_" + dev.type, dev)):
        a = f1.clone().to(d).requires_grad_(True)
        b = f2.clone().to(d).requires_grad_(True)
        impl = "rust" if name == "rust_cpu" else "torch"
        look = CorrPyramid(a, b, 24, 4, 4, impl=impl)(disp.to(d))
        (look * torch.linspace(-1, 1, look.numel(), device=d).view_as(look)).sum().backward()
        res[name] = [look.detach().cpu(), a.grad.cpu(), b.grad.cpu()]
    (ka, va), (kb, vb) = res.items()
    for k, x, y in zip(("lookup", "grad_left", "grad_right"), va, vb):
        out[f"max |{ka} - {kb}| {k}"] = float((x - y).abs().max())
    return out


def model_parity(dev) -> dict:
    ref = DualExposureStereo.from_pretrained(precision="float32")
    out = {}
    pairs = [speed_inputs(320, 192)]
    for precision in ("float32", "bfloat16"):
        if dev.type == "cpu" and precision == "bfloat16":
            continue  # emulated on CPUs without AMX: slow, and not what this script is for
        m = DualExposureStereo.from_pretrained(device=str(dev), precision=precision)
        diffs = [float(np.abs(m(*p, ev1=0.0, ev2=-2.0) - ref(*p, ev1=0.0, ev2=-2.0)).max()) for p in pairs]
        out[f"max |{dev.type} {precision} - cpu float32| px"] = max(diffs)
    return out


def speed(dev, sizes, seconds) -> dict:
    out = {}
    for w, h in sizes:
        p = speed_inputs(w, h)
        cpu = DualExposureStereo.from_pretrained(precision="float32")
        row = {"cpu float32 (reference)": rate(lambda: cpu(*p, ev1=0.0, ev2=-2.0), torch.device("cpu"), seconds)}
        for precision in ("float32", "bfloat16"):
            if dev.type == "cpu":
                break
            m = DualExposureStereo.from_pretrained(device=str(dev), precision=precision)
            row[f"{dev.type} {precision}"] = rate(lambda: m(*p, ev1=0.0, ev2=-2.0), dev, seconds)
            flows = m.flows(*p, ev1=0.0, ev2=-2.0)
            row[f"{dev.type} {precision}, flows given"] = rate(
                lambda: m(*p, ev1=0.0, ev2=-2.0, flows=flows), dev, seconds
            )
        try:
            import onnxruntime as ort

            if "CUDAExecutionProvider" in ort.get_available_providers():
                from dualexpo.stereo.export import export_onnx

                path = Path(os.environ.get("OUT", ".")) / f"compact_{w}x{h}.onnx"
                export_onnx(cpu.net, path, (w, h))
                sess = ort.InferenceSession(str(path), providers=["CUDAExecutionProvider"])
                x = [(np.asarray(i, np.float32).transpose(2, 0, 1)[None] / 255).astype(np.float32) for i in p[:2]]
                row["onnxruntime CUDA, single pair"] = rate(
                    lambda: sess.run(None, {"left": x[0], "right": x[1]}), torch.device("cpu"), seconds
                )
        except ImportError:
            row["onnxruntime"] = "not installed"
        out[f"{w}x{h} pairs/s"] = row
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--quick", action="store_true", help="one size, short timings")
    ap.add_argument("--out", default=os.environ.get("OUT", "gpu_check_out"))
    a = ap.parse_args()
    dev = torch.device(a.device)
    info = {
        "device": torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu",
        "torch": torch.__version__,
        "cpu threads": torch.get_num_threads(),
    }
    t0 = time.time()
    res = {"info": info, "correlation": correlation_parity(dev), "model": model_parity(dev)}
    sizes = [(640, 384)] if a.quick else [(640, 384), (1280, 384)]
    res["speed"] = speed(dev, sizes, 0.5 if a.quick else 3.0)
    res["seconds"] = round(time.time() - t0, 1)
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "gpu_check.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
