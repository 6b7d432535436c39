"""Issue 36: one output policy (``dualexpo.outputs``) and one error boundary for the CLI. Each
regression test names its row of the issue; the property test at the end checks the policy on
random layouts of inputs, earlier outputs, reruns and collisions."""

import errno
import hashlib
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from dualexpo import cli, outputs
from dualexpo.errors import InvalidValueError

SIZE = (48, 64)  # (height, width) of the test frames


def _image(seed, size=SIZE, gray=False):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 255, (*size, 3), dtype=np.uint8), (3, 3), 0)
    return img[..., 0].copy() if gray else img


def _frames(root, names, seed=0, left="L", right="R"):
    """Left and right frames (the right shifted by 3 px) named ``names`` in root/L and root/R."""
    (root / left).mkdir(parents=True, exist_ok=True)
    (root / right).mkdir(parents=True, exist_ok=True)
    for k, name in enumerate(names):
        img = _image(seed + k)
        cv2.imwrite(str(root / left / name), img)
        cv2.imwrite(str(root / right / name), np.roll(img, -3, axis=1))
    return root / left, root / right


def _tree(root):
    """Every file under ``root`` with the hash of its bytes."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(Path(root).rglob("*"))
        if p.is_file()
    }


def _temporaries(folder):
    return [p.name for p in Path(folder).iterdir() if p.name.startswith(".") and ".tmp" in p.name]


@pytest.fixture
def no_run(monkeypatch):
    """The depth method may not be made: a test that uses this checks a refusal comes before any work."""

    def refuse(args):
        raise AssertionError("the method ran before the outputs were refused")

    monkeypatch.setattr(cli, "_method_model", refuse)


def _depth(*argv):
    return cli.main(["depth", "--method", "sgm", "--no-progress", *[str(a) for a in argv]])


def test_row1_output_folder_is_the_input_folder_is_refused(tmp_path, capsys, no_run):
    """Row 1 (data loss): `depth --left il --right ir --out il --formats png` replaced the input
    frames 0000-0002.png by disparity PNGs; now exit 2 before any work, inputs unchanged."""
    il, ir = _frames(tmp_path, ["0000.png", "0001.png", "0002.png"], left="il", right="ir")
    before = _tree(tmp_path)
    for out in (il, ir):
        assert _depth("--left", il, "--right", ir, "--out", out, "--formats", "png") == 2
        err = capsys.readouterr().err
        assert "out:" in err and "reads from" in err and ("--left" in err or "--right" in err), err
    assert _tree(tmp_path) == before


def test_row2_two_inputs_on_one_output_name_are_an_error(tmp_path, capsys):
    """Row 2 (data loss): a folder with a.png and a.jpg (or a glob whose files share a name) wrote
    "2 disparities" into one file; now an error naming both inputs, nothing written."""
    L, R = _frames(tmp_path, ["a.png", "b.png", "c.png"])
    for side in (L, R):
        (side / "a.jpg").write_bytes((side / "a.png").read_bytes())
    out = tmp_path / "out"
    out.mkdir()
    assert _depth("--left", L, "--right", R, "--out", out, "--formats", "npy") == 2
    err = capsys.readouterr().err
    assert "a.jpg" in err and "a.png" in err and "a.npy" in err, err
    assert list(out.iterdir()) == []
    # A glob over two runs whose frames share names.
    _frames(tmp_path / "run1", ["f0.png", "f1.png"])
    _frames(tmp_path / "run2", ["f0.png", "f1.png"])
    glob = ["--left", tmp_path / "run*" / "L" / "*.png", "--right", tmp_path / "run*" / "R" / "*.png"]
    assert _depth(*glob, "--out", out, "--formats", "npy") == 2
    err = capsys.readouterr().err
    assert "run1" in err and "run2" in err and "f0.npy" in err, err
    assert list(out.iterdir()) == []


def test_row3_a_rerun_does_not_replace_an_earlier_run_without_overwrite(tmp_path, capsys, caplog):
    """Row 3 (data loss): a shorter sequence run into a folder holding an earlier run's results
    replaced them silently; now refused (exit 2, naming an existing file); --overwrite replaces the
    files of the names it writes and leaves every other file as it was."""
    out = tmp_path / "out"
    out.mkdir()
    L, R = _frames(tmp_path / "long", ["0000.png", "0001.png", "0002.png", "0003.png"])
    assert _depth("--left", L, "--right", R, "--out", out, "--formats", "pfm") == 0
    assert sorted(p.name for p in out.iterdir()) == ["0000.pfm", "0001.pfm", "0002.pfm"]
    capsys.readouterr()
    before = _tree(out)
    L2, R2 = _frames(tmp_path / "short", ["0000.png", "0001.png", "0002.png"], seed=50)
    assert _depth("--left", L2, "--right", R2, "--out", out, "--formats", "pfm") == 2
    err = capsys.readouterr().err
    assert "0000.pfm" in err and "exists" in err and "--overwrite" in err, err
    assert _tree(out) == before
    assert _depth("--left", L2, "--right", R2, "--out", out, "--formats", "pfm", "--overwrite") == 0
    after = _tree(out)
    assert after["0002.pfm"] == before["0002.pfm"]  # not a name this run writes: left as it was
    assert after["0000.pfm"] != before["0000.pfm"] and after["0001.pfm"] != before["0001.pfm"]
    assert "0002.pfm and 0 other files" in caplog.text and "left as they were" in caplog.text
    # The help says what --overwrite replaces, and one pair is refused the same way.
    helps = {a.dest: a.help for a in _subparser("depth")._actions}
    assert "replace" in helps["overwrite"] and "other files" in helps["overwrite"]
    pair = ["--left1", L / "0000.png", "--right1", R / "0000.png", "--out", out / "0000.pfm"]
    assert _depth(*pair) == 2 and "exists" in capsys.readouterr().err
    assert _tree(out) == after


def _subparser(name):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[name]


def test_row18_no_formats_is_an_error_before_running(tmp_path, capsys, no_run):
    """Row 18: `--formats ,` ran the network, wrote nothing and exited 0; now exit 2 before running."""
    L, R = _frames(tmp_path, ["0.png", "1.png"])
    (tmp_path / "o").mkdir()
    for formats in (",", "", " , "):
        assert _depth("--left", L, "--right", R, "--out", tmp_path / "o", "--formats", formats) == 2
        assert "formats: expected at least one of" in capsys.readouterr().err
    assert list((tmp_path / "o").iterdir()) == []


def test_row19_an_output_that_is_a_folder_is_refused_before_running(tmp_path, capsys, no_run, monkeypatch):
    """Row 19: `mkdir x.pfm; depth ... --out x.pfm` ran, then failed naming a temporary that stayed;
    now refused before running, no temporary left. `export --out dir.onnx` the same."""
    L, R = _frames(tmp_path, ["0.png"])
    (tmp_path / "x.pfm").mkdir()
    (tmp_path / "v.png").mkdir()
    for out in (["--out", tmp_path / "x.pfm"], ["--out", tmp_path / "d.pfm", "--vis", tmp_path / "v.png"]):
        assert _depth("--left1", L / "0.png", "--right1", R / "0.png", *out) == 2
        assert "is a folder, expected a file name" in capsys.readouterr().err
    assert _temporaries(tmp_path) == [] and not (tmp_path / "d.pfm").exists()
    from dualexpo import stereo

    def loaded(*a, **k):
        raise AssertionError("the network was loaded before --out was refused")

    monkeypatch.setattr(stereo.DualExposureStereo, "from_pretrained", loaded)
    (tmp_path / "dir.onnx").mkdir()
    assert cli.main(["export", "--size", "64x48", "--out", str(tmp_path / "dir.onnx")]) == 2
    assert "is a folder" in capsys.readouterr().err
    (tmp_path / "m.onnx").write_bytes(b"an earlier graph")
    assert cli.main(["export", "--size", "64x48", "--out", str(tmp_path / "m.onnx")]) == 2
    assert "exists" in capsys.readouterr().err and (tmp_path / "m.onnx").read_bytes() == b"an earlier graph"


@pytest.mark.parametrize(
    "exc, words",
    [
        (OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), "No space left on device"),
        (OSError(errno.EROFS, os.strerror(errno.EROFS)), "Read-only file system"),
        (OSError(errno.EACCES, os.strerror(errno.EACCES)), "Permission denied"),
        (OSError(errno.EDQUOT, os.strerror(errno.EDQUOT)), os.strerror(errno.EDQUOT)),
        (MemoryError(), "cannot allocate memory"),
        (RuntimeError("DefaultCPUAllocator: not enough memory: you tried to allocate 4096 bytes."), "memory"),
        (type("OutOfMemoryError", (RuntimeError,), {})("CUDA out of memory.\nTried to allocate 2 GiB"), "memory"),
    ],
)
def test_row20_a_full_disk_or_no_memory_is_exit_1_with_the_reason(tmp_path, capsys, monkeypatch, exc, words):
    """Row 20: `depth ... --out small/d.png` on a full disk exited 2 with "could not write" and no
    reason; now exit 1 and one line with the system's reason (the disk) or naming memory."""
    from dualexpo import depthio

    def full(path, *a, **k):
        raise exc

    monkeypatch.setattr(depthio, "write_disparity", full)
    L, R = _frames(tmp_path, ["0.png"])
    assert _depth("--left1", L / "0.png", "--right1", R / "0.png", "--out", tmp_path / "d.png") == 1
    err = capsys.readouterr().err
    assert err.startswith("dualexpo depth: error: ") and err.count("\n") == 1 and words in err, err
    if isinstance(exc, OSError):
        assert f"could not write {str(tmp_path / 'd.png')!r}: {words}" in err
    assert not (tmp_path / "d.png").exists() and _temporaries(tmp_path) == []


def test_row20_a_png_writer_reports_the_systems_reason(tmp_path, capsys, monkeypatch):
    """Row 20: OpenCV's imwrite says only False, so a full disk was "could not write" with no reason;
    PNGs are now encoded by OpenCV and written by Python (``data.io.write_png``), whose OSError
    carries the reason: exit 1, the file named, no temporary left."""
    from pathlib import Path

    real = Path.write_bytes

    def full(self, data):
        if self.name.endswith(".png"):  # the PNG's temporary (.d.png.XXXX.tmp.png)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    L, R = _frames(tmp_path, ["0.png"])
    monkeypatch.setattr(Path, "write_bytes", full)
    pair = ["--left1", L / "0.png", "--right1", R / "0.png", "--out", tmp_path / "d.png"]
    assert _depth(*pair) == 1
    assert f"could not write {str(tmp_path / 'd.png')!r}: No space left on device" in capsys.readouterr().err
    assert not (tmp_path / "d.png").exists() and _temporaries(tmp_path) == []
    monkeypatch.undo()
    assert _depth(*pair) == 0 and (tmp_path / "d.png").is_file()


def test_row20_a_failed_rename_leaves_no_temporary(tmp_path, capsys, monkeypatch):
    """Row 20 / 19: a rename that fails (the temporary is complete) is removed on the way out."""
    from dualexpo.data import io

    real = os.replace

    def refused(src, dst):
        if str(tmp_path) in str(dst):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        return real(src, dst)

    monkeypatch.setattr(io.os, "replace", refused)
    L, R = _frames(tmp_path, ["0.png"])
    assert _depth("--left1", L / "0.png", "--right1", R / "0.png", "--out", tmp_path / "d.pfm") == 1
    assert "Permission denied" in capsys.readouterr().err
    assert _temporaries(tmp_path) == [] and not (tmp_path / "d.pfm").exists()


def test_a_bug_in_the_writer_is_still_raised(tmp_path, monkeypatch):
    """The boundary maps only the disk and memory: another RuntimeError is a bug, with its traceback."""
    from dualexpo import depthio

    def bug(*a, **k):
        raise RuntimeError("index 3 is out of bounds")

    monkeypatch.setattr(depthio, "write_disparity", bug)
    L, R = _frames(tmp_path, ["0.png"])
    with pytest.raises(RuntimeError, match="out of bounds"):
        _depth("--left1", L / "0.png", "--right1", R / "0.png", "--out", tmp_path / "d.pfm")
    assert _temporaries(tmp_path) == []


def test_row21_a_frame_of_another_size_names_the_file_and_both_sizes(tmp_path, capsys):
    """Row 21: one frame of another size (or one gray frame among RGB) said "left2: expected left1's
    shape", options the user never gave; now the file and both sizes."""
    L, R = _frames(tmp_path, ["0000.png", "0001.png", "0002.png"])
    out = tmp_path / "out"
    out.mkdir()
    cv2.imwrite(str(L / "0002.png"), _image(9, (24, 32)))
    assert _depth("--left", L, "--right", R, "--out", out, "--formats", "npy") == 2
    err = capsys.readouterr().err
    assert "left: " in err and "0002.png" in err and "32x24" in err and "64x48" in err and "left2" not in err, err
    cv2.imwrite(str(L / "0002.png"), _image(9, SIZE))
    cv2.imwrite(str(R / "0001.png"), _image(9, SIZE, gray=True))
    for p in out.iterdir():
        p.unlink()
    assert _depth("--left", L, "--right", R, "--out", out, "--formats", "npy") == 2
    err = capsys.readouterr().err
    assert "right: " in err and "0001.png" in err and "64x48 gray" in err and "64x48 RGB" in err, err


@pytest.mark.parametrize(
    "argv",
    [
        ["camera", "run", "--backend", "sim", "--save-every", "-2"],
        ["camera", "run", "--backend", "sim", "--seed", "-1"],
        ["depth", "--left1", "l.png", "--right1", "r.png", "--max-disp", "0"],
        ["eval", "--workers", "0"],
        ["eval", "--fps-seconds", "-1"],
        ["eval", "--fps-seconds", "nan"],
        ["train", "--videos", "0"],
        ["demo", "--seed", "-3"],
        ["camera", "run", "--save-every", "x"],
    ],
)
def test_row26_numeric_options_refuse_nonsense(argv, capsys, tmp_path, monkeypatch):
    """Row 26: `camera run --save-every -2` was accepted (and other numbers: negative seeds, zero
    workers, a zero band); now argparse's usage error (exit 2) naming the option, before any work."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main(argv + ["--out", str(tmp_path / "o")])
    assert e.value.code == 2
    flag = next(a for a in argv if a.startswith("--") and a not in ("--backend", "--left1", "--right1"))
    err = capsys.readouterr().err
    assert f"argument {flag}: expected" in err, err
    assert list(tmp_path.iterdir()) == []


def test_row26_the_shared_number_types():
    """Row 26: the argparse types themselves: >= lo for integers, finite > 0 for seconds."""
    import argparse

    every = cli._int_at_least(0, " (0: none)")
    assert every("0") == 0 and every("12") == 12
    for bad in ("-1", "1.5", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="expected an integer >= 0 \\(0: none\\)"):
            every(bad)
    assert cli._positive_float("0.25") == 0.25
    for bad in ("0", "-1", "inf", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="finite number > 0"):
            cli._positive_float(bad)


def test_row4_camera_run_records_a_full_disk_and_fails(tmp_path, capsys, monkeypatch):
    """Row 4: `camera run --backend sim --save-every 1` into a full disk wrote run.json with
    "stopped": "completed", "error": null (0 of 30 frames) and exit 0; now run.json records the
    reason and the exit is 1."""
    from dualexpo import data

    data.generate(tmp_path / "v", "test", videos=1, frames=4, size=(64, 32), progress=False, workers=1)
    real = Path.write_bytes

    def full(self, b):
        if self.name.startswith(".pair_"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, b)

    monkeypatch.setattr(Path, "write_bytes", full)
    out = tmp_path / "run"
    argv = ["camera", "run", "--backend", "sim", "--video", str(tmp_path / "v" / "test"), "--frames", "30"]
    assert cli.main(argv + ["--save-every", "1", "--no-progress", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and "pair_000000_left.png" in err and err.count("\n") == 1, err
    run = json.loads((out / "run.json").read_text())
    assert run["stopped"] == "error" and "No space left on device" in run["error"] and run["frames"] == 0, run
    assert _temporaries(out) == [] and not list(out.glob("pair_*"))
    # The pairs are still written as PNG files OpenCV reads back.
    monkeypatch.undo()
    assert cli.main(argv[:-1] + ["2", "--save-every", "1", "--no-progress", "--out", str(out), "--overwrite"]) == 0
    assert json.loads((out / "run.json").read_text())["stopped"] == "completed"
    assert cv2.imread(str(out / "pair_000001_right.png")).shape[:2] == (32, 64)


def test_score_and_demo_follow_the_policy(tmp_path, capsys):
    """`score`: score.json and the model's pred/ files are not replaced without --overwrite; `demo`
    and `score` refuse an --out that is a file, before any work."""
    k = tmp_path / "kitti"
    for d in ("image_2", "image_3", "disp_occ_0"):
        (k / d).mkdir(parents=True)
    img = _image(0, (24, 32))
    cv2.imwrite(str(k / "image_2" / "000000_10.png"), img)
    cv2.imwrite(str(k / "image_3" / "000000_10.png"), img)
    from dualexpo import depthio

    depthio.write_kitti_png(k / "disp_occ_0" / "000000_10.png", np.full((24, 32), 10.0, np.float32))
    out = tmp_path / "score_out"
    argv = ["score", "--gt", str(k), "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0 and (out / "pred" / "000000_10.pfm").exists()
    before = _tree(out)
    assert cli.main(argv) == 2 and "exists" in capsys.readouterr().err
    assert _tree(out) == before
    assert cli.main(argv + ["--overwrite"]) == 0
    (tmp_path / "f").write_text("mine")
    assert cli.main(argv[:-1] + [str(tmp_path / "f")]) == 2 and "is a file" in capsys.readouterr().err
    assert cli.main(["demo", "--no-depth", "--out", str(tmp_path / "f")]) == 2
    assert "is a file" in capsys.readouterr().err and (tmp_path / "f").read_text() == "mine"


# The property test: random layouts of input frames, earlier outputs and output folders.

STEMS = ["a", "b", "c", "a_vis", "0000"]
SUFFIXES = [".pfm", ".npy", ".png", "_vis.png"]


def _expected_error(targets, inputs, out_kind, overwrite):
    """Whether the policy must refuse, written from the rules (not the implementation): an output
    whose folder is missing or a file, that is a folder, that is or resolves to an input, that lies
    in a folder inputs are read from, two outputs on one name, or an existing file without overwrite."""
    if out_kind != "dir":
        return True
    real_inputs = {os.path.realpath(p) for p in inputs}
    input_dirs = {os.path.dirname(os.path.realpath(p)) for p in inputs}
    reals = [os.path.realpath(t) for t, _ in targets]
    if len(set(reals)) < len(reals):
        return True
    for (t, _), r in zip(targets, reals):
        if os.path.isdir(t) or r in real_inputs or os.path.dirname(r) in input_dirs:
            return True
        if os.path.lexists(t) and not overwrite:
            return True
    return False


def _layout(rng, root):
    """One random case: frames in in1/in2 (or in the output folder), earlier files in out, targets
    as a sequence names them (one per input and format), sometimes an explicit --out onto an input."""
    in1, in2, out = root / "in1", root / "in2", root / "out"
    in1.mkdir(parents=True)
    in2.mkdir()
    out_kind = rng.choice(["dir"] * 6 + ["missing", "file", "input"])
    if out_kind == "input":
        out, out_kind = in1, "dir"
    elif out_kind == "dir":
        out.mkdir()
    elif out_kind == "file":
        out.write_bytes(b"not a folder")
    inputs = set()
    for _ in range(int(rng.integers(1, 6))):
        folder = in1 if rng.random() < 0.6 else in2
        inputs.add(folder / f"{rng.choice(STEMS)}{rng.choice(['.png', '.jpg'])}")
    inputs = sorted(inputs)
    for p in inputs:
        p.write_bytes(rng.bytes(8))
    suffixes = [s for s in SUFFIXES if rng.random() < 0.5] or [SUFFIXES[int(rng.integers(len(SUFFIXES)))]]
    targets = [(out / f"{p.stem}{s}", repr(str(p))) for p in inputs for s in suffixes]
    if rng.random() < 0.1:  # --out naming an input
        targets.append((inputs[int(rng.integers(len(inputs)))], "--out"))
    if out_kind == "dir" and out != in1:
        # Earlier runs' files, a file of the user's, a folder with an output's name, a link to an input.
        for name in sorted({f"{stem}{s}" for stem in STEMS for s in SUFFIXES + [".txt"]}):
            u = rng.random()
            if u < 0.08:
                (out / name).write_bytes(rng.bytes(8))
            elif u < 0.1:
                (out / name).mkdir()
            elif u < 0.11:
                (out / name).symlink_to(inputs[0])
    return targets, inputs, out, out_kind


def _write_all(plan, targets, rng, fail_at):
    """Writes every target through the plan as the CLI does (each through ``atomic_path``); at
    index ``fail_at`` the writer fails half-way with a full disk."""
    from dualexpo.data.io import atomic_path

    for k, (t, _) in enumerate(targets):

        def write(p, k=k):
            with atomic_path(p) as tmp:
                tmp.write_bytes(rng.bytes(16))
                if k == fail_at:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        plan.write(t, write)


def test_the_policy_on_random_layouts(tmp_path):
    """Property (600 seeded cases): the plan is refused exactly when the rules see a collision; a
    refused plan changes nothing; an accepted one, written (sometimes failing half-way with a full
    disk), never changes an input, never changes an earlier file without overwrite, never touches a
    file it does not name, and leaves no temporary; a rerun without overwrite is then refused."""
    rng = np.random.default_rng(36)
    cases, refused, failed = 600, 0, 0
    t0 = time.perf_counter()
    for case in range(cases):
        root = tmp_path / f"c{case}"
        targets, inputs, out, out_kind = _layout(rng, root)
        overwrite = bool(rng.random() < 0.5)
        before = _tree(root)
        expect = _expected_error(targets, inputs, out_kind, overwrite)
        folders = {p.parent: "--left" for p in inputs}
        try:
            plan = outputs.plan([outputs.Target(t, s) for t, s in targets], inputs, folders, overwrite=overwrite)
        except InvalidValueError as e:
            assert expect, (case, str(e))
            assert str(e).startswith("out: ")
            assert _tree(root) == before, case
            refused += 1
            continue
        assert not expect, (case, [str(t) for t, _ in targets], out_kind, overwrite)
        fail_at = int(rng.integers(len(targets))) if rng.random() < 0.2 else -1
        try:
            with plan.writing():
                _write_all(plan, targets, rng, fail_at)
        except outputs.WriteError as e:
            assert fail_at >= 0 and e.errno == errno.ENOSPC and str(targets[fail_at][0]) in str(e), case
            failed += 1
        after = _tree(root)
        named = {str(Path(t).relative_to(root)) for t, _ in targets}
        for name, digest in before.items():
            if name not in named:
                assert after.get(name) == digest, (case, name)  # inputs and files it does not name
            elif after.get(name) != digest:
                assert overwrite, (case, name)
        assert _temporaries(out) == [], case
        if fail_at < 0:
            with pytest.raises(InvalidValueError, match="exists"):
                outputs.plan([outputs.Target(t, s) for t, s in targets], inputs, folders)
            assert _tree(root) == after
    took = time.perf_counter() - t0
    # Both decisions, and failures half-way, are exercised in fair numbers.
    assert 0.3 * cases < refused < 0.9 * cases and failed > 20, (refused, failed)
    assert took < 60, took


def test_the_policy_through_the_cli_on_random_reruns(tmp_path, capsys):
    """The same property through `dualexpo depth` (16 seeded cases, SGM on 64x48 frames): random
    sequences, duplicate names, output folders (fresh, an earlier run's, the input folder) and
    --overwrite; exit 2 exactly when the rules see a collision, inputs never change."""
    rng = np.random.default_rng(360)
    out = tmp_path / "out"
    out.mkdir()
    for case in range(16):
        src = tmp_path / f"s{case}"
        names = sorted({f"{rng.choice(['0', '1', '2', 'x'])}{rng.choice(['.png', '.png', '.jpg'])}" for _ in range(3)})
        if len(names) < 2:
            names.append("9.png")
        L, R = _frames(src, names, seed=case)
        where = rng.choice(["out", "out", "fresh", "input"])
        target = {"out": out, "fresh": tmp_path / f"fresh{case}", "input": L}[where]
        target.mkdir(exist_ok=True)
        formats = ",".join(f for f in ("pfm", "npy") if rng.random() < 0.6) or "pfm"
        overwrite = bool(rng.random() < 0.5)
        suffix = {"pfm": ".pfm", "npy": ".npy"}
        frames = sorted(L.iterdir())
        targets = [(target / f"{p.stem}{suffix[f]}", "") for p in frames[:-1] for f in formats.split(",")]
        expect = _expected_error(targets, list(L.iterdir()) + list(R.iterdir()), "dir", overwrite)
        inputs_before, out_before = _tree(src), _tree(out)
        argv = ["--left", L, "--right", R, "--out", target, "--formats", formats] + (
            ["--overwrite"] if overwrite else []
        )
        code = _depth(*argv)
        capsys.readouterr()
        assert code == (2 if expect else 0), (case, names, where, formats, overwrite)
        assert _tree(src) == inputs_before or (where == "input" and not expect), case
        if code == 2:
            assert _tree(out) == out_before, case
