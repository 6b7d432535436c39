"""The live loop against two real Aravis fake GigE cameras on loopback (not mocks), and the sim backend."""

import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

from dualexpo import camera, control
from dualexpo.camera import CameraError
from dualexpo.data import synthetic_video

FAKE = shutil.which("arv-fake-gv-camera-0.8")


def _lo_has(addr):
    out = subprocess.run(["ip", "-4", "addr", "show", "lo"], capture_output=True, text=True)
    return out.returncode == 0 and addr in out.stdout


@pytest.fixture(scope="module")
def fake_pair():
    if FAKE is None:
        pytest.skip("Aravis is not installed here (apt-get install aravis-tools libaravis-0.8-0): no fake cameras")
    try:
        from dualexpo.camera import aravis

        aravis.load()
    except CameraError as e:
        pytest.skip(str(e))
    if not _lo_has("127.0.0.2"):
        subprocess.run(["ip", "addr", "add", "127.0.0.2/32", "dev", "lo"], capture_output=True)
        if not _lo_has("127.0.0.2"):
            pytest.skip("cannot add 127.0.0.2 to lo (needs root): the second fake camera has no address")
    procs = {
        s: subprocess.Popen([FAKE, "-i", ip, "-s", s], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for s, ip in (("L01", "127.0.0.1"), ("R01", "127.0.0.2"))
    }
    deadline = time.time() + 15
    while time.time() < deadline:
        ids = aravis.device_ids()
        if {"Aravis-Fake-L01", "Aravis-Fake-R01"} <= set(ids):
            break
        time.sleep(0.3)
    else:
        for p in procs.values():
            p.kill()
        pytest.fail(f"the fake cameras did not appear (found {ids})")
    yield procs
    for p in procs.values():
        p.kill()
        p.wait()


def _open(timeout_s=2.0):
    return camera.open_stereo("aravis", left_id="Aravis-Fake-L01", right_id="Aravis-Fake-R01", timeout_s=timeout_s)


class Hooked:
    """A controller that passes through to ``ctl`` and calls ``after(update)`` on each update."""

    def __init__(self, ctl, after=None, before=None):
        self.ctl, self.after, self.before = ctl, after, before
        self.name, self.dual = ctl.name, ctl.dual

    def exposure_for_next_frame(self):
        ev = self.ctl.exposure_for_next_frame()
        if self.before:
            self.before(ev)
        return ev

    def update(self, img, exposure_ev=None):
        u = self.ctl.update(img, exposure_ev)
        if self.after:
            self.after(img, u)
        return u


def _rows(out):
    return [json.loads(l) for l in (out / "frames.jsonl").read_text().splitlines()]


def test_adec_drives_the_fake_pair(fake_pair, tmp_path):
    st = _open()
    lo, hi = st.ev_bounds()
    ctl = control.make("adec", ev_min=lo, ev_max=hi)
    commanded = []

    def check(img, u):
        assert img.dtype == np.uint8 and img.ndim == 2

    s = camera.run(st, Hooked(ctl, after=check, before=commanded.append), 16, tmp_path, save_every=5, progress=False)
    assert (s["frames"], s["skipped"], s["stopped"]) == (16, 0, "completed")
    rows = _rows(tmp_path)
    assert [r["frame"] for r in rows] == list(range(16))
    for r, ev in zip(rows, commanded):
        assert r["exposure_ev"] == pytest.approx(ev)  # what ADEC commanded, frame by frame
        assert abs(r["readback_us"] - r["exposure_us"]) <= 1.0 and abs(r["readback_us_right"] - r["exposure_us"]) <= 1.0
        assert not r["skipped"] and set(r["timings_ms"]) == {"set", "grab", "control"}
    assert all(rows[i]["branch"] in ("diverge", "hold", "skewness") for i in range(1, 16, 2))
    assert all(rows[i]["branch"] is None for i in range(0, 16, 2))
    assert sorted(p.name for p in tmp_path.glob("pair_*_left.png")) == [
        f"pair_{i:06d}_left.png" for i in (0, 5, 10, 15)
    ]
    assert json.loads((tmp_path / "run.json").read_text())["frames"] == 16


def test_fake_images_brighten_with_exposure(fake_pair, tmp_path):
    st = _open()
    means = {}
    for ev in (-1.5, 0.5):
        st.set_exposure(ev)
        left, right = st.grab()
        means[ev] = (float(left.mean()), float(right.mean()))
    st.close()
    assert means[0.5][0] > means[-1.5][0] + 5 and means[0.5][1] > means[-1.5][1] + 5, means


def _fds():
    return len(os.listdir("/proc/self/fd")), len(os.listdir("/proc/self/task"))


def test_nothing_leaks_after_close(fake_pair):
    st = _open()
    st.set_exposure(0.0)
    st.grab()
    st.close()
    fds = _fds()
    for _ in range(5):
        st = _open()
        st.set_exposure(0.0)
        st.grab()
        st.close()
    now = _fds()
    assert now[0] <= fds[0] and now[1] <= fds[1], ("fds, threads", fds, now)
    st.close()  # closing twice is harmless


def test_a_camera_that_disappears_stops_the_run_cleanly(fake_pair, tmp_path):
    st = _open(timeout_s=0.5)

    def kill_at_four(img, u):
        if u.frame == 4:
            fake_pair["R01"].kill()
            fake_pair["R01"].wait()

    with pytest.raises(CameraError, match="R01"):
        camera.run(st, Hooked(control.make("adec"), after=kill_at_four), 20, tmp_path, progress=False)
    rows = _rows(tmp_path)  # every line complete JSON
    assert [r["frame"] for r in rows] == [0, 1, 2, 3, 4]
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["stopped"] == "camera error" and "R01" in summary["error"] and summary["frames"] == 5
    # Bring the right camera back for any later test.
    fake_pair["R01"] = subprocess.Popen(
        [FAKE, "-i", "127.0.0.2", "-s", "R01"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def test_mismatched_readbacks_are_skipped_and_counted(tmp_path):
    video = synthetic_video(2, 4, (64, 24))
    # A camera whose shutter clock ticks every 700 us cannot apply most commands exactly.
    st = camera.open_stereo("sim", video=video, exposure_step_us=700.0)
    ctl = control.make("average")
    s = camera.run(st, ctl, 12, tmp_path, progress=False)
    rows = _rows(tmp_path)
    skipped = [r for r in rows if r["skipped"]]
    assert s["skipped"] == len(skipped) > 0
    assert all(r["branch"] is None and r["S"] is None for r in skipped)
    assert all(r["branch"] == "average" for r in rows if not r["skipped"])


def test_the_controller_is_told_the_exposure_the_cameras_applied(tmp_path):
    """Issue 26 item 23: the loop passes the read-back exposure (not the command, not None) to the
    controller. A 37 us shutter clock applies every command within the 1 % tolerance but not exactly,
    so the two differ on most frames by 1e-4 EV or more."""
    video = synthetic_video(2, 4, (64, 24))
    st = camera.open_stereo("sim", video=video, exposure_step_us=37.0)
    captured = []  # the EV each grabbed frame was captured at, from the simulated camera itself
    grab = st.grab

    def grab_and_record():
        captured.append(st._applied_ev)
        return grab()

    st.grab = grab_and_record
    told, commanded = [], []

    class Recording(Hooked):
        def update(self, img, exposure_ev=None):
            told.append(exposure_ev)
            return super().update(img, exposure_ev)

    s = camera.run(st, Recording(control.make("adec"), before=commanded.append), 12, tmp_path, progress=False)
    assert (s["frames"], s["skipped"]) == (12, 0)
    assert len(told) == 12 and all(isinstance(e, float) for e in told), told
    assert told == pytest.approx(captured, abs=1e-9)
    assert sum(abs(t - c) > 1e-4 for t, c in zip(told, commanded)) >= 6, (told, commanded)
    assert [r["applied_ev"] for r in _rows(tmp_path)] == pytest.approx(captured, abs=1e-9)


def test_interrupt_leaves_consistent_files(tmp_path):
    video = synthetic_video(2, 4, (64, 24))
    st = camera.open_stereo("sim", video=video)

    def stop_at_three(img, u):
        if u.frame == 3:
            raise KeyboardInterrupt

    s = camera.run(st, Hooked(control.make("adec"), after=stop_at_three), 10, tmp_path, progress=False)
    assert s["stopped"] == "interrupted" and s["frames"] == 3
    assert [r["frame"] for r in _rows(tmp_path)] == [0, 1, 2]
    assert st.closed


def test_cli_camera_run_with_the_sim_backend(tmp_path, capsys):
    from dualexpo import cli

    assert (
        cli.main(
            [
                "camera",
                "run",
                "--backend",
                "sim",
                "--frames",
                "6",
                "--out",
                str(tmp_path),
                "--no-progress",
                "--save-every",
                "3",
            ]
        )
        == 0
    )
    assert "6 frames (0 skipped, completed)" in capsys.readouterr().out
    assert len(_rows(tmp_path)) == 6 and (tmp_path / "pair_000003_right.png").exists()
    assert cli.main(["camera", "run", "--backend", "aravis", "--frames", "1", "--out", str(tmp_path)]) == 2


def test_camera_list_names_the_fake_pair(fake_pair, capsys):
    """Issue 26 item 28: `camera list` is run: both fake cameras listed, exit 0."""
    from dualexpo import cli

    assert cli.main(["camera", "list"]) == 0
    out = capsys.readouterr().out
    assert "Aravis-Fake-L01" in out and "Aravis-Fake-R01" in out


def test_camera_list_with_no_camera_exits_1(monkeypatch, capsys):
    from dualexpo import cli
    from dualexpo.camera import aravis

    monkeypatch.setattr(aravis, "devices", lambda: [])
    assert cli.main(["camera", "list"]) == 1
    assert "no cameras found" in capsys.readouterr().err
