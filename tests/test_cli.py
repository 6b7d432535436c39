"""The CLI's conventions: one error boundary (a named error, OSError or MemoryError is one line on
stderr and an exit code: 1 failed, 2 used wrongly), -q / -v logging."""

import argparse
import logging

import pytest

from dualexpo import cli


def _ns(func, cmd="demo"):
    return argparse.Namespace(func=func, cmd=cmd)


@pytest.mark.parametrize(
    "exc, code",
    [
        (OSError(28, "No space left on device"), 1),
        (MemoryError(), 1),
        (__import__("dualexpo.data.io", fromlist=["DataFormatError"]).DataFormatError("x.pfm: truncated"), 1),
        (__import__("dualexpo.camera.base", fromlist=["CameraError"]).CameraError("left: gone"), 1),
        (__import__("dualexpo.errors", fromlist=["InvalidValueError"]).InvalidValueError("frames: expected >= 1"), 2),
    ],
)
def test_errors_become_one_line_and_an_exit_code(exc, code, capsys):
    def boom(_):
        raise exc

    assert cli._run(_ns(boom)) == code
    err = capsys.readouterr().err
    assert err.startswith("dualexpo demo: error: ") and err.count("\n") == 1 and "Traceback" not in err
    if isinstance(exc, MemoryError):
        assert "cannot allocate memory" in err


def test_a_bug_is_not_swallowed():
    def bug(_):
        raise KeyError("widths")

    with pytest.raises(KeyError):
        cli._run(_ns(bug))


def test_usage_errors_exit_2_and_runtime_failures_exit_1(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["dataset", "generate", "--split", "nope"])
    assert e.value.code == 2
    # A damaged data file is a failure of the run (1), a bad value a usage error (2).
    v = tmp_path / "things" / "video_00000"
    v.mkdir(parents=True)
    (v / "done.json").write_text("{}")
    (v / "calib.json").write_text("not json")
    assert cli.main(["dataset", "show", str(tmp_path / "things"), "--out", str(tmp_path / "s.png")]) == 1
    assert "calib.json" in capsys.readouterr().err
    assert cli.main(["dataset", "generate", "--videos", "0", "--out", str(tmp_path / "g"), "--no-progress"]) == 2


def test_quiet_and_verbose_set_the_log_level():
    root = logging.getLogger()
    old = root.level
    try:
        for level, want in ((-1, logging.ERROR), (0, logging.WARNING), (1, logging.INFO), (2, logging.DEBUG)):
            for h in list(root.handlers):
                root.removeHandler(h)
            cli._setup_logging(level)
            assert root.level == want
    finally:
        root.setLevel(old)


def test_camera_run_refuses_to_mix_with_an_earlier_run(tmp_path, capsys):
    from dualexpo import data

    data.generate(tmp_path / "v", "test", videos=1, frames=4, size=(64, 32), progress=False, workers=1)
    sim = ["--backend", "sim", "--video", str(tmp_path / "v" / "test")]
    tmp_path = tmp_path / "run"
    args = ["camera", "run", *sim, "--frames", "3", "--save-every", "1", "--no-progress"]
    assert cli.main(args + ["--out", str(tmp_path)]) == 0
    before = (tmp_path / "frames.jsonl").read_text()
    assert cli.main(args + ["--out", str(tmp_path)]) == 2
    assert "earlier run" in capsys.readouterr().err
    assert (tmp_path / "frames.jsonl").read_text() == before
    assert (
        cli.main(
            args[:4] + ["--frames", "2", "--save-every", "1", "--no-progress", "--out", str(tmp_path), "--overwrite"]
        )
        == 0
    )
    assert len((tmp_path / "frames.jsonl").read_text().splitlines()) == 2
    assert sorted(p.name for p in tmp_path.glob("pair_*_left.png")) == ["pair_000000_left.png", "pair_000001_left.png"]


@pytest.mark.parametrize(
    "flag, value", [("--shutter-max-ms", "-1"), ("--timeout", "nan"), ("--frames", "-1"), ("--exposure-ref-ms", "0")]
)
def test_camera_run_refuses_nonsense_settings(tmp_path, flag, value, capsys):
    assert cli.main(["camera", "run", "--backend", "sim", flag, value, "--out", str(tmp_path), "--no-progress"]) == 2
    assert flag in capsys.readouterr().err


def test_dataset_show_names_videos_by_their_folder(tmp_path, capsys):
    from dualexpo import data

    data.generate(tmp_path, "test", videos=3, frames=1, size=(64, 32), progress=False, workers=1)
    (tmp_path / "test" / "video_00001" / "done.json").unlink()  # an unfinished video in the middle
    out = tmp_path / "s.png"
    assert cli.main(["dataset", "show", str(tmp_path / "test"), "--video", "2", "--out", str(out)]) == 0
    assert out.exists()
    assert cli.main(["dataset", "show", str(tmp_path / "test"), "--video", "1", "--out", str(out)]) == 2
    assert "no finished video_00001" in capsys.readouterr().err
    assert cli.main(["dataset", "show", str(tmp_path / "test"), "--frame", "-1", "--out", str(out)]) == 2
    assert cli.main(["dataset", "show", str(tmp_path / "test"), "--frame", "5", "--out", str(out)]) == 2


def test_every_option_of_every_command_has_help():
    """Issue 23: no option without a line in --help."""
    from dualexpo.cli import build_parser

    missing = []

    def walk(parser, path):
        for a in parser._actions:
            if a.__class__.__name__ == "_SubParsersAction":
                for name, sp in a.choices.items():
                    walk(sp, path + [name])
            elif a.option_strings and not a.help:
                missing.append(f"{' '.join(path)} {a.option_strings[0]}")

    walk(build_parser(), ["dualexpo"])
    assert not missing, missing


def test_the_rest_of_issue_26_item_6_are_named_errors(tmp_path, capsys):
    """A gray left1 with RGB others, an empty or giant-header .hdr scene, a string .npy scene,
    dataset generate --workers -1 and --seed -1: each one line naming the argument, exit 2, no
    traceback."""
    import cv2
    import numpy as np

    from dualexpo.cli import main

    img = np.random.default_rng(0).integers(0, 255, (32, 48, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "l.png"), img)
    cv2.imwrite(str(tmp_path / "g.png"), img[..., 0])
    (tmp_path / "empty.hdr").write_bytes(b"")
    (tmp_path / "huge.hdr").write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 999999999 +X 999999999\n")
    np.save(tmp_path / "s.npy", np.array(["a", "b"]))
    l, g = str(tmp_path / "l.png"), str(tmp_path / "g.png")
    cases = [
        (
            ["depth", "--left1", g, "--right1", l, "--left2", l, "--right2", l, "--out", str(tmp_path / "d.pfm")],
            "right1",
        ),
        *[
            (
                [
                    "demo",
                    "--scene",
                    str(tmp_path / f),
                    "--frames",
                    "12",
                    "--no-depth",
                    "--out",
                    str(tmp_path / f"o{k}"),
                ],
                "path",
            )
            for k, f in enumerate(("empty.hdr", "huge.hdr", "s.npy"))
        ],
        (
            [
                "dataset",
                "generate",
                "--workers",
                "-1",
                "--videos",
                "1",
                "--size",
                "32x24",
                "--out",
                str(tmp_path / "g1"),
            ],
            "workers",
        ),
        (
            ["dataset", "generate", "--seed", "-1", "--videos", "1", "--size", "32x24", "--out", str(tmp_path / "g2")],
            "seed",
        ),
    ]
    for argv, word in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert word in err and "Traceback" not in err, (argv, err[-300:])


def test_opencvs_own_warnings_stay_quiet(tmp_path):
    """Issue 23: OpenCV's own log (its "[ WARN ] ... imread_" lines) stays quiet unless -v -v, set
    through cv2.utils.logging (OpenCV 5 has no cv2.setLogLevel)."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "dualexpo.cli", "depth", "--left1", "nothere.png", "--right1", "nothere.png"]
    quiet = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert quiet.returncode == 2 and "could not read" in quiet.stderr and "WARN" not in quiet.stderr, quiet.stderr
    loud = subprocess.run(cmd[:3] + ["-v", "-v"] + cmd[3:], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert loud.returncode == 2 and "WARN" in loud.stderr, loud.stderr
