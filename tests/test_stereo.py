import json
import math

import numpy as np
import pytest
import torch

from dualexpo.errors import DTypeError, InvalidValueError, ShapeError
from dualexpo.stereo import CONFIGS, DualExposureStereo, get_config
from dualexpo.stereo.config import PRESETS, FusionConfig
from dualexpo.stereo.model import RAFTStereo
from dualexpo.stereo.train import TrainConfig, load_checkpoint, save_checkpoint, sequence_loss


@pytest.mark.parametrize("fusion", ["feature", "image", "disparity", "none"])
def test_any_size_and_every_fusion_mode(fusion):
    torch.manual_seed(0)
    net = RAFTStereo(get_config("compact"), FusionConfig(fusion=fusion)).eval()
    x = torch.rand(1, 3, 37, 61)
    fl = torch.zeros(1, 2, 37, 61)
    with torch.no_grad():
        out = net(x, x, x, x, fl, fl, torch.tensor([2.0]), iters=3)
    assert len(out) == 3 and out[-1].shape == (1, 1, 37, 61) and torch.isfinite(out[-1]).all()


def test_configs_and_parameter_counts():
    n = {k: sum(p.numel() for p in RAFTStereo(c).parameters()) for k, c in CONFIGS.items()}
    assert 0.8e6 < n["compact"] < 2e6 < n["realtime"] < n["default"]
    with pytest.raises(InvalidValueError, match="fusion"):
        FusionConfig(fusion="median")
    with pytest.raises(InvalidValueError, match="config"):
        get_config("huge")


def test_sequence_loss_weights():
    gt = torch.zeros(1, 1, 2, 2)
    valid = torch.ones_like(gt, dtype=torch.bool)
    preds = [torch.full_like(gt, 1.0), torch.full_like(gt, 2.0), torch.full_like(gt, 3.0)]
    loss, m = sequence_loss(preds, gt, valid, 0.9)
    want = 0.9**15 * 1 + 0.9**7.5 * 2 + 1.0 * 3
    assert float(loss) == pytest.approx(want) and m["epe"] == pytest.approx(3.0) and m["bad3"] == 0.0


def test_checkpoints_round_trip_and_refuse_others(tmp_path):
    net = RAFTStereo(get_config("compact"))
    save_checkpoint(tmp_path / "a.pt", net, 5, TrainConfig())
    back, state = load_checkpoint(tmp_path / "a.pt", expect=get_config("compact"))
    assert state["step"] == 5
    for k, v in net.state_dict().items():
        assert torch.equal(v, back.state_dict()[k])
    with pytest.raises(InvalidValueError, match="config"):
        load_checkpoint(tmp_path / "a.pt", expect=get_config("realtime"))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(InvalidValueError, match="weights-only"):
        load_checkpoint(tmp_path / "bad.pt")
    # A pickle that would run code is refused by weights_only, not executed.
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"model": Evil(), "config": {}}, f)
    with pytest.raises(InvalidValueError, match="weights-only"):
        load_checkpoint(tmp_path / "evil.pt")
    with pytest.raises(InvalidValueError, match="no file"):
        load_checkpoint(tmp_path / "none.pt")


def test_training_steps_reduce_the_loss_on_one_batch():
    from dualexpo.stereo.train import to_batch

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    h, w = 32, 64
    tex = rng.integers(0, 255, (h, w + 8, 3), dtype=np.uint8)
    left, right = tex[:, 8:], tex[:, :-8]  # a fronto-parallel plane at 8 px disparity
    sample = {
        "left1": left,
        "right1": right,
        "disparity": np.full((h, w), 8.0, np.float32),
        "valid": np.ones((h, w), bool),
    }
    batch = to_batch([sample], "cpu")
    net = RAFTStereo(get_config("compact"), FusionConfig(fusion="none"))
    opt = torch.optim.AdamW(net.parameters(), lr=5e-4)
    losses = []
    for _ in range(15):
        preds = net(batch["left1"], batch["right1"], iters=3)
        loss, _ = sequence_loss(preds, batch["disparity"], batch["valid"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses


def test_api_takes_numpy_and_rejects_bad_images(tmp_path):
    net = RAFTStereo(get_config("compact"))
    save_checkpoint(tmp_path / "w.pt", net, 0, TrainConfig())
    model = DualExposureStereo.from_pretrained("compact", weights=tmp_path / "w.pt")
    rng = np.random.default_rng(1)
    a = rng.integers(0, 200, (40, 72, 3), dtype=np.uint8)
    d = model(a, a, a, np.clip(a.astype(int) * 2, 0, 255).astype(np.uint8), iters=2)
    assert d.shape == (40, 72) and d.dtype == np.float32 and np.isfinite(d).all()
    assert model(a[..., 0], a[..., 0], iters=2).shape == (40, 72)
    with pytest.raises(DTypeError, match="left1"):
        model(a.astype(np.float32), a)
    with pytest.raises(ShapeError, match="right1"):
        model(a, a[:, :-1])
    with pytest.raises(InvalidValueError, match="no weights"):
        DualExposureStereo.from_pretrained("realtime")


def test_given_flows_replace_dis_and_are_checked(shipped_model):
    from dualexpo.stereo.fusion import flow_between

    shipped = PRESETS["shipped"]
    FLOW_PRESET, FLOW_CHECK, FLOW_MIN_WIDTH = shipped.flow_preset, shipped.flow_check, shipped.flow_min_width
    model = shipped_model
    rng = np.random.default_rng(2)
    l1 = rng.integers(20, 200, (48, 96, 3), dtype=np.uint8)
    r1 = np.roll(l1, -3, axis=1)
    l2, r2 = np.roll(l1, 2, axis=1) // 2, np.roll(r1, 2, axis=1) // 2
    # The API's own flows: DIS on the images enlarged to >= FLOW_MIN_WIDTH (96 px wide: 4x, the cap).
    assert FLOW_MIN_WIDTH == 640 and model.fusion.flow_min_width == FLOW_MIN_WIDTH
    dis = [flow_between(a, b, 0.0, -1.0, FLOW_PRESET, FLOW_CHECK, upsample=4) for a, b in ((l1, l2), (r1, r2))]
    base = model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2)
    assert np.array_equal(model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2, flows=dis), base)
    # DIS at the input's size (flow_min_width=0) is another flow, another result.
    native = DualExposureStereo.from_pretrained(precision="float32", flow_min_width=0)
    dis0 = [flow_between(a, b, 0.0, -1.0, FLOW_PRESET, FLOW_CHECK) for a, b in ((l1, l2), (r1, r2))]
    assert np.array_equal(
        native(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2),
        native(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2, flows=dis0),
    )
    assert not np.array_equal(native(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2), base)
    with pytest.raises(InvalidValueError, match="flow_min_width"):
        DualExposureStereo.from_pretrained(precision="float32", flow_min_width=-5)
    # Other flows change the result: frame 2 shifted by 2 px, or with no match anywhere.
    shift = np.zeros((48, 96, 2), np.float32)
    shift[..., 0] = 2.0
    assert not np.allclose(model(l1, r1, l2, r2, ev1=0.0, ev2=-1.0, iters=2, flows=(shift, shift)), base, atol=1e-3)
    with pytest.raises(ShapeError, match=r"flows\[1\]"):
        model(l1, r1, l2, r2, flows=(shift, shift[:, :-1]))
    with pytest.raises(InvalidValueError, match="flows"):
        model(l1, r1, l2, r2, flows=(shift,))
    with pytest.raises(InvalidValueError, match=r"flows\[0\]"):
        model(l1, r1, l2, r2, flows=(np.full_like(shift, np.inf), shift))


def test_two_process_gloo_training_with_torchrun(tmp_path):
    import subprocess
    import sys

    from dualexpo import data

    data.generate(tmp_path / "d", "train", videos=2, frames=2, size=(64, 32), workers=1, progress=False)
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node",
        "2",
        "--master_port",
        "29533",
        "-m",
        "dualexpo.cli",
        "train",
        "--steps",
        "2",
        "--batch",
        "1",
        "--crop",
        "64x32",
        "--iters",
        "2",
        "--data",
        str(tmp_path / "d"),
        "--videos",
        "2",
        "--frames",
        "2",
        "--size",
        "64x32",
        "--out",
        str(tmp_path / "o"),
        "--no-progress",
        "--checkpoint-every",
        "1",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = (tmp_path / "o" / "log.jsonl").read_text().splitlines()
    assert len(lines) == 2  # rank 0 logs; both ranks stepped together
    from dualexpo.stereo.train import load_checkpoint

    m, state = load_checkpoint(tmp_path / "o" / "final.pt")
    assert state["step"] == 2
    # Both ranks' parameters, compared bit for bit at the end of training, and equal to what was saved.
    from dualexpo.stereo.train import weights_checksum

    assert len(state["replicas"]) == 2 and len(set(state["replicas"])) == 1, state["replicas"]
    assert state["replicas"][0] == weights_checksum(m, buffers=False)


def test_an_interrupted_training_resumes_to_the_uninterrupted_weights(tmp_path, monkeypatch):
    """Issue 26 item 26: the optimiser, the schedule and the sample stream come back from last.pt, so
    4 steps interrupted after step 2 (a KeyboardInterrupt in the 3rd step's sampling) and resumed end
    with the same weights, bit for bit, as 4 steps in one go."""
    from dualexpo import data
    from dualexpo.stereo import train as tr

    data.generate(tmp_path / "d", "train", videos=2, frames=2, size=(64, 32), workers=1, progress=False)
    videos = list(data.open_dataset(tmp_path / "d", "train"))
    cfg = tr.TrainConfig(steps=4, batch=1, crop=(32, 64), iters=2, checkpoint_every=1, lr=1e-3)
    small = get_config("compact")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one reduction order for both runs
    try:
        _interrupt_and_resume(tr, videos, cfg, small, tmp_path, monkeypatch)
    finally:
        torch.set_num_threads(threads)


def _interrupt_and_resume(tr, videos, cfg, small, tmp_path, monkeypatch):
    whole = tr.train(videos, tmp_path / "whole", small, cfg, progress=False)
    real, calls = tr.sample_batch, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(tr, "sample_batch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        tr.train(videos, tmp_path / "resumed", small, cfg, progress=False)
    assert tr.read_checkpoint(tmp_path / "resumed" / "last.pt")["step"] == 2
    assert not (tmp_path / "resumed" / "final.pt").exists()
    # The resumed run draws only the two batches left (a trainer that started again from step 0 would
    # draw four and, being seeded, end with the same weights: the checksum alone cannot tell).
    drawn = []

    def counted(*a, **k):
        drawn.append(1)
        return real(*a, **k)

    monkeypatch.setattr(tr, "sample_batch", counted)
    again = tr.train(videos, tmp_path / "resumed", small, cfg, progress=False)
    assert len(drawn) == 2
    a, _ = tr.load_checkpoint(tmp_path / "whole" / "final.pt")
    b, _ = tr.load_checkpoint(tmp_path / "resumed" / "final.pt")
    assert tr.weights_checksum(a) == tr.weights_checksum(b)
    assert again["loss"] == whole["loss"] and again["step"] == 4
    # The log holds each step once per run: 4 lines, then 2 + 2.
    assert len((tmp_path / "resumed" / "log.jsonl").read_text().splitlines()) == 4


def test_training_refuses_fewer_steps_trims_its_log_and_checks_its_config(tmp_path, monkeypatch):
    """Issue 36 rows 5, 9 and 15: ``--steps 50`` into a folder whose last.pt holds more steps gave a
    final.pt labelled 50 holding the later weights (now an error naming steps); a run killed after
    logging past its checkpoint logged those steps twice on resume (now once); ``--steps 0`` was a
    ZeroDivisionError (now a named error)."""
    from dualexpo import data
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo import train as tr

    for bad in (dict(steps=0), dict(batch=0), dict(iters=0), dict(checkpoint_every=0), dict(lr=0.0)):
        with pytest.raises(InvalidValueError, match=next(iter(bad))):
            tr.TrainConfig(**bad)
    data.generate(tmp_path / "d", "train", videos=1, frames=2, size=(64, 32), workers=1, progress=False)
    videos = list(data.open_dataset(tmp_path / "d", "train"))
    small = get_config("compact")
    cfg = tr.TrainConfig(steps=3, batch=1, crop=(32, 64), iters=1, checkpoint_every=1, lr=1e-3)
    real, calls = tr.sample_batch, []

    def killed(*a, **k):
        calls.append(1)
        if len(calls) == 3:  # step 3 was logged by the killed process before it died
            with open(tmp_path / "o" / "log.jsonl", "a") as f:
                f.write('{"step": 3, "loss": 1.0}\n{"step": 4, "lo')  # and a torn line
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(tr, "sample_batch", killed)
    with pytest.raises(KeyboardInterrupt):
        tr.train(videos, tmp_path / "o", small, cfg, progress=False)
    monkeypatch.setattr(tr, "sample_batch", real)
    tr.train(videos, tmp_path / "o", small, cfg, progress=False)
    steps = [json.loads(ln)["step"] for ln in (tmp_path / "o" / "log.jsonl").read_text().splitlines()]
    assert steps == [1, 2, 3]
    before = (tmp_path / "o" / "final.pt").read_bytes()
    with pytest.raises(InvalidValueError, match="steps: .* already holds 3 steps"):
        tr.train(videos, tmp_path / "o", small, tr.TrainConfig(**{**cfg.__dict__, "steps": 2}), progress=False)
    assert (tmp_path / "o" / "final.pt").read_bytes() == before


def test_a_damaged_user_checkpoint_is_refused_and_a_missing_one_named(tmp_path):
    """Issue 36: a user's weights file with bytes flipped in the middle loaded without error (only
    the shipped file was checked); row 22: ``--weights nope.pt`` said "no weights for 'compact'"."""
    from dualexpo.stereo.train import read_checkpoint

    model = RAFTStereo(get_config("compact"))
    path = tmp_path / "user.pt"
    save_checkpoint(path, model, 1, TrainConfig())
    read_checkpoint(path)  # whole: loads
    state = torch.load(path, weights_only=True)
    name = next(k for k, v in state["model"].items() if v.is_floating_point() and v.numel() > 1000)
    state["model"][name].view(-1)[500:1000] += 0.25  # the bytes of 500 weights changed, the checksum kept
    torch.save(state, tmp_path / "flipped.pt")
    with pytest.raises(InvalidValueError, match="damaged"):
        read_checkpoint(tmp_path / "flipped.pt")
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 2000] = bytes(b ^ 0xFF for b in raw[mid : mid + 2000])
    (tmp_path / "raw.pt").write_bytes(bytes(raw))
    with pytest.raises(InvalidValueError, match="checkpoint: .*(damaged|not a loadable)"):
        read_checkpoint(tmp_path / "raw.pt")
    with pytest.raises(InvalidValueError, match="weights: 'nope.pt' does not exist"):
        DualExposureStereo.from_pretrained(weights="nope.pt")


def test_video_streaming_encodes_each_frame_once_and_matches_pairs():
    # The paper's feature warp: cached features serve both pairs (warp="images" re-encodes frame 2).
    model = DualExposureStereo.from_pretrained(warp="features")
    rng = np.random.default_rng(4)
    frames = [
        (rng.integers(0, 200, (40, 72, 3), dtype=np.uint8), rng.integers(0, 200, (40, 72, 3), dtype=np.uint8), ev)
        for ev in (0.0, 1.5, 0.0, 1.5)
    ]
    calls = []
    h = model.net.fnet.register_forward_hook(lambda m, i, o: calls.append(o.shape[0]))
    streamed = list(model.video(frames, iters=2))
    h.remove()
    assert len(streamed) == 3 and sum(calls) == 2 * len(frames)  # two views per frame, each frame once
    for t, d in enumerate(streamed):
        (l1, r1, e1), (l2, r2, e2) = frames[t], frames[t + 1]
        assert np.allclose(d, model(l1, r1, l2, r2, ev1=e1, ev2=e2, iters=2), atol=1e-4)


def test_training_exposure_gaps_and_contrast_augmentation():
    import math

    from dualexpo import data
    from dualexpo.formation import CameraModel
    from dualexpo.scenes import scale_contrast
    from dualexpo.stereo.train import TrainConfig, make_sample

    vid = data.synthetic_video(3, 2, (64, 32))
    rng = np.random.default_rng(0)
    cam = CameraModel()
    gaps = [
        abs(
            math.log2(
                float(make_sample(vid, 0, rng, cam, (32, 64), 192, True, TrainConfig(gap_ev=(2.0, 3.0)))["ratio"])
            )
        )
        for _ in range(20)
    ]
    assert all(2.0 - 1e-6 <= g <= 3.0 + 1e-6 for g in gaps)
    # The supplement's default: e2 / e1 in [0.5, 3].
    r = [float(make_sample(vid, 0, rng, cam, (32, 64), 192, True)["ratio"]) for _ in range(20)]
    assert all(0.5 - 1e-6 <= x <= 3.0 + 1e-6 for x in r)
    # Contrast k about the median: luminance ratios to the median are raised to the power k.
    rad = vid[0].radiance_left
    from dualexpo.scenes import luminance

    y = luminance(rad)
    m = float(np.median(y))
    y2 = luminance(scale_contrast(rad, 2.0, m))
    ok = y > 1e-6
    np.testing.assert_allclose(np.log(y2[ok] / m), 2.0 * np.log(y[ok] / m), rtol=1e-3, atol=1e-3)


def test_still_samples_bracket_frame_one_and_the_fraction_is_checked():
    from dualexpo import data
    from dualexpo.formation import CameraModel
    from dualexpo.stereo.train import TrainConfig, make_sample

    vid = data.synthetic_video(3, 2, (64, 32))
    cam = CameraModel(sigma_pre=0.0, sigma_post=0.0, shot_noise=False)  # noiseless: equal exposures, equal levels
    for still, same in ((1.0, True), (0.0, False)):
        s = make_sample(
            vid,
            0,
            np.random.default_rng(0),
            cam,
            (32, 64),
            192,
            True,
            TrainConfig(gap_ev=(0.0, 0.0), still_fraction=still),
        )
        assert np.array_equal(s["left2"], s["left1"]) == same and np.array_equal(s["right2"], s["right1"]) == same
    with pytest.raises(InvalidValueError, match="still_fraction"):
        TrainConfig(still_fraction=1.5)
    for bad in ((3.0, 1.0), (-1.0, 2.0), (1.0,), (0.0, math.inf)):
        with pytest.raises(InvalidValueError, match="gap_ev"):
            TrainConfig(gap_ev=bad)
    with pytest.raises(InvalidValueError, match="contrast_max"):
        TrainConfig(contrast_max=0.5)
    with pytest.raises(InvalidValueError, match="contrast_mode"):
        TrainConfig(contrast_mode="gamma")
    # The training flows are DIS's on enlarged frames where flow_min_width asks (the same draws, other flows).

    flows = {
        mw: make_sample(
            vid,
            0,
            np.random.default_rng(3),
            cam,
            (32, 64),
            192,
            True,
            TrainConfig(fusion=FusionConfig(flow_preset=2, flow_check=True, flow_min_width=mw)),
        )
        for mw in (0, 256)
    }
    a, b = flows[0], flows[256]
    assert np.array_equal(a["left2"], b["left2"]) and not np.array_equal(a["flow_left"], b["flow_left"], equal_nan=True)
    with pytest.raises(InvalidValueError, match="flow_min_width"):
        FusionConfig(flow_min_width=-1)
    # The mode is what widens the contrast: same draws, other images once the augmentation fires.
    draws = {
        m: [
            make_sample(
                vid,
                0,
                np.random.default_rng(s),
                cam,
                (32, 64),
                192,
                False,
                TrainConfig(contrast_max=3.0, contrast_mode=m),
            )["left1"]
            for s in range(6)
        ]
        for m in ("power", "illumination")
    }
    assert any(not np.array_equal(a, b) for a, b in zip(draws["power"], draws["illumination"]))


def test_instance_norm_is_torchs_and_final_only_is_the_last_iteration():
    from dualexpo.stereo.model import InstanceNorm

    x = torch.randn(3, 5, 7, 9) * 4 + 2
    torch.testing.assert_close(InstanceNorm(5)(x), torch.nn.InstanceNorm2d(5)(x), atol=1e-5, rtol=1e-5)
    xc = x.contiguous(memory_format=torch.channels_last)
    assert InstanceNorm(5)(xc).is_contiguous(memory_format=torch.channels_last)
    torch.manual_seed(0)
    net = RAFTStereo(get_config("compact")).eval()
    x1, x2 = torch.rand(1, 3, 40, 72), torch.rand(1, 3, 40, 72)
    fl = torch.randn(1, 2, 40, 72)
    with torch.no_grad():
        full = net(x1, x2, x2, x1, fl, fl, iters=4)
        last = net(x1, x2, x2, x1, fl, fl, iters=4, final_only=True)
    assert len(full) == 4 and len(last) == 1
    torch.testing.assert_close(last[0], full[-1], atol=0, rtol=0)


def test_channels_last_features_take_the_zero_copy_path_with_the_same_results():
    from dualexpo.stereo.corr import CorrPyramid

    g = torch.Generator().manual_seed(1)
    f1, f2 = (
        torch.randn(2, 7, 5, 23, generator=g, dtype=torch.float64),
        torch.randn(2, 7, 5, 23, generator=g, dtype=torch.float64),
    )
    disp = torch.rand(2, 5, 23, generator=g, dtype=torch.float64) * 12
    ref = CorrPyramid(f1, f2, 16, 3, 2, impl="torch")(disp)
    a, b = (t.contiguous(memory_format=torch.channels_last).requires_grad_(True) for t in (f1, f2))
    out = CorrPyramid(a, b, 16, 3, 2, impl="rust")(disp)
    torch.testing.assert_close(out, ref)
    out.pow(2).sum().backward()
    a2, b2 = f1.clone().requires_grad_(True), f2.clone().requires_grad_(True)
    CorrPyramid(a2, b2, 16, 3, 2, impl="rust")(disp).pow(2).sum().backward()
    torch.testing.assert_close(a.grad, a2.grad)
    torch.testing.assert_close(b.grad, b2.grad)


def test_bfloat16_inference_matches_float32_and_precision_is_checked():
    from dualexpo.stereo.api import resolve_precision

    with pytest.raises(InvalidValueError, match="precision"):
        DualExposureStereo.from_pretrained("compact", precision="fp8")
    with pytest.raises(InvalidValueError, match="flow_preset"):
        DualExposureStereo.from_pretrained("compact", flow_preset=3)
    with pytest.raises(InvalidValueError, match="flow_preset"):
        FusionConfig(flow_preset=-1)
    assert resolve_precision("auto", torch.device("cpu")) in ("float32", "bfloat16")
    # A textured plane at 6 px, the second frame 1 EV darker: both precisions agree, float32 out.
    rng = np.random.default_rng(0)
    tex = np.repeat(np.repeat(rng.integers(40, 200, (16, 40, 3), dtype=np.uint8), 4, axis=0), 4, axis=1)
    l1, r1 = tex[:, 8:136], tex[:, 14:142]  # left(x) = right(x - 6)
    l2, r2 = l1 // 2, r1 // 2
    m32 = DualExposureStereo.from_pretrained("compact", precision="float32")
    m16 = DualExposureStereo.from_pretrained("compact", precision="bfloat16")
    assert m16.net.dtype == torch.bfloat16 and m16.with_variant(motion=False).net.dtype == torch.bfloat16
    d32, d16 = m32(l1, r1, l2, r2, ev1=0.0, ev2=-1.0), m16(l1, r1, l2, r2, ev1=0.0, ev2=-1.0)
    assert d16.dtype == np.float32 and d16.shape == (64, 128)
    assert abs(float(np.median(d32[:, 16:])) - 6.0) < 0.5
    assert float(np.abs(d16 - d32)[:, 16:].mean()) < 0.1


def test_compiled_model_matches_eager_and_compile_is_checked(monkeypatch):
    import shutil

    with pytest.raises(InvalidValueError, match="compile"):
        DualExposureStereo.from_pretrained("compact", compile="yes")
    with monkeypatch.context() as mp:  # no C++ compiler: a clear error, not inductor's deep one
        mp.setattr(shutil, "which", lambda name: None)
        with pytest.raises(InvalidValueError, match="C\\+\\+ compiler"):
            DualExposureStereo.from_pretrained("compact", compile=True)
    if not any(shutil.which(c) for c in ("g++", "clang++", "c++")):
        pytest.skip("no C++ compiler for torch.compile's CPU backend")
    rng = np.random.default_rng(1)
    tex = np.repeat(np.repeat(rng.integers(40, 200, (16, 40, 3), dtype=np.uint8), 4, axis=0), 4, axis=1)
    l1, r1 = tex[:, 8:136], tex[:, 14:142]  # left(x) = right(x - 6)
    l2, r2 = l1 // 2, r1 // 2
    eager = DualExposureStereo.from_pretrained("compact", precision="float32")
    comp = DualExposureStereo.from_pretrained("compact", precision="float32", compile=True)
    # Compiled in place: the same parameters under the same names, and ablations stay compiled.
    assert comp.compiled and comp.with_variant(motion=False).compiled
    assert comp.net.state_dict().keys() == eager.net.state_dict().keys()
    d0, d1 = eager(l1, r1, l2, r2, ev1=0.0, ev2=-1.0), comp(l1, r1, l2, r2, ev1=0.0, ev2=-1.0)
    assert d1.dtype == np.float32 and d1.shape == d0.shape
    assert float(np.abs(d1 - d0).max()) < 1e-3
    assert abs(float(np.median(d1[:, 16:])) - 6.0) < 0.5


@pytest.mark.parametrize("config", ["compact", "realtime"])
@pytest.mark.parametrize("fusion", ["feature", "image", "disparity", "none"])
def test_every_fusion_mode_runs_in_bfloat16(config, fusion):
    torch.manual_seed(0)
    net = (
        RAFTStereo(get_config(config), FusionConfig(fusion=fusion))
        .to(torch.bfloat16)
        .to(memory_format=torch.channels_last)
        .eval()
    )
    x = torch.rand(1, 3, 37, 61)
    fl = torch.rand(1, 2, 37, 61)
    with torch.no_grad():
        out = net(x, x, x, x, fl, fl, torch.tensor([2.0]), iters=2, final_only=True)
    assert len(out) == 1 and out[0].dtype == torch.float32 and torch.isfinite(out[0]).all()


def test_train_cli_takes_the_exposure_and_flow_options(tmp_path, capsys):
    from dualexpo.cli import main

    out = tmp_path / "out"
    args = [
        "train",
        "--stage",
        "dual",
        "--steps",
        "1",
        "--data",
        str(tmp_path / "d"),
        "--videos",
        "1",
        "--frames",
        "2",
        "--size",
        "96x32",
        "--crop",
        "96x32",
        "--gap-ev",
        "0,3",
        "--contrast-max",
        "2",
        "--flow-preset",
        "2",
        "--flow-check",
        "--still-fraction",
        "0.25",
        "--contrast-mode",
        "illumination",
        "--warp",
        "images",
        "--context",
        "fused",
        "--flow-confidence",
        "0.5",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(args) == 0
    net, state = load_checkpoint(out / "final.pt")
    net = load_checkpoint(out / "final.pt")[0]
    assert net.fcfg.warp == "images" and net.fcfg.context == "fused" and net.fcfg.flow_confidence == 0.5
    t = state["train"]
    assert t["gap_ev"] == [0.0, 3.0] and t["contrast_max"] == 2.0
    assert list(t["crop"]) == [32, 96]  # --crop 96x32 is WIDTHxHEIGHT, as every size on the command line
    assert t["fusion"]["flow_preset"] == 2 and t["fusion"]["flow_check"] is True and state["fusion"] == t["fusion"]
    # What inference reads from that file: the switches training used.
    m = DualExposureStereo.from_pretrained(weights=out / "final.pt", precision="float32")
    assert (m.fusion.warp, m.fusion.context, m.fusion.flow_preset, m.fusion.flow_check) == ("images", "fused", 2, True)
    assert t["still_fraction"] == 0.25 and t["contrast_mode"] == "illumination"
    assert "train: step 1: loss" in capsys.readouterr().out
    # Rerun on a finished run: it resumes with nothing left to train, says so, and keeps the weights.
    assert main(args) == 0 and "already has all 1 steps" in capsys.readouterr().out
    again, _ = load_checkpoint(out / "final.pt")
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), again.state_dict().values()))
    assert main(args[:-3] + ["--gap-ev", "3,1", "--no-progress"]) != 0  # a named error, not a traceback
    assert main(args[:-3] + ["--gap-ev", "x", "--no-progress"]) != 0
    assert main(args[:-3] + ["--flow-confidence", "-1", "--no-progress"]) != 0


def test_depth_cli_writes_the_apis_disparity_for_both_fusions(tmp_path):
    import cv2

    from dualexpo.cli import main
    from dualexpo.data.io import read_pfm

    rng = np.random.default_rng(4)
    l1 = rng.integers(20, 200, (48, 96, 3), dtype=np.uint8)
    r1 = np.roll(l1, -3, axis=1)
    l2, r2 = (np.clip(x.astype(int) * 2, 0, 255).astype(np.uint8) for x in (l1, r1))
    paths = []
    for name, img in (("l1", l1), ("r1", r1), ("l2", l2), ("r2", r2)):
        paths.append(str(tmp_path / f"{name}.png"))
        cv2.imwrite(paths[-1], img[..., ::-1])
    pair = ["--left1", paths[0], "--right1", paths[1], "--left2", paths[2], "--right2", paths[3]]
    base = ["depth", "--method", "network", *pair, "--ev1", "0", "--ev2", "1", "--precision", "float32"]
    out = {}
    for fusion in ("feature", "image"):
        pfm, png = tmp_path / f"{fusion}.pfm", tmp_path / f"{fusion}.png"
        args = [*base, "--fusion", fusion, "--out", str(pfm), "--vis", str(png)]
        assert main(args) == 0 and png.exists()
        out[fusion] = read_pfm(pfm)
        api = DualExposureStereo.from_pretrained(precision="float32", fusion=fusion)
        assert api.fusion.fusion == fusion
        np.testing.assert_array_equal(out[fusion], api(l1, r1, l2, r2, ev1=0.0, ev2=1.0))
    assert not np.allclose(out["feature"], out["image"], atol=1e-3)

    def depth(name, *flags):
        """``dualexpo depth`` on the four images with ``flags``: its disparity."""
        pfm = tmp_path / f"{name}.pfm"
        assert main([*base, *flags, "--out", str(pfm)]) == 0
        return read_pfm(pfm)

    def api_of(**kw):
        return DualExposureStereo.from_pretrained(precision="float32", **kw)(l1, r1, l2, r2, ev1=0.0, ev2=1.0)

    # --context frame1: the paper's context encoder input, as the API gives it.
    np.testing.assert_array_equal(depth("paper", "--context", "frame1"), api_of(context="frame1"))
    # --flow-min-width 0: DIS at the images' size, as the API gives it.
    native = depth("native", "--flow-min-width", "0")
    np.testing.assert_array_equal(native, api_of(flow_min_width=0))
    assert not np.array_equal(native, out["feature"])
    # --flow-confidence: the API's switch of the same name (the shipped weights' own is 0.5).
    assert DualExposureStereo.from_pretrained(precision="float32").fusion.flow_confidence == 0.5
    no_confidence = depth("no_confidence", "--flow-confidence", "0")
    np.testing.assert_array_equal(no_confidence, api_of(flow_confidence=0.0))
    assert not np.array_equal(no_confidence, out["feature"])  # the flag reaches the model
    # --preset paper: every switch the paper's, over what the weights file records; a switch given
    # beside it still wins.
    paper = depth("paper_preset", "--preset", "paper")
    np.testing.assert_array_equal(paper, api_of(preset="paper"))
    assert DualExposureStereo.from_pretrained(precision="float32", preset="paper").fusion == FusionConfig()
    assert not np.array_equal(paper, out["feature"])
    mixed = depth("paper_fused", "--preset", "paper", "--context", "fused")
    np.testing.assert_array_equal(mixed, api_of(preset="paper", context="fused"))
    with pytest.raises(InvalidValueError, match="preset"):
        DualExposureStereo.from_pretrained(preset="authors")
    with pytest.raises(InvalidValueError, match="not a fusion switch"):
        DualExposureStereo.from_pretrained(motion_gate=4.0)
    with pytest.raises(InvalidValueError, match="fusion"):
        DualExposureStereo.from_pretrained(fusion="median")
    with pytest.raises(InvalidValueError, match="flow_confidence"):
        DualExposureStereo.from_pretrained(flow_confidence=-1.0)


def test_weights_file_records_the_switches_in_the_one_precedence(tmp_path):
    """What a weights file records sets the switches no argument sets: the shipped file's ``inference``
    entry (written before the ``fusion`` entry existed) and a new file's ``fusion`` entry alike; a
    switch the file does not record comes from the shipped preset; an argument wins over the file, a
    preset over the file, a switch over the preset; an entry naming no switch is refused."""
    import torch

    from dualexpo.stereo.api import weights_path

    shipped = torch.load(weights_path("compact"), weights_only=True)
    assert shipped["inference"] == {"flow_confidence": 0.5} and "flow_confidence" not in shipped["config"]
    assert DualExposureStereo.from_pretrained(precision="float32").fusion == PRESETS["shipped"]
    path = tmp_path / "w.pt"
    for state, want in (
        (dict(shipped, inference={"flow_confidence": 0.25}), 0.25),
        (dict(shipped, inference={}), PRESETS["shipped"].flow_confidence),  # not recorded
        (dict(shipped, fusion=PRESETS["shipped"].variant(flow_confidence=0.0, flow_preset=1).as_dict()), 0.0),
    ):
        torch.save(state, path)
        m = DualExposureStereo.from_pretrained(weights=path, precision="float32")
        assert m.fusion.flow_confidence == want and m.with_variant(weighted=False).fusion.flow_confidence == want
        assert (
            DualExposureStereo.from_pretrained(
                weights=path, precision="float32", flow_confidence=1.0
            ).fusion.flow_confidence
            == 1.0
        )
    assert m.fusion.flow_preset == 1  # the new entry's own flows
    paper = DualExposureStereo.from_pretrained(weights=path, precision="float32", preset="paper", flow_check=True)
    assert paper.fusion == FusionConfig(flow_check=True)
    torch.save(dict(shipped, inference={"tau": 0.5}), tmp_path / "bad.pt")
    with pytest.raises(InvalidValueError, match="inference"):
        DualExposureStereo.from_pretrained(weights=tmp_path / "bad.pt")
    torch.save(dict(shipped, fusion={"gate": 4}), tmp_path / "bad2.pt")
    with pytest.raises(InvalidValueError, match="fusion entry"):
        DualExposureStereo.from_pretrained(weights=tmp_path / "bad2.pt")


def test_flows_are_the_models_own_dis_flows_and_checked():
    """``flows()`` gives what the model warps with: DIS with its preset and check on the images
    enlarged to its flow_min_width (96 px wide: 4x); bad images are named errors."""
    from dualexpo.stereo.fusion import flow_between

    rng = np.random.default_rng(4)
    l1 = rng.integers(20, 200, (48, 96, 3), dtype=np.uint8)
    r1 = np.roll(l1, -3, axis=1)
    l2, r2 = np.roll(l1, 2, axis=1) // 2, np.roll(r1, 2, axis=1) // 2
    off = DualExposureStereo.from_pretrained(precision="float32")
    fu = off.fusion
    dis = off.flows(l1, r1, l2, r2, ev1=0.0, ev2=-1.0)
    for f, (a, b) in zip(dis, ((l1, l2), (r1, r2))):
        np.testing.assert_array_equal(f, flow_between(a, b, 0.0, -1.0, fu.flow_preset, fu.flow_check, upsample=4))
    with pytest.raises(DTypeError, match="left2"):
        off.flows(l1, r1, l2.astype(np.float32), r2)
    with pytest.raises(ShapeError, match="right2"):
        off.flows(l1, r1, l2, r2[:, :-1])


def test_paired_difference_resamples_whole_videos():
    """Video 0's images differ by 1 px (three images), video 1's by 3 (two): the mean over the five
    images is 9 / 5 = 1.8. Resampling two videos draws {0, 0} (mean 1), {1, 1} (3) or one of each
    (1.8) with probabilities 1/4, 1/4, 1/2, so the 95% interval is [1, 3]; a constant difference has
    no spread; the same seed gives the same interval."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.evaluation.paired import paired_difference

    res = paired_difference([1, 1, 1, 3, 3], [0, 0, 0, 1, 1], seed=3)
    assert res == {"mean": 1.8, "lo": 1.0, "hi": 3.0, "images": 5, "groups": 2}
    flat = paired_difference([0.25] * 6, [0, 0, 1, 1, 2, 2])
    assert flat["lo"] == flat["hi"] == flat["mean"] == 0.25
    spread = [0.1, -0.2, 0.05, 0.3, -0.1, 0.0, 0.2, -0.05]
    assert paired_difference(spread, range(8), seed=1) == paired_difference(spread, range(8), seed=1)
    with pytest.raises(InvalidValueError, match="groups"):
        paired_difference([1.0, 2.0], [0])
    with pytest.raises(InvalidValueError, match="diff"):
        paired_difference([], [])


def test_update_block_fine_tune_leaves_every_other_layer_as_loaded(tmp_path):
    """TrainConfig(trainable="update"), the supplement's fine-tune: after two dual steps from given
    weights the encoders, the context projections and the batch-norm statistics are exactly as
    loaded, and the update block has moved; with "all" the encoders move too."""
    from dualexpo.data import synthetic_video
    from dualexpo.stereo.train import train

    vid = synthetic_video(4, 3, (96, 32))
    torch.manual_seed(0)
    init = RAFTStereo(get_config("compact"))
    save_checkpoint(tmp_path / "init.pt", init, 0, TrainConfig())
    ref = {k: v.clone() for k, v in init.state_dict().items()}
    moved = {}
    for trainable in ("update", "all"):
        cfg = TrainConfig(steps=2, batch=1, crop=(32, 96), stage="dual", trainable=trainable, checkpoint_every=10)
        train([vid], tmp_path / trainable, get_config("compact"), cfg, init=str(tmp_path / "init.pt"), progress=False)
        net, _ = load_checkpoint(tmp_path / trainable / "final.pt")
        moved[trainable] = {k for k, v in net.state_dict().items() if not torch.equal(v, ref[k])}
    update = {k for k in moved["update"]}
    assert update and all(k.split(".")[0] in RAFTStereo.UPDATE_BLOCK for k in update), sorted(update)[:5]
    assert any(k.startswith("fnet.") for k in moved["all"]) and any(k.startswith("cnet.") for k in moved["all"])
    with pytest.raises(InvalidValueError, match="trainable"):
        TrainConfig(trainable="gru")


def test_bad_images_exposures_and_iterations_are_named_errors(shipped_model):
    """Issue 26 (items 8, 9, 21): a NaN, infinite or absurd exposure, one exposure without the other,
    tensors with NaN/inf, 0-255 floats, ints, the wrong layout, images too small for the flows, numpy
    mixed with tensors, and iters < 1 are each a named error, never a silent NaN or a torch/OpenCV crash."""
    model = shipped_model
    rng = np.random.default_rng(0)
    l1 = rng.integers(20, 200, (32, 48, 3), dtype=np.uint8)
    args = (l1, l1, l1, l1)
    for ev1, ev2, match in (
        (float("nan"), 0.0, "ev1"),
        (0.0, float("inf"), "ev2"),
        (0.0, 2000.0, "ev2"),
        (0.0, None, "ev1, ev2"),
        ("0", 1.0, "ev1"),
    ):
        with pytest.raises(InvalidValueError, match=match):
            model(*args, ev1=ev1, ev2=ev2)
    t = torch.rand(1, 3, 32, 48)
    nan = t.clone()
    nan[..., 2:12, 2:12] = float("nan")
    for bad, err, match in (
        (nan, InvalidValueError, "finite"),
        (t * 255, InvalidValueError, r"\[0, 1\]"),
        (t.to(torch.int32), DTypeError, "int32"),
        (t[:, :1], ShapeError, "3, H, W"),
        (t[0, 0], ShapeError, "3, H, W"),
        (t.permute(0, 2, 3, 1), ShapeError, "3, H, W"),
    ):
        with pytest.raises(err, match=match):
            model(bad, t)
    with pytest.raises(ShapeError, match="at least 16"):
        model(l1[:1, :1], l1[:1, :1])
    with pytest.raises(DTypeError, match="right1"):
        model(l1, t)
    with pytest.raises(InvalidValueError, match="iters"):
        model(l1, l1, iters=-1)
    assert np.isfinite(model(*args, ev1=0.0, ev2=1.0, iters=1)).all()


def test_depth_cli_refuses_outputs_it_cannot_write(tmp_path, capsys):
    """Issue 26 item 3 (and the --vis x.jpgx crash of item 6): a --vis or --out in a missing folder, or
    an image name OpenCV cannot write, is an error before the network runs, not a silent exit 0."""
    import cv2

    from dualexpo.cli import main

    img = np.random.default_rng(0).integers(20, 200, (32, 48, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "l.png"), img)
    base = [
        "depth",
        "--method",
        "network",
        "--left1",
        str(tmp_path / "l.png"),
        "--right1",
        str(tmp_path / "l.png"),
        "--precision",
        "float32",
    ]
    for extra, word in (
        (["--out", str(tmp_path / "d.pfm"), "--vis", str(tmp_path / "missing" / "v.png")], "vis"),
        (["--out", str(tmp_path / "missing" / "d.pfm")], "out"),
        (["--out", str(tmp_path / "d.pfm"), "--vis", str(tmp_path / "v.jpgx")], "vis"),
    ):
        assert main(base + extra) != 0
        assert f"{word}:" in capsys.readouterr().err
        assert not (tmp_path / "missing").exists() and not (tmp_path / "d.pfm").exists()
    assert main(base + ["--out", str(tmp_path / "d.pfm"), "--vis", str(tmp_path / "v.png")]) == 0
    assert (tmp_path / "d.pfm").exists() and (tmp_path / "v.png").exists()


def test_the_updates_start_from_a_given_disparity(shipped_model):
    """Issue 35 item 1: ``disp_init`` (RAFT-Stereo's flow_init) starts the GRU from a disparity, e.g.
    SGM's: 0 everywhere gives the default result bit for bit; another start gives another result,
    closer to it after one iteration; a map of the wrong shape is a named error."""
    rng = np.random.default_rng(3)
    left = rng.integers(0, 255, (48, 80, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    m = shipped_model
    zero = np.zeros((48, 80), np.float32)
    np.testing.assert_array_equal(m(left, right, iters=1, disp_init=zero), m(left, right, iters=1))
    far = np.full((48, 80), 30.0, np.float32)
    d_far = m(left, right, iters=1, disp_init=far)
    assert np.abs(d_far - 30.0).mean() < np.abs(m(left, right, iters=1) - 30.0).mean()
    with pytest.raises(InvalidValueError, match="disp_init"):
        m(left, right, disp_init=zero[:-1])
