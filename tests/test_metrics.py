import numpy as np
import pytest
from conftest import numpy_metrics
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from dualexpo import metrics
from dualexpo.errors import DTypeError, DualExpoError, InvalidValueError, ShapeError


def test_hand_computed_four_pixels():
    img = np.array([[0, 0], [255, 128]], np.uint8)
    m = metrics.metrics(img)
    u = 0.5 / 127.5
    assert m.S == pytest.approx((-1 - 1 + 1 + u**3) / 4, abs=1e-15)
    assert (m.L, m.H, m.n) == (0.5, 0.25, 4)
    h = metrics.histogram(img)
    assert h.dtype == np.uint64 and h.shape == (256,)
    assert (h[0], h[128], h[255], h.sum()) == (2, 1, 1, 4)
    assert metrics.metrics_from_histogram(h) == m


def test_bit_depth_sets_k_and_the_thresholds():
    # 12-bit camera in uint16: K = 4095, T_low = floor(204.75) = 204, T_high = floor(3890.25) = 3890.
    img = np.array([[204, 205, 3890, 3889, 4095, 0]], np.uint16)
    m = metrics.metrics(img, bits=12)
    assert m.L == pytest.approx(2 / 6) and m.H == pytest.approx(2 / 6)
    assert metrics.histogram(img, bits=12).shape == (4096,)
    with pytest.raises(InvalidValueError, match="K = 1023"):
        metrics.metrics(img, bits=10)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.uint8, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=70)))
def test_matches_numpy_reference_gray(img):
    assert metrics.metrics(img) == pytest.approx(numpy_metrics(img), rel=1e-12, abs=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    hnp.arrays(np.uint16, st.tuples(st.integers(1, 40), st.integers(1, 40), st.just(3)), elements=st.integers(0, 1023))
)
def test_matches_numpy_reference_rgb_10bit(img):
    assert metrics.metrics(img, bits=10) == pytest.approx(numpy_metrics(img, bits=10), rel=1e-12, abs=1e-15)


def test_large_and_constant_images(rng):
    img = rng.integers(0, 256, (928, 1440), dtype=np.uint8)
    assert metrics.metrics(img) == pytest.approx(numpy_metrics(img), rel=1e-12)
    const = np.full((928, 1440), 255, np.uint8)
    m = metrics.metrics(const)
    assert (m.S, m.L, m.H, m.n) == (1.0, 0.0, 1.0, 928 * 1440)


def test_roi_stride_and_non_contiguous_views(rng):
    img = rng.integers(0, 256, (200, 300, 3), dtype=np.uint8)
    roi = (10, 20, 100, 150)
    sub = img[10:110, 20:170]
    assert metrics.metrics(img, roi=roi) == pytest.approx(numpy_metrics(sub))
    assert metrics.metrics(img, stride=3) == pytest.approx(numpy_metrics(img[::3, ::3]))
    assert metrics.metrics(img, roi=roi, stride=2) == pytest.approx(numpy_metrics(sub[::2, ::2]))
    # Views with any strides (a crop, a transpose, a channel-reversed view) need no copy.
    for view in (img[5:150:2, 7:290:3], img.transpose(1, 0, 2), img[..., ::-1], img[:, :, 1]):
        assert not view.flags.c_contiguous
        assert metrics.metrics(view) == pytest.approx(numpy_metrics(np.ascontiguousarray(view)))


@pytest.mark.parametrize(
    "bad, exc, match",
    [
        (np.zeros((4, 4), np.float32), DTypeError, "img: expected a numpy uint8 or uint16"),
        (np.zeros((4, 4), np.int64), DTypeError, "dtype int64"),
        ([[1, 2], [3, 4]], DTypeError, "img"),
        (np.zeros((0, 4), np.uint8), ShapeError, "non-empty"),
        (np.zeros((4,), np.uint8), ShapeError, r"\(H, W\)"),
        (np.zeros((4, 4, 2), np.uint8), ShapeError, "C = 1 or 3"),
        (np.zeros((2, 4, 4, 3), np.uint8), ShapeError, "img"),
    ],
)
def test_bad_images_raise_named_errors(bad, exc, match):
    with pytest.raises(exc, match=match):
        metrics.metrics(bad)


def test_bad_parameters_raise_named_errors():
    img = np.zeros((8, 8), np.uint8)
    with pytest.raises(InvalidValueError, match="stride"):
        metrics.metrics(img, stride=0)
    with pytest.raises(InvalidValueError, match="roi"):
        metrics.metrics(img, roi=(4, 4, 8, 8))
    with pytest.raises(InvalidValueError, match="bits"):
        metrics.metrics(img, bits=9)
    with pytest.raises(InvalidValueError, match="low_threshold"):
        metrics.metrics(img, low_threshold=0.99)
    with pytest.raises(InvalidValueError, match="histogram"):
        metrics.metrics_from_histogram(np.zeros(256, np.uint64))
    with pytest.raises(ShapeError, match="histogram"):
        metrics.metrics_from_histogram(np.ones(100, np.uint64))
    # Every error is a DualExpoError and a standard Python error.
    with pytest.raises(DualExpoError):
        metrics.metrics(img, stride=0)
    with pytest.raises(ValueError):
        metrics.metrics(img, stride=0)
    with pytest.raises(TypeError):
        metrics.metrics(img.astype(np.float64))
