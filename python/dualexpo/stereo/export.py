"""The stereo network as an ONNX graph, and ONNX Runtime or OpenVINO as the engine behind
``DualExposureStereo``.

``export_onnx`` traces the network at one input size with the correlation in standard ops
(``corr.volume_torch`` / ``lookup_torch``: the same band volume, pyramid and lookup as the Rust
kernel, which stays the torch path). Two graphs per size:

* single: inputs ``left``, ``right`` (1, 3, H, W) float32 in [0, 1] -> ``disparity`` (1, 1, H, W);
* dual: inputs ``left1``, ``right1``, ``left2``, ``right2``, ``flow_left``, ``flow_right`` (1, 2, H, W,
  px from frame 1 to frame 2, NaN = no match) and ``ratio`` (1,) = e2 / e1 -> ``disparity``. The fusion
  (warping, intensity weights, deformation confidence) is in the graph; the flows are computed
  outside it as for the torch path (OpenCV DIS), so both engines fuse the same flows. One departure
  from the torch path: torch skips the resampling of a flow that is zero everywhere (the graph
  resamples it, which moves values by about 1e-5 before the GRU).

The graph's refinement iterations are fixed when it is exported. ``OnnxEngine`` keeps one session per
(size, single or dual, iterations), exported on first use into a cache folder
(``DUALEXPO_CACHE`` or ``~/.cache/dualexpo``) and reused by the weights' SHA-256; ``runtime`` picks
ONNX Runtime (all graph optimisations) or OpenVINO (its CPU plugin, float32, latency hint) to run it.
The graph carries no NaN from one operator to the next (frame 2's match masks are tensors of their
own, and no-match flows are read with where(isfinite)): OpenVINO 2026.5 evaluates
isfinite(where(mask, 0, NaN)) and nan_to_num's export wrong (experiments/openvino_onnx.py).
"""

from __future__ import annotations

import hashlib
import os
import threading
import warnings
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np
import torch

from ..errors import InvalidValueError

__all__ = ["export_onnx", "OnnxEngine", "RUNTIMES", "cache_dir"]

RUNTIMES = ("torch", "onnxruntime", "openvino")
# The engines of the exported graph: the runtime's name, its Python package and how to install it.
_PACKAGES = {
    "onnxruntime": ("onnxruntime", "pip install 'dualexpo[onnx]', or onnxruntime"),
    "openvino": ("openvino", "pip install 'dualexpo[openvino]', or openvino"),
}
OPSET = 18


class _Single(torch.nn.Module):
    def __init__(self, net, iters: int) -> None:
        super().__init__()
        self.net, self.iters = net, iters

    def forward(self, left, right):
        return self.net(left, right, iters=self.iters, final_only=True)[-1]


class _Dual(torch.nn.Module):
    def __init__(self, net, iters: int) -> None:
        super().__init__()
        self.net, self.iters = net, iters

    def forward(self, left1, right1, left2, right2, flow_left, flow_right, ratio):
        return self.net(left1, right1, left2, right2, flow_left, flow_right, ratio, iters=self.iters, final_only=True)[
            -1
        ]


def _float_copy(net):
    """A float32, contiguous-format copy of ``net`` whose correlation is the torch one."""
    from .model import RAFTStereo

    copy = RAFTStereo(net.cfg, net.fcfg)
    copy.load_state_dict({k: v.float() for k, v in net.state_dict().items()})
    copy.corr_impl = "torch"
    return copy.eval()


# The graphs' input names, single and dual.
SINGLE_INPUTS = ("left", "right")
DUAL_INPUTS = ("left1", "right1", "left2", "right2", "flow_left", "flow_right", "ratio")
INPUTS = SINGLE_INPUTS + DUAL_INPUTS


def export_onnx(
    net, path: "str | os.PathLike", size: Tuple[int, int], dual: bool = False, iters: Optional[int] = None
) -> Path:
    """Writes ``net`` (a ``RAFTStereo``, or a ``DualExposureStereo``'s ``.net``) as ONNX for images of
    ``size`` = (width, height); ``dual``: the two-exposure graph (see the module doc)."""
    from ..data.io import atomic_path

    w, h = (int(x) for x in size)
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InvalidValueError(f"size: expected (width, height) of 16..8192 px, got {tuple(size)}")
    model = _float_copy(net)
    iters = int(iters or model.cfg.iters)
    img = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    if dual:
        wrapper = _Dual(model, iters)
        # A flow that moves: ``fusion.warp`` returns a zero-flow input as it is, and the tracer would
        # record that branch (the graph would then ignore every flow).
        flow = 0.5 + 0.25 * torch.rand(1, 2, h, w, generator=torch.Generator().manual_seed(1))
        args = (img, img, img, img, flow, flow, torch.ones(1))
        names = list(DUAL_INPUTS)
    else:
        wrapper = _Single(model, iters)
        args = (img, img)
        names = list(SINGLE_INPUTS)
    path = Path(path)
    with atomic_path(path) as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on Python ints in the graph
        torch.onnx.export(
            wrapper, args, str(tmp), input_names=names, output_names=["disparity"], opset_version=OPSET, dynamo=False
        )
    return path


def _graph_code() -> str:
    """SHA-256 of the sources the exported graph is traced from."""
    from . import config, corr, fusion, model

    h = hashlib.sha256()
    for source in (model.__file__, fusion.__file__, corr.__file__, config.__file__, __file__):
        h.update(Path(source).read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    return Path(os.environ.get("DUALEXPO_CACHE") or Path.home() / ".cache" / "dualexpo") / "onnx"


class OnnxEngine:
    """Sessions of one network's exported graphs in ``runtime`` ("onnxruntime" or "openvino"), one per
    (height, width, dual, iterations). Thread-safe: sessions are made under a lock; ONNX Runtime's
    sessions take concurrent runs, and OpenVINO runs each thread on an infer request of its own."""

    def __init__(self, net, threads: Optional[int] = None, runtime: str = "onnxruntime") -> None:
        import importlib

        if runtime not in _PACKAGES:
            raise InvalidValueError(
                f"runtime: expected one of {sorted(_PACKAGES)} for an exported graph, got {runtime!r}"
            )
        package, how = _PACKAGES[runtime]
        try:
            importlib.import_module(package)
        except ImportError:
            raise InvalidValueError(f"runtime: {package} is not installed ({how})") from None
        # An export needs the onnx package whichever runtime runs the graph.
        try:
            importlib.import_module("onnx")
        except ImportError:
            raise InvalidValueError("runtime: onnx is not installed (pip install 'dualexpo[onnx]')") from None
        from .checkpoint import weights_checksum

        self.net = net
        self.threads = threads
        self.runtime = runtime
        # The cache's key: the weights bit for bit, the layers, the switches, the exporter, and the code
        # that the graph is traced from (a graph exported by another version is not reused).
        what = repr(
            (weights_checksum(net), net.cfg.as_dict(), net.fcfg.as_dict(), OPSET, torch.__version__, _graph_code())
        )
        self.key = hashlib.sha256(what.encode()).hexdigest()[:16]
        # (session, the names of its inputs) per (height, width, dual, iterations).
        self.sessions: Dict[Tuple[int, int, bool, int], Tuple[object, set]] = {}
        self._lock = threading.Lock()

    def _session(self, h: int, w: int, dual: bool, iters: int):
        """(run: feeds -> disparity, the names of the graph's inputs)."""
        k = (h, w, dual, iters)
        with self._lock:  # one export and one session per key, whichever thread asks first
            if k not in self.sessions:
                name = f"{self.net.cfg.name}_{self.key}_{w}x{h}_{'dual' if dual else 'single'}_{iters}.onnx"
                path = self._cached_graph(cache_dir() / name, (w, h), dual, iters)
                # An input the graph does not use (the ratio, without fused context) is not in it.
                self.sessions[k] = self._open_openvino(path) if self.runtime == "openvino" else self._open_ort(path)
        return self.sessions[k]

    def _cached_graph(self, path: Path, size, dual: bool, iters: int) -> Path:
        """``path``, exported there unless a whole copy is cached: each graph has its SHA-256 beside it
        (``.sha256``), and a cached graph that differs from it (torn by a killed export, damaged on
        disk) is exported again, once, with a warning saying so."""
        from ..data.io import atomic_path, file_sha256

        stamp = path.with_name(path.name + ".sha256")
        if path.exists():
            want = stamp.read_text().strip() if stamp.is_file() else None
            if want is not None and file_sha256(path) == want:
                return path
            warnings.warn(
                f"runtime: the cached graph {path.name} is damaged or unverified "
                f"({'no ' + stamp.name if want is None else 'its SHA-256 differs'}); exporting it again",
                stacklevel=3,
            )
        export_onnx(self.net, path, size, dual=dual, iters=iters)
        with atomic_path(stamp) as tmp:
            tmp.write_text(file_sha256(path) + "\n")
        return path

    def _open_ort(self, path: Path):
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        if self.threads:
            so.intra_op_num_threads = int(self.threads)
        sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        return (lambda feeds: sess.run(None, feeds)[0]), {x.name for x in sess.get_inputs()}

    def _open_openvino(self, path: Path):
        import openvino as ov

        props = {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"}
        if self.threads:
            props["INFERENCE_NUM_THREADS"] = int(self.threads)
        compiled = ov.Core().compile_model(str(path), "CPU", props)
        # An infer request serves one call at a time ("Infer Request is busy" from a second thread):
        # each thread has its own, on the one compiled model.
        local = threading.local()
        # OpenVINO lists a tensor under several names (an input's and those of the operators it merged
        # with, e.g. "/net/Cast_4_output_0"): the graph's own is the one among ours.
        ports = {}
        for port in compiled.inputs:
            name = [n for n in port.get_names() if n in INPUTS]
            if len(name) != 1:
                raise InvalidValueError(f"runtime: openvino names an input of {path.name} {sorted(port.get_names())}")
            ports[name[0]] = port
        out = compiled.outputs[0]

        def run(feeds):
            # OpenVINO runs a request with inputs left unset (on stale memory): every one must be given.
            if set(feeds) != set(ports):
                raise InvalidValueError(f"runtime: the graph takes {sorted(ports)}, given {sorted(feeds)}")
            request = getattr(local, "request", None)
            if request is None:
                request = local.request = compiled.create_infer_request()
            return np.array(request.infer({ports[k]: v for k, v in feeds.items()})[out])

        return run, set(ports)

    def __call__(self, left1, right1, left2=None, right2=None, flow_left=None, flow_right=None, ratio=None, iters=None):
        """The network's final disparity (B, 1, H, W) for (B, 3, H, W) inputs, one image at a time."""
        iters = int(iters or self.net.cfg.iters)
        dual = left2 is not None and self.net.fcfg.fusion != "none"
        b, _, h, w = left1.shape
        run, names = self._session(h, w, dual, iters)
        if dual:
            given = dict(left1=left1, right1=right1, left2=left2, right2=right2, flow_left=flow_left)
            given.update(flow_right=flow_right, ratio=ratio.reshape(-1))
        else:
            given = dict(left=left1, right=right1)
        given = {k: v.detach().float().cpu().contiguous().numpy() for k, v in given.items() if k in names}
        outs = [run({k: v[i : i + 1] for k, v in given.items()}) for i in range(b)]
        return torch.from_numpy(np.concatenate(outs, axis=0))
