import math

import numpy as np
import pytest
import torch

from dualexpo import neural_ae
from dualexpo.errors import InvalidValueError, ShapeError


def test_histograms_by_hand():
    img = np.zeros((14, 21), np.uint8)
    img[:, 12:] = 255  # the right third is white, the rest black
    f = neural_ae.histogram_features(img)
    assert f.shape == (59, 256) and f.dtype == np.float32
    np.testing.assert_allclose(f.sum(axis=1), 1.0, rtol=1e-6)
    # Level 0 maps to the first log bin, level 255 to the last.
    assert f[0, 0] == pytest.approx(12 / 21) and f[0, 255] == pytest.approx(9 / 21)
    # 3x3 grid (rows 1..9, row-major): columns 0-6, 7-13, 14-20; the first cell is black, the last white.
    assert f[1, 0] == 1.0 and f[3, 255] == 1.0
    assert f[2, 0] == pytest.approx(5 / 7) and f[2, 255] == pytest.approx(2 / 7)
    # 7x7 grid: cells of 2x3 pixels; cell column 4 spans pixels 12-14 (white).
    assert f[10 + 4, 255] == 1.0 and f[10 + 3, 0] == 1.0


def test_log_bins_are_monotone_and_span_the_range():
    lut = neural_ae._level_to_bin(8)
    assert lut[0] == 0 and lut[255] == 255 and np.all(np.diff(lut) >= 0)
    # Log spacing: the top levels share bins, the bottom levels are far apart.
    assert lut[1] - lut[0] > 10 and lut[255] - lut[250] <= 1


def test_histograms_reject_bad_images():
    with pytest.raises(InvalidValueError, match="img"):
        neural_ae.histogram_features(np.zeros((16, 16), np.float32))
    with pytest.raises(ShapeError, match="7x7"):
        neural_ae.histogram_features(np.zeros((4, 40), np.uint8))
    with pytest.raises(ShapeError, match="img"):
        neural_ae.histogram_features(np.zeros((16, 16, 2), np.uint8))


def test_multiplier_is_the_papers_map():
    x = np.linspace(-3, 3, 13)
    m = np.exp(2.0 * (1.0 / (1.0 + np.exp(-3.0 * x)) - 0.5) * math.log(4.0))
    np.testing.assert_allclose(neural_ae.multiplier_ev(x), np.log2(m), atol=1e-12)
    np.testing.assert_allclose(neural_ae.multiplier_ev(torch.tensor(x)).numpy(), np.log2(m), atol=1e-12)
    assert neural_ae.multiplier_ev(0.0) == 0.0 and neural_ae.multiplier_ev(-50.0) == pytest.approx(-2.0)


def test_interpolated_loss_by_hand():
    rel = torch.arange(9, dtype=torch.float64)[None].repeat(3, 1) ** 2  # 0, 1, 4, 9, ...
    d = torch.tensor([-2.0, -1.75, 1.25], dtype=torch.float64, requires_grad=True)
    loss = neural_ae._interp_loss(d, rel)
    np.testing.assert_allclose(loss.detach().numpy(), [0.0, 0.5, (36 + 49) / 2])
    loss.sum().backward()
    np.testing.assert_allclose(d.grad.numpy(), [1 / 0.5, 1 / 0.5, 13 / 0.5])


def test_fit_learns_which_way_to_go():
    """A table whose best exposure change is +1 EV for dark images and -1 EV for bright ones."""
    rng = np.random.default_rng(0)
    n = 120
    feats = np.zeros((n, 59, 256), np.float32)
    errs = np.zeros((n, 9), np.float32)
    dark = rng.random(n) < 0.5
    for i in range(n):
        lo = rng.integers(0, 60) if dark[i] else rng.integers(196, 256)
        feats[i, :, lo] = 1.0
        best = 1.0 if dark[i] else -1.0
        errs[i] = 1.0 + (neural_ae.DELTAS - best) ** 2
    net, info = neural_ae.fit({"features": feats, "errors": errs}, steps=300, progress=False)
    assert info["val_rel_error_neural"] < 0.5 * info["val_rel_error_keep"] + 0.5
    with torch.no_grad():
        d = neural_ae.multiplier_ev(net(torch.from_numpy(feats))).numpy()
    assert np.all(d[dark] > 0.5) and np.all(d[~dark] < -0.5)


def test_controller_steps_by_the_network_and_clamps(tmp_path):
    ctl = neural_ae.NeuralAE(exposure_ev=1.0, ev_min=-1.5, ev_max=1.5)
    img = np.full((32, 32, 3), 10, np.uint8)
    d = ctl.predict_delta(img)
    u = ctl.update(img)
    assert u.exposure_ev == 1.0 and u.next_exposure_ev == pytest.approx(min(max(1.0 + d, -1.5), 1.5))
    assert ctl.exposure_for_next_frame() == u.next_exposure_ev and u.frame == 0 and ctl.update(img).frame == 1
    # Its logged S, L, H come from the whole-image cell of its histograms: the same as ADEC's metrics.
    from dualexpo.metrics import metrics

    rgb = np.random.default_rng(3).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    assert ctl.update(rgb).metrics == metrics(rgb)
    # A dark frame asks for more light, a clipped frame for less.
    assert ctl.predict_delta(np.full((32, 32), 3, np.uint8)) > 0
    assert ctl.predict_delta(np.full((32, 32), 255, np.uint8)) < 0
    with pytest.raises(InvalidValueError, match="exposure_ev"):
        neural_ae.NeuralAE(exposure_ev=float("nan"))


def test_bad_weight_files_are_refused(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InvalidValueError, match="weights"):
        neural_ae.NeuralAE(weights=junk)
    other = tmp_path / "other.pt"
    torch.save({"model": {}, "config": {}}, other)
    with pytest.raises(InvalidValueError, match="not a NeuralAE checkpoint"):
        neural_ae.load(other)
    with pytest.raises(InvalidValueError, match="no NeuralAE weights"):
        neural_ae.load(tmp_path / "missing.pt")

    class Evil:
        def __reduce__(self):
            return (print, ("ran code",))

    evil = tmp_path / "evil.pt"
    torch.save({"kind": "neural_ae", "model": Evil()}, evil)
    with pytest.raises(InvalidValueError, match="weights-only"):
        neural_ae.load(evil)


def test_a_nan_exposure_is_refused_and_the_controller_stays_usable():
    """update(exposure_ev=nan) is a named error, not a NaN the controller keeps (issue 26, item 13)."""
    import numpy as np

    from dualexpo.control import NeuralAE
    from dualexpo.errors import InvalidValueError

    ctl = NeuralAE(exposure_ev=0.0)
    img = np.full((32, 32), 100, np.uint8)
    with pytest.raises(InvalidValueError, match="exposure_ev"):
        ctl.update(img, exposure_ev=float("nan"))
    assert np.isfinite(ctl.update(img).next_exposure_ev)
