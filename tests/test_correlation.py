import numpy as np
import pytest
import torch

from dualexpo import _native
from dualexpo.errors import DualExpoError, InvalidValueError, ShapeError
from dualexpo.stereo.corr import CorrBlock1D, CorrPyramid


def feats(b, c, h, w, dtype=torch.float32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, c, h, w, generator=g, dtype=dtype), torch.randn(b, c, h, w, generator=g, dtype=dtype)


def test_volume_by_hand():
    f1 = torch.zeros(1, 4, 1, 3)
    f2 = torch.zeros(1, 4, 1, 3)
    f1[0, :, 0, 2] = torch.tensor([1.0, 2.0, 0.0, 1.0])
    f2[0, :, 0, 0] = torch.tensor([3.0, 1.0, 5.0, 1.0])
    f2[0, :, 0, 2] = torch.tensor([1.0, 1.0, 1.0, 1.0])
    p = CorrPyramid(f1, f2, max_disp=3, num_levels=1, radius=0, impl="rust")
    v = p.levels[0][0, 0]  # (W, D)
    assert v[2, 0].item() == pytest.approx((1 + 2 + 0 + 1) / 2)  # <F_l(2), F_r(2)> / sqrt(4)
    assert v[2, 2].item() == pytest.approx((3 + 2 + 0 + 1) / 2)  # <F_l(2), F_r(0)> / sqrt(4)
    assert v[0, 1].item() == 0.0 and v[1, 2].item() == 0.0  # x - d < 0
    # Lookup at disparity 1.5 interpolates d = 1 and d = 2.
    out = p(torch.full((1, 1, 3), 1.5))
    assert out[0, 0, 0, 2].item() == pytest.approx(0.5 * v[2, 1].item() + 0.5 * v[2, 2].item())


@pytest.mark.parametrize("shape,max_disp", [((2, 20, 5, 37), 24), ((1, 7, 3, 9), 16), ((1, 64, 2, 40), 8)])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rust_matches_the_torch_reference(shape, max_disp, dtype):
    f1, f2 = feats(*shape, dtype=dtype)
    disp = (
        torch.rand(shape[0], shape[2], shape[3], dtype=dtype, generator=torch.Generator().manual_seed(3))
        * max_disp
        * 1.2
        - 2
    )
    levels = 3 if max_disp >= 4 else 1
    r = CorrPyramid(f1, f2, max_disp, levels, 3, impl="rust")
    t = CorrPyramid(f1, f2, max_disp, levels, 3, impl="torch")
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    for a, b in zip(r.levels, t.levels):
        assert a.dtype == dtype and torch.allclose(a, b, atol=tol, rtol=tol)
    assert torch.allclose(r(disp), t(disp), atol=tol, rtol=tol)


def test_level0_equals_raft_stereo_corrblock1d_on_the_band():
    f1, f2 = feats(2, 20, 5, 37)
    disp = torch.rand(2, 5, 37, generator=torch.Generator().manual_seed(1)) * 14
    band = CorrPyramid(f1, f2, 24, 1, 4, impl="rust")(disp)
    full = CorrBlock1D(f1, f2, 1, 4)(disp)
    x = torch.arange(37).view(1, 1, 37)
    inside = (disp - 4 >= 0) & (disp + 4 <= 23) & (x - disp - 4 >= 0)
    assert inside.float().mean() > 0.3
    assert torch.allclose(band.permute(0, 2, 3, 1)[inside], full.permute(0, 2, 3, 1)[inside], atol=1e-5)


def test_gradcheck_through_volume_pyramid_and_lookup():
    f1, f2 = feats(1, 5, 2, 11, dtype=torch.float64, seed=4)
    f1.requires_grad_(True)
    f2.requires_grad_(True)
    # Disparities away from integers: the lookup is piecewise linear in the volume, smooth in features.
    disp = torch.tensor([[[0.3, 1.7, 2.2, 3.6, 4.1, 5.4, 6.3, 1.2, 2.8, 7.5, 3.3]] * 2], dtype=torch.float64)

    def f(a, b):
        return CorrPyramid(a, b, 8, 3, 2, impl="rust")(disp)

    assert torch.autograd.gradcheck(f, (f1, f2), eps=1e-6, atol=1e-8)


def test_rust_gradients_match_torch_autograd():
    f1, f2 = feats(2, 16, 3, 30, seed=5)
    disp = torch.rand(2, 3, 30, generator=torch.Generator().manual_seed(2)) * 20
    w = torch.randn(2, 27, 3, 30, generator=torch.Generator().manual_seed(9))
    grads = []
    for impl in ("rust", "torch"):
        a, b = f1.clone().requires_grad_(True), f2.clone().requires_grad_(True)
        (CorrPyramid(a, b, 24, 3, 4, impl=impl)(disp) * w).sum().backward()
        grads.append((a.grad, b.grad))
    assert torch.allclose(grads[0][0], grads[1][0], atol=1e-4) and torch.allclose(grads[0][1], grads[1][1], atol=1e-4)


def test_results_repeat_exactly():
    # (Independence of the thread count is a cargo test: tests/correlation.rs.)
    f1, f2 = feats(1, 32, 8, 64)
    disp = torch.rand(1, 8, 64) * 30
    a = CorrPyramid(f1, f2, 32, 4, 4, impl="rust")(disp)
    b = CorrPyramid(f1, f2, 32, 4, 4, impl="rust")(disp)
    assert torch.equal(a, b)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_channels_first_and_channels_last_give_one_volume(dtype):
    # torch's (B, C, H, W) features go to Rust as they are (rows gathered there); same volume and
    # gradients as the (B, H, W, C) layout.
    rng = np.random.default_rng(3)
    f1, f2 = (rng.standard_normal((2, 37, 5, 29)).astype(dtype) for _ in range(2))
    last = lambda a: np.ascontiguousarray(a.transpose(0, 2, 3, 1))
    v = _native.corr_volume(f1, f2, 11, channels_first=True)
    np.testing.assert_array_equal(v, _native.corr_volume(last(f1), last(f2), 11))
    g = rng.standard_normal(v.shape).astype(dtype)
    g1, g2 = _native.corr_volume_backward(f1, f2, g, 11, channels_first=True)
    h1, h2 = _native.corr_volume_backward(last(f1), last(f2), g, 11)
    np.testing.assert_array_equal(last(g1), h1)
    np.testing.assert_array_equal(last(g2), h2)


def test_bad_inputs_are_named_errors():
    f1, f2 = feats(1, 4, 2, 8)
    with pytest.raises(ShapeError, match="fmap1, fmap2"):
        CorrPyramid(f1, f2[..., :7], 4)
    with pytest.raises(InvalidValueError, match="max_disp"):
        CorrPyramid(f1, f2, 4, num_levels=4)
    with pytest.raises(InvalidValueError, match="impl"):
        CorrPyramid(f1, f2, 8, impl="cuda-magic")
    with pytest.raises(InvalidValueError, match="max_disp"):
        _native.corr_volume(np.zeros((1, 2, 3, 4), np.float32), np.zeros((1, 2, 3, 4), np.float32), 0)
    with pytest.raises(ShapeError, match="fmap2"):
        _native.corr_volume(np.zeros((1, 2, 3, 4), np.float32), np.zeros((1, 2, 3, 5), np.float32), 2)
    with pytest.raises(DualExpoError, match="fmap1"):
        _native.corr_volume(np.zeros((1, 2, 3, 4), np.int32), np.zeros((1, 2, 3, 4), np.int32), 2)
    with pytest.raises(ShapeError, match="volumes"):
        _native.corr_lookup([np.zeros((1, 2, 3, 4), np.float32)], np.zeros((1, 2, 4), np.float32), 1)
    with pytest.raises(ShapeError, match="fmap2"):
        _native.corr_volume_backward(
            np.zeros((1, 2, 3, 4), np.float32),
            np.zeros((1, 2, 3, 5), np.float32),
            np.zeros((1, 3, 4, 2), np.float32),
            2,
            channels_first=True,
        )
