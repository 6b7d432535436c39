"""Stereo calibrations as ``read_calib`` reads them: a Middlebury ``calib.txt``, a KITTI calibration
(``calib_cam_to_cam.txt`` or an object-benchmark calib) or an OpenCV YAML/XML/JSON file, each turned into
one :class:`StereoCalib` and then checked.

Normalised before parsing, in every format: a UTF-8 (or UTF-16) byte-order mark, CRLF and CR line ends,
spaces around ``=`` and ``:`` and inside brackets; in JSON and YAML, numbers written as strings (``"0.12"``)
and matrices written as nested or flat lists (``"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``) or as OpenCV
matrices. Checked after: focal length and baseline finite and > 0, cx, cy and doffs finite, a known unit for
``T``. A file that breaks any of these raises a named error naming ``calib``, the file, the key, what was
expected and what was found: ``DataFormatError`` when the file is not what it says (no such key, not a
number, cannot be parsed), ``InvalidValueError`` when a value is out of range. Nothing is defaulted in
silence: the only defaults are documented ones (``doffs`` 0 outside Middlebury, ``T`` in metres).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from .data.io import DataFormatError
from .errors import InvalidValueError

__all__ = ["StereoCalib", "read_calib"]

# The units ``T_unit_m`` may name instead of giving metres per unit of ``T``.
T_UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclass(frozen=True)
class StereoCalib:
    """A rectified pair: focal length and principal point (px), baseline (m), ``doffs`` (px) and the
    file it came from (``source``, for messages). Checked on construction: ``focal_px`` and
    ``baseline_m`` finite numbers > 0, ``cx``, ``cy`` and ``doffs`` finite numbers; each is stored as a
    Python float."""

    focal_px: float
    baseline_m: float
    cx: float
    cy: float
    doffs: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        where = f"calib: {self.source}: " if self.source else "calib: "
        for name in ("focal_px", "baseline_m", "cx", "cy", "doffs"):
            v = getattr(self, name)
            positive = name in ("focal_px", "baseline_m")
            expected = "a finite number > 0" if positive else "a finite number"
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise InvalidValueError(f"{where}{name}: expected {expected}, got {v!r}") from None
            if isinstance(v, (bool, np.bool_)) or not math.isfinite(f) or (positive and f <= 0):
                raise InvalidValueError(f"{where}{name}: expected {expected}, got {v!r}")
            object.__setattr__(self, name, f)


def _show(value: Any) -> str:
    """``value`` as a message quotes it: JSON's spelling for null, at most 80 characters."""
    s = "null" if value is None else repr(value)
    return s if len(s) <= 80 else s[:77] + "..."


def _number(value: Any, key: str, path: str) -> float:
    """``value`` (a number, or a number written as a string) as a float. NaN and infinities pass:
    ``_finite`` checks the range after."""
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
    elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    raise DataFormatError(f"calib: {path}: {key}: expected a number, found {_show(value)}")


def _finite(value: float, key: str, path: str, unit: str, positive: bool = False, hint: str = "") -> float:
    """``value`` where it is finite (and > 0 with ``positive``), else an ``InvalidValueError``."""
    if not math.isfinite(value) or (positive and value <= 0):
        expected = "a finite number > 0" if positive else "a finite number"
        raise InvalidValueError(f"calib: {path}: {key}: expected {expected} ({unit}), found {float(value)!r}{hint}")
    return value


def _array(value: Any, key: str, path: str) -> np.ndarray:
    """A matrix given as a nested or flat list (of numbers or numeric strings), an OpenCV matrix
    (``{"rows": r, "cols": c, "data": [...]}``) or an array, as float64; its entries are finite."""
    if isinstance(value, dict) and {"rows", "cols", "data"} <= set(value):
        data = _array(value["data"], key, path).ravel()
        rows, cols = _number(value["rows"], f"{key}.rows", path), _number(value["cols"], f"{key}.cols", path)
        if not (rows * cols == data.size and rows > 0 and rows.is_integer() and cols.is_integer()):
            raise DataFormatError(
                f"calib: {path}: {key}: expected rows x cols = {rows:g} x {cols:g} numbers in data, found {data.size}"
            )
        return data.reshape(int(rows), int(cols))
    if isinstance(value, np.ndarray):
        arr = value.astype(np.float64)
    elif isinstance(value, (list, tuple)):

        def numbers(v):
            return [numbers(x) for x in v] if isinstance(v, (list, tuple)) else _number(v, key, path)

        try:
            arr = np.array(numbers(value), dtype=np.float64)
        except ValueError:
            raise DataFormatError(
                f"calib: {path}: {key}: expected a matrix with rows of equal length, found {_show(value)}"
            ) from None
    else:
        raise DataFormatError(f"calib: {path}: {key}: expected a matrix (a list of numbers), found {_show(value)}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        at = tuple(int(i) for i in bad[0])
        raise InvalidValueError(
            f"calib: {path}: {key}: expected finite numbers, found {float(arr[at])!r} at index {at}"
        )
    return arr


def _camera_matrix(value: Any, key: str, path: str) -> np.ndarray:
    """A 3x3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, given as 9 numbers in any shape."""
    k = _array(value, key, path)
    if k.size != 9:
        raise DataFormatError(
            f"calib: {path}: {key}: expected a 3x3 camera matrix (9 numbers), found {k.size} of shape {k.shape}"
        )
    return k.reshape(3, 3)


def _tokens(value: str, key: str, path: str) -> List[float]:
    """The numbers of a text value such as ``[713.189 0 356.021; 0 713.189 238.263; 0 0 1]``: brackets,
    ``;``, ``,`` and spaces separate them; anything else is an error, ``nan`` a number to check."""
    out = []
    for t in re.split(r"[\s,;\[\]]+", value):
        if t:
            try:
                out.append(float(t))
            except ValueError:
                raise DataFormatError(f"calib: {path}: {key}: expected numbers, found {t!r} in {value!r}") from None
    return out


def _one(value: str, key: str, path: str, unit: str) -> float:
    """The single number of a text value, e.g. ``baseline=178.089``."""
    nums = _tokens(value, key, path)
    if len(nums) != 1:
        found = "an empty value" if not value.strip() else f"{len(nums)} numbers in {value!r}"
        raise DataFormatError(f"calib: {path}: {key}: expected one number ({unit}), found {found}")
    return nums[0]


def _key_values(text: str, sep: str) -> Dict[str, str]:
    """``key <sep> value`` lines as a dict, spaces around key and value dropped (the last line of a key wins)."""
    kv = {}
    for line in text.splitlines():
        if sep in line:
            k, v = line.split(sep, 1)
            kv[k.strip()] = v.strip()
    return kv


def _middlebury(text: str, path: str) -> StereoCalib:
    """Middlebury 2014 ``calib.txt``: ``cam0=[f 0 cx; 0 f cy; 0 0 1]``, ``baseline=`` (mm) and ``doffs=``
    (px; where the line is missing, cam1's cx - cam0's cx, the quantity doffs is, else 0)."""
    kv = _key_values(text, "=")
    for need in ("cam0", "baseline"):
        if need not in kv:
            raise DataFormatError(f"calib: {path}: expected a {need}= line (Middlebury calib.txt), found none")
    k0 = _camera_matrix(_tokens(kv["cam0"], "cam0", path), "cam0", path)
    f = _finite(k0[0, 0], "cam0[0, 0] (focal length)", path, "px", positive=True)
    baseline_mm = _finite(_one(kv["baseline"], "baseline", path, "mm"), "baseline", path, "mm", positive=True)
    if "doffs" in kv:
        doffs = _finite(_one(kv["doffs"], "doffs", path, "px"), "doffs", path, "px")
    elif "cam1" in kv:
        doffs = _camera_matrix(_tokens(kv["cam1"], "cam1", path), "cam1", path)[0, 2] - k0[0, 2]
    else:
        doffs = 0.0
    return StereoCalib(f, baseline_mm / 1000.0, k0[0, 2], k0[1, 2], doffs, path)


def _kitti(text: str, path: str) -> StereoCalib:
    """KITTI ``calib_cam_to_cam.txt`` (``P_rect_02:`` / ``P_rect_03:``) or an object-benchmark calib
    (``P2:`` / ``P3:``), each a 3x4 projection of 12 numbers: B = (P2[0, 3] - P3[0, 3]) / f (m)."""
    rows = _key_values(text, ":")
    for a, b in (("P_rect_02", "P_rect_03"), ("P2", "P3")):
        if a not in rows:
            continue
        if b not in rows:
            raise DataFormatError(f"calib: {path}: expected a {b}: row beside {a}: (KITTI), found none")
        p = {}
        for name in (a, b):
            nums = _tokens(rows[name], name, path)
            if len(nums) != 12:
                raise DataFormatError(
                    f"calib: {path}: {name}: expected 12 numbers (a 3x4 projection, KITTI), found {len(nums)}"
                )
            p[name] = _array(nums, name, path).reshape(3, 4)
        f = _finite(p[a][0, 0], f"{a}[0, 0] (focal length)", path, "px", positive=True)
        baseline = (p[a][0, 3] - p[b][0, 3]) / f
        key = f"baseline ({a}[0, 3] - {b}[0, 3]) / f"
        _finite(baseline, key, path, "m", positive=True, hint=f" ({a} should be the left camera)")
        return StereoCalib(f, baseline, p[a][0, 2], p[a][1, 2], 0.0, path)
    raise DataFormatError(f"calib: {path}: expected P_rect_02:/P_rect_03: (or P2:/P3:) rows (KITTI), found none")


def _cv_reason(e: BaseException) -> str:
    """An OpenCV error's own words, without its source path: ``line 2: Missing , between the elements``."""
    cause = e.__cause__ or e.__context__ or e
    s = str(cause).strip()
    m = re.search(r"in function '\((\d+)\): (.*)'$", s)
    if m:
        return f"line {m[1]}: {m[2]}"
    m = re.search(r"error: \([-\d]+:([^)]*)\) (.*)", s)
    return f"{m[1]}: {m[2]}" if m else s[:200]


def _yaml(text: str, path: str) -> Dict[str, Any]:
    """An OpenCV FileStorage YAML or XML file as a dict: numbers as floats, strings as they are, matrices
    as arrays, sequences as lists, maps as dicts."""
    import cv2

    def value(node):
        if node.isInt() or node.isReal():
            return float(node.real())
        if node.isString():
            return node.string()
        if node.isMap():
            try:
                m = node.mat()
            except cv2.error:  # a map that is not an OpenCV matrix
                m = None
            return np.asarray(m, np.float64) if m is not None else {k: value(node.getNode(k)) for k in node.keys()}
        if node.isSeq():
            return [value(node.at(i)) for i in range(node.size())]
        return None

    flags = cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_AUTO
    try:
        fs = cv2.FileStorage(text, flags)
    except (cv2.error, SystemError) as e:  # OpenCV's bindings raise SystemError around a parse error
        raise DataFormatError(f"calib: {path}: cannot parse YAML/XML: {_cv_reason(e)}") from None
    try:
        root = fs.root()
        if not fs.isOpened() or not root.isMap():
            raise DataFormatError(f"calib: {path}: expected a YAML/XML map of keys (focal_px, K, T, ...), found none")
        return {k: value(fs.getNode(k)) for k in root.keys()}
    except (cv2.error, SystemError) as e:
        raise DataFormatError(f"calib: {path}: cannot read YAML/XML: {_cv_reason(e)}") from None
    finally:
        fs.release()


def _json(text: str, path: str) -> Dict[str, Any]:
    """A JSON object as a dict (Python's parser: its reason for a broken file is the message)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataFormatError(f"calib: {path}: cannot parse JSON: {e}") from None
    if not isinstance(d, dict):
        raise DataFormatError(
            f"calib: {path}: expected a JSON object of keys (focal_px, baseline_m, ...), found a {type(d).__name__}"
        )
    return d


def _t_unit_m(value: Any, path: str) -> float:
    """Metres per unit of ``T``: a finite number > 0 (or one as a string) or a unit name of ``T_UNITS_M``."""
    if isinstance(value, str) and value.strip().lower() in T_UNITS_M:
        return T_UNITS_M[value.strip().lower()]
    expected = f"a finite number > 0 (metres per unit of T, e.g. 0.001 for mm) or one of {', '.join(T_UNITS_M)}"
    try:
        u = _number(value, "T_unit_m", path)
    except DataFormatError:
        raise InvalidValueError(f"calib: {path}: T_unit_m: expected {expected}, found {_show(value)}") from None
    if not (math.isfinite(u) and u > 0):
        raise InvalidValueError(f"calib: {path}: T_unit_m: expected {expected}, found {u!r}")
    return u


def _opencv(d: Dict[str, Any], path: str, kind: str) -> StereoCalib:
    """The keys of an OpenCV YAML/XML/JSON calibration: ``focal_px`` (or ``fx``, or a 3x3 ``K`` /
    ``camera_matrix`` / ``M1``), ``cx`` and ``cy`` (or that matrix), ``baseline_m`` (or ``baseline``, m;
    or ``T``, the stereo translation, whose norm is taken in the unit ``T_unit_m`` says, default 1 m), and
    an optional ``doffs`` (px, default 0). A key given explicitly wins over the matrix; other keys are
    ignored."""

    def first(*names: str) -> Tuple[Optional[str], Any]:
        for n in names:
            if n in d:
                return n, d[n]
        return None, None

    kname, kval = first("K", "camera_matrix", "M1")
    k = _camera_matrix(kval, kname, path) if kname else None
    got: Dict[str, Tuple[str, float]] = {}
    fields = (("focal_px", ("focal_px", "fx"), (0, 0)), ("cx", ("cx",), (0, 2)), ("cy", ("cy",), (1, 2)))
    for field, names, at in fields:
        name, v = first(*names)
        if name is not None:
            got[field] = (name, _number(v, name, path))
        elif k is not None:
            got[field] = (f"{kname}[{at[0]}, {at[1]}]", float(k[at]))
    name, v = first("baseline_m", "baseline")
    if name is not None:
        got["baseline_m"] = (name, _number(v, name, path))
    elif "T" in d:
        t = _array(d["T"], "T", path)
        if t.size != 3:
            raise DataFormatError(
                f"calib: {path}: T: expected 3 numbers (the stereo translation), found {t.size} of shape {t.shape}"
            )
        unit = _t_unit_m(d["T_unit_m"], path) if "T_unit_m" in d else 1.0
        got["baseline_m"] = ("|T| x T_unit_m", float(np.linalg.norm(t)) * unit)
    missing = [
        need
        for field, need in (
            ("focal_px", "focal_px (or fx or K)"),
            ("cx", "cx (or K)"),
            ("cy", "cy (or K)"),
            ("baseline_m", "baseline_m (or T)"),
        )
        if field not in got
    ]
    if missing:
        raise DataFormatError(
            f"calib: {path}: expected focal_px (or fx or K), cx and cy (or K) and baseline_m (or T) "
            f"(OpenCV {kind}), found no {', '.join(missing)}"
        )
    units = {"focal_px": "px", "cx": "px", "cy": "px", "baseline_m": "m"}
    vals = {
        field: _finite(v, name, path, units[field], positive=field in ("focal_px", "baseline_m"))
        for field, (name, v) in got.items()
    }
    doffs = _finite(_number(d["doffs"], "doffs", path), "doffs", path, "px") if "doffs" in d else 0.0
    return StereoCalib(vals["focal_px"], vals["baseline_m"], vals["cx"], vals["cy"], doffs, path)


def _text(raw: bytes) -> str:
    """A calibration file's text with its byte-order mark dropped and its line ends made ``\\n``."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        text = raw.decode("utf-16", errors="replace")
    else:
        text = raw.decode("utf-8-sig", errors="replace")
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_calib(path: "str | os.PathLike") -> StereoCalib:
    """A stereo calibration from a Middlebury ``calib.txt`` (a ``cam0=`` line), a KITTI calibration
    (``P_rect_02:`` or ``P2:`` rows) or an OpenCV file: JSON (starts with ``{``, or ``.json``; read with
    Python's parser) or YAML/XML (``%YAML`` or ``<``, or ``.yml``/``.yaml``/``.xml``; read with OpenCV's
    FileStorage), told apart by content, then by extension. The text is normalised and the values checked
    as this module's docstring says; a file that fails raises ``DataFormatError`` or ``InvalidValueError``
    naming it."""
    path = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InvalidValueError(f"calib: {path!r} does not exist") from None
    except IsADirectoryError:
        raise InvalidValueError(f"calib: {path!r} is a folder, not a calibration file") from None
    text = _text(raw)
    head, ext = text.lstrip(), Path(path).suffix.lower()
    if re.search(r"^\s*cam0\s*=", text, flags=re.M):
        return _middlebury(text, path)
    if re.search(r"^\s*(P_rect_02|P2)\s*:", text, flags=re.M):
        return _kitti(text, path)
    if head.startswith("{") or (ext == ".json" and not head.startswith(("%YAML", "<"))):
        return _opencv(_json(text, path), path, "JSON")
    if ext in (".yml", ".yaml", ".xml") or head.startswith(("%YAML", "<")):
        return _opencv(_yaml(text, path), path, "YAML/XML")
    first = head.splitlines()[0] if head else ""
    raise DataFormatError(
        f"calib: {path}: expected a Middlebury calib.txt (cam0=), a KITTI calibration (P_rect_02: or P2:) or an "
        f"OpenCV YAML/XML/JSON file, found {'an empty file' if not head else f'first line {_show(first)}'}"
    )
