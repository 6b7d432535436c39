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
