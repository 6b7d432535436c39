import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualexpo import adec
from dualexpo.adec import ADEC, Step
from dualexpo.errors import DTypeError, InvalidValueError
from dualexpo.formation import CameraModel, capture
from dualexpo.metrics import Metrics


def ramp(lo, hi, shape=(64, 64)):
    return np.linspace(lo, hi, shape[0] * shape[1]).round().astype(np.uint8).reshape(shape)


def test_step_on_a_full_ramp_diverges_from_equal_exposures():
    # Levels 0..255 once each (x4 rows): L = 13/256 (0..12), H = 14/256 (242..255): wide.
    img = np.tile(np.arange(256, dtype=np.uint8), (4, 1))
    s = adec.step(0.0, 0.0, img, img)
    assert isinstance(s, Step) and s.branch == "diverge"
    assert s.e1 == pytest.approx(-0.5 * 14 / 256) and s.e2 == pytest.approx(0.5 * 13 / 256)
    assert s.m1.L == pytest.approx(13 / 256) and s.m2.H == pytest.approx(14 / 256)
    assert s.gap == pytest.approx(0.5 * 27 / 256)


def test_each_branch_by_hand():
    m = lambda S, L, H: Metrics(S, L, H, 0.5, 100)
    s = adec.step_from_metrics(1.0, 0.0, m(0, 0.2, 0.1), m(0, 0.06, 0.3))
    assert (s.branch, s.e1, s.e2) == ("diverge", pytest.approx(1.1), pytest.approx(-0.15))
    s = adec.step_from_metrics(2.0, -0.6, m(0, 0.3, 0.3), m(0, 0.3, 0.3))
    assert (s.branch, s.e1, s.e2) == ("hold", 2.0, -0.6)
    s = adec.step_from_metrics(0.5, 0.5, m(0.4, 0.3, 0.01), m(-0.3, 0.01, 0.3))
    assert (s.branch, s.e1, s.e2) == ("skewness", pytest.approx(0.3), pytest.approx(0.65))
    # Paper constants are parameters.
    s = adec.step_from_metrics(0.5, 0.5, m(0.4, 0.0, 0.0), m(0.4, 0.0, 0.0), alpha=0.1)
    assert s.e1 == pytest.approx(0.46)
    s = adec.step_from_metrics(2.0, 0.0, m(0, 0.3, 0.3), m(0, 0.3, 0.3), gap=1.5)
    assert s.branch == "hold"
    s = adec.step_from_metrics(0.0, 0.0, m(0, 0.08, 0.08), m(0, 0.0, 0.0), tau_h=0.1)
    assert s.branch == "skewness"
    s = adec.step_from_metrics(9.9, 9.9, m(-1.0, 0, 0), m(-1.0, 0, 0), ev_max=10.0)
    assert (s.e1, s.e2) == (10.0, 10.0)


def test_step_errors_name_the_argument():
    img = ramp(0, 255)
    with pytest.raises(InvalidValueError, match="e1"):
        adec.step(math.nan, 0.0, img, img)
    with pytest.raises(InvalidValueError, match="e2"):
        adec.step(0.0, math.inf, img, img)
    with pytest.raises(DTypeError, match="img2"):
        adec.step(0.0, 0.0, img, img.astype(np.float32))
    with pytest.raises(InvalidValueError, match="alpha"):
        adec.step(0.0, 0.0, img, img, alpha=-0.5)
    with pytest.raises(InvalidValueError, match="ev_min"):
        adec.step(0.0, 0.0, img, img, ev_min=3.0, ev_max=-3.0)
    with pytest.raises(TypeError, match="unexpected parameter"):
        adec.step(0.0, 0.0, img, img, alfa=0.5)
    with pytest.raises(InvalidValueError, match="m1.L"):
        adec.step_from_metrics(0.0, 0.0, (0.0, 2.0, 0.0), (0.0, 0.0, 0.0))


def test_stateful_controller_steps_once_per_pair():
    imgs = [ramp(0, 255), ramp(0, 190), ramp(40, 255), ramp(0, 255), ramp(10, 200), ramp(0, 230)]
    ctl = ADEC(e1=0.0, e2=0.0)
    pair = []
    for f, img in enumerate(imgs):
        ev = ctl.exposure_for_next_frame()
        assert ev == ctl.exposures[f % 2]
        u = ctl.update(img)
        assert (u.frame, u.exposure_ev) == (f, ev)
        pair.append((ev, img))
        if f % 2 == 0:
            assert u.step is None and u.branch is None
            assert u.next_exposure_ev == ctl.exposures[1]
            continue
        want = adec.step(pair[0][0], pair[1][0], pair[0][1], pair[1][1])
        assert (u.step.e1, u.step.e2, u.step.branch) == (want.e1, want.e2, want.branch)
        assert (u.step.m1, u.step.m2) == (want.m1, want.m2)
        assert u.branch == want.branch
        assert ctl.exposures == (want.e1, want.e2)
        assert u.next_exposure_ev == want.e1
        pair = []


metric = st.tuples(st.floats(-1, 1), st.floats(0, 1), st.floats(0, 1))


@settings(max_examples=300, deadline=None)
@given(st.floats(-40, 40), st.floats(-40, 40), metric, metric, st.floats(0, 2), st.floats(0, 5))
def test_exposures_are_always_finite_and_in_bounds(e1, e2, m1, m2, alpha, gap):
    s = adec.step_from_metrics(e1, e2, m1, m2, alpha=alpha, gap=gap, ev_min=-8.0, ev_max=8.0)
    assert math.isfinite(s.e1) and math.isfinite(s.e2)
    assert -8.0 <= s.e1 <= 8.0 and -8.0 <= s.e2 <= 8.0


@settings(max_examples=300, deadline=None)
@given(st.floats(-7, 7), st.floats(-7, 7), metric, metric)
def test_diverge_starts_within_the_gap_and_widens_by_at_most_two_alpha(e1, e2, m1, m2):
    s = adec.step_from_metrics(e1, e2, m1, m2)
    before, after = abs(e1 - e2), abs(s.e1 - s.e2)
    if s.branch == "diverge":
        assert before <= 2.5
        assert before - 1e-12 <= after <= before + 2 * 0.5 + 1e-12
    elif s.branch == "hold":
        assert before > 2.5 and (s.e1, s.e2) == (e1, e2)


def closed_loop(radiance, ctl, frames, camera=None, seed=0):
    cam = camera or CameraModel()
    out = []
    for f in range(frames):
        img = capture(radiance, ctl.exposure_for_next_frame(), cam, seed=seed + f)
        out.append(ctl.update(img))
    return out


def texture(lo, hi, shape=(96, 96), seed=0):
    r = np.random.default_rng(seed)
    smooth = r.random((shape[0] // 8, shape[1] // 8))
    t = np.kron(smooth, np.ones((8, 8)))
    return (lo * (hi / lo) ** t).astype(np.float32)


@pytest.mark.parametrize("start", [(-3.0, -3.0), (2.5, 2.5), (-2.0, 1.0)])
def test_static_low_dr_scene_converges_to_equal_exposures(start):
    # 1.6 stops of texture: well inside the 8-bit camera's range.
    rad = texture(0.5, 1.5)
    log = closed_loop(rad, ADEC(*start), 120)
    e1, e2 = log[-1].step.e1, log[-1].step.e2
    assert abs(e1 - e2) < 0.05, (e1, e2)
    assert all(abs(u.metrics.S) < 0.05 for u in log[-4:]), [u.metrics.S for u in log[-4:]]
    assert all(u.branch == "skewness" for u in log[-20:] if u.step)
    assert sum(u.step is not None for u in log) == 60


def test_wide_dr_scene_diverges_up_to_the_gap_and_holds():
    # 16 stops, log-uniform: clipped at both ends at any single exposure.
    rad = texture(0.9 / 2**8, 0.9 * 2**8)
    log = closed_loop(rad, ADEC(0.0, 0.0), 200)
    gaps = [abs(u.step.e1 - u.step.e2) for u in log if u.step]
    assert max(gaps) <= 2.5 + 2 * 0.5
    assert gaps[-1] > 2.5
    assert log[-1].branch == "hold"
    branches = [u.branch for u in log if u.step]
    assert branches[0] == "diverge"
    first_hold = branches.index("hold")
    assert gaps[first_hold - 1] > 2.5
    # Gap never narrows while the scene stays wide.
    assert all(b >= a - 1e-12 for a, b in zip(gaps, gaps[1:]))


def test_exposure_ev_override_is_what_the_step_uses():
    ctl = ADEC(0.0, 0.0)
    img = np.tile(np.arange(256, dtype=np.uint8), (4, 1))  # L = 13/256, H = 14/256: wide
    ctl.update(img, exposure_ev=-1.0)
    u = ctl.update(img, exposure_ev=1.0)  # completes the pair
    assert u.step.branch == "diverge"
    assert u.step.e1 == pytest.approx(-1.0 - 0.5 * 14 / 256)  # e1 < e2: e1 - alpha H1
    assert u.step.e2 == pytest.approx(1.0 + 0.5 * 13 / 256)  # e2 + alpha L2
    with pytest.raises(InvalidValueError, match="exposure_ev"):
        ctl.update(img, exposure_ev=math.nan)


def test_linear_domain_is_the_papers_literal_form():
    """domain="linear": Algorithm 1 on e = 2^EV. e = 2 and 1, both frames clipped at both ends:
    e1' = 2 + 0.5 x 0.2 = 2.1, e2' = 1 - 0.5 x 0.3 = 0.85 (returned in EV); the default (EV) steps
    the stops themselves; the controller takes the same switch; anything else is a named error."""
    import math

    from dualexpo import adec
    from dualexpo.errors import InvalidValueError

    lin = adec.step_from_metrics(1.0, 0.0, (0.0, 0.2, 0.1), (0.0, 0.06, 0.3), domain="linear")
    assert lin.branch == "diverge"
    assert 2**lin.e1 == pytest.approx(2.1, abs=1e-12) and 2**lin.e2 == pytest.approx(0.85, abs=1e-12)
    ev = adec.step_from_metrics(1.0, 0.0, (0.0, 0.2, 0.1), (0.0, 0.06, 0.3))
    assert (ev.e1, ev.e2) == pytest.approx((1.1, -0.15))
    ctl = adec.ADEC(e1=1.0, e2=0.0, domain="linear")
    dark_and_bright = np.zeros((8, 8), np.uint8)
    dark_and_bright[:, 4:] = 255
    ctl.update(dark_and_bright)
    upd = ctl.update(dark_and_bright)  # a pair: L = H = 0.5 in both frames
    assert upd.branch == "diverge" and math.isclose(2**upd.step.e1, 2.25) and math.isclose(2**upd.step.e2, 0.75)
    with pytest.raises(InvalidValueError, match="domain"):
        adec.ADEC(domain="log")


def test_the_paper_constants_come_from_one_place():
    """The core's constants (dualexpo_core::paper) are the paper's, and every default reads them."""
    import inspect

    from dualexpo import _native, metrics

    assert _native.PAPER == {
        "alpha": 0.5,
        "tau_h": 0.05,
        "gap_ev": 2.5,
        "low_threshold": 0.05,
        "high_threshold": 0.95,
        "ev_min": -10.0,
        "ev_max": 10.0,
        "weight_alpha": 0.02,
        "weight_beta": 0.98,
    }
    sig = inspect.signature(metrics.metrics).parameters
    assert sig["low_threshold"].default == 0.05 and sig["high_threshold"].default == 0.95
    # The controller's defaults are the same: a step with them equals one with them spelt out.
    m = (0.0, 0.2, 0.3)
    assert adec.step_from_metrics(0.0, 0.0, m, m) == adec.step_from_metrics(
        0.0, 0.0, m, m, alpha=0.5, tau_h=0.05, gap=2.5
    )
