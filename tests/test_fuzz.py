"""Property-based fuzzing of the entry points that take outside input: whatever comes in, the result
is a value or a DualExpoError / TypeError / ValueError, never a crash or a Rust panic (pyo3 raises
PanicException, which is none of those)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st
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


@FUZZ
@given(
    hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=9)),
    st.one_of(st.none(), st.integers(-3, 20)),
    st.integers(-2, 5),
    st.one_of(st.none(), st.tuples(*[st.integers(-3, 12)] * 4)),
    floats,
    floats,
)
def test_metrics_survive_anything(img, bits, stride, roi, lo, hi):
    m = _call(metrics.metrics, img, bits=bits, roi=roi, stride=stride, low_threshold=lo, high_threshold=hi)
    if m is not None:
        assert -1 <= m.S <= 1 and 0 <= m.L <= 1 and 0 <= m.H <= 1 and m.n > 0


@FUZZ
@given(
    hnp.arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40))).map(
        lambda a: a[:, ::2] if a.shape[1] > 1 else a
    ),
    st.integers(1, 3),
)
def test_strided_views_match_copies(img, stride):
    assert metrics.metrics(img, stride=stride) == metrics.metrics(np.ascontiguousarray(img), stride=stride)


@FUZZ
@given(
    floats,
    floats,
    st.tuples(floats, floats, floats),
    st.tuples(floats, floats, floats),
    floats,
    floats,
    floats,
    floats,
    floats,
)
def test_adec_step_survives_anything(e1, e2, m1, m2, alpha, tau_h, gap, ev_min, ev_max):
    s = _call(adec.step_from_metrics, e1, e2, m1, m2, alpha=alpha, tau_h=tau_h, gap=gap, ev_min=ev_min, ev_max=ev_max)
    if s is not None:
        assert math.isfinite(s.e1) and math.isfinite(s.e2) and ev_min <= s.e1 <= ev_max and ev_min <= s.e2 <= ev_max


@FUZZ
@given(
    st.sampled_from(["physical", "paper"]),
    st.integers(-2, 20),
    floats,
    floats,
    floats,
    floats,
    floats,
    floats,
    hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=1, max_dims=4, min_side=0, max_side=6),
        elements=st.one_of(st.floats(-1, 1e6, width=32), st.sampled_from([np.nan, np.inf, -np.inf])),
    ),
    floats,
    st.integers(0, 2**64 - 1),
)
def test_capture_survives_anything(recipe, bits, ref, tmin, tmax, gmax, spre, spost, rad, ev, seed):
    cam = _call(
        CameraModel,
        recipe=recipe,
        bits=bits,
        exposure_ref_s=ref,
        shutter_min_s=tmin,
        shutter_max_s=tmax,
        gain_max=gmax,
        sigma_pre=spre,
        sigma_post=spost,
    )
    if cam is None:
        cam = CameraModel(recipe=recipe)
    img = _call(capture, rad, ev, cam, seed=seed)
    if img is not None:
        assert img.shape == rad.shape and int(img.max(initial=0)) <= cam.max_level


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


@FUZZ
@given(st.binary(min_size=0, max_size=200))
def test_pfm_reader_on_mutated_valid_files(tmp_path_factory, noise):
    from dualexpo.data import io

    d = tmp_path_factory.mktemp("pfm2")
    io.write_pfm(d / "ok.pfm", np.arange(12, dtype=np.float32).reshape(3, 4))
    raw = bytearray((d / "ok.pfm").read_bytes())
    for i, byte in enumerate(noise[: len(raw)]):
        raw[(i * 7) % len(raw)] ^= byte
    (d / "m.pfm").write_bytes(bytes(raw[: len(raw) - (noise[0] % 10 if noise else 0)]))
    _call(io.read_pfm, d / "m.pfm")


@FUZZ
@given(
    st.dictionaries(
        st.sampled_from(["width", "height", "focal_px", "baseline_m", "cx", "cy", "fps"]),
        st.one_of(floats, st.integers(-5, 5000), st.text(max_size=5), st.none()),
    )
)
def test_calibration_parser(d):
    from dualexpo.data import Calib

    c = _call(Calib.from_dict, d)
    if c is not None:
        assert c.width > 0 and c.focal_px > 0 and c.baseline_m > 0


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
