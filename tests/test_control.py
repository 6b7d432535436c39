import math

import numpy as np
import pytest
from test_adec import closed_loop, texture

from dualexpo import control
from dualexpo.adec import Update
from dualexpo.errors import InvalidValueError
from dualexpo.formation import capture


@pytest.mark.parametrize("name", ["adec", "average", "gradient", "fixed_dual", "neural"])
def test_every_controller_has_the_same_shape(name):
    ctl = control.make(name)
    assert ctl.name == name and isinstance(ctl.dual, bool)
    img = capture(texture(0.3, 3.0), ctl.exposure_for_next_frame(), seed=1)
    u = ctl.update(img)
    assert isinstance(u, Update) and u.frame == 0 and math.isfinite(u.next_exposure_ev)
    assert 0.0 <= u.metrics.L <= 1.0 and -1.0 <= u.metrics.S <= 1.0
    assert math.isfinite(ctl.exposure_for_next_frame())


def test_make_rejects_unknown_names():
    with pytest.raises(InvalidValueError, match="name"):
        control.make("magic")


def test_average_ae_drives_the_mean_to_its_target():
    rad = texture(0.5, 1.5)
    for start in (-4.0, 3.0):
        log = closed_loop(rad, control.AverageAE(exposure_ev=start), 40)
        assert log[-1].metrics.mean == pytest.approx(0.5, abs=0.02), (start, log[-1].metrics)
    ctl = control.AverageAE(target=0.25, k=1.0)
    log = closed_loop(rad, ctl, 20)
    assert log[-1].metrics.mean == pytest.approx(0.25, abs=0.02)


def test_average_ae_step_by_hand():
    ctl = control.AverageAE(exposure_ev=1.0)
    u = ctl.update(np.full((8, 8), 51, np.uint8))  # mean 0.2
    assert u.next_exposure_ev == pytest.approx(1.0 + 0.5 * math.log2(0.5 / 0.2))
    assert u.branch == "average" and u.step is None


def test_gradient_ae_moves_towards_detail():
    rad = texture(0.5, 1.5)
    dark = control.GradientAE(exposure_ev=-4.0)
    log = closed_loop(rad, dark, 1)
    assert dark.last_gamma < 1.0 and log[-1].next_exposure_ev > -4.0
    bright = control.GradientAE(exposure_ev=3.0)
    log = closed_loop(rad, bright, 1)
    assert bright.last_gamma > 1.0 and log[-1].next_exposure_ev < 3.0
    # In closed loop it settles where the gradient information peaks, away from both clippings.
    log = closed_loop(rad, control.GradientAE(exposure_ev=-4.0), 80)
    assert abs(log[-1].next_exposure_ev - log[-2].next_exposure_ev) < 0.05
    assert log[-1].metrics.L < 0.05 and log[-1].metrics.H < 0.05


def test_fixed_dual_alternates():
    ctl = control.FixedDual(-1.0, 2.0)
    img = np.zeros((4, 4), np.uint8)
    assert [ctl.update(img).exposure_ev for _ in range(4)] == [-1.0, 2.0, -1.0, 2.0]


def test_bad_parameters_are_named():
    with pytest.raises(InvalidValueError, match="target"):
        control.AverageAE(target=0.0)
    with pytest.raises(InvalidValueError, match="anchors"):
        control.GradientAE(anchors=[0.5, 1.0, 2.0])
    with pytest.raises(InvalidValueError, match="e1"):
        control.FixedDual(math.nan, 1.0)
    with pytest.raises(TypeError, match="unexpected parameter"):
        control.AverageAE(alpha=0.3)
