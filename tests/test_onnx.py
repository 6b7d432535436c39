"""The ONNX export and its engines, ONNX Runtime and OpenVINO (issue 24 item 3): the exported graph's
disparities equal the torch path's within 1e-3 px, single and dual, for the fusions and both
presets, with flows that move and flows with no-match (NaN) pixels; the flows reach the graph (a
zero-flow shortcut must not be traced into it); named errors."""

import numpy as np
import onnxruntime  # dev dependencies: where they are missing these tests fail rather than skip
import openvino  # noqa: F401
import pytest

from dualexpo.errors import InvalidValueError
from dualexpo.stereo import DualExposureStereo


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALEXPO_CACHE", str(tmp_path / "cache"))


def _frames(seed=0, h=64, w=96):
    import cv2

    rng = np.random.default_rng(seed)
    l1 = cv2.GaussianBlur(rng.integers(10, 240, (h, w, 3), dtype=np.uint8), (3, 3), 0)
    r1 = np.roll(l1, -3, axis=1)
    # Frame 2: 1 EV darker and moved 2 px down and 1 px right, so the flows are not zero.
    l2, r2 = (np.roll(x // 2, (2, 1), axis=(0, 1)) for x in (l1, r1))
    return l1, r1, l2, r2


def _assert_the_graph_ran(model, size):
    """Guards against an engine that answers with torch (issue 36: matching torch within 1e-3 px passes
    then too): each (size, single or dual) the model was called at has a session of the exported graph,
    and its graph file, named by the engine's key and the size, is in the cache folder."""
    from dualexpo.stereo import export

    engine = model._onnx
    assert isinstance(engine, export.OnnxEngine) and engine.sessions, "no exported graph ran"
    w, h = size
    dual = model.fusion.fusion != "none"
    assert {k[:3] for k in engine.sessions} == {(h, w, False)} | ({(h, w, True)} if dual else set())
    graphs = sorted(p.name for p in export.cache_dir().glob("*.onnx"))
    assert len(graphs) == len(engine.sessions), graphs
    assert all(f"_{engine.key}_{w}x{h}_" in g for g in graphs), (engine.key, graphs)


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
@pytest.mark.parametrize(
    "switches",
    [{}, {"fusion": "image"}, {"preset": "paper"}],
    ids=["shipped-feature", "shipped-image", "paper"],
)
def test_exported_graph_matches_torch(switches, runtime):
    torch_model = DualExposureStereo.from_pretrained(precision="float32", **switches)
    onnx_model = DualExposureStereo.from_pretrained(runtime=runtime, **switches)
    l1, r1, l2, r2 = _frames()
    for args, kw in (((l1, r1), {}), ((l1, r1, l2, r2), {"ev1": 0.0, "ev2": -1.0}), ((l1, r1, l2, r2), {})):
        a, b = torch_model(*args, **kw), onnx_model(*args, **kw)
        assert a.shape == b.shape == l1.shape[:2]
        assert np.abs(a - b).max() < 1e-3, (switches, len(args), float(np.abs(a - b).max()))
    # The graph uses the flows: other flows, other disparities (as in torch).
    zero = np.zeros((*l1.shape[:2], 2), np.float32)
    moved = np.full_like(zero, 1.5)
    d0 = onnx_model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, flows=(zero, zero))
    d1 = onnx_model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, flows=(moved, moved))
    t1 = torch_model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, flows=(moved, moved))
    assert np.abs(d1 - t1).max() < 1e-3 and np.abs(d1 - d0).max() > 0.01
    # Flows that vary (the deformation confidence is not 1) with no-match pixels (NaN), and samples
    # that leave the image: the graph's no-match and out-of-image paths.
    rng = np.random.default_rng(5)
    rough = (rng.standard_normal(zero.shape) * 2).astype(np.float32)
    rough[:8, :12] = np.nan
    flows = (rough, rough[:, ::-1].copy())
    d2, t2 = (
        onnx_model(l1, r1, l2, r2, ev1=0.0, ev2=2.0, flows=flows),
        torch_model(l1, r1, l2, r2, ev1=0.0, ev2=2.0, flows=flows),
    )
    assert np.abs(d2 - t2).max() < 1e-3, (switches, float(np.abs(d2 - t2).max()))
    _assert_the_graph_ran(onnx_model, (l1.shape[1], l1.shape[0]))


def test_export_cli_writes_a_graph_onnx_runtime_runs(tmp_path, capsys):
    import onnx

    from dualexpo.cli import main

    out = tmp_path / "m.onnx"
    assert main(["export", "--size", "96x64", "--out", str(out)]) == 0
    onnx.checker.check_model(str(out))
    sess = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["left", "right"]
    l1, r1, _, _ = _frames()
    x = [(np.asarray(i, np.float32).transpose(2, 0, 1)[None] / 255.0).astype(np.float32) for i in (l1, r1)]
    d = sess.run(None, {"left": x[0], "right": x[1]})[0]
    ref = DualExposureStereo.from_pretrained(precision="float32")(l1, r1)
    assert d.shape == (1, 1, 64, 96) and np.abs(d[0, 0] - ref).max() < 1e-3
    assert main(["export", "--size", "96x64", "--out", str(tmp_path / "m.txt")]) == 2
    assert "onnx" in capsys.readouterr().err


def test_runtime_is_checked():
    with pytest.raises(InvalidValueError, match="runtime"):
        DualExposureStereo.from_pretrained(runtime="tensorflow")
    with pytest.raises(InvalidValueError, match="runtime"):
        DualExposureStereo.from_pretrained(runtime="onnxruntime", precision="bfloat16")
    with pytest.raises(InvalidValueError, match="runtime: openvino runs float32 on the CPU"):
        DualExposureStereo.from_pretrained(runtime="openvino", precision="bfloat16")


def test_a_missing_engine_is_named(monkeypatch):
    """Without the runtime's package: an InvalidValueError that says how to install it."""
    import sys

    monkeypatch.setitem(sys.modules, "openvino", None)  # any import of it raises ImportError
    with pytest.raises(InvalidValueError, match=r"openvino is not installed \(pip install 'dualexpo\[openvino\]'"):
        DualExposureStereo.from_pretrained(runtime="openvino")


def test_cached_graphs_are_keyed_by_the_code_they_are_traced_from(tmp_path, monkeypatch):
    """A graph exported from other model code is not reused from the cache: the key holds the
    sources' hash besides the weights and the settings, and the cached file's name holds the key
    (issue 36: a name without the key passed the key's checks and reused the old graph)."""
    import torch

    from dualexpo.stereo import export, model

    net = DualExposureStereo.from_pretrained(precision="float32").net
    first = export.OnnxEngine(net)
    before = first.key
    assert export.OnnxEngine(net).key == before
    x = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    first(x, x)
    graphs = sorted(export.cache_dir().glob("*.onnx"))
    assert len(graphs) == 1 and f"_{before}_" in graphs[0].name, graphs
    edited = tmp_path / "model.py"
    edited.write_bytes(open(model.__file__, "rb").read() + b"\n# another version\n")
    monkeypatch.setattr(model, "__file__", str(edited))
    second = export.OnnxEngine(net)
    assert second.key != before
    second(x, x)
    # Another key, another file: the first graph is not the one the new code runs.
    now = sorted(export.cache_dir().glob("*.onnx"))
    assert len(now) == 2 and graphs[0] in now, now
    (new,) = set(now) - set(graphs)
    assert f"_{second.key}_" in new.name and before not in new.name, new.name


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_a_damaged_cached_graph_is_exported_again_once(tmp_path, runtime):
    """Issue 36 row 13: a truncated .onnx in the cache raised InvalidProtobuf / RuntimeError on every
    later run; now each cached graph is checked against the SHA-256 stored beside it, exported again
    once (with a warning), and the graph then runs."""
    from dualexpo.stereo import export

    l1, r1, _, _ = _frames()
    model = DualExposureStereo.from_pretrained(precision="float32", runtime=runtime)
    want = model(l1, r1)
    graphs = list((tmp_path / "cache" / "onnx").glob("*.onnx"))
    assert len(graphs) == 1 and graphs[0].with_name(graphs[0].name + ".sha256").is_file()
    graphs[0].write_bytes(graphs[0].read_bytes()[:5000])  # torn
    again = DualExposureStereo.from_pretrained(precision="float32", runtime=runtime)
    with pytest.warns(UserWarning, match="damaged or unverified"):
        got = again(l1, r1)
    np.testing.assert_allclose(got, want, atol=1e-4)
    assert isinstance(again._onnx, export.OnnxEngine) and again._onnx.sessions  # the graph ran, not torch
    # Whole again: the next process reuses it without a word.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(
            DualExposureStereo.from_pretrained(precision="float32", runtime=runtime)(l1, r1), want, atol=1e-4
        )


def test_openvino_runs_from_several_threads():
    """Issue 36 row 16: ``from_pretrained(runtime="openvino")`` called from 4 threads raised "Infer
    Request is busy" in 3 of them; each thread now runs on an infer request of its own."""
    from concurrent.futures import ThreadPoolExecutor

    frames = [_frames(seed=s) for s in range(4)]
    model = DualExposureStereo.from_pretrained(precision="float32", runtime="openvino")
    alone = [model(l1, r1) for l1, r1, _, _ in frames]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(lambda f: model(f[0], f[1]), frames * 2))
    for i, d in enumerate(together):
        np.testing.assert_allclose(d, alone[i % 4], atol=1e-4)
