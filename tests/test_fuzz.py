"""Property-based fuzzing of the entry points that take outside input: whatever comes in, the result
is a value or a DualExpoError / TypeError / ValueError, never a crash or a Rust panic (pyo3 raises
PanicException, which is none of those).

Where a target checks the values it returns, each example runs one input drawn valid beside one drawn
anywhere, a minimum share of the valid ones must reach those checks (``_Reached``), and one known-valid
call must succeed: issue 36 found 0 of 450 examples reaching them, so out-of-range S, L, NaN exposures
or a capture that ignored the camera passed."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from dualexpo import _native, adec, metrics
from dualexpo.errors import DualExpoError
from dualexpo.formation import CameraModel, capture

ALLOWED = (DualExpoError, TypeError, ValueError, OverflowError)
# 150 examples per target in the suite; DUALEXPO_FUZZ_EXAMPLES=N for a longer fuzzing budget.
import os

FUZZ = settings(
    max_examples=int(os.environ.get("DUALEXPO_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
dtypes = st.sampled_from([np.uint8, np.uint16, np.int8, np.float32, np.float64, np.bool_, np.int64])


def _call(f, *a, **k):
    try:
        return f(*a, **k)
    except ALLOWED:
        return None


class _Reached:
    """Counts a fuzz target's examples and those whose valid draw reached the value checks. Each example
    draws one input from a strategy of valid inputs and one from anywhere (``one`` runs on both and says
    whether its input reached the checks): a share of a mixed strategy swings with Hypothesis's choices,
    this one does not. The valid draws are valid by construction, so nearly all (90 %) must reach."""

    def __init__(self, least: float = 0.9) -> None:
        self.n, self.reached, self.least = 0, 0, least

    def both(self, one, valid, anything) -> None:
        self.n += 1
        self.reached += bool(one(valid))
        one(anything)

    def check(self, what: str) -> None:
        assert self.n and self.reached >= self.least * self.n, (
            f"{what}: {self.reached} of {self.n} examples reached the value checks (at least {self.least:.0%})"
        )


# --- metrics ---------------------------------------------------------------------------------------


@st.composite
def _valid_metrics_call(draw):
    """A gray or RGB uint8 / uint16 image, its bits, a stride, a region inside it, thresholds lo < hi."""
    dtype = draw(st.sampled_from([np.uint8, np.uint16]))
    bits = None if dtype == np.uint8 or draw(st.booleans()) else draw(st.integers(9, 16))
    top = (1 << (bits or (8 if dtype == np.uint8 else 16))) - 1
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    shape = (h, w) if draw(st.booleans()) else (h, w, 3)
    img = draw(hnp.arrays(dtype, shape, elements=st.integers(0, top)))
    roi = None
    if draw(st.booleans()):
        y, x = draw(st.integers(0, h - 1)), draw(st.integers(0, w - 1))
        roi = (y, x, draw(st.integers(1, h - y)), draw(st.integers(1, w - x)))
    lo = draw(st.floats(0.0, 0.9))
    hi = draw(st.floats(lo + 0.01, 1.0))
    return img, bits, draw(st.integers(1, 4)), roi, lo, hi


_any_metrics_call = st.tuples(
    hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=9)),
    st.one_of(st.none(), st.integers(-3, 20)),
    st.integers(-2, 5),
    st.one_of(st.none(), st.tuples(*[st.integers(-3, 12)] * 4)),
    floats,
    floats,
)


def _metrics_by_hand(img, bits, stride, roi, lo, hi):
    """Eq. 2-3 on a gray image's sampled levels: S = mean (2 j - K)^3 / K^3, L = share <= floor(lo K),
    H = share >= floor(hi K)."""
    k = (1 << (bits or 8 * img.itemsize)) - 1
    y, x, h, w = roi or (0, 0, *img.shape)
    j = img[y : y + h : stride, x : x + w : stride].astype(np.float64).ravel()
    return np.mean((2 * j - k) ** 3) / k**3, np.mean(j <= math.floor(lo * k)), np.mean(j >= math.floor(hi * k))


def test_metrics_survive_anything():
    """Any input: metrics or a named error; valid ones: S in [-1, 1], L and H in [0, 1], n the sampled
    pixels, and for gray images S, L, H as Eq. 2-3 give them by hand."""
    m = metrics.metrics(np.array([[0, 255]], np.uint8))  # known valid: symmetric, one pixel at each end
    assert (m.S, m.L, m.H, m.n) == (0.0, 0.5, 0.5, 2)
    seen = _Reached()

    def one(call):
        img, bits, stride, roi, lo, hi = call
        m = _call(metrics.metrics, img, bits=bits, roi=roi, stride=stride, low_threshold=lo, high_threshold=hi)
        if m is None:
            return False
        assert -1 <= m.S <= 1 and 0 <= m.L <= 1 and 0 <= m.H <= 1 and m.n > 0, m
        y, x, h, w = roi or (0, 0, *img.shape[:2])
        assert m.n == len(range(y, y + h, stride)) * len(range(x, x + w, stride)), (m, img.shape, roi, stride)
        if img.ndim == 2:
            s, low, high = _metrics_by_hand(img, bits, stride, roi, lo, hi)
            assert m.S == pytest.approx(s, abs=1e-9) and (m.L, m.H) == pytest.approx((low, high)), (m, s, low, high)
        return True

    @FUZZ
    @given(_valid_metrics_call(), _any_metrics_call)
    def run(valid, anything):
        seen.both(one, valid, anything)

    run()
    seen.check("metrics")


@FUZZ
@given(
    hnp.arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40))).map(
        lambda a: a[:, ::2] if a.shape[1] > 1 else a
    ),
    st.integers(1, 3),
)
def test_strided_views_match_copies(img, stride):
    assert metrics.metrics(img, stride=stride) == metrics.metrics(np.ascontiguousarray(img), stride=stride)


@st.composite
def _valid_step(draw):
    """Finite exposures near the bounds, S in [-1, 1], L, H in [0, 1], parameters in their ranges."""
    lo = draw(st.floats(-12, 4))
    hi = draw(st.floats(lo + 0.1, lo + 20))
    ev = st.floats(lo - 1, hi + 1)
    metric = st.tuples(st.floats(-1, 1), st.floats(0, 1), st.floats(0, 1))
    params = (draw(st.floats(0, 3)), draw(st.floats(0, 1)), draw(st.floats(0, 6)), lo, hi)
    return (draw(ev), draw(ev), draw(metric), draw(metric), *params, draw(st.sampled_from(["ev", "linear"])))


_any_step = st.tuples(
    floats,
    floats,
    st.tuples(floats, floats, floats),
    st.tuples(floats, floats, floats),
    floats,
    floats,
    floats,
    floats,
    floats,
    st.sampled_from(["ev", "linear", "log"]),
)


def test_adec_step_survives_anything():
    """Any input: a step or a named error; valid ones: finite exposures inside [ev_min, ev_max], in
    either domain (the linear one without its guard below 0 gave NaN)."""
    s = adec.step_from_metrics(0.0, 0.0, (0.5, 0.0, 0.0), (0.5, 0.0, 0.0))  # known valid: e - alpha S
    assert (s.e1, s.e2, s.branch) == (-0.25, -0.25, "skewness")
    seen = _Reached()

    def one(call):
        e1, e2, m1, m2, alpha, tau_h, gap, ev_min, ev_max, domain = call
        kw = dict(alpha=alpha, tau_h=tau_h, gap=gap, ev_min=ev_min, ev_max=ev_max, domain=domain)
        s = _call(adec.step_from_metrics, e1, e2, m1, m2, **kw)
        if s is None:
            return False
        assert math.isfinite(s.e1) and math.isfinite(s.e2), (call, s)
        assert ev_min <= s.e1 <= ev_max and ev_min <= s.e2 <= ev_max, (call, s)
        assert s.branch in ("diverge", "hold", "skewness"), s
        return True

    @FUZZ
    @given(_valid_step(), _any_step)
    def run(valid, anything):
        seen.both(one, valid, anything)

    run()
    seen.check("ADEC step")


@st.composite
def _valid_capture(draw):
    """A valid camera of either recipe and any bit depth 1-16, finite non-negative radiance (H, W) or
    (H, W, 3), an exposure within +-12 EV."""
    tmin = draw(st.floats(1e-6, 1e-3))
    camera = dict(
        recipe=draw(st.sampled_from(["physical", "paper"])),
        bits=draw(st.integers(1, 16)),
        exposure_ref_s=draw(st.floats(1e-4, 1.0)),
        shutter_min_s=tmin,
        shutter_max_s=draw(st.floats(tmin, 1.0)),
        gain_max=draw(st.floats(1.0, 1e3)),
        sigma_pre=draw(st.floats(0.0, 5.0)),
        sigma_post=draw(st.floats(0.0, 5.0)),
    )
    h, w = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    shape = (h, w) if draw(st.booleans()) else (h, w, 3)
    rad = draw(hnp.arrays(np.float32, shape, elements=st.floats(0, 1e3, width=32)))
    return camera, rad, draw(st.floats(-12, 12)), draw(st.integers(0, 2**64 - 1))


_any_capture = st.tuples(
    st.fixed_dictionaries(
        {
            "recipe": st.sampled_from(["physical", "paper"]),
            "bits": st.integers(-2, 20),
            **{k: floats for k in ("exposure_ref_s", "shutter_min_s", "shutter_max_s", "gain_max")},
            **{k: floats for k in ("sigma_pre", "sigma_post")},
        }
    ),
    hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=1, max_dims=4, min_side=0, max_side=6),
        elements=st.one_of(st.floats(-1, 1e6, width=32), st.sampled_from([np.nan, np.inf, -np.inf])),
    ),
    floats,
    st.integers(0, 2**64 - 1),
)


def test_capture_survives_anything():
    """Any camera, radiance and exposure: levels or a named error; with a valid fuzzed camera (not
    only the default one, which a rejected camera falls back to): the radiance's shape, the camera's
    dtype and levels within [0, K]."""
    four = CameraModel(bits=4)  # known valid: a bright 4-bit capture clips at K = 15
    img = capture(np.full((2, 3), 1e3, np.float32), 8.0, four, seed=0)
    assert img.dtype == np.uint8 and img.shape == (2, 3) and int(img.max()) == 15
    seen = _Reached()

    def one(call):
        camera, rad, ev, seed = call
        cam = _call(CameraModel, **camera)
        fuzzed = cam is not None
        if cam is None:
            cam = CameraModel(recipe=camera["recipe"])
        img = _call(capture, rad, ev, cam, seed=seed)
        if img is None:
            return False
        assert img.shape == rad.shape and img.dtype == cam.dtype, (camera, img.dtype, img.shape)
        assert int(img.max(initial=0)) <= cam.max_level, (camera, int(img.max(initial=0)))
        return fuzzed

    @FUZZ
    @given(_valid_capture(), _any_capture)
    def run(valid, anything):
        seen.both(one, valid, anything)

    run()
    seen.check("capture with a fuzzed camera")


@FUZZ
@given(
    st.integers(1, 2),
    st.integers(1, 9),
    st.integers(1, 4),
    st.integers(1, 17),
    st.integers(0, 20),
    st.integers(0, 3),
    st.sampled_from([np.float32, np.float64]),
)
def test_correlation_on_odd_sizes(b, c, h, w, max_disp, radius, dtype):
    rng = np.random.default_rng(0)
    f1 = rng.standard_normal((b, h, w, c)).astype(dtype)
    f2 = rng.standard_normal((b, h, w, c)).astype(dtype)
    v = _call(_native.corr_volume, f1, f2, max_disp)
    if v is None:
        assert max_disp == 0
        return
    assert v.shape == (b, h, w, max_disp) and np.isfinite(v).all()
    disp = (rng.random((b, h, w)) * (max_disp + 4) - 2).astype(dtype)
    out = _native.corr_lookup([v], disp, radius)
    assert out.shape == (b, 2 * radius + 1, h, w) and np.isfinite(out).all()
    g1, g2 = _native.corr_volume_backward(f1, f2, np.ones_like(v), max_disp)
    assert g1.shape == f1.shape and np.isfinite(g1).all() and np.isfinite(g2).all()
    if max_disp >= 2:
        p = _native.corr_pool(v)
        assert p.shape[-1] == max_disp // 2
    # Disparities that are NaN or huge sample nothing rather than crash.
    bad = np.full_like(disp, np.nan)
    assert np.all(_native.corr_lookup([v], bad, radius) == 0)


@FUZZ
@given(st.binary(max_size=300))
def test_pfm_reader_on_random_bytes(tmp_path_factory, raw):
    from dualexpo.data import io

    p = tmp_path_factory.mktemp("pfm") / "x.pfm"
    p.write_bytes(raw)
    a = _call(io.read_pfm, p)
    if a is not None:
        assert a.dtype == np.float32 and a.ndim in (2, 3)


def test_pfm_reader_on_mutated_valid_files(tmp_path_factory):
    """A valid 4x3 PFM with XOR-flipped bytes (in its data, or anywhere) and cut short: the outcome is
    asserted (issue 36: it was not). An intact header and whole data: the map, each float as its
    (flipped) little-endian bytes say, rows top to bottom; an intact header and data cut short: a
    DataFormatError saying truncated; a damaged header: a DataFormatError or a float32 map of a
    size the file holds. Nothing else (no other exception)."""
    from dualexpo.data import io

    d = tmp_path_factory.mktemp("pfm2")
    want = np.arange(12, dtype=np.float32).reshape(3, 4)
    io.write_pfm(d / "ok.pfm", want)
    good = (d / "ok.pfm").read_bytes()
    head = len(b"Pf\n4 3\n-1.0\n")
    assert good[:head] == b"Pf\n4 3\n-1.0\n" and len(good) == head + 48
    assert np.array_equal(io.read_pfm(d / "ok.pfm"), want)  # known valid
    seen = _Reached()

    def one(call):
        flips, cut = call
        raw = bytearray(good)
        for i, byte in flips:
            raw[i] ^= byte
        raw = bytes(raw[: len(raw) - cut])
        (d / "m.pfm").write_bytes(raw)
        try:
            a = io.read_pfm(d / "m.pfm")
        except io.DataFormatError as e:
            a, error = None, str(e)
        intact = raw[:head] == good[:head]
        if intact and cut == 0:
            assert a is not None, error
            by_hand = np.frombuffer(raw[head:], "<f4").reshape(3, 4)[::-1]
            assert a.dtype == np.float32 and np.array_equal(a, by_hand, equal_nan=True), (flips, a)
            return True
        if intact:
            assert a is None and "truncated" in error, (cut, a)
        elif a is not None:
            assert a.dtype == np.float32 and a.ndim in (2, 3) and 4 * a.size <= len(raw), (flips, cut, a.shape)
        return False

    flip = st.tuples(st.integers(0, len(good) - 1), st.integers(1, 255))

    @FUZZ
    @given(
        st.tuples(st.lists(st.tuples(st.integers(head, len(good) - 1), st.integers(1, 255)), max_size=8), st.just(0)),
        st.tuples(st.lists(flip, max_size=8), st.integers(0, len(good))),
    )
    def run(valid, anything):
        seen.both(one, valid, anything)

    run()
    seen.check("PFM with an intact header")


_CALIB_KEYS = ["width", "height", "focal_px", "baseline_m", "cx", "cy", "fps"]


@st.composite
def _valid_calib(draw):
    """A whole calibration, its numbers as numbers or (one of them) as a string."""
    d = {
        "width": draw(st.integers(1, 5000)),
        "height": draw(st.integers(1, 5000)),
        "focal_px": draw(st.floats(1e-3, 1e5)),
        "baseline_m": draw(st.floats(1e-4, 10.0)),
        "cx": draw(st.floats(-1e4, 1e4)),
        "cy": draw(st.floats(-1e4, 1e4)),
    }
    if draw(st.booleans()):
        d["fps"] = draw(st.floats(0.1, 1000))
    if draw(st.booleans()):
        k = draw(st.sampled_from(sorted(d)))
        d[k] = str(d[k])
    return d


# What a calibration must refuse in each of the four fields that must be > 0 (and finite everywhere).
_EDGES = [0, -1, -0.5, 0.0, -2000, float("nan"), float("inf"), "x", None]


@st.composite
def _near_valid_calib(draw):
    """A whole calibration with one value replaced by an edge case (0, negative, NaN, inf, a string,
    None) or its key dropped."""
    d = draw(_valid_calib())
    k = draw(st.sampled_from(_CALIB_KEYS))
    if draw(st.integers(0, 4)) == 0:
        d.pop(k, None)
    else:
        d[k] = draw(st.sampled_from(_EDGES))
    return d


def test_calibration_parser():
    """Any dictionary: a calibration or a DataFormatError; an accepted one holds the values given,
    finite, with width, height, focal length and baseline > 0. Each example runs a valid calibration
    (which must be accepted), one with an edge case in one field, and an arbitrary dictionary; every
    edge case in each field that must be > 0 is refused (issue 36: a parser that let a baseline of 0
    through passed)."""
    from dualexpo.data import Calib
    from dualexpo.data.io import DataFormatError

    good = {"width": 64, "height": 32, "focal_px": 100.0, "baseline_m": 0.2, "cx": 32, "cy": 16}
    c = Calib.from_dict(good)  # known valid
    assert (c.width, c.height, c.focal_px, c.baseline_m, c.cx, c.cy, c.fps) == (64, 32, 100.0, 0.2, 32.0, 16.0, 10.0)
    for k in ("width", "height", "focal_px", "baseline_m"):
        for v in _EDGES:
            # An infinite width or height (int(inf) raised a bare OverflowError) is a named error too.
            with pytest.raises(DataFormatError, match=k):
                Calib.from_dict({**good, k: v})
    seen = _Reached()

    def one(d):
        c = _call(Calib.from_dict, d)
        if c is None:
            return False
        assert c.width > 0 and c.height > 0 and c.focal_px > 0 and c.baseline_m > 0, (d, c)
        vals = (c.width, c.height, c.focal_px, c.baseline_m, c.cx, c.cy, c.fps)
        assert all(math.isfinite(v) for v in vals), (d, c)
        assert (c.width, c.height) == (int(d["width"]), int(d["height"])), (d, c)
        assert (c.focal_px, c.baseline_m, c.cx, c.cy) == tuple(
            float(d[k]) for k in ("focal_px", "baseline_m", "cx", "cy")
        )
        return True

    anything = st.dictionaries(
        st.sampled_from(_CALIB_KEYS), st.one_of(floats, st.integers(-5, 5000), st.text(max_size=5), st.none())
    )

    @FUZZ
    @given(_valid_calib(), _near_valid_calib(), anything)
    def run(valid, edge, anything):
        seen.both(one, valid, edge)
        one(anything)

    run()
    seen.check("calibration")


def _mutated(raw: bytes, noise: bytes) -> bytes:
    b = bytearray(raw)
    for i, byte in enumerate(noise[: len(b)]):
        b[(i * 131 + (noise[0] if noise else 0)) % len(b)] ^= byte
    cut = (noise[-1] * 3) % (len(b) // 2) if noise else 0
    return bytes(b[: len(b) - cut])


@FUZZ
@given(st.binary(min_size=0, max_size=64))
def test_npy_reader_on_mutated_valid_files(tmp_path_factory, noise):
    from dualexpo.data import io

    d = tmp_path_factory.mktemp("npy")
    np.save(d / "ok.npy", np.arange(24, dtype=np.float32).reshape(2, 4, 3))
    (d / "m.npy").write_bytes(_mutated((d / "ok.npy").read_bytes(), noise))
    a = _call(io.read_npy, d / "m.npy")
    if a is not None:
        assert a.dtype != object


@FUZZ
@given(st.binary(min_size=0, max_size=64))
def test_exr_reader_on_mutated_valid_files(tmp_path_factory, noise):
    from dualexpo.data import io

    d = tmp_path_factory.mktemp("exr")
    io.write_exr(d / "ok.exr", np.arange(8 * 6 * 3, dtype=np.float32).reshape(8, 6, 3))
    (d / "m.exr").write_bytes(_mutated((d / "ok.exr").read_bytes(), noise))
    a = _call(io.read_exr, d / "m.exr")
    if a is not None:
        assert a.dtype == np.float32 and a.ndim in (2, 3)
