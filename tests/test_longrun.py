"""Long runs: the controller over many frames keeps constant memory and stable exposures."""

import numpy as np

from dualexpo import adec
from dualexpo.formation import CameraModel, capture


def _rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4


def test_a_million_steps_in_constant_memory():
    ctl = adec.ADEC(0.0, 0.0)
    m = (0.05, 0.2, 0.2, 0.5, 1000)  # S, L, H, mean, N of a wide scene: diverge, then hold
    for _ in range(10_000):
        ctl._native.update_metrics(m)
    settled = ctl.exposures
    before = _rss_kb()
    for _ in range(1_000_000):
        ctl._native.update_metrics(m)
    grown = _rss_kb() - before
    assert grown < 2048, f"RSS grew by {grown} kB over 10^6 frames"
    e1, e2 = ctl.exposures
    assert 2.5 < abs(e1 - e2) <= 3.5
    # The hold state is a fixed point: 10^6 more frames of the same scene move neither exposure.
    assert (e1, e2) == settled


def test_closed_loop_on_a_static_scene_does_not_drift_or_oscillate():
    rng = np.random.default_rng(0)
    rad = (0.5 * 3.0 ** rng.random((24, 24))).astype(np.float32)  # 1.6 stops: a low-DR scene
    cam = CameraModel()
    ctl = adec.ADEC(-3.0, -3.0)
    evs = []
    for f in range(100_000):
        u = ctl.update(capture(rad, ctl.exposure_for_next_frame(), cam, seed=f))
        evs.append(u.exposure_ev)
    tail = np.array(evs[1000:])
    # Converged: both exposures within a band set by the sensor noise, with no trend.
    assert tail.std() < 0.02, tail.std()
    assert abs(tail[: len(tail) // 2].mean() - tail[len(tail) // 2 :].mean()) < 0.01
    assert tail.max() - tail.min() < 0.2
