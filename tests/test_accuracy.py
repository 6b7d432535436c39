"""Accuracy bounds of the shipped weights (issue 26 item 25), so that a broken backbone or fusion fails
CI: on fixed renders, on one real Middlebury scene as stored, and on the same scene captured dark
with a well-exposed second frame, where the dual exposure must win back what the dark one loses.

The bounds are the shipped weights' values measured on this version (2 cores of an Intel Xeon @ 2.00
GHz, float32) with a margin of about 10 % for other CPUs' rounding; every capture is seeded."""

import numpy as np
import pytest

from dualexpo.data import synthetic_video
from dualexpo.data.middlebury import _linear, load_scene, scene_names
from dualexpo.evaluation.metrics import image_values
from dualexpo.formation import CameraModel, capture_stereo
from dualexpo.scenes import base_ev
from dualexpo.stereo import DualExposureStereo

CAM = CameraModel()


@pytest.fixture(scope="module")
def model():
    return DualExposureStereo.from_pretrained("compact", precision="float32")


def _scores(d, gt, valid):
    v = image_values(d, gt, valid)
    return v["epe_px"], v["bad2"]


def test_fixed_renders_single_and_dual(model):
    """Three driving renders, 320x96, frame 1 at -1 EV and frame 2 at +1.5 EV from the 18 % exposure.
    Measured: single EPE 0.370 / 0.921 / 0.417 px (mean 0.569), bad-2 1.2 / 9.0 / 2.8 %; dual
    0.346 / 0.888 / 0.412 px (mean 0.549)."""
    single, dual, bad2 = [], [], []
    for seed in (0, 1, 2):
        video = synthetic_video(seed, 2, (320, 96))
        f1, f2 = video[0], video[1]
        b = base_ev(f1.radiance_left, CAM)
        gt = f1.disparity_left
        valid = np.isfinite(gt) & ~f1.occlusion_left  # the evaluation's pixels: seen by the right view
        l1, r1 = capture_stereo(f1.radiance_left, f1.radiance_right, b - 1.0, CAM, seed=1)
        l2, r2 = capture_stereo(f2.radiance_left, f2.radiance_right, b + 1.5, CAM, seed=2)
        e, b2 = _scores(model(l1, r1), gt, valid)
        single.append(e)
        bad2.append(b2)
        dual.append(_scores(model(l1, r1, l2, r2, ev1=b - 1.0, ev2=b + 1.5), gt, valid)[0])
    assert np.mean(single) < 0.63 and np.mean(bad2) < 5.0, (single, bad2)
    assert np.mean(dual) < 0.61 and max(dual) < 1.0, dual
    # Guards against a model that ignores frame 2 (issue 36): the bounds above admit dual = single, so
    # the second exposure must lower the error on every render and by 0.01 px on the mean (measured
    # 0.020; a fusion that drops frame 2 gives exactly the single-pair numbers).
    assert all(d < s for d, s in zip(dual, single)), (single, dual)
    assert np.mean(single) - np.mean(dual) > 0.01, (single, dual)


def _baby2():
    if "Baby2" not in scene_names():
        pytest.skip("shared/data/middlebury2006_thirdsize/Baby2 is absent here")
    left, right, gt, _ = load_scene("Baby2")
    return left, right, gt, np.isfinite(gt)


def test_a_real_middlebury_scene_as_stored(model):
    """Baby2 (a test scene, never chosen on): measured EPE 1.829 px, bad-2 17.4 % (SGBM: 1.547 / 11.0)."""
    left, right, gt, valid = _baby2()
    epe, bad2 = _scores(model(left, right), gt, valid)
    assert epe < 2.05 and bad2 < 19.5, (epe, bad2)


def test_the_dual_exposure_wins_back_what_a_dark_frame_loses(model):
    """Baby2 linearised and captured 5 EV below its 18 % exposure (mean level 1.5 of 255) and at it.
    Measured EPE / bad-2: the dark frame alone 2.648 px / 34.8 %, the well exposed one alone 1.785 /
    17.7, both fused 1.996 / 22.8. The fusion must keep most of the second frame's gain: a fusion
    that drops frame 2, or weights it like frame 1's black pixels, fails."""
    left, right, gt, valid = _baby2()
    rl, rr = _linear(left), _linear(right)
    b = base_ev(rl, CAM)
    e1, e2 = b - 5.0, b
    l1, r1 = capture_stereo(rl, rr, e1, CAM, seed=1)
    l2, r2 = capture_stereo(rl, rr, e2, CAM, seed=2)
    dark = _scores(model(l1, r1), gt, valid)
    good = _scores(model(l2, r2), gt, valid)
    dual = _scores(model(l1, r1, l2, r2, ev1=e1, ev2=e2), gt, valid)
    assert dual[0] < 2.25 and dual[1] < 25.5, dual
    # At least 60 % of the gap between the dark frame and the well exposed one won back, both metrics.
    for k in (0, 1):
        assert (dark[k] - dual[k]) > 0.6 * (dark[k] - good[k]) > 0, (dark, good, dual)
