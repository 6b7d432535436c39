"""The learned refinement on top of dual-exposure SGM (``stereo.refine``, ``stereo.refine_train``): its
inputs computed by hand, an untrained network that returns SGM's disparity, checkpoints that refuse
damage, a cache and a training run that resume to the same weights."""

import json

import numpy as np
import pytest
import torch

from dualexpo.errors import InvalidValueError, WeightsError
from dualexpo.stereo import DualExposureSGM
from dualexpo.stereo.checkpoint import tensors_checksum
from dualexpo.stereo.refine import (
    WEIGHTS_FILE,
    RefineConfig,
    RefinedSGM,
    RefineNet,
    cost_cue,
    load_refine,
    refine_inputs,
)
from dualexpo.stereo.sgm import fused_image


def _pair(h=40, w=64, shift=5, seed=0):
    rng = np.random.default_rng(seed)
    tex = rng.integers(0, 256, (h, w + shift), dtype=np.uint8)
    return np.ascontiguousarray(tex[:, shift:]), np.ascontiguousarray(tex[:, :w])


def test_cost_cue_by_hand():
    # Codes of one row: left [0b1011, 0b0001, 0b1111], right [0b0000, 0b1011, 0b0111]; 4-bit codes.
    L = np.array([[0b1011, 0b0001, 0b1111]], np.uint64)
    R = np.array([[0b0000, 0b1011, 0b0111]], np.uint64)
    d = np.array([[0.0, 1.2, 0.6]], np.float32)  # rounds to 0, 1, 1
    cue = cost_cue({"lefts": [L], "rights": [R], "weights": None, "bits": 4}, d, 1)
    # x = 0, d0 = 0: k = -1 -> xr = 1: popcount(1011 ^ 1011) = 0; k = 0 -> xr = 0: popcount(1011) = 3;
    # k = +1 -> xr = -1, outside: 0.5.
    # x = 1, d0 = 1: k = -1 -> xr = 1: popcount(0001 ^ 1011) = 2; k = 0 -> xr = 0: 1; k = 1 -> outside.
    # x = 2, d0 = 1: k = -1 -> xr = 2: popcount(1111 ^ 0111) = 1; k = 0 -> xr = 1: popcount(0100) = 1;
    # k = 1 -> xr = 0: 4.
    want = np.array([[[0 / 4, 2 / 4, 1 / 4]], [[3 / 4, 1 / 4, 1 / 4]], [[0.5, 0.5, 4 / 4]]], np.float32)
    np.testing.assert_allclose(cue, want, atol=1e-6)


def test_cost_cue_fuses_the_exposures_by_their_weights():
    L1 = np.array([[0b11]], np.uint64)
    R1 = np.array([[0b00]], np.uint64)  # Hamming 2 of 2 bits: cost 1
    L2 = np.array([[0b11]], np.uint64)
    R2 = np.array([[0b11]], np.uint64)  # cost 0
    w1, w2 = np.array([[0.25]], np.float32), np.array([[0.75]], np.float32)
    cue = cost_cue({"lefts": [L1, L2], "rights": [R1, R2], "weights": [w1, w2], "bits": 2}, np.zeros((1, 1)), 0)
    # (0.25 x 1 + 0.75 x 0) / (0.25 + 0.75 + 1e-6)
    np.testing.assert_allclose(cue[0, 0, 0], 0.25 / (1.0 + 1e-6), rtol=1e-6)


def test_fused_image_by_hand():
    i1 = np.array([[100, 255]], np.uint8)
    i2 = np.array([[200, 40]], np.uint8)
    w1, w2 = np.array([[1.0, 0.0]], np.float32), np.array([[1.0, 1.0]], np.float32)
    g = fused_image([i1, i2], [w1, w2], 2.0, 255)
    # pixel 0: (100/255 + 200/255/2) / 2 = 100/255; pixel 1: frame 2 alone, 40/255/2; min(1, 2) = 1.
    np.testing.assert_allclose(g, [[100 / 255 / (1 + 5e-7), 20 / 255 / (1 + 1e-6)]], rtol=1e-5)
    np.testing.assert_array_equal(fused_image([i1], None, 1.0, 255), i1 / np.float32(255))


def test_parts_leave_the_disparity_unchanged_and_hold_what_was_matched():
    left, right = _pair()
    m = DualExposureSGM(max_disp=16, motion=False)
    plain = m.match(left, right, left, right, ev1=0.0, ev2=1.0)
    kept = m.match(left, right, left, right, ev1=0.0, ev2=1.0, parts=True)
    np.testing.assert_array_equal(plain.disparity, kept.disparity)
    assert plain.parts is None
    p = kept.parts
    assert len(p["lefts"]) == 2 and p["lefts"][0].dtype == np.uint64 and len(p["weights"]) == 2
    assert p["image"].shape == left.shape and p["bits"] == 7 * 9 - 1


def test_refine_inputs_layout_and_its_errors():
    left, right = _pair()
    m = DualExposureSGM(max_disp=16)
    cfg = RefineConfig()
    x = refine_inputs(m.match(left, right, parts=True), cfg)
    assert x.shape == (cfg.in_channels, *left.shape) and x.dtype == np.float32
    np.testing.assert_allclose(x[0], left / 255.0, atol=1e-6)  # a gray image fills the three channels
    with pytest.raises(InvalidValueError, match="parts=True"):
        refine_inputs(m.match(left, right), cfg)
    with pytest.raises(InvalidValueError, match="cue_radius"):
        RefineConfig(cue_radius=-1)


def test_an_untrained_network_returns_sgm_exactly():
    left, right = _pair()
    m = DualExposureSGM(max_disp=16)
    r = RefinedSGM(RefineNet(), m)
    np.testing.assert_array_equal(r(left, right), m(left, right))


def test_checkpoints_refuse_damage_and_absence(tmp_path):
    net = RefineNet(RefineConfig(width=4))
    torch.nn.init.normal_(net.out.weight)
    state = net.state_dict()
    good = tmp_path / "good.pt"
    torch.save({"model": state, "checksum": tensors_checksum(state), "config": net.cfg.as_dict()}, good)
    loaded, _ = load_refine(good)
    assert torch.equal(loaded.out.weight, net.out.weight)
    bad_state = {k: v.clone() for k, v in state.items()}
    bad_state["out.weight"].view(-1)[0] += 1.0
    bad = tmp_path / "bad.pt"
    torch.save({"model": bad_state, "checksum": tensors_checksum(state), "config": net.cfg.as_dict()}, bad)
    with pytest.raises(WeightsError, match="damaged"):
        load_refine(bad)
    with pytest.raises(WeightsError, match="does not exist"):
        load_refine(tmp_path / "nope.pt")
    torn = tmp_path / "torn.pt"
    torn.write_bytes(good.read_bytes()[:100])
    with pytest.raises(WeightsError, match="not a refinement checkpoint"):
        load_refine(torn)


@pytest.mark.skipif(WEIGHTS_FILE.is_file(), reason="a refinement ships")
def test_no_shipped_refinement_says_so():
    with pytest.raises(NotImplementedError, match="no refinement ships"):
        RefinedSGM.from_pretrained()


@pytest.fixture(scope="module")
def tiny_split(tmp_path_factory):
    from dualexpo.data.generation import generate

    out = tmp_path_factory.mktemp("things")
    generate(out, "things", videos=3, size=(96, 64), workers=1, progress=False)
    return out / "things"


def test_cache_resumes_and_refuses_other_settings(tiny_split, tmp_path):
    from dualexpo.stereo.refine_train import CacheConfig, build_cache, load_cache

    cfg = CacheConfig(samples_per_video=2, max_disp=32)
    out = tmp_path / "cache"
    assert build_cache(tiny_split, out, cfg, videos=2, progress=False) == 4
    first = {p.name: p.read_bytes() for p in out.glob("*.npz")}
    (out / "v00001_1.npz").unlink()  # a build killed before its last sample
    assert build_cache(tiny_split, out, cfg, videos=2, progress=False) == 4
    assert {p.name: p.read_bytes() for p in out.glob("*.npz")} == first  # the same sample again
    samples, man = load_cache(out)
    assert len(samples) == 4 and man["version"] == 1
    s = samples[0]
    assert s["x"].shape[0] == RefineConfig().in_channels and s["gt"].shape == s["valid"].shape
    assert np.all(s["gt"][~s["valid"]] == 0) and np.all(np.isfinite(s["gt"]))
    with pytest.raises(InvalidValueError, match="made otherwise"):
        build_cache(tiny_split, out, CacheConfig(samples_per_video=2, max_disp=48), videos=2, progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.txt").write_text("keep")
    with pytest.raises(InvalidValueError, match="not empty"):
        build_cache(tiny_split, other, cfg, videos=1, progress=False)
    assert (other / "mine.txt").read_text() == "keep"


def test_training_resumes_to_the_same_weights_and_log(tiny_split, tmp_path):
    from dualexpo.stereo.refine_train import CacheConfig, RefineTrainConfig, build_cache, train

    cache = tmp_path / "cache"
    build_cache(tiny_split, cache, CacheConfig(samples_per_video=1, max_disp=32), progress=False)
    net_cfg = RefineConfig(width=4)
    cfg = RefineTrainConfig(steps=6, batch=2, crop=(32, 48), checkpoint_every=3)
    whole = tmp_path / "whole"
    train(cache, whole, cfg, net_cfg, progress=False)
    assert torch.load(whole / "last.pt", weights_only=True)["step"] == 6
    # The same run killed just after its step-3 checkpoint, its log already past it; then resumed.
    from dualexpo.stereo import refine_train as rt

    part = tmp_path / "part"
    calls = {"n": 0}
    real_save = rt._save

    def killing_save(path, *a, **k):
        real_save(path, *a, **k)
        calls["n"] += 1
        if calls["n"] == 1:
            with open(part / "log.jsonl", "a") as f:
                f.write(json.dumps({"step": 4, "loss": 0.0}) + "\n")
            raise KeyboardInterrupt

    rt._save = killing_save
    try:
        with pytest.raises(KeyboardInterrupt):
            train(cache, part, cfg, net_cfg, progress=False)
    finally:
        rt._save = real_save
    assert torch.load(part / "last.pt", weights_only=True)["step"] == 3
    train(cache, part, cfg, net_cfg, progress=False)
    a = torch.load(whole / "final.pt", weights_only=True)
    b = torch.load(part / "final.pt", weights_only=True)
    assert a["checksum"] == b["checksum"] and a["step"] == b["step"] == 6
    steps = [json.loads(ln)["step"] for ln in (part / "log.jsonl").read_text().splitlines()]
    assert steps == [1, 2, 3, 4, 5, 6]
    # Other settings into the same folder: refused, the folder as it was.
    with pytest.raises(InvalidValueError, match="other settings"):
        train(cache, part, RefineTrainConfig(steps=9, batch=2, crop=(32, 48), checkpoint_every=3), net_cfg)
    net, record = load_refine(part / "final.pt")
    assert record["step"] == 6 and record["cache"]["samples"] == 3


def test_the_cli_runs_a_refinement_checkpoint_and_names_a_missing_one(tmp_path, capsys):
    """``dualexpo depth --method refine``: with no refinement shipped, exit 2 naming --weights; with
    a checkpoint, the refined disparity; the network's options stay errors."""
    import cv2

    from dualexpo.cli import main

    left, right = _pair(48, 64)
    cv2.imwrite(str(tmp_path / "l.png"), left)
    cv2.imwrite(str(tmp_path / "r.png"), right)
    net = RefineNet(RefineConfig(width=4))
    state = net.state_dict()
    ckpt = tmp_path / "r.pt"
    torch.save({"model": state, "checksum": tensors_checksum(state), "config": net.cfg.as_dict()}, ckpt)
    argv = ["depth", "--left1", str(tmp_path / "l.png"), "--right1", str(tmp_path / "r.png"), "--method", "refine"]
    if not WEIGHTS_FILE.is_file():
        assert main([*argv, "--out", str(tmp_path / "a.pfm")]) == 2
        assert "--weights" in capsys.readouterr().err
    assert main([*argv, "--weights", str(ckpt), "--out", str(tmp_path / "b.npy")]) == 0
    sgm = DualExposureSGM()(left, right)
    np.testing.assert_array_equal(np.load(tmp_path / "b.npy"), sgm)  # an untrained refinement: SGM's
    assert main([*argv, "--weights", str(ckpt), "--iters", "3", "--out", str(tmp_path / "c.npy")]) == 2
    assert "--iters" in capsys.readouterr().err


def test_the_evaluation_builds_the_refined_rows_and_their_reference(tmp_path):
    """``EvalConfig(method="refine")``: every row's matcher refined by the one network, plus SGM alone
    (``sgm_alone``), the row the refinement must beat; the weights' bytes are in the cache key."""
    from dualexpo.evaluation import runner

    net = RefineNet(RefineConfig(width=4))
    state = net.state_dict()
    ckpt = tmp_path / "r.pt"
    torch.save({"model": state, "checksum": tensors_checksum(state), "config": net.cfg.as_dict()}, ckpt)
    cfg = runner.EvalConfig(method="refine", refine_weights=str(ckpt))
    models = runner._models(cfg)
    assert isinstance(models["full"], RefinedSGM) and isinstance(models["no_motion"], RefinedSGM)
    assert models["no_motion"].sgm.config.motion is False and models["no_weights"].sgm.config.weights == "none"
    assert isinstance(models["sgm_alone"], DualExposureSGM)
    key = runner.settings_key(cfg)
    torch.nn.init.normal_(net.out.weight)
    state = net.state_dict()
    torch.save({"model": state, "checksum": tensors_checksum(state), "config": net.cfg.as_dict()}, ckpt)
    assert runner.settings_key(cfg) != key
    with pytest.raises(InvalidValueError, match="refine_weights"):
        runner.EvalConfig(method="sgm", refine_weights=str(ckpt))
    with pytest.raises(InvalidValueError, match="method refine"):
        runner.EvalConfig(method="refine", preset="paper")
