"""Issue 24: OpenVINO against ONNX Runtime on the exported graphs of the shipped weights (float32, the
CPU): graphs/s of each in the same run, and how far OpenVINO's disparities are from ONNX Runtime's on
the same inputs (random images, a flow of 0.5 px everywhere for the dual graph); and the cause of
the dual graph's disagreement, on a graph of four operators (``nan_sentinel``).

    pip install 'dualexpo[openvino]'   # in the dev extras already
    .venv/bin/python experiments/openvino_onnx.py --size 640x384
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dualexpo.data.dataset import parse_size
from dualexpo.stereo import DualExposureStereo
from dualexpo.stereo.export import export_onnx

from stamp import write_result


def rate(f, n: int = 5) -> float:
    f()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return round(1.0 / float(np.median(ts)), 3)


def nan_sentinel(ov, ort, work: Path) -> dict:
    """How the dual graph marked frame 2's pixels without a match until it carried match masks: a NaN
    flow (where(match, 0, NaN)) read back with isfinite. This graph is those operators alone:
    OpenVINO's count of finite values against ONNX Runtime's and torch's."""
    import torch

    class Sentinel(torch.nn.Module):
        def forward(self, f):
            match = f[:, :1] < 0.5
            g = torch.where(match, torch.zeros_like(f), torch.full_like(f, float("nan")))
            return torch.isfinite(g).all(dim=1, keepdim=True).float()

    f = torch.rand(1, 2, 12, 16, generator=torch.Generator().manual_seed(0))
    path = work / "nan_sentinel.onnx"
    torch.onnx.export(Sentinel(), (f,), str(path), input_names=["f"], opset_version=18, dynamo=False)
    compiled = ov.Core().compile_model(str(path), "CPU")
    ort_out = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"f": f.numpy()})[0]
    return {
        "pixels": int(f[0, 0].numel()),
        "finite_torch": int(Sentinel()(f).sum()),
        "finite_onnxruntime": int(ort_out.sum()),
        "finite_openvino": int(compiled({"f": f.numpy()})[compiled.outputs[0]].sum()),
    }


def main() -> None:
    import onnxruntime as ort
    import openvino as ov

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x384", type=parse_size)
    ap.add_argument("--work", default="/tmp/dualexpo_openvino")
    ap.add_argument("--out", default="experiments/results/openvino_onnx.json")
    args = ap.parse_args()
    w, h = args.size
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    net = DualExposureStereo.from_pretrained("compact", precision="float32").net
    rng = np.random.default_rng(0)
    img = rng.random((1, 3, h, w), dtype=np.float32)
    flow = np.full((1, 2, h, w), 0.5, np.float32)
    given = dict(left=img, right=img, left1=img, right1=img, left2=img, right2=img)
    given.update(flow_left=flow, flow_right=flow, ratio=np.ones(1, np.float32))
    res = {"size": [w, h], "openvino": ov.__version__, "onnxruntime": ort.__version__}
    for dual in (False, True):
        what = "dual" if dual else "single"
        path = export_onnx(net, work / f"compact_{w}x{h}_{what}.onnx", (w, h), dual=dual)
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        feeds = {i.name: given[i.name] for i in sess.get_inputs()}
        compiled = ov.Core().compile_model(
            str(path), "CPU", {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"}
        )
        req = compiled.create_infer_request()
        # An input's names include the graph's (OpenVINO may list a tensor under several).
        ov_feeds = {i: given[next(n for n in i.get_names() if n in given)] for i in compiled.inputs}
        a = sess.run(None, feeds)[0]
        b = req.infer(ov_feeds)[compiled.outputs[0]]
        res[what] = {
            "onnxruntime_graphs_per_s": rate(lambda: sess.run(None, feeds)),
            "openvino_graphs_per_s": rate(lambda: req.infer(ov_feeds)),
            "max_abs_difference_px": round(float(np.abs(a - b).max()), 6),
            "mean_abs_difference_px": round(float(np.abs(a - b).mean()), 6),
        }
        print(what, res[what], flush=True)
    res["nan_sentinel"] = nan_sentinel(ov, ort, work)
    print("nan_sentinel", res["nan_sentinel"], flush=True)
    write_result(args.out, res)


if __name__ == "__main__":
    main()
