"""Dual-exposure SGM through its Python API: the weight map's one definition (core and torch forms
equal), known disparities of synthetic pairs, the second exposure's gain where the first clips, the
inputs it takes and the named errors it gives, the ablations, thread safety, and a fuzz of sizes,
ranges and values (every outcome a disparity of the input's size or a DualExpoError)."""

import json
import os
import threading

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualexpo import _native
from dualexpo.errors import DTypeError, DualExpoError, InvalidValueError, ShapeError
from dualexpo.stereo import DualExposureSGM, SGMConfig
from dualexpo.stereo.fusion import weight_map


def texture(h, w, seed=0):
    """A smooth random texture in [0, 1] (noise blurred over 3x3)."""
    import cv2

    rng = np.random.default_rng(seed)
    return cv2.blur(rng.random((h, w)).astype(np.float32), (3, 3))


def shifted_pair(h=64, w=160, d=7, seed=0):
    """A textured scene at disparity ``d`` everywhere: left(x) = right(x - d), both (H, W) in [0, 1]."""
    t = texture(h, w + d, seed)
    return t[:, :w], t[:, d : d + w]


def to8(x, gain=1.0):
    return np.clip(np.round(x * gain * 255), 0, 255).astype(np.uint8)


# --- the weight map: one definition ---------------------------------------------------------------


def test_the_weight_map_is_the_same_in_the_core_and_in_torch():
    """The core's W (used by SGM) and the torch form (used by the network) on every 8-bit level and
    on RGB means: equal to float32 rounding (1e-5: the ramps' slopes 1/alpha and 1/(1 - beta) = 50
    magnify the intensity's rounding). Fails if either's thresholds or formula drift."""
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    core = _native.sgm_weight_map(levels, 255, _native.PAPER["weight_alpha"], _native.PAPER["weight_beta"])
    t = weight_map(torch.from_numpy(levels.astype(np.float32) / 255.0)[None, None])[0, 0].numpy()
    np.testing.assert_allclose(core, t, atol=1e-5)
    rgb = np.random.default_rng(0).integers(0, 256, (8, 9, 3), dtype=np.uint8)
    core = _native.sgm_weight_map(rgb, 255, 0.02, 0.98)
    t = weight_map(torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1)[None])[0, 0].numpy()
    np.testing.assert_allclose(core, t, atol=1e-5)
    # The paper's values at hand-computed levels: 0 -> 0, 5/255 < 0.02 -> 5/255/0.02, 128 -> 1, 255 -> 0.
    assert core.dtype == np.float32
    w = _native.sgm_weight_map(np.array([[0, 5, 128, 255]], np.uint8), 255, 0.02, 0.98)[0]
    np.testing.assert_allclose(w, [0.0, 5 / 255 / 0.02, 1.0, 0.0], atol=1e-6)


def test_the_contrast_weights_follow_the_local_texture():
    """weights="contrast": the trapezoid times min(1, local std / contrast_levels): 0 on a flat patch,
    1 on a strongly textured one, between on a faint texture; matching works with them."""
    rng = np.random.default_rng(1)
    img = np.full((40, 90), 120, np.uint8)
    img[:, 30:60] = rng.integers(60, 180, (40, 30))  # strong texture
    img[:, 60:] = 120 + rng.integers(-2, 3, (40, 30))  # faint: std about 1.4 levels
    sgm = DualExposureSGM(weights="contrast", contrast_levels=8.0)
    c = sgm._contrast(img, 255)
    assert c[:, :20].max() == 0.0
    assert c[5:-5, 35:55].min() == pytest.approx(1.0)
    assert 0.05 < np.median(c[5:-5, 65:85]) < 0.4
    left, right, _, _ = two_planes(64, 200)
    d = sgm(to8(left), to8(right), to8(left / 2), to8(right / 2), ev1=0.0, ev2=-1.0)
    assert np.abs(d[:, 24:80] - 5).mean() < 0.5


def test_the_config_reads_its_defaults_from_the_core():
    c = SGMConfig()
    d = _native.SGM_DEFAULTS
    assert (c.max_disp, c.paths, c.p1, c.p2, c.p2_gradient, c.uniqueness, c.lr_max_diff, c.subpixel) == (
        d["max_disp"],
        d["paths"],
        d["p1"],
        d["p2"],
        d["p2_gradient"],
        d["uniqueness"],
        d["lr_max_diff"],
        d["subpixel"],
    )
    assert c.census == tuple(d["census"]) and c.blur == d["blur"]
    assert (c.alpha, c.beta) == (_native.PAPER["weight_alpha"], _native.PAPER["weight_beta"])


# --- known disparities ----------------------------------------------------------------------------


@pytest.mark.parametrize("d", [3, 12])
def test_a_shifted_pair_gives_its_disparity(d):
    left, right = shifted_pair(d=d)
    out = DualExposureSGM(max_disp=32)(to8(left), to8(right))
    assert out.shape == left.shape and out.dtype == np.float32
    inner = out[:, 40:-8]
    assert np.median(np.abs(inner - d)) < 0.25
    assert np.mean(np.abs(inner - d) < 1) > 0.95


def two_planes(h, w, d_bg=5, d_fg=12, seed=3):
    """A background plane at ``d_bg`` (left of the middle) and a foreground plane at ``d_fg`` (right
    of it, occluding): (left, right) in [0, 1] and the foreground masks of each view."""
    t = texture(h, w + d_fg, seed)
    xb = w // 2
    xr = np.arange(w)
    fg_right = xr >= xb - d_fg
    right = np.where(fg_right[None, :], t[:, np.minimum(xr + d_fg, w + d_fg - 1)], t[:, xr + d_bg])
    return t[:, :w], right, np.arange(w) >= xb, fg_right


def clipped_pair(h, w, seed=3, gain=8.0, margin=30):
    """``two_planes`` lit so that one exposure clips the foreground and ``margin`` px of background
    beside it (``gain`` x a texture of 0.2 .. 0.8: no structure left, not even the object's edge),
    and a 3 EV darker one does not: (l1, r1, l2, r2) uint8. The light falls on surface points: the
    right view's background is lit as the left's at x_r + 5."""
    left, right, fg_l, fg_r = two_planes(h, w, seed=seed)
    xb, x = w // 2, np.arange(w)
    gl = np.where(x >= xb - margin, gain, 0.9)[None, :].astype(np.float32)
    gr = np.where(fg_r | (x + 5 >= xb - margin), gain, 0.9)[None, :].astype(np.float32)
    return to8(left * gl), to8(right * gr), to8(left * gl / 8), to8(right * gr / 8)


def test_the_second_exposure_recovers_what_the_first_clips():
    """The foreground (12 px) is saturated in frame 1 and well exposed in frame 2, 3 EV darker; the
    background (5 px) is well exposed in frame 1 and dark in frame 2. One exposure loses the
    foreground (filled with the background's disparity); the dual-exposure fusion recovers it (its
    error there at most a quarter of the single's) and keeps the background. Fails if frame 2 is
    ignored or the weights favour the clipped frame."""
    h, w = 64, 200
    l1, r1, l2, r2 = clipped_pair(h, w)
    sgm = DualExposureSGM(max_disp=32, motion=False)
    single = sgm(l1, r1)
    dual = sgm(l1, r1, l2, r2, ev1=0.0, ev2=-3.0)
    fg = (slice(None), slice(w // 2 + 8, w - 4))
    bg = (slice(None), slice(24, w // 2 - 40))
    e_single, e_dual = np.abs(single[fg] - 12).mean(), np.abs(dual[fg] - 12).mean()
    assert e_single > 3.0, e_single  # the clipped foreground is lost to one exposure
    assert e_dual < e_single / 4, (e_dual, e_single)
    assert np.abs(dual[bg] - 5).mean() < 0.5  # and the background kept


def striped(h, w, seed=7, stripe=24, near=(12, 16)):
    """A background at 5 px left of the middle and, right of it, stripes ``stripe`` px wide
    alternating between the disparities ``near`` (depth edges): (left, right) in [0, 1] and the
    left view's disparity. The right view is the left's texture moved by the disparity, the nearer
    surface winning; its disoccluded pixels show the background's texture."""
    t = texture(h, w + 24, seed)
    x = np.arange(w)
    disp = np.where(x < w // 2, 5, np.where(((x - w // 2) // stripe) % 2 == 0, near[0], near[1]))
    right = t[:, x + 5].copy()
    best = np.full(w, -1)
    for xl in range(w):
        xr = xl - disp[xl]
        if 0 <= xr and disp[xl] > best[xr]:
            right[:, xr], best[xr] = t[:, xl], disp[xl]
    return t[:, :w], right, disp


def test_motion_compensation_brings_frame_2_back():
    """Frame 2 is frame 1's scene moved 3 px right and 2 px down, 3 EV darker; frame 1 clips the
    striped foreground (and its edges). With its flows (given, exact) the stripes are recovered;
    with the flow set to 0 (the ablation) frame 2's depth edges are 3 px off and the error grows.
    Fails if the warp goes the wrong way or is not applied."""
    h, w, m = 72, 240, 6
    left, right, disp = striped(h + m, w + m)
    x = np.arange(w + m)
    gain = np.where(x >= (w + m) // 2 - 30, 8.0, 0.9)[None, :].astype(np.float32)
    lit = lambda a, g: to8(a * g)  # noqa: E731
    l1, r1 = lit(left, gain)[2 : h + 2, 3 : w + 3], lit(right, np.roll(gain, -5, axis=1))[2 : h + 2, 3 : w + 3]
    l2, r2 = lit(left, gain / 8)[4 : h + 4, 6 : w + 6], lit(right, np.roll(gain, -5, axis=1) / 8)[4 : h + 4, 6 : w + 6]
    flow = np.zeros((h, w, 2), np.float32)
    flow[..., 0], flow[..., 1] = -3.0, -2.0  # frame 1's (x, y) is frame 2's (x - 3, y - 2)
    gt = disp[3 : w + 3][None, :]
    sgm = DualExposureSGM(max_disp=32)
    fg = (slice(8, -8), slice((w + m) // 2 + 4, w - 8))
    moved = sgm(l1, r1, l2, r2, ev1=0.0, ev2=-3.0, flows=(flow, flow))
    still = sgm.with_variant(motion=False)(l1, r1, l2, r2, ev1=0.0, ev2=-3.0)
    e_moved, e_still = (np.abs(x[fg] - np.broadcast_to(gt, x.shape)[fg]).mean() for x in (moved, still))
    assert e_moved < 0.3, e_moved
    assert e_still > 3 * e_moved, (e_still, e_moved)


def test_dis_flows_run_on_a_moving_pair():
    h, w, d = 96, 200, 8
    left, right = shifted_pair(h + 4, w + 6, d, seed=6)
    l1, r1 = to8(left)[2 : h + 2, 3 : w + 3], to8(right)[2 : h + 2, 3 : w + 3]
    l2, r2 = to8(left / 2)[4 : h + 4, 6 : w + 6], to8(right / 2)[4 : h + 4, 6 : w + 6]
    sgm = DualExposureSGM(max_disp=32)
    fl, fr = sgm.flows(l1, r1, l2, r2, ev1=0.0, ev2=-1.0)
    ok = np.isfinite(fl).all(axis=2)
    assert ok.mean() > 0.8
    np.testing.assert_allclose(np.median(fl[ok], axis=0), [-3.0, -2.0], atol=0.25)
    out = sgm(l1, r1, l2, r2, ev1=0.0, ev2=-1.0)
    assert np.median(np.abs(out[:, 40:-8] - d)) < 0.3


# --- inputs -----------------------------------------------------------------------------------------


def test_every_input_kind_gives_the_same_disparity():
    """uint8 gray, its uint16 copy (x 257), floats in [0, 1], RGB of three equal channels and torch
    tensors: the same census codes and weights, so the same disparities."""
    left, right = shifted_pair(d=5, seed=1)
    l8, r8 = to8(left), to8(right)
    sgm = DualExposureSGM(max_disp=24)
    base = sgm(l8, r8)
    np.testing.assert_array_equal(sgm(l8.astype(np.uint16) * 257, r8.astype(np.uint16) * 257), base)
    np.testing.assert_array_equal(sgm(l8 / 255.0, r8 / 255.0), base)
    rgb = lambda a: np.repeat(a[..., None], 3, axis=2)  # noqa: E731
    np.testing.assert_array_equal(sgm(rgb(l8), rgb(r8)), base)
    t = sgm(torch.from_numpy(rgb(l8)).permute(2, 0, 1), torch.from_numpy(rgb(r8)).permute(2, 0, 1))
    assert t.shape == (1, 1, *l8.shape)
    np.testing.assert_array_equal(t[0, 0].numpy(), base)
    # A 12-bit image in a uint16 container with bits=12: the same codes; the guide of P2 differs by
    # the scale's rounding (16 / 4095 is not 1 / 255) only.
    l12, r12 = (a.astype(np.uint16) * 16 for a in (l8, r8))
    assert np.abs(sgm(l12, r12, bits=12) - base).mean() < 0.01


@pytest.mark.parametrize(
    "call, err, words",
    [
        (lambda s, a: s(a.astype(np.int32), a), DTypeError, "left1"),
        (lambda s, a: s(a, a[:, :-1]), ShapeError, "right1"),
        (lambda s, a: s(a, np.repeat(a[..., None], 3, axis=2)), ShapeError, "right1"),
        (lambda s, a: s(a, a, a), InvalidValueError, "left2, right2"),
        (lambda s, a: s(a, a, a, a, ev1=0.0), InvalidValueError, "ev1, ev2"),
        (lambda s, a: s(a, a, a, a, ev1=0.0, ev2=float("nan")), InvalidValueError, "ev2"),
        (lambda s, a: s(a / 255.0 * np.nan, a / 255.0), InvalidValueError, "left1"),
        (lambda s, a: s(a / 255.0 * 2.0, a / 255.0), InvalidValueError, "left1"),
        (lambda s, a: s(a, a, bits=0), InvalidValueError, "bits"),
        (lambda s, a: s(a.astype(np.uint16) * 64, a.astype(np.uint16), bits=12), InvalidValueError, "bits=12"),
        (lambda s, a: s(a, a, a, a, flows=(np.zeros((2, 2, 2)),) * 2), ShapeError, "flows[0]"),
        (lambda s, a: s(a[:8, :8], a[:8, :8], a[:8, :8], a[:8, :8]), ShapeError, "motion=False"),
        (lambda s, a: s([[1]], a), DTypeError, "left1"),
    ],
)
def test_bad_input_is_a_named_error(call, err, words):
    a = to8(shifted_pair(d=4)[0])
    with pytest.raises(err, match=words.replace("[", r"\[").replace("(", r"\(")):
        call(DualExposureSGM(max_disp=16), a)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"max_disp": 0}, "max_disp"),
        ({"max_disp": 5000}, "max_disp"),
        ({"census": (8, 7)}, "census"),
        ({"census": (9, 9)}, "census"),
        ({"paths": 6}, "paths"),
        ({"p2": 300}, "p2"),
        ({"p1": 70}, "p1"),
        ({"p2_gradient": -1.0}, "p2_gradient"),
        ({"uniqueness": 101}, "uniqueness"),
        ({"lr_max_diff": -1}, "lr_max_diff"),
        ({"subpixel": "cubic"}, "subpixel"),
        ({"speckle_range": 0.0}, "speckle_range"),
        ({"median": 4}, "median"),
        ({"weights": "learned"}, "weights"),
        ({"alpha": 0.99}, "alpha, beta"),
        ({"weight_smooth": 4}, "weight_smooth"),
        ({"flow_preset": 7}, "flow_preset"),
        ({"motion": "yes"}, "motion"),
        ({"nonsense": 1}, "unknown settings"),
    ],
)
def test_bad_settings_are_named_errors(change, words):
    with pytest.raises(InvalidValueError, match=words):
        DualExposureSGM(**change)


def test_tiny_images_and_ranges_beyond_the_width_work():
    rng = np.random.default_rng(0)
    for h, w in [(1, 1), (1, 9), (5, 3), (3, 40)]:
        a = rng.integers(0, 256, (h, w), dtype=np.uint8)
        out = DualExposureSGM(max_disp=64)(a, a)
        assert out.shape == (h, w) and np.isfinite(out).all()
        out = DualExposureSGM(max_disp=64, motion=False)(a, a, a, a)
        assert out.shape == (h, w) and np.isfinite(out).all()
    # Constant and saturated frames: no texture anywhere, a finite answer all the same.
    for v in (0, 255):
        a = np.full((24, 48), v, np.uint8)
        out = DualExposureSGM(max_disp=16)(a, a, a, a, ev1=0.0, ev2=1.0)
        assert np.isfinite(out).all()


def test_match_reports_validity_and_confidence():
    left, right = shifted_pair(d=6, seed=2)
    r = DualExposureSGM(max_disp=24).match(to8(left), to8(right))
    assert r.valid.dtype == bool and r.valid.shape == left.shape
    assert r.valid[:, 40:].mean() > 0.9  # the texture matches
    # x < 6: the true match is outside the right image; what passes there is a wrong small winner
    # that the left-right check (tolerance 2) cannot tell from a right one: rare.
    assert r.valid[:, :5].mean() < 0.1
    assert ((r.confidence >= 0) & (r.confidence <= 1)).all()
    assert r.confidence[r.valid].mean() > r.confidence[~r.valid].mean()


def test_one_matcher_is_safe_from_many_threads():
    left, right = shifted_pair(d=5, seed=4)
    l8, r8 = to8(left), to8(right)
    sgm = DualExposureSGM(max_disp=24)
    want = sgm(l8, r8)
    outs, errors = [], []

    def work():
        try:
            outs.append(sgm(l8, r8))
        except Exception as e:  # collected, asserted below
            errors.append(e)

    ts = [threading.Thread(target=work) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors
    assert len(outs) == 4 and all(np.array_equal(o, want) for o in outs)


# --- fuzz ---------------------------------------------------------------------------------------------

FUZZ = settings(
    max_examples=int(os.environ.get("DUALEXPO_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)


@FUZZ
@given(
    h=st.integers(1, 24),
    w=st.integers(1, 90),
    max_disp=st.integers(1, 200),
    kind=st.sampled_from(["uint8", "uint16", "float", "float_bad", "constant", "saturated"]),
    rgb=st.booleans(),
    dual=st.booleans(),
    paths=st.sampled_from([4, 8, 16]),
    seed=st.integers(0, 2**16),
)
def test_sgm_survives_anything(h, w, max_disp, kind, rgb, dual, paths, seed):
    """A disparity of the input's size, finite, or a DualExpoError; never another exception or a
    crash across the FFI. At least the valid kinds must give a disparity."""
    rng = np.random.default_rng(seed)
    shape = (h, w, 3) if rgb else (h, w)
    if kind == "uint8":
        make = lambda: rng.integers(0, 256, shape, dtype=np.uint8)  # noqa: E731
    elif kind == "uint16":
        make = lambda: rng.integers(0, 65536, shape, dtype=np.uint16)  # noqa: E731
    elif kind == "float":
        make = lambda: rng.random(shape)  # noqa: E731
    elif kind == "float_bad":
        make = lambda: np.where(rng.random(shape) < 0.1, rng.choice([np.nan, np.inf, -1.0, 2.0]), rng.random(shape))  # noqa: E731
    else:
        v = 0 if kind == "constant" else 255
        make = lambda: np.full(shape, v, np.uint8)  # noqa: E731
    imgs = [make() for _ in range(4 if dual else 2)]
    sgm = DualExposureSGM(max_disp=max_disp, paths=paths, motion=False)
    try:
        out = sgm(*imgs, **({"ev1": 0.0, "ev2": 1.5} if dual else {}))
    except DualExpoError:
        assert kind == "float_bad", "a valid input was refused"
        return
    assert kind != "float_bad" or not any(np.isnan(i).any() or (i > 1).any() or (i < 0).any() for i in imgs)
    assert out.shape == (h, w) and out.dtype == np.float32 and np.isfinite(out).all()


def test_review_cases_are_named_errors_or_work():
    """The hostile review's cases (each failed before its fix): float or numpy settings, a huge speckle
    size, flows without frame 2, an empty tensor batch, a video item that is not a triple (named
    errors); big-endian images and numpy settings (work, and the config stays JSON)."""
    import json

    for change in ({"paths": 4.0}, {"median": 5.0}, {"speckle_size": 2**31}):
        with pytest.raises(InvalidValueError, match=list(change)[0]):
            DualExposureSGM(**change)
    a = to8(shifted_pair(d=4)[0])
    s = DualExposureSGM(max_disp=16)
    with pytest.raises(InvalidValueError, match="left2, right2"):
        s.flows(a, a, None, None)
    with pytest.raises(ShapeError, match="at least one"):
        s(torch.zeros(0, 3, 24, 40), torch.zeros(0, 3, 24, 40))
    with pytest.raises(InvalidValueError, match="frames"):
        list(s.video([(a, a)]))
    wide = a.astype(np.uint16) * 257
    np.testing.assert_array_equal(s(wide.astype(">u2"), wide.astype(">u2")), s(wide, wide))
    cfg = SGMConfig(max_disp=np.int64(16), paths=np.int64(4), speckle_range=np.float32(2.0))
    assert json.loads(json.dumps(cfg.as_dict()))["max_disp"] == 16 and type(cfg.paths) is int


def test_score_searches_sgm_over_the_ground_truths_range(tmp_path, capsys):
    """``dualexpo score --method sgm`` on a scene wider than SGM's default range (140 px > 128):
    searched over the ground truth's range as SGBM is, and the method named in the summary line."""
    import cv2

    from dualexpo.cli import main
    from dualexpo.data.io import write_pfm

    rng = np.random.default_rng(1)
    scene = tmp_path / "gt" / "wide"
    scene.mkdir(parents=True)
    left = cv2.blur(rng.integers(0, 256, (32, 300, 3), dtype=np.uint8), (3, 3))
    cv2.imwrite(str(scene / "im0.png"), left)
    cv2.imwrite(str(scene / "im1.png"), np.roll(left, -140, axis=1))
    gt = np.full((32, 300), 140.0, np.float32)
    gt[:, :160] = np.inf
    write_pfm(scene / "disp0GT.pfm", gt)
    out = tmp_path / "score"
    assert main(["score", "--gt", str(tmp_path / "gt"), "--method", "sgm", "--no-progress", "--out", str(out)]) == 0
    res = json.loads((out / "score.json").read_text())
    assert res["mean"]["model"]["epe_px"] < 1.0, res["mean"]
    assert "sgm (saved in" in capsys.readouterr().out
