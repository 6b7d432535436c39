"""The Rust boundary: a panic (a bug) or an allocation that cannot be had comes back as a Python
exception an `except Exception` catches (DualExpoError, MemoryError), never a PanicException (a
BaseException) or an aborted interpreter."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from dualexpo import _native
from dualexpo.errors import DualExpoError, InvalidValueError
from dualexpo.stereo import corr


def test_a_panic_in_a_worker_thread_is_a_dualexpo_error():
    with pytest.raises(DualExpoError, match="internal error"):
        _native._panic_selftest()


def test_correlation_sizes_that_overflow_or_cannot_be_allocated():
    f = torch.randn(1, 4, 2, 8)
    # Sizes whose products overflow or whose taps run past the volume: the band volume's size is
    # checked before anything is allocated (issue 36: a huge max_disp was a bare MemoryError).
    with pytest.raises(InvalidValueError, match="max_disp: the band volume"):
        corr.corr_pyramid(f, f, 2**62, 1, 1)
    with pytest.raises(InvalidValueError, match="radius"):
        corr.corr_pyramid(f, f, 16, 1, 2**61)(torch.zeros(1, 2, 8))
    with pytest.raises(MemoryError, match="max_disp: cannot allocate"):
        _native.corr_volume(f.numpy(), f.numpy(), 2**40)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ulimit -v is how the test bounds memory")
def test_an_image_too_large_for_memory_is_a_memory_error_not_an_abort():
    # 3 x 2^27 pixels of one stored byte: GradientAE's working images need 6 GB, the limit is 3 GB.
    code = (
        "import numpy as np\n"
        "from numpy.lib.stride_tricks import as_strided\n"
        "from dualexpo import control\n"
        "img = as_strided(np.full(1, 100, np.uint8), (3, 2**27), (0, 0))\n"
        "try:\n"
        "    control.GradientAE().update(img)\n"
        "except MemoryError as e:\n"
        "    print('MemoryError', e)\n"
    )
    r = subprocess.run(
        ["bash", "-c", f'ulimit -v 3000000; exec "{sys.executable}" -c "$0"', code],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "MemoryError img: cannot allocate" in r.stdout


def test_histogram_of_a_broadcast_view_counts_every_pixel():
    # A small broadcast view through the same slow (non-contiguous) path the 2^33 case takes
    # (that case, 40 s, is the core's cargo test counts_beyond_u32_do_not_wrap).
    view = np.broadcast_to(np.full((1, 1), 7, np.uint8), (3, 100_000))
    h = _native.histogram(view)
    assert int(h.sum()) == 300_000 and int(h[7]) == 300_000


def _procs_with(marker: str):
    import os

    pids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    if marker.encode() in f.read():
                        pids.append(int(d))
            except OSError:
                pass
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_render_workers_die_with_their_parent(tmp_path):
    import os
    import signal
    import time

    marker = str(tmp_path / "pdeathsig-marker")
    code = (
        "import sys\n"
        "from dualexpo import data\n"
        f"data.generate({marker!r}, 'test', videos=8, frames=6, size=(320, 96), workers=2, progress=False)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 60
        while len(_procs_with(marker)) < 3 and time.time() < deadline:  # the parent and its 2 workers
            time.sleep(0.1)
        assert len(_procs_with(marker)) >= 3
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        deadline = time.time() + 10
        while _procs_with(marker) and time.time() < deadline:
            time.sleep(0.1)
        assert _procs_with(marker) == []
    finally:
        for pid in _procs_with(marker):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize(
    "call, arg",
    [
        (lambda img: __import__("dualexpo.metrics", fromlist=["x"]).metrics(img, stride=-1), "stride"),
        (lambda img: __import__("dualexpo.metrics", fromlist=["x"]).metrics(img, roi=(-1, 0, 2, 2)), "roi"),
        (lambda img: __import__("dualexpo.metrics", fromlist=["x"]).metrics(img, bits=-1), "bits"),
        (lambda img: __import__("dualexpo.adec", fromlist=["x"]).step(0.0, 0.0, img, img, stride=-1), "stride"),
        (lambda img: __import__("dualexpo.adec", fromlist=["x"]).ADEC(stride=-1), "stride"),
        (
            lambda img: __import__("dualexpo.formation", fromlist=["x"]).capture(
                np.ones((4, 4, 3), np.float32), 0.0, seed=-1
            ),
            "seed",
        ),
        (lambda img: _native.standard_normal((-1, 3)), "shape"),
    ],
)
def test_negative_integers_are_named_errors(call, arg):
    # A named error, not pyo3's bare OverflowError ("can't convert negative int to unsigned").
    with pytest.raises(InvalidValueError, match=f"^{arg}: expected an integer (>= 0|in \\[0, 4294967295\\]), got -1"):
        call(np.zeros((4, 4), np.uint8))


def test_damaged_or_non_finite_weights_are_refused(tmp_path, monkeypatch):
    """A packaged weights file with flipped bytes, and a checkpoint with a NaN weight."""
    from dualexpo.stereo import DualExposureStereo, api
    from dualexpo.stereo.train import read_checkpoint

    src = api.weights_path("compact")
    damaged = tmp_path / "weights"
    damaged.mkdir()
    raw = bytearray(src.read_bytes())
    for i in range(len(raw) // 2, len(raw) // 2 + 2000):
        raw[i] ^= 0x5A
    (damaged / "compact.pt").write_bytes(bytes(raw))
    monkeypatch.setattr(api, "WEIGHTS", damaged)
    with pytest.raises(InvalidValueError, match="damaged or was replaced"):
        DualExposureStereo.from_pretrained("compact")
    state = read_checkpoint(src)
    state["model"]["disp_head.0.weight"][0, 0, 0, 0] = float("nan")
    torch.save(state, tmp_path / "nan.pt")
    with pytest.raises(InvalidValueError, match="non-finite weights"):
        DualExposureStereo.from_pretrained("compact", weights=tmp_path / "nan.pt")


def test_gradient_ae_refuses_a_lambda_beyond_float32():
    from dualexpo import control

    with pytest.raises(InvalidValueError, match="lambda"):
        control.GradientAE(lam=1e39)  # inf in float32
