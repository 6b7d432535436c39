"""Property-based fuzzing of the stereo API and of the CLI's argument surface (issue 26): whatever
comes in, the stereo model returns a finite disparity of the input's size or raises a DualExpoError
(or MemoryError); the CLI returns 0, 1 or 2 (argparse's usage errors exit 2) with no traceback, and
an exit 0 leaves the output it promised.

40 examples per target in the suite (the stereo model's: one valid call and one arbitrary call each);
DUALEXPO_FUZZ_EXAMPLES=N for a longer budget (docs/reliability.md records the long runs). Left out of
the CLI fuzz, each for its own tests: `train`, `eval` and `demo` (any valid value starts minutes of
work) and `camera run --backend aravis` (needs cameras)."""

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualexpo.errors import DualExpoError

FUZZ = settings(
    max_examples=int(os.environ.get("DUALEXPO_FUZZ_EXAMPLES", "40")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large],
    database=None,
)
ALLOWED = (DualExpoError, MemoryError)

_MODEL = {}


def _tiny_net(cfg, fusion):
    """A network of ``cfg``'s structure with narrow layers, one iteration and seeded random weights
    (the long runs, DUALEXPO_FUZZ_NET=tiny): every line of the API at a fiftieth of the cost."""
    from dualexpo.stereo.model import RAFTStereo

    torch.manual_seed(0)
    return RAFTStereo(cfg.variant(widths=(8, 8, 8, 8), feat_dim=8, context_dim=8, hidden_dims=(8,), iters=1), fusion)


def _model():
    """The shipped compact model; with DUALEXPO_FUZZ_NET=tiny (the long runs) the same API over a
    network of compact's structure with narrow layers, one iteration and random weights, and flows
    on the images as they are: every line of the API runs, at a fiftieth of the cost."""
    if "m" not in _MODEL:
        from dualexpo.stereo import DualExposureStereo

        if os.environ.get("DUALEXPO_FUZZ_NET") == "tiny":
            from dualexpo.stereo.config import PRESETS, get_config

            _MODEL["m"] = DualExposureStereo(
                _tiny_net(get_config("compact"), PRESETS["shipped"].variant(flow_min_width=0))
            )
        else:
            _MODEL["m"] = DualExposureStereo.from_pretrained("compact", precision="float32")
    return _MODEL["m"]


SHAPES = [(16, 16, 3), (24, 20, 3), (16, 16), (16, 16, 1), (16, 16, 4), (0, 16, 3), (1, 1, 3), (15, 16, 3), (3,)]
TENSOR_SHAPES = [(1, 3, 16, 16), (2, 3, 16, 24), (3, 16, 16), (1, 1, 16, 16), (1, 16, 16, 3), (1, 3, 0, 16)]
NUMBERS = [None, 0, 1, -1, 0.5, 3.0, -2.5, 1e300, -1e300, float("nan"), float("inf"), True, "2", 10**40]


@st.composite
def image(draw, shape=None):
    kind = draw(
        st.sampled_from(["u8", "u8", "u8", "u16", "f32", "f64", "i32", "bool", "tensor", "list", "none", "str"])
    )
    if kind == "none":
        return None
    if kind == "str":
        return "left.png"
    if kind == "tensor":
        tshape = shape if shape is not None and len(shape) == 4 else draw(st.sampled_from(TENSOR_SHAPES))
        dtype = draw(st.sampled_from([torch.float32, torch.float64, torch.float16, torch.int32, torch.uint8]))
        t = torch.rand(tshape).to(dtype) if dtype.is_floating_point else torch.randint(0, 255, tshape, dtype=dtype)
        if dtype.is_floating_point and t.numel() and draw(st.booleans()):
            t.view(-1)[0] = draw(st.sampled_from([float("nan"), float("inf"), -1.0, 255.0]))
        return t
    shape = shape if shape is not None and len(shape) != 4 else draw(st.sampled_from(SHAPES))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.integers(0, 256, shape)
    a = {
        "u8": a.astype(np.uint8),
        "u16": (a * 257).astype(np.uint16),
        "f32": (a / 255).astype(np.float32),
        "f64": a.astype(np.float64),
        "i32": a.astype(np.int32),
        "bool": a > 127,
        "list": a.astype(np.uint8).tolist(),
    }[kind]
    if kind in ("f32", "f64") and a.size and draw(st.booleans()):
        a.reshape(-1)[0] = draw(st.sampled_from([np.nan, np.inf, -1.0]))
    if kind == "u8" and a.ndim >= 2 and draw(st.integers(0, 4)) == 0:
        a = a[:, ::-1]  # a negative-stride view
    return a


@st.composite
def calls(draw):
    left1 = draw(image())
    shape = getattr(left1, "shape", None)
    same = draw(st.integers(0, 9)) < 8  # mostly the same shape and kind for the other three
    images = [left1] + [draw(image(tuple(shape) if (same and shape is not None) else None)) for _ in range(3)]
    if draw(st.booleans()):
        images[2] = images[3] = None  # a single pair
    elif same and isinstance(left1, np.ndarray) and left1.dtype == np.uint8 and left1.ndim >= 2:
        images = [left1] + [
            draw(image(tuple(shape))) if draw(st.integers(0, 4)) == 0 else np.roll(left1, k, axis=1)
            for k in (-2, 1, -1)
        ]
    kw = {}
    if draw(st.booleans()):
        kw["ev1"], kw["ev2"] = draw(st.sampled_from(NUMBERS)), draw(st.sampled_from(NUMBERS))
    if draw(st.integers(0, 3)) == 0:
        kw["iters"] = draw(st.sampled_from([None, 0, 1, 2, -1, 1.5, "3", True, 10**9]))
    if draw(st.integers(0, 4)) == 0 and shape is not None and len(shape) >= 2:
        h, w = shape[:2]
        f = np.zeros((h, w, 2), np.float32)
        kw["flows"] = draw(
            st.sampled_from([(f, f), (f, None), f, (f[:1], f), (np.full_like(f, np.inf), f), (f.astype(int), f)])
        )
    return images, kw


@st.composite
def valid_calls(draw):
    """A call the model must answer: uint8 RGB or gray images of 16-32 px (or float tensors in [0, 1]),
    the right view shifted, one pair or a second one at half the level; maybe the exposures, the
    iterations and zero flows."""
    h, w = draw(st.integers(16, 32)), draw(st.integers(16, 32))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    dual = draw(st.booleans())
    kw = {}
    if draw(st.integers(0, 4)) == 0:
        t = torch.from_numpy(rng.random((draw(st.integers(1, 2)), 3, h, w), dtype=np.float32))
        images = [t, t.roll(-2, dims=3)] + ([t * 0.5, t.roll(-2, dims=3) * 0.5] if dual else [None, None])
    else:
        a = rng.integers(0, 256, (h, w) if draw(st.booleans()) else (h, w, 3)).astype(np.uint8)
        images = [a, np.roll(a, -2, axis=1)] + ([a // 2, np.roll(a // 2, -2, axis=1)] if dual else [None, None])
        if dual and draw(st.integers(0, 3)) == 0:
            f = np.zeros((h, w, 2), np.float32)
            kw["flows"] = (f, f)
    if dual and draw(st.booleans()):
        kw["ev1"], kw["ev2"] = draw(st.floats(-4, 4)), draw(st.floats(-4, 4))
    if draw(st.booleans()):
        kw["iters"] = draw(st.integers(1, 3))
    return images, kw


def test_the_stereo_model_survives_anything():
    """Any call: a finite disparity of the input's size or a named error. Each example runs one call
    drawn anywhere and one drawn valid, which must return a disparity (issue 36: 1-2 of 40 calls did,
    so a model that refused every image passed); at least 30 % of all calls return one."""
    seen = {"calls": 0, "answered": 0}

    def one(call, valid):
        images, kw = call
        seen["calls"] += 1
        try:
            out = _model()(*images, **kw)
        except ALLOWED as e:
            assert not valid, (f"a valid call was refused: {e}", [getattr(x, "shape", x) for x in images], kw)
            return
        seen["answered"] += 1
        left1 = images[0]
        if isinstance(left1, np.ndarray):
            assert isinstance(out, np.ndarray) and out.dtype == np.float32 and out.shape == left1.shape[:2]
            assert np.isfinite(out).all()
        else:
            assert torch.is_tensor(out) and out.shape[-2:] == left1.shape[-2:] and bool(torch.isfinite(out).all())

    @FUZZ
    @given(valid_calls(), calls())
    def run(valid, anything):
        one(valid, True)
        one(anything, False)

    run()
    assert seen["answered"] >= 0.3 * seen["calls"], f"{seen['answered']} of {seen['calls']} calls returned a disparity"


def test_the_16_px_minimum_is_exact():
    """Images 16 px high and wide are the smallest taken, 15 px is refused by name, as numpy images and
    as tensors (issue 36: an off-by-one either way passed)."""
    from dualexpo.errors import ShapeError

    m = _model()
    rng = np.random.default_rng(1)
    for h, w in ((15, 16), (16, 15), (15, 40)):
        a = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        with pytest.raises(ShapeError, match=f"at least 16 px high and wide, got {h}x{w}"):
            m(a, a)
        t = torch.rand(1, 3, h, w)
        with pytest.raises(ShapeError, match="at least 16 px"):
            m(t, t)
    for h, w in ((16, 16), (16, 40), (40, 16)):
        a = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        d = m(a, np.roll(a, -2, axis=1), iters=1)
        assert d.shape == (h, w) and np.isfinite(d).all()
        t = torch.rand(1, 3, h, w)
        assert m(t, t, iters=1).shape == (1, 1, h, w)


# -- the CLI ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Inputs of every kind the CLI may be pointed at."""
    from dualexpo import data

    root = tmp_path_factory.mktemp("cli_fuzz")
    rng = np.random.default_rng(0)
    img = rng.integers(20, 230, (24, 32, 3), dtype=np.uint8)
    paths = {
        "rgb": root / "rgb.png",
        "rgb_shifted": root / "rgb_shifted.png",
        "gray": root / "gray.png",
        "rgb16": root / "rgb16.png",
        "other_size": root / "other.png",
        "garbage": root / "garbage.png",
        "missing": root / "missing.png",
        "dir": root,
        "text": root / "notes.txt",
    }
    cv2.imwrite(str(paths["rgb"]), img)
    cv2.imwrite(str(paths["rgb_shifted"]), np.roll(img, -2, axis=1))
    cv2.imwrite(str(paths["gray"]), img[..., 0])
    cv2.imwrite(str(paths["rgb16"]), img.astype(np.uint16) * 257)
    cv2.imwrite(str(paths["other_size"]), img[:20])
    paths["garbage"].write_bytes(b"\x89PNG garbage")
    paths["text"].write_text("not an image\n")
    data.generate(root / "ds", "train", videos=1, frames=2, size=(32, 24), workers=1, progress=False)
    scene = root / "mb" / "Toy"  # a Middlebury 2006 layout for `score`
    scene.mkdir(parents=True)
    cv2.imwrite(str(scene / "view1.png"), img)
    cv2.imwrite(str(scene / "view5.png"), np.roll(img, -2, axis=1))
    cv2.imwrite(str(scene / "disp1.png"), np.full(img.shape[:2], 6, np.uint8))
    paths["middlebury"] = root / "mb"
    paths["dataset"] = root / "ds" / "train"
    paths["video"] = root / "ds" / "train" / "video_00000"
    return root, paths


GENERIC = ["-1", "0", "1", "2", "nan", "inf", "-inf", "1e309", "", "x", "1.5", "16x16", "0x0", "-5x3", "99999x9", "--"]


def _values(action, paths, out):
    """What a fuzzed option is given: its choices, junk, numbers, and paths of every kind."""
    pool = list(GENERIC)
    if action.choices:
        pool += [str(c) for c in action.choices] * 3
    pool += [str(p) for p in paths.values()]
    pool += [str(out / "o.pfm"), str(out / "o.png"), str(out / "sub" / "o.pfm"), str(out), str(out / "v.jpgx")]
    return pool


def _options(parser):
    return [a for a in parser._actions if a.option_strings and a.dest not in ("help", "version")]


def _subparser(parser, path):
    for name in path:
        sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        parser = sub.choices[name]
    return parser


# Options set on every case of a command, from small pools, so that a case whose other options are
# all valid does seconds of work, not hours (the defaults render 1000 videos of 1280x384).
FORCED = {
    ("dataset", "generate"): [("--videos", ["1", "0", "-1", "x"]), ("--size", ["32x24", "16x16", "8x8", "0x5", "ax"])],
    ("camera", "run"): [("--backend", ["sim", "sim", "x"]), ("--frames", ["1", "3", "0", "-1", "x"])],
}


@st.composite
def argvs(draw, parser, paths, out):
    path = draw(
        st.sampled_from(
            [
                ("depth",),
                ("depth",),
                ("dataset", "generate"),
                ("dataset", "show"),
                ("camera", "run"),
                ("camera", "list"),
                ("score",),
            ]
        )
    )
    sp = _subparser(parser, path)
    argv = list(path)
    if path == ("depth",):
        for flag, choices in (
            ("--left1", ["rgb"] * 4 + ["gray", "rgb16", "garbage", "missing", "dir", "other_size"]),
            ("--right1", ["rgb_shifted"] * 4 + ["rgb", "other_size", "missing", "gray"]),
        ):
            if draw(st.integers(0, 9)):
                argv += [flag, str(paths[draw(st.sampled_from(choices))])]
        argv += ["--out", str(out / "d.pfm")] if draw(st.booleans()) else []
    if path == ("dataset", "show"):
        argv.append(
            draw(
                st.sampled_from(
                    [str(paths["dataset"]), str(paths["video"]), str(paths["missing"]), str(paths["text"]), ""]
                )
            )
        )
        argv += ["--out", str(out / "show.png")] if draw(st.booleans()) else []
    if path == ("camera", "run"):
        argv += [
            "--video",
            draw(
                st.sampled_from([str(paths["dataset"]), str(paths["video"]), str(paths["missing"]), str(paths["text"])])
            ),
        ]
        argv += ["--out", str(out / "cam"), "--no-progress", "--overwrite"]
    if path == ("score",) and draw(st.integers(0, 4)):
        argv += ["--gt", str(paths["middlebury"]), "--no-progress", "--out", str(out / "score")]
    if path == ("dataset", "generate"):
        argv += ["--out", str(out / "gen"), "--no-progress", "--workers", "1"]
    for flag, pool in FORCED.get(path, []):
        argv += [flag, draw(st.sampled_from(pool))]
    opts = _options(sp)
    # Few options on most cases, so that a fair share of them are valid and run to the end.
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 1, 2, 3, 5])) if opts else 0):
        a = draw(st.sampled_from(opts))
        flag = draw(st.sampled_from(a.option_strings))
        if a.nargs == 0:
            argv.append(flag)
        elif a.dest == "workers":
            argv += [flag, draw(st.sampled_from(["1", "0", "-1", "x"]))]
        else:
            argv += [flag, draw(st.sampled_from(_values(a, paths, out)))]
    if draw(st.integers(0, 9)) == 0:
        argv.insert(draw(st.integers(0, len(argv))), draw(st.sampled_from(GENERIC + ["-v", "-q", "--help"])))
    return argv


def _tiny_like(real):
    """``train.model_from_state`` for the long CLI runs (DUALEXPO_FUZZ_NET=tiny): the real one runs
    (every check of the checkpoint and the fusion), then its network is swapped for ``_tiny_net`` of
    the same config and fusion, so that a case that runs the model costs milliseconds, not a second."""

    def model_from_state(*args, **kwargs):
        net = real(*args, **kwargs)
        return _tiny_net(net.cfg, net.fcfg)

    return model_from_state


def test_the_cli_survives_any_arguments(files, tmp_path_factory, capsys, monkeypatch):
    from dualexpo import cli

    if os.environ.get("DUALEXPO_FUZZ_NET") == "tiny":
        from dualexpo.stereo import train

        monkeypatch.setattr(train, "model_from_state", _tiny_like(train.model_from_state))
    root, paths = files
    parser = cli.build_parser()
    out = tmp_path_factory.mktemp("cli_out")
    # --runtime onnxruntime/openvino export graphs: into the fuzz's own cache, not the user's.
    monkeypatch.setenv("DUALEXPO_CACHE", str(tmp_path_factory.mktemp("onnx_cache")))

    @FUZZ
    @given(argvs(parser, paths, out))
    def case(argv):
        try:
            code = cli.main(argv)
        except SystemExit as e:  # argparse: --help (0) and usage errors (2)
            code = e.code
        captured = capsys.readouterr()
        tally[f"{argv[0]} exit {code}"] = tally.get(f"{argv[0]} exit {code}", 0) + 1
        assert code in (0, 1, 2), (argv, code, captured.err[-500:])
        assert "Traceback" not in captured.err, (argv, captured.err[-2000:])
        if code == 0 and argv[0] == "depth" and "--help" not in argv and "-h" not in argv:
            target = argv[len(argv) - 1 - argv[::-1].index("--out") + 1] if "--out" in argv else "disparity.pfm"
            assert Path(target).is_file(), (argv, target)

    tally = {}
    cwd = os.getcwd()
    os.chdir(out)  # the default outputs (disparity.pfm, camera_out/) land in the fuzz's own folder
    try:
        case()
    finally:
        os.chdir(cwd)
        if os.environ.get("DUALEXPO_FUZZ_TALLY"):  # the long runs record what the cases did
            Path(os.environ["DUALEXPO_FUZZ_TALLY"]).write_text(json.dumps(dict(sorted(tally.items())), indent=1))


def test_defects_the_fuzz_found_stay_fixed():
    """The inputs the fuzz runs above found, each a named error: an exposure int beyond float64,
    10^9 iterations, a gray frame 2 with an RGB frame 1, a device torch does not know or this
    machine does not have (docs/reliability.md lists what each raised before)."""
    from dualexpo.errors import InvalidValueError, ShapeError

    m = _model()
    rgb = np.random.default_rng(0).integers(0, 255, (16, 16, 3), dtype=np.uint8)
    with pytest.raises(InvalidValueError, match="ev2"):
        m(rgb, rgb, rgb, rgb, ev1=0, ev2=10**40)
    with pytest.raises(InvalidValueError, match="iters"):
        m(rgb, rgb, iters=10**9)
    with pytest.raises(ShapeError, match="left2"):
        m(rgb, rgb, rgb[..., 0], rgb[..., 0])
    from dualexpo.stereo import DualExposureStereo

    for device in ("-1", "npu", "cuda:99"):  # through the CLI's --device too
        with pytest.raises(InvalidValueError, match="device"):
            DualExposureStereo.from_pretrained(device=device)


def test_cli_defects_the_fuzz_found_stay_fixed(files, tmp_path, capsys):
    """The CLI fuzz's finds, each a usage error on one line and no file: `dataset show --out` with a
    name matplotlib has no writer for (.pfm, .jpgx, no suffix) or in a missing folder."""
    from dualexpo import cli

    _, paths = files
    for name in ("o.pfm", "o.jpgx", "o"):
        assert cli.main(["dataset", "show", str(paths["dataset"]), "--out", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert "error: out:" in err and "Traceback" not in err, err
        assert not (tmp_path / name).exists()
    assert cli.main(["dataset", "show", str(paths["dataset"]), "--out", str(tmp_path / "missing" / "o.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["dataset", "show", str(paths["dataset"]), "--out", str(tmp_path / "o.png")]) == 0
    assert (tmp_path / "o.png").stat().st_size > 0


def _tree_bytes(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_cli_on_valid_argument_combinations(tmp_path_factory, capsys):
    """Issue 36: the CLI fuzz above draws mostly usage errors; this one draws valid ``depth`` calls
    (one pair or a dual pair or a sequence; any subset of outputs, with or without a calibration and
    --overwrite; random earlier files at the output names): each call exits 0, or 2 exactly where it
    would replace a file it did not create without --overwrite, and then that file is as it was; the
    inputs never change; every promised output exists. At least 30 % of the cases get past validation
    (their share is printed, and recorded with DUALEXPO_FUZZ_TALLY)."""
    from dualexpo import cli

    src = tmp_path_factory.mktemp("valid_in")
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.integers(0, 255, (32, 60, 3), dtype=np.uint8), (3, 3), 0)
    for k in range(3):  # a 3-frame sequence of alternating exposures, 4 px of disparity
        for side, img in (("L", tex[:, 4:52]), ("R", tex[:, :48])):
            (src / side).mkdir(exist_ok=True)
            cv2.imwrite(str(src / side / f"{k:04d}.png"), img // (1 + k % 2))
    (src / "calib.txt").write_text(
        "cam0=[50 0 24; 0 50 16; 0 0 1]\ncam1=[50 0 24; 0 50 16; 0 0 1]\ndoffs=0\nbaseline=100\n"
    )
    before = _tree_bytes(src)
    tally = {"cases": 0, "past_validation": 0, "refused_existing": 0}

    @FUZZ
    @given(
        st.sampled_from(["pair", "dual", "sequence"]),
        st.lists(st.sampled_from(["pfm", "png", "npy", "ply", "vis"]), min_size=1, max_size=5, unique=True),
        st.booleans(),
        st.booleans(),
        st.sets(st.integers(0, 4), max_size=2),
        st.sampled_from([16, 32, None]),
    )
    def case(kind, formats, calib, overwrite, earlier, max_disp):
        out = Path(tmp_path_factory.mktemp("valid_out"))
        if "ply" in formats and not calib:
            formats = [f for f in formats if f != "ply"] or ["pfm"]
        argv = ["depth", "--method", "sgm", "--no-progress"]
        if kind == "sequence":
            argv += [
                "--left",
                str(src / "L"),
                "--right",
                str(src / "R"),
                "--out",
                str(out),
                "--formats",
                ",".join(formats),
            ]
            ext = {"pfm": ".pfm", "png": ".png", "npy": ".npy", "ply": ".ply", "vis": "_vis.png"}
            wants = [out / f"{k:04d}{ext[f]}" for k in range(2 if kind == "sequence" else 1) for f in formats]
        else:
            argv += ["--left1", str(src / "L" / "0000.png"), "--right1", str(src / "R" / "0000.png")]
            if kind == "dual":
                argv += ["--left2", str(src / "L" / "0001.png"), "--right2", str(src / "R" / "0001.png")]
            files = {"pfm": "d.pfm", "png": "d.png", "npy": "d.npy", "ply": "cloud.ply"}
            wants = [out / files[f] for f in formats if f != "vis"] or [out / "d.pfm"]
            argv += ["--out", *map(str, wants)]
            if "vis" in formats:
                wants.append(out / "v.png")
                argv += ["--vis", str(out / "v.png")]
        if calib:
            argv += ["--calib", str(src / "calib.txt")]
        if max_disp:
            argv += ["--max-disp", str(max_disp)]
        if overwrite:
            argv.append("--overwrite")
        planted = {}
        for i in earlier:  # an earlier run's file (or a stranger's) at one of the output names
            if i < len(wants):
                wants[i].write_bytes(b"earlier")
                planted[wants[i]] = b"earlier"
        code = cli.main(argv)
        err = capsys.readouterr().err
        tally["cases"] += 1
        assert "Traceback" not in err, (argv, err[-2000:])
        assert _tree_bytes(src) == before, argv  # the inputs never change
        if planted and not overwrite:
            assert code == 2, (argv, code, err[-500:])
            tally["refused_existing"] += 1
            for p, b in planted.items():
                assert p.read_bytes() == b, (argv, p)
        else:
            assert code == 0, (argv, code, err[-500:])
            tally["past_validation"] += 1
            for p in wants:
                assert p.is_file() and p.read_bytes() != b"earlier", (argv, p)

    case()
    share = tally["past_validation"] / max(tally["cases"], 1)
    print(f"valid CLI fuzz: {tally}; past validation {share:.0%}")
    if os.environ.get("DUALEXPO_FUZZ_TALLY"):
        Path(os.environ["DUALEXPO_FUZZ_TALLY"] + ".valid.json").write_text(json.dumps(tally, indent=1))
    assert tally["cases"] > 0 and share >= 0.30, tally
