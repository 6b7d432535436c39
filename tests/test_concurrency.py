import multiprocessing as mp
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from dualexpo import adec, control, formation, metrics


def _child(rad, q):
    q.put((int(formation.capture(rad, 0.5, seed=7).sum()), metrics.metrics(np.full((600, 600), 9, np.uint8)).n))


@pytest.mark.skipif(sys.platform == "win32", reason="fork is POSIX-only")
def test_forked_children_do_not_deadlock_on_the_thread_pool():
    rad = np.ones((600, 600, 3), np.float32)
    want = int(formation.capture(rad, 0.5, seed=7).sum())  # the parent's pool is running now
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(rad, q))
    p.start()
    p.join(30)
    if p.is_alive():
        p.kill()
        pytest.fail("a forked child hung in its first parallel call")
    assert p.exitcode == 0
    assert q.get(timeout=5) == (want, 360_000)


def test_threads_get_the_serial_results(rng):
    rad = rng.uniform(0, 4, (300, 400, 3)).astype(np.float32)
    imgs = [formation.capture(rad, ev, seed=s) for s, ev in enumerate(np.linspace(-2, 2, 8))]
    serial = [
        (adec.step(0.0, 1.0, a, b), formation.capture(rad, 0.3, seed=i).sum())
        for i, (a, b) in enumerate(zip(imgs, imgs[1:]))
    ]

    def work(i):
        return adec.step(0.0, 1.0, imgs[i], imgs[i + 1]), formation.capture(rad, 0.3, seed=i).sum()

    with ThreadPoolExecutor(8) as ex:
        for _ in range(3):
            assert list(ex.map(work, range(len(imgs) - 1))) == serial


def test_threads_calling_the_correlation_get_the_serial_results():
    import torch

    from dualexpo.stereo.corr import corr_pyramid

    g = torch.Generator().manual_seed(0)
    feats = [(torch.randn(1, 16, 12, 40, generator=g), torch.randn(1, 16, 12, 40, generator=g)) for _ in range(6)]
    disp = torch.rand(1, 1, 12, 40, generator=g) * 20

    def work(i):
        a, b = feats[i]
        return corr_pyramid(a, b, 24, impl="rust")(disp)

    serial = [work(i) for i in range(len(feats))]
    with ThreadPoolExecutor(6) as ex:
        for _ in range(3):
            for got, want in zip(ex.map(work, range(len(feats))), serial):
                assert torch.equal(got, want)


def test_one_controller_shared_by_threads_serialises_its_updates():
    """Four threads updating one controller: no 'RuntimeError: Already borrowed'; each update runs
    whole, one after another (every frame number once)."""
    import threading

    ctl = control.make("adec")
    img = np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8)
    errors, frames = [], []

    def work():
        try:
            for _ in range(25):
                frames.append(ctl.update(img).frame)
        except Exception as e:  # noqa: BLE001 - the test reports any
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert sorted(frames) == list(range(100))  # every update whole, each frame number once


def test_threads_sharing_adec_get_each_pairs_own_first_metrics(monkeypatch):
    """Found by the fourth session's test review: the Python wrapper kept the pair's first metrics
    outside the native lock, so with threads sharing one ADEC a step could report another thread's
    frame as its m1. Each frame's image differs here; the step completing pair (2k, 2k + 1) must
    carry frame 2k's metrics."""
    import threading

    ctl = control.make("adec")
    rng = np.random.default_rng(1)
    imgs = [rng.integers(lo, lo + 60, (120, 160), dtype=np.uint8) for lo in (10, 70, 130, 190)]
    seen, errors = [], []

    def work(i):
        try:
            for _ in range(40):
                seen.append(ctl.update(imgs[i]))
        except Exception as e:  # noqa: BLE001 - the test reports any
            errors.append(e)

    import time

    from dualexpo import adec

    real = adec._update

    def slow_update(*a, **k):  # widens the window between the native update and the bookkeeping
        time.sleep(0.0005)
        return real(*a, **k)

    monkeypatch.setattr(adec, "_update", slow_update)
    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    by_frame = {u.frame: u for u in seen}
    assert sorted(by_frame) == list(range(160))
    for f in range(1, 160, 2):
        step = by_frame[f].step
        assert step is not None and step.m1 == by_frame[f - 1].metrics, f
