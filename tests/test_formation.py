import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualexpo import formation
from dualexpo.errors import DTypeError, InvalidValueError, ShapeError
from dualexpo.formation import CameraModel, capture, capture_stereo, standard_normal


def test_split_is_the_papers_rule():
    cam = CameraModel()
    s = cam.split(0.0)
    assert (s.exposure_s, s.shutter_s, s.gain, s.clamped) == (5e-3, 5e-3, 1.0, False)
    s = cam.split(3.0)  # 40 ms > t_max: g = e / t_max = 1.2, t = t_max
    assert (
        s.gain == pytest.approx(1.2)
        and s.shutter_s == pytest.approx(1 / 30)
        and s.gain_db == pytest.approx(20 * math.log10(1.2))
    )
    lo, hi = cam.ev_bounds()
    assert lo < -8 and hi > 8
    assert cam.split(hi + 3).clamped and cam.split(hi + 3).exposure_ev == pytest.approx(hi)


def test_noiseless_levels_by_hand():
    rad = np.array([[0.4, 1.0, 9.0, 0.0]], np.float32)
    assert capture(rad, 0.0, noiseless=True).tolist() == [[20, 51, 255, 0]]  # 800 e- * 255/1e4 = 20.4
    assert capture(rad, 1.0, noiseless=True).tolist() == [[41, 102, 255, 0]]
    assert capture(rad, 0.0, CameraModel(bits=12), noiseless=True).dtype == np.uint16
    assert capture(rad, 0.0, CameraModel(bits=12), noiseless=True).tolist() == [
        [328, 819, 4095, 0]
    ]  # 800*4095/1e4=327.6


def test_paper_recipe_by_hand():
    rad = np.array([[0.0, 1.0, 4.5, 8.0]], np.float32)
    lo, hi = 8 / 9, 64 / 9  # max 8: mid 4, interval 4 * 7 / 9
    want = [round((min(max(p, lo), hi) - lo) / (hi - lo) * 255) for p in [0.0, 1.0, 4.5, 8.0]]
    assert capture(rad, 0.0, CameraModel.paper(), noiseless=True).tolist() == [want]


def test_paper_unity_gain_keeps_the_gain_at_one():
    assert CameraModel.paper().split(10.0).gain == pytest.approx(2**10 / 5.0)  # t_max = 5 s
    s = CameraModel.paper(unity_gain=True).split(10.0)
    assert s.gain == 1.0 and s.shutter_s == pytest.approx(2**10)


def test_base_ev_puts_the_median_at_18_percent_in_both_recipes():
    from dualexpo.scenes import base_ev

    rad = np.array([[0.5, 1.0, 1.0, 9.0]], np.float32)  # median luminance 1.0, max 9
    # Physical: 0.18 x 1e4 e- / (2000 e- per unit x 1.0) = 0.9 = 2^EV.
    assert base_ev(rad, CameraModel()) == pytest.approx(math.log2(0.9))
    assert capture(rad, base_ev(rad, CameraModel()), noiseless=True)[0, 1] == round(0.18 * 255)
    # Paper recipe: window [9/9, 72/9] = [1, 8]; 18% of it is 1 + 0.18 x 7 = 2.26 = 2^EV x 1.0 (a black
    # pixel in view, so that the min-max normalisation spans the window).
    rad = np.array([[0.0, 0.5, 1.0, 1.0, 1.0, 9.0]], np.float32)
    cam = CameraModel.paper()
    assert base_ev(rad, cam) == pytest.approx(math.log2(2.26))
    assert capture(rad, base_ev(rad, cam), cam, noiseless=True)[0, 2] == round(0.18 * 255)


def test_expand_illumination_moves_regions_apart_and_keeps_texture():
    from dualexpo.scenes import expand_illumination, luminance, scale_contrast

    # Two regions 4 stops apart (left at the median 1.0, right at 16), each with a +-0.25-stop
    # checker texture of 2 px cells.
    h, w = 64, 128
    yy, xx = np.mgrid[0:h, 0:w]
    tex = np.where(((yy // 2) + (xx // 2)) % 2 == 0, 0.25, -0.25)
    ly = np.where(xx < w // 2, 0.0, 4.0) + tex
    rad = np.repeat(np.exp2(ly)[..., None], 3, axis=2).astype(np.float32)
    rad *= np.array([1.0, 0.8, 0.6], np.float32) / luminance(np.ones((1, 1, 3), np.float32) * [1.0, 0.8, 0.6])[0, 0]
    np.testing.assert_allclose(expand_illumination(rad, 1.0, 1.0), rad, rtol=1e-6)
    out = np.log2(luminance(expand_illumination(rad, 2.0, 1.0)))
    left, right = out[8:-8, 8 : w // 2 - 8], out[8:-8, w // 2 + 8 : -8]
    # The regions' means: 0 -> 0 and 4 -> 8 stops; the texture keeps its +-0.25 stops (power scaling
    # would double both).
    assert abs(left.mean()) < 0.02 and abs(right.mean() - 8.0) < 0.02
    assert abs(right.std() - 0.25) < 0.02 and abs(left.std() - 0.25) < 0.02
    powered = np.log2(luminance(scale_contrast(rad, 2.0, 1.0)))[8:-8, w // 2 + 8 : -8]
    assert abs(powered.std() - 0.5) < 0.02
    # Colours kept: the channel ratios are the input's.
    e = expand_illumination(rad, 2.0, 1.0)
    np.testing.assert_allclose(e[..., 1] / e[..., 0], 0.8, rtol=1e-5)
    with pytest.raises(InvalidValueError, match="k"):
        expand_illumination(rad, 0.0, 1.0)
    with pytest.raises(InvalidValueError, match="median"):
        expand_illumination(rad, 2.0, float("nan"))
    bad = rad.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(InvalidValueError, match="radiance"):
        expand_illumination(bad, 2.0, 1.0)
    with pytest.raises(ShapeError, match="radiance"):
        expand_illumination(rad[..., :2], 2.0, 1.0)


def test_mean_and_variance_follow_the_model():
    cam = CameraModel()
    scale = 255 / 1e4
    img = capture(np.full((800, 800), 0.1, np.float32), 5.0, cam, seed=9).astype(np.float64)
    g, s = 4.8, 0.1 * 2000 * (1 / 30) / 5e-3  # EV 5: e = 160 ms, g = e / t_max
    assert img.mean() == pytest.approx(g * s * scale, abs=0.02)  # mean = g Phi t (in levels)
    var = (g * g * (3.0**2 + s) + 2.0**2) * scale**2 + 1 / 12
    assert img.var() == pytest.approx(var, rel=0.03)
    assert np.array_equal(img, np.round(img))


def test_saturation_clips_and_levels_stay_in_range(rng):
    rad = rng.uniform(0, 20, (64, 64, 3)).astype(np.float32)
    img = capture(rad, 2.0, seed=1)
    assert img.dtype == np.uint8 and img.shape == rad.shape
    assert (img[rad > 10] == 255).all()


def test_seeds_reproduce_and_streams_differ():
    rad = np.full((60, 70, 3), 0.8, np.float32)
    a, b = capture(rad, 0.0, seed=5), capture(rad, 0.0, seed=5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, capture(rad, 0.0, seed=6))
    assert not np.array_equal(a, capture(rad, 0.0, seed=5, view=1))
    l, r = capture_stereo(rad, rad, 0.0, seed=5)
    assert np.array_equal(l, a) and np.array_equal(r, capture(rad, 0.0, seed=5, view=1))
    # The seeded noise is exactly the standard normals `standard_normal` returns.
    z = standard_normal(rad.shape, seed=5)
    assert z.dtype == np.float32 and abs(z.mean()) < 0.02 and z.std() == pytest.approx(1, abs=0.02)
    assert np.array_equal(capture(rad, 0.0, noise=z), a)


def test_non_contiguous_radiance_is_read_by_strides(rng):
    rad = rng.uniform(0, 3, (50, 80, 3)).astype(np.float32)
    view = rad[:, ::2]
    assert np.array_equal(capture(view, 0.0, seed=2), capture(np.ascontiguousarray(view), 0.0, seed=2))


@pytest.mark.parametrize(
    "bad, exc, match",
    [
        (np.ones((4, 4), np.float64), DTypeError, "radiance: expected a numpy float32"),
        (np.ones((4, 4, 4), np.float32), ShapeError, "radiance"),
        (np.ones((4,), np.float32), ShapeError, "radiance"),
        (np.ones((0, 4), np.float32), ShapeError, "non-empty"),
        (
            np.array([[1.0, np.nan]], np.float32),
            InvalidValueError,
            "radiance: expected finite radiance >= 0, got NaN at flat index 1",
        ),
        (np.array([[1.0, -2.0]], np.float32), InvalidValueError, "radiance"),
        (np.array([[np.inf, 1.0]], np.float32), InvalidValueError, "radiance"),
    ],
)
def test_bad_radiance_raises_named_errors(bad, exc, match):
    with pytest.raises(exc, match=match):
        capture(bad, 0.0)
    with pytest.raises(exc):
        capture(bad, 0.0, CameraModel.paper())


def test_bad_exposures_cameras_and_pairs():
    rad = np.ones((4, 4), np.float32)
    for ev in (math.nan, math.inf):
        with pytest.raises(InvalidValueError, match="exposure_ev"):
            capture(rad, ev)
    with pytest.raises(InvalidValueError, match="camera.shutter_max_s"):
        CameraModel(shutter_max_s=0.0)
    with pytest.raises(InvalidValueError, match="camera.bits"):
        CameraModel(bits=20)
    with pytest.raises(InvalidValueError, match="camera.recipe"):
        CameraModel(recipe="film")
    with pytest.raises(DTypeError, match="camera"):
        capture(rad, 0.0, camera="physical")
    with pytest.raises(ShapeError, match="right"):
        capture_stereo(rad, np.ones((4, 5), np.float32), 0.0)
    with pytest.raises(ShapeError, match="noise_radiance"):
        capture(rad, 0.0, noise=np.zeros((4, 5), np.float32))
    with pytest.raises(DTypeError, match="noise_radiance"):
        capture(rad, 0.0, noise=np.zeros((4, 4), np.float64))


CAM12 = CameraModel(bits=12, black_level=64.0)


def _noiseless_by_hand(cam, phi, ev):
    """Eq. 1 of the physical recipe in float64: black + clip(g a phi, 0, full well) (K - black) / full
    well, rounded half to even."""
    sp = cam.split(ev)
    x = min(max(sp.gain * cam.electrons_per_unit * sp.shutter_s / cam.exposure_ref_s * phi, 0.0), cam.full_well_e)
    return np.round(cam.black_level + x * (cam.max_level - cam.black_level) / cam.full_well_e)


@settings(max_examples=60, deadline=None)
@given(st.floats(-12, 12), st.floats(0, 50), st.integers(0, 2**63), st.sampled_from(["8bit", "12bit"]))
def test_any_exposure_gives_the_levels_of_eq1(ev, phi, seed, bits):
    """Noiseless: the level computed by hand (float32 may land one level apart on a rounding
    boundary). Noisy: within 8 sigma of it per pixel (sigma from the model's variance), and in the
    camera's range (a 12-bit camera's uint16 levels at most 4095)."""
    cam = CameraModel() if bits == "8bit" else CAM12
    rad = np.full((8, 8), phi, np.float32)
    want = _noiseless_by_hand(cam, float(np.float32(phi)), ev)
    quiet = capture(rad, ev, cam, noiseless=True).astype(np.int64)
    assert np.abs(quiet - want).max() <= 1, (quiet[0, 0], want)
    noisy = capture(rad, ev, cam, seed=seed).astype(np.int64)
    sp = cam.split(ev)
    s = cam.electrons_per_unit * sp.shutter_s / cam.exposure_ref_s * float(np.float32(phi))
    sd_e = math.sqrt(sp.gain**2 * (cam.sigma_pre**2 + s) + cam.sigma_post**2)
    sd = sd_e * (cam.max_level - cam.black_level) / cam.full_well_e
    assert noisy.min() >= 0 and noisy.max() <= cam.max_level
    assert np.abs(noisy - want).max() <= 8 * sd + 1, (noisy.min(), noisy.max(), want, sd)


import torch


@pytest.mark.parametrize(
    "camera",
    [CameraModel(), CameraModel(bits=12, black_level=16.0), CameraModel.paper()],
    ids=["physical", "physical-12bit", "paper"],
)
@pytest.mark.parametrize("ev", [-2.0, 0.0, 4.5])
def test_torch_mirror_matches_rust_given_the_same_noise(camera, ev, rng):
    rad = (rng.uniform(0, 1, (64, 96, 3)) ** 4 * 12).astype(np.float32)
    z = standard_normal(rad.shape, seed=3)
    ref = capture(rad, ev, camera, seed=3).astype(np.int64)
    out = formation.capture_torch(torch.from_numpy(rad), ev, camera, noise=torch.from_numpy(z))
    lev = torch.round(out * camera.max_level).numpy().astype(np.int64)
    # float32 in both; only a value on a rounding boundary may land one level apart.
    diff = np.abs(lev - ref)
    assert diff.max() <= 1 and (diff == 0).mean() > 0.999, (diff.max(), (diff == 0).mean())


def test_torch_mirror_is_differentiable_straight_through():
    cam = CameraModel()
    rad = torch.full((2, 3, 8, 8), 0.5, dtype=torch.float64, requires_grad=True)
    ev = torch.tensor([0.0, 1.0], dtype=torch.float64).view(2, 1, 1, 1).requires_grad_(True)
    out = formation.capture_torch(rad, ev, cam, noiseless=True)
    out.sum().backward()
    # Unclipped: level = Phi * 2000 * 2^EV * K / 1e4 (gain 1), rounding passes the gradient through.
    scale = 2000 * 255 / 1e4 / 255
    assert torch.allclose(rad.grad[0], torch.full_like(rad.grad[0], scale))
    assert torch.allclose(rad.grad[1], torch.full_like(rad.grad[1], 2 * scale))
    assert ev.grad[1, 0, 0, 0].item() == pytest.approx(3 * 64 * 0.5 * 2 * scale * math.log(2))
    # Levels are on the K grid in the forward pass.
    assert torch.allclose(out * 255, torch.round(out * 255))
    # Saturated pixels carry no gradient.
    hot = torch.full((4, 4), 100.0, requires_grad=True)
    formation.capture_torch(hot, 0.0, cam, noiseless=True).sum().backward()
    assert hot.grad.abs().max() == 0


def test_import_needs_no_torch():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import dualexpo, numpy as np\n"
        "from dualexpo import adec, control, formation\n"
        "img = formation.capture(np.ones((8, 8), np.float32), 0.0)\n"
        "print(adec.step(0.0, 0.0, img, img).branch)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("diverge", "hold", "skewness")


def test_capture_torch_refuses_what_capture_refuses():
    """Issue 26 item 12: negative or non-finite radiance is a named error in the torch mirror too."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.formation import capture_torch

    for bad in (-0.5, float("nan"), float("inf")):
        rad = torch.full((4, 4), 0.2)
        rad[1, 1] = bad
        with pytest.raises(InvalidValueError, match="radiance"):
            capture_torch(rad, 0.0)
    with pytest.raises(InvalidValueError, match="radiance"):
        capture(np.full((4, 4), -0.5, np.float32), 0.0)


@pytest.mark.parametrize("camera", [CameraModel(), CameraModel.paper()], ids=["physical", "paper"])
@pytest.mark.parametrize("phi, ev", [(3e38, 0.0), (1e35, 8.0), (3.4e38, 12.0)])
def test_radiance_beyond_the_float32_signal_saturates(camera, phi, ev):
    """Issue 26 item 11: a finite radiance whose signal overflows float32 is a saturated pixel, with
    noise as without (the noisy signal is inf - inf there, which must clip to the top, not to 0)."""
    rad = np.full((32, 32), phi, np.float32)
    rad[0, 0] = 0.0  # the paper recipe's min-max needs a span
    k = camera.max_level
    noisy = capture(rad, ev, camera, seed=5)
    quiet = capture(rad, ev, camera, noiseless=True)
    assert (quiet.ravel()[1:] == k).all()
    assert (noisy.ravel()[1:] == k).all(), np.unique(noisy)
    out = formation.capture_torch(torch.from_numpy(rad), ev, camera, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(out).all() and (out.flatten()[1:] == 1.0).all()


def test_non_finite_noise_and_out_of_range_camera_constants_are_named_errors():
    """Issue 26 item 11: NaN or infinite given noise, and a full well of 1e39 e- (inf in the float32
    capture), are named errors, not a black or white image."""
    rad = np.full((4, 4), 0.5, np.float32)
    for bad in (math.nan, math.inf, -math.inf):
        z = np.zeros((4, 4), np.float32)
        z[2, 1] = bad
        with pytest.raises(InvalidValueError, match="noise.*finite"):
            capture(rad, 0.0, noise=z)
        with pytest.raises(InvalidValueError, match="noise.*finite"):
            formation.capture_torch(torch.from_numpy(rad), 0.0, noise=torch.from_numpy(z))
    for field, value in (
        ("full_well_e", 1e39),
        ("full_well_e", 1e-30),
        ("electrons_per_unit", 1e39),
        ("sigma_pre", 1e30),
        ("sigma_post", math.inf),
    ):
        with pytest.raises(InvalidValueError, match=f"camera.{field}"):
            CameraModel(**{field: value})
    # The limits leave real cameras alone: a 1e6 e- full well with 1e3 e- of read noise captures.
    img = capture(rad, 0.0, CameraModel(full_well_e=1e6, sigma_pre=1e3), seed=1)
    assert img.dtype == np.uint8 and 0 < img.mean() < 255
