"""Speed of the dual-exposure stereo network, against the plain eager torch path in the same process.

For each configuration (compact with the shipped weights; realtime and default with random weights,
which run at the same speed as trained ones) and size, it times a dual-exposure pair through the API
(``model(left1, right1, left2, right2)``: both DIS flows, fusion, the iterations, upsampling) and the
video mode (``model.video``: each frame's features computed once), in float32 and bfloat16, and the
reference: the same weights as a plain float32 NCHW torch model (nn.InstanceNorm2d, every
iteration upsampled, as the sequence loss needs) with the same flows (DIS preset and check of the
API's defaults). Prints pairs/s and the ratio against the reference, and the flows' share.

    python benches/bench_stereo.py [--quick] [--configs compact,realtime,default] [--precisions auto] [--compile]
        [--onnx]

``--precisions auto`` (the default) times float32, and bfloat16 where the CPU has it natively (AMX):
emulated bfloat16 is several times slower than float32 and no setting of the API picks it there.
``--compile`` adds a column: the float32 pair with ``compile=True`` (torch.compile on the encoders,
GRUs and heads; compiled before timing, the compile time printed), and its largest difference from the
eager disparity. ``--onnx`` adds the same pair through ``runtime="onnxruntime"`` and
``runtime="openvino"`` (the exported graph; the first call exports it, its time printed) and the
single pair through each engine and torch.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from dualexpo.stereo.api import native_bf16
from dualexpo.stereo.config import PRESETS

from _timing import bench


def speed_inputs(width: int, height: int):
    """The timing pair: a textured scene (left, right at 8 px) and the same scene 2 EV darker and
    3 px to the left as the second frame, uint8 (H, W, 3) x 4."""
    rng = np.random.default_rng(0)
    l1 = rng.integers(30, 220, (height, width, 3), dtype=np.uint8)
    r1 = np.roll(l1, -8, axis=1)
    l2, r2 = (np.roll(x, -3, axis=1) // 4 for x in (l1, r1))
    return l1, r1, l2, r2


def timing_model(config: str, precision: str = "float32", compile: bool = False, runtime: str = "torch"):
    """The model a timing runs: the shipped weights where they exist (compact), else seeded random
    ones with the shipped fusion switches (the same speed)."""
    from dualexpo.stereo import DualExposureStereo
    from dualexpo.stereo.api import weights_path
    from dualexpo.stereo.config import PRESETS, get_config
    from dualexpo.stereo.model import RAFTStereo

    if weights_path(config).exists():
        return DualExposureStereo.from_pretrained(config, precision=precision, compile=compile, runtime=runtime)
    torch.manual_seed(0)
    net = RAFTStereo(get_config(config), PRESETS["shipped"])
    return DualExposureStereo(net, precision=precision, compile=compile, runtime=runtime)


from dualexpo.stereo.model import InstanceNorm, RAFTStereo


def reference_net(net: RAFTStereo) -> RAFTStereo:
    """The same weights as a plain eager float32 NCHW model with torch's own instance norm."""
    ref = RAFTStereo(net.cfg, net.fcfg)
    ref.load_state_dict({k: v.float() for k, v in net.state_dict().items()})
    for mod in list(ref.modules()):
        for name, child in list(mod.named_children()):
            if isinstance(child, InstanceNorm):
                setattr(mod, name, torch.nn.InstanceNorm2d(child.ch))
    return ref.eval()


def parse_precisions(text: str, native: bool):
    """``--precisions``: "auto" -> float32 (+ bfloat16 where ``native``), else the listed ones."""
    if text == "auto":
        return ["float32", "bfloat16"] if native else ["float32"]
    out = [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in out if p not in ("float32", "bfloat16")]
    if not out or bad:
        raise SystemExit(f"--precisions: expected auto or a list of float32, bfloat16, got {text!r}")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one size, shorter timing")
    ap.add_argument("--configs", default="compact,realtime,default")
    ap.add_argument("--compile", action="store_true", help="also time the float32 pair with compile=True")
    ap.add_argument(
        "--onnx",
        action="store_true",
        help="also time runtime='onnxruntime' and 'openvino' (the exported graph, float32)",
    )
    ap.add_argument(
        "--precisions",
        default="auto",
        help="comma-separated float32 / bfloat16, or auto: float32, and bfloat16 where native (AMX)",
    )
    a = ap.parse_args()
    t = 0.5 if a.quick else 2.0
    sizes = [(640, 384)] if a.quick else [(640, 384), (1280, 384)]
    precisions = parse_precisions(a.precisions, native_bf16(torch.device("cpu")))
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"native bfloat16 (AMX): {native_bf16(torch.device('cpu'))}, "
        f"flows: DIS preset {PRESETS['shipped'].flow_preset}, forward-backward check {PRESETS['shipped'].flow_check}"
    )
    for config in a.configs.split(","):
        for w, h in sizes:
            l1, r1, l2, r2 = speed_inputs(w, h)
            frames = [(l1, r1, 0.0), (l2, r2, -2.0)] * 3
            row = {}
            for precision in precisions:
                m = timing_model(config, precision)
                pair = bench(lambda: m(l1, r1, l2, r2, ev1=0.0, ev2=-2.0), t, 3)
                list(m.video(frames[:2]))  # warm-up
                t0 = time.perf_counter()
                n = sum(1 for _ in m.video(frames))
                row[precision] = (1.0 / pair, n / (time.perf_counter() - t0))
            # The reference: same inputs and flows, plain eager float32 NCHW, every iteration upsampled.
            api = timing_model(config, "float32")
            ref = reference_net(api.net)
            tens = [torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255.0 for x in (l1, r1, l2, r2)]

            def flows():  # the API's own DIS flows (preset, check, enlargement)
                return api.flows(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)

            def reference():
                fl, fr = (torch.from_numpy(f).permute(2, 0, 1)[None] for f in flows())
                with torch.no_grad():
                    return ref(*tens, flow_left=fl, flow_right=fr)[-1]

            ref_pairs = 1.0 / bench(reference, t, 3)
            flow_s = bench(flows, t, 3)
            cells = " | ".join(
                f"{p}: pair {row[p][0]:5.2f} ({row[p][0] / ref_pairs:4.2f}x), video {row[p][1]:5.2f}"
                for p in precisions
            )
            if a.compile:
                # A fresh dynamo cache for each model: torch recompiles a function (one class's forward,
                # shared by its instances) at most recompile_limit times per process, then runs it eager,
                # so the configurations compiled earlier in this process would leave the later ones eager.
                torch._dynamo.reset()
                mc = timing_model(config, "float32", compile=True)
                t0 = time.perf_counter()
                out = mc(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)  # compiles
                took = time.perf_counter() - t0
                diff = float(abs(out - api(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)).max())
                cp = 1.0 / bench(lambda: mc(l1, r1, l2, r2, ev1=0.0, ev2=-2.0), t, 3)
                cells += (
                    f" | compiled float32: pair {cp:5.2f} ({cp / ref_pairs:4.2f}x; first call {took:.0f} s,"
                    f" max |d disp| {diff:.1e} px)"
                )
            if a.onnx:
                singles = [f"torch {1.0 / bench(lambda: api(l1, r1), t, 3):5.2f}"]
                for runtime in ("onnxruntime", "openvino"):
                    mo = timing_model(config, "float32", runtime=runtime)
                    t0 = time.perf_counter()
                    out = mo(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)  # exports the graph (or reads it from the cache)
                    took = time.perf_counter() - t0
                    diff = float(abs(out - api(l1, r1, l2, r2, ev1=0.0, ev2=-2.0)).max())
                    op = 1.0 / bench(lambda: mo(l1, r1, l2, r2, ev1=0.0, ev2=-2.0), t, 3)
                    mo(l1, r1)  # the single-pair graph
                    singles.append(f"{runtime} {1.0 / bench(lambda: mo(l1, r1), t, 3):5.2f}")
                    cells += (
                        f" | {runtime} float32: pair {op:5.2f} ({op / ref_pairs:4.2f}x; first call {took:.0f} s,"
                        f" max |d disp| {diff:.1e} px)"
                    )
                cells += " | single pair " + ", ".join(singles)
            print(
                f"{config:8s} {w}x{h}: pairs/s reference {ref_pairs:5.2f} | {cells} | both flows {flow_s * 1e3:.0f} ms"
            )


if __name__ == "__main__":
    main()
