"""Calibration files and image bit depths as ``read_calib`` and ``read_image`` take them (issue 36): one
parser layer that normalises every format (byte-order mark, CRLF, spaces, numbers as strings, nested
lists) into one ``StereoCalib``, then checks it; a wrong file is a named error naming ``calib`` and the
file, never a silent default or a raw traceback. Each test's docstring names the issue row it guards."""

import json
import warnings

import cv2
import numpy as np
import pytest

from dualexpo import depthio
from dualexpo.cli import main
from dualexpo.data.io import DataFormatError
from dualexpo.errors import DualExpoError, InvalidValueError

MIDDLEBURY = """cam0=[713.189 0 356.021; 0 713.189 238.263; 0 0 1]
cam1=[713.189 0 387.361; 0 713.189 238.263; 0 0 1]
doffs=31.34
baseline=178.089
width=707
height=481
"""
KITTI = (
    "P_rect_02: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 0\n"
    "P_rect_03: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 0\n"
)
K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return p


def _yaml(tmp_path, **values):
    p = tmp_path / "stereo.yaml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k, v in values.items():
        fs.write(k, v)
    fs.release()
    return p


def _middlebury_values(c):
    assert (c.focal_px, c.cx, c.cy) == (713.189, 356.021, 238.263)
    assert c.doffs == pytest.approx(31.34) and c.baseline_m == pytest.approx(0.178089)


def test_t_unit_m_of_zero_is_an_error_not_one_metre(tmp_path):
    """Row 6: ``T_unit_m: 0`` was read as 1 m (``or 1.0`` took 0 for missing), depths 1000x wrong."""
    t = np.array([[-120.0], [0.0], [0.0]])
    for unit in (0, -0.001, float("nan"), "furlong"):
        p = _yaml(tmp_path, K=np.array(K), T=t, T_unit_m=unit)
        with pytest.raises(InvalidValueError, match=r"calib: .*stereo\.yaml: T_unit_m: expected a finite number > 0"):
            depthio.read_calib(p)
    for unit in (0.001, "mm"):
        c = depthio.read_calib(_yaml(tmp_path, K=np.array(K), T=t, T_unit_m=unit))
        assert c.baseline_m == pytest.approx(0.12)
    assert depthio.read_calib(_yaml(tmp_path, K=np.array(K), T=t / 1000.0)).baseline_m == pytest.approx(0.12)


@pytest.mark.parametrize(
    "line, key",
    [
        ("doffs=nan", "doffs"),
        ("baseline=nan", "baseline"),
        ("baseline=inf", "baseline"),
        ("cam0=[nan 0 356.021; 0 713.189 238.263; 0 0 1]", "cam0"),
        ("cam0=[713.189 0 nan; 0 713.189 238.263; 0 0 1]", "cam0"),
    ],
)
def test_middlebury_nan_is_an_error_not_zero(tmp_path, line, key):
    """Row 7: ``doffs=nan`` was read as 0 (the number pattern skipped ``nan``); NaN baselines and
    camera matrices are errors too."""
    k = line.split("=")[0]
    text = "".join(line + "\n" if row.startswith(k + "=") else row + "\n" for row in MIDDLEBURY.splitlines())
    p = _write(tmp_path, "calib.txt", text)
    with pytest.raises(InvalidValueError, match=rf"calib: .*calib\.txt: {key}.*expected .*finite.*found (nan|inf)"):
        depthio.read_calib(p)


@pytest.mark.parametrize("value", ["", "   ", "mm", "178.089 1"])
def test_middlebury_empty_baseline_is_a_named_error(tmp_path, value):
    """Row 10: an empty ``baseline=`` raised a bare IndexError."""
    p = _write(tmp_path, "calib.txt", MIDDLEBURY.replace("baseline=178.089", f"baseline={value}"))
    with pytest.raises(DataFormatError, match=r"calib: .*calib\.txt: baseline: expected (one number|numbers)"):
        depthio.read_calib(p)


def test_json_matrices_as_nested_or_flat_lists(tmp_path):
    """Row 11: ``"K": [[...]]`` in JSON raised cv2.error; it is read as the 3x3 camera matrix, as are a
    flat list of 9, an OpenCV matrix object, and T as a column."""
    j = tmp_path / "stereo.json"
    flat = sum(K, [])
    for k in (K, flat, {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d", "data": flat}):
        j.write_text(json.dumps({"K": k, "T": [[-0.12], [0], [0]]}))
        c = depthio.read_calib(j)
        assert (c.focal_px, c.cx, c.cy, c.doffs) == (500.0, 320.0, 240.0, 0.0)
        assert c.baseline_m == pytest.approx(0.12)
    for k, found in (([[500, 0, 320], [0, 500, 240]], "found 6"), ([[500, 0], [0, 500, 240], [0, 0, 1]], "equal")):
        j.write_text(json.dumps({"K": k, "baseline_m": 0.1}))
        with pytest.raises(DataFormatError, match=rf"calib: .*stereo\.json: K: expected .*{found}"):
            depthio.read_calib(j)


def test_json_missing_its_closing_brace_cannot_be_parsed(tmp_path):
    """Row 12: a JSON file without its closing brace raised SystemError from cv2.FileStorage."""
    j = _write(tmp_path, "stereo.json", '{"focal_px": 400, "baseline_m": 0.1, "cx": 10, "cy": 8')
    with pytest.raises(DataFormatError, match=r"calib: .*stereo\.json: cannot parse JSON: Expecting"):
        depthio.read_calib(j)


def test_middlebury_with_spaces_bom_and_crlf(tmp_path):
    """Row 24: ``cam0 = [...]`` (spaces around =) or a UTF-8 byte-order mark was refused as having "no
    cam0=[3x3] and baseline= lines"; both are read, as are CRLF line ends and spaces in brackets."""
    spaced = MIDDLEBURY.replace("=", " = ").replace("[", "[ ").replace("]", " ]").replace(";", " ; ")
    for name, raw in (
        ("spaced.txt", spaced.encode()),
        ("bom.txt", b"\xef\xbb\xbf" + MIDDLEBURY.encode()),
        ("crlf.txt", b"\xef\xbb\xbf" + spaced.replace("\n", "\r\n").encode()),
    ):
        _middlebury_values(depthio.read_calib(_write(tmp_path, name, raw)))
    # Without a doffs= line, doffs is what Middlebury defines it as: cam1's cx - cam0's cx.
    no_doffs = "".join(r + "\n" for r in MIDDLEBURY.splitlines() if not r.startswith("doffs"))
    _middlebury_values(depthio.read_calib(_write(tmp_path, "nodoffs.txt", no_doffs)))
    # KITTI and JSON take the same normalisation.
    c = depthio.read_calib(_write(tmp_path, "k.txt", b"\xef\xbb\xbf" + KITTI.replace(": ", " :  ").encode()))
    assert c.focal_px == pytest.approx(721.5377) and c.baseline_m == pytest.approx(384.38148 / 721.5377)
    j = json.dumps({"focal_px": 400, "baseline_m": 0.1, "cx": 10, "cy": 8}, indent=1).replace("\n", "\r\n")
    assert depthio.read_calib(_write(tmp_path, "s.json", b"\xef\xbb\xbf" + j.encode())).focal_px == 400.0


def test_numbers_written_as_strings(tmp_path):
    """Issue 36: numbers given as strings in JSON (``"baseline_m": "0.12"``) or YAML were not found
    ("needs ... baseline_m"); they are read as numbers."""
    j = tmp_path / "stereo.json"
    j.write_text(json.dumps({"focal_px": " 400 ", "baseline_m": "0.12", "cx": "10", "cy": 8, "doffs": "1.5"}))
    c = depthio.read_calib(j)
    assert (c.focal_px, c.baseline_m, c.cx, c.cy, c.doffs) == (400.0, 0.12, 10.0, 8.0, 1.5)
    j.write_text(json.dumps({"K": [[str(v) for v in row] for row in K], "T": ["-120", "0", "0"], "T_unit_m": "0.001"}))
    assert depthio.read_calib(j).baseline_m == pytest.approx(0.12)
    c = depthio.read_calib(_yaml(tmp_path, focal_px="400", baseline_m="0.12", cx=10.0, cy=8.0))
    assert (c.focal_px, c.baseline_m) == (400.0, 0.12)
    for bad in ("abc", None, True, [0.12]):
        j.write_text(json.dumps({"focal_px": 400, "baseline_m": bad, "cx": 10, "cy": 8}))
        with pytest.raises(DataFormatError, match=r"calib: .*stereo\.json: baseline_m: expected a number, found"):
            depthio.read_calib(j)


@pytest.mark.parametrize(
    "name, text, key",
    [
        ("s.json", {"focal_px": 0, "baseline_m": 0.1, "cx": 1, "cy": 1}, "focal_px"),
        ("s.json", {"focal_px": -400, "baseline_m": 0.1, "cx": 1, "cy": 1}, "focal_px"),
        ("s.json", {"focal_px": 400, "baseline_m": 0, "cx": 1, "cy": 1}, "baseline_m"),
        ("s.json", {"focal_px": 400, "baseline_m": -0.1, "cx": 1, "cy": 1}, "baseline_m"),
        # An explicit focal length of 0 is not replaced by K's (``f or K[0, 0]`` did).
        ("s.json", {"focal_px": 0, "K": K, "baseline_m": 0.1}, "focal_px"),
        ("s.json", {"K": [[0, 0, 320], [0, 0, 240], [0, 0, 1]], "baseline_m": 0.1}, r"K\[0, 0\]"),
        ("s.json", {"K": K, "T": [0, 0, 0]}, r"\|T\|"),
        ("s.json", {"focal_px": 400, "baseline_m": 0.1, "cx": 1, "cy": float("nan")}, "cy"),
        ("calib.txt", MIDDLEBURY.replace("baseline=178.089", "baseline=0"), "baseline"),
        ("calib.txt", MIDDLEBURY.replace("baseline=178.089", "baseline=-178"), "baseline"),
        ("calib.txt", MIDDLEBURY.replace("cam0=[713.189", "cam0=[0"), r"cam0\[0, 0\] \(focal length\)"),
        ("k.txt", KITTI.replace("P_rect_02: 7.215377e+02", "P_rect_02: 0"), r"P_rect_02\[0, 0\] \(focal length\)"),
        (
            "k.txt",
            KITTI.replace("P_rect_02", "X").replace("P_rect_03", "P_rect_02").replace("X", "P_rect_03"),
            r"baseline \(P_rect_02",
        ),
    ],
)
def test_zero_or_negative_focal_and_baseline_are_errors(tmp_path, name, text, key):
    """Issue 36: a zero or negative focal length or baseline is an error naming the file's own key (KITTI
    with f = 0 divided into a NaN baseline; a focal_px of 0 next to K was taken from K)."""
    p = _write(tmp_path, name, json.dumps(text) if isinstance(text, dict) else text)
    with pytest.raises(InvalidValueError, match=rf"calib: .*{name}: .*{key}.*expected a finite number"):
        depthio.read_calib(p)


@pytest.mark.parametrize(
    "name, text, words",
    [
        ("e.json", "", "cannot parse JSON"),
        ("e.yaml", "", "cannot parse YAML"),
        ("e.txt", "", "empty file"),
        ("b.yaml", "%YAML:1.0\nK: [1, 2\n", "cannot parse YAML/XML: line 2"),
        ("l.json", "[1, 2, 3]", "expected a JSON object"),
        ("t.json", json.dumps({"K": K, "T": [1, 2]}), "T: expected 3 numbers"),
        ("m.json", json.dumps({"K": K}), "found no baseline_m"),
        ("m.json", json.dumps({"focal_px": 400, "baseline_m": 0.1}), "found no cx"),
        ("m.yaml", "%YAML:1.0\nfocal_px: 400.\n", "found no cx"),
        ("g.txt", b"\x89PNG\r\n\x1a\n\x00\x00", "expected a Middlebury"),
        ("calib.txt", MIDDLEBURY.replace("baseline=178.089\n", ""), "expected a baseline= line"),
        ("calib.txt", MIDDLEBURY.replace("cam0=[713.189 0", "cam0=[713.189"), "3x3 camera matrix"),
        ("calib.txt", MIDDLEBURY.replace("doffs=31.34", "doffs=31,34"), "doffs: expected one number"),
        ("calib.txt", MIDDLEBURY.replace("doffs=31.34", "doffs=3l.34"), "doffs: expected numbers, found '3l.34'"),
        ("k.txt", KITTI.replace(" 2.199936e+00", ""), "P_rect_03: expected 12 numbers"),
        ("k.txt", KITTI.splitlines()[0] + "\n", "expected a P_rect_03: row"),
        ("k.txt", KITTI.replace("0 7.215377e+02", "0 abc", 1), "P_rect_02: expected numbers, found 'abc'"),
    ],
)
def test_every_wrong_file_is_a_named_error(tmp_path, name, text, words):
    """Issue 36: a wrong calibration is a ``DataFormatError`` or ``InvalidValueError`` naming calib, the
    file and what was expected, never a raw IndexError, cv2.error or SystemError."""
    p = _write(tmp_path, name, text)
    with pytest.raises(DualExpoError) as e:
        depthio.read_calib(p)
    assert isinstance(e.value, (DataFormatError, InvalidValueError))
    msg = str(e.value)
    assert msg.startswith("calib: ") and name in msg and words in msg, msg


def test_stereo_calib_checks_what_it_is_given():
    """Issue 36: ``StereoCalib`` itself checks its fields (the backstop of every format)."""
    c = depthio.StereoCalib(np.float32(100.0), 0.5, 1, 2)
    assert type(c.focal_px) is float and type(c.cx) is float and c.doffs == 0.0
    for kw, key in (({"focal_px": 0.0}, "focal_px"), ({"baseline_m": np.nan}, "baseline_m"), ({"cx": "a"}, "cx")):
        args = {"focal_px": 100.0, "baseline_m": 0.5, "cx": 0.0, "cy": 0.0, "doffs": 0.0, **kw}
        with pytest.raises(InvalidValueError, match=rf"calib: {key}: expected a finite number"):
            depthio.StereoCalib(**args)
    with pytest.raises(InvalidValueError, match=r"calib: x\.txt: doffs: expected a finite number, got inf"):
        depthio.StereoCalib(1.0, 1.0, 0.0, 0.0, float("inf"), "x.txt")


def test_calib_module_imports_no_depthio():
    """Issue 36: the parser lives in ``dualexpo.calib``; depthio re-exports it (no import circle)."""
    import dualexpo.calib as calib

    assert depthio.read_calib is calib.read_calib and depthio.StereoCalib is calib.StereoCalib
    assert "depthio" not in open(calib.__file__).read().split('"""', 2)[2]


def test_16_bit_file_with_low_values_warns(tmp_path):
    """Row 8: a 16-bit PNG holding 0..255 (every pixel comes out 0) or 12-bit data 0..4095 read without
    bits (16x darker) gave no sign; it warns, naming the file's maximum and ``bits``, values unchanged."""
    p = tmp_path / "g16.png"
    cv2.imwrite(str(p), np.arange(256, dtype=np.uint16).reshape(16, 16))
    with pytest.warns(UserWarning, match=r"maximum value is 255.*--bits / bits=8"):
        assert depthio.read_image(p).max() == 0
    assert depthio.read_image(p, bits=8).tolist() == np.arange(256).reshape(16, 16).tolist()
    cv2.imwrite(str(p), np.full((4, 4), 4095, np.uint16))
    for bits in (None, 16):
        with pytest.warns(UserWarning, match=r"maximum value is 4095.*bits=12"):
            assert depthio.read_image(p, bits=bits).max() == 15
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert depthio.read_image(p, bits=12).max() == 255
        cv2.imwrite(str(p), np.full((4, 4), 4096, np.uint16))
        assert depthio.read_image(p).max() == 16


@pytest.mark.parametrize("bits", [0, -1, 17, 99, 2.5, True, "12"])
def test_bits_out_of_range_is_an_error(tmp_path, bits):
    """Row 25: ``bits=99`` or ``bits=0`` with an 8-bit input was accepted in silence."""
    p = tmp_path / "g8.png"
    cv2.imwrite(str(p), np.full((4, 4), 200, np.uint8))
    with pytest.raises(InvalidValueError, match=r"bits: expected None or an integer 1\.\.16"):
        depthio.read_image(p, bits=bits)


def test_bits_beyond_an_8_bit_file_is_an_error(tmp_path):
    """Row 25: an 8-bit file read with bits > 8 is an error naming bits; 1..8 or None read it as it is."""
    p = tmp_path / "g8.png"
    cv2.imwrite(str(p), np.full((4, 4), 200, np.uint8))
    with pytest.raises(InvalidValueError, match=r"bits: .*g8\.png' is an 8-bit image: expected None or 1\.\.8, got 12"):
        depthio.read_image(p, bits=12)
    for bits in (None, 8, np.int64(8)):
        assert depthio.read_image(p, bits=bits).max() == 200


def test_cli_exits_2_on_a_wrong_calibration_or_bits(tmp_path, capsys):
    """Rows 10, 12 and 25 through ``dualexpo depth``: the named error and its exit code, no traceback."""
    img = tmp_path / "l.png"
    cv2.imwrite(str(img), np.full((32, 64), 100, np.uint8))
    j = _write(tmp_path, "stereo.json", '{"focal_px": 400, "baseline_m": 0.1')
    m = _write(tmp_path, "calib.txt", MIDDLEBURY.replace("baseline=178.089", "baseline="))
    base = ["depth", "--method", "sgm", "--left1", str(img), "--right1", str(img), "--out", str(tmp_path / "d.pfm")]
    # A file that is not what it says is a failed run (exit 1), a value out of range a wrong use (exit 2).
    for extra, code, words in (
        (["--calib", str(j)], 1, "cannot parse JSON"),
        (["--calib", str(m)], 1, "baseline: expected one number"),
        (["--bits", "99"], 2, "bits: expected None or an integer 1..16"),
        (["--bits", "12"], 2, "is an 8-bit image"),
    ):
        assert main([*base, *extra]) == code, extra
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (extra, err[-300:])
