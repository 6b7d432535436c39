"""Bad files end to end: OpenEXR and .npy readers (truncated, corrupt, huge headers, objects), and
radiance maps through ``scenes.load_radiance``."""

import numpy as np
import OpenEXR  # noqa: F401  (a dev dependency: a missing package fails, not skips)
import pytest

from dualexpo import scenes
from dualexpo.data import io
from dualexpo.errors import DualExpoError, InvalidValueError


def _rgb(h=12, w=20):
    return np.random.default_rng(0).random((h, w, 3)).astype(np.float32) * 100


def test_exr_round_trip_and_radiance(tmp_path):
    a = _rgb()
    io.write_exr(tmp_path / "r.exr", a)
    assert np.array_equal(io.read_exr(tmp_path / "r.exr"), a)
    assert np.array_equal(scenes.load_radiance(tmp_path / "r.exr"), a)
    g = a[..., 1].copy()
    io.write_exr(tmp_path / "g.exr", g)
    assert np.array_equal(io.read_exr(tmp_path / "g.exr"), g)
    # A gray map becomes RGB radiance.
    assert np.array_equal(scenes.load_radiance(tmp_path / "g.exr"), np.repeat(g[..., None], 3, axis=2))
    assert not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize("cut", [0.1, 0.5, 0.95])
def test_truncated_exr_is_a_named_error(tmp_path, cut):
    io.write_exr(tmp_path / "r.exr", _rgb(64, 64))
    raw = (tmp_path / "r.exr").read_bytes()
    (tmp_path / "t.exr").write_bytes(raw[: int(len(raw) * cut)])
    with pytest.raises(io.DataFormatError, match="t.exr"):
        io.read_exr(tmp_path / "t.exr")
    with pytest.raises(DualExpoError, match="t.exr"):
        scenes.load_radiance(tmp_path / "t.exr")


def test_corrupt_exr_and_nan_radiance(tmp_path):
    (tmp_path / "junk.exr").write_bytes(b"v/1\x01" + b"\x00garbage" * 20)
    with pytest.raises(io.DataFormatError, match="junk.exr"):
        io.read_exr(tmp_path / "junk.exr")
    with pytest.raises(io.DataFormatError, match="missing"):
        io.read_exr(tmp_path / "none.exr")
    bad = _rgb()
    bad[3, 4, 1] = np.nan
    io.write_exr(tmp_path / "nan.exr", bad)
    with pytest.raises(InvalidValueError, match="non-finite"):
        scenes.load_radiance(tmp_path / "nan.exr")
    bad[3, 4, 1] = -1.0
    io.write_exr(tmp_path / "neg.exr", bad)
    with pytest.raises(InvalidValueError, match="negative"):
        scenes.load_radiance(tmp_path / "neg.exr")


def _npy_header(shape, dtype="<f4"):
    h = {"descr": dtype, "fortran_order": False, "shape": shape}
    text = repr(h).encode() + b" " * 10 + b"\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text


def test_npy_with_a_huge_header_is_refused_before_allocating(tmp_path):
    p = tmp_path / "huge.npy"
    p.write_bytes(_npy_header((1 << 20, 1 << 20, 3)) + b"\x00" * 64)
    with pytest.raises(io.DataFormatError, match="claims"):
        io.read_npy(p)
    p.write_bytes(_npy_header((1000, 1000, 3)) + b"\x00" * 64)
    with pytest.raises(io.DataFormatError, match="truncated .npy"):
        io.read_npy(p)
    with pytest.raises(io.DataFormatError, match="truncated"):
        scenes.load_radiance(p)


def test_npy_with_objects_or_garbage(tmp_path):
    p = tmp_path / "obj.npy"
    np.save(p, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(io.DataFormatError, match="objects"):
        io.read_npy(p)
    (tmp_path / "g.npy").write_bytes(b"\x93NUMPY\x01\x00\x10\x00{'descr': 1!!}\n")
    with pytest.raises(io.DataFormatError, match="g.npy"):
        io.read_npy(tmp_path / "g.npy")
    a = _rgb(5, 6)
    np.save(tmp_path / "ok.npy", a)
    assert np.array_equal(io.read_npy(tmp_path / "ok.npy"), a)


def test_npy_header_that_breaks_the_tokenizer(tmp_path):
    """Found by fuzzing: an unclosed bracket in the header made numpy raise tokenize.TokenError."""
    text = b"{'descr': '<f4', 'fortran_order': False, 'shape': (2, 4, 3"
    text += b" " * (64 - 10 - len(text) - 1) + b"\n"
    (tmp_path / "t.npy").write_bytes(b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text + b"\x00" * 96)
    with pytest.raises(io.DataFormatError, match="t.npy"):
        io.read_npy(tmp_path / "t.npy")


def test_huge_sizes_are_refused_before_allocating():
    from dualexpo import data
    from dualexpo.errors import ShapeError

    with pytest.raises(ShapeError, match="8192"):
        scenes.generated(height=100_000, width=100_000)
    with pytest.raises(InvalidValueError, match="size"):
        data.synthetic_video(0, 1, (100_000, 100_000))
    with pytest.raises(InvalidValueError, match="size"):
        data.generate("/nonexistent-never-written", "train", videos=1, frames=1, size=(0, 10), progress=False)
