"""Soak test of the live loop against two Aravis fake GigE cameras on loopback: ADEC drives the pair
for FRAMES frames (36 000 = an hour at 10 FPS) while the process's memory and file descriptors are
sampled; prints their first/last/max and writes soak.csv. Needs aravis-tools and root (127.0.0.2).

    .venv/bin/python scripts/camera_soak.py [--frames 36000] [--out soak_out]
"""

import argparse
import csv
import os
import shutil
import subprocess
import time
from pathlib import Path

from dualexpo import camera, control


def rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=36000)
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--out", default="soak_out")
    a = ap.parse_args()
    fake = shutil.which("arv-fake-gv-camera-0.8")
    if fake is None:
        raise SystemExit("aravis-tools is not installed")
    subprocess.run(["ip", "addr", "add", "127.0.0.2/32", "dev", "lo"], capture_output=True)
    procs = [subprocess.Popen([fake, "-i", ip, "-s", s], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for s, ip in (("L01", "127.0.0.1"), ("R01", "127.0.0.2"))]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        time.sleep(2)
        st = camera.open_stereo("aravis", left_id="Aravis-Fake-L01", right_id="Aravis-Fake-R01")
        lo, hi = st.ev_bounds()
        ctl = control.make("adec", ev_min=lo, ev_max=hi)
        rows, done, t0 = [], 0, time.time()
        # One stereo object for the whole run, chunked only to sample memory between chunks.
        run_stereo = _KeepOpen(st)
        while done < a.frames:
            n = min(a.chunk, a.frames - done)
            s = camera.run(run_stereo, ctl, n, out / "chunk", progress=False, overwrite=True)
            done += s["frames"]
            rows.append({"frames": done, "rss_kb": rss_kb(), "fds": len(os.listdir("/proc/self/fd")),
                         "threads": len(os.listdir("/proc/self/task")), "skipped": s["skipped"], "s": round(time.time() - t0, 1)})
            print(rows[-1], flush=True)
        st.close()
        with open(out / "soak.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        r = [x["rss_kb"] for x in rows]
        print(f"{done} frames in {rows[-1]['s']} s; RSS first {r[0]} kB, last {r[-1]} kB, max {max(r)} kB; "
              f"fds {rows[0]['fds']} -> {rows[-1]['fds']}; threads {rows[0]['threads']} -> {rows[-1]['threads']}")
    finally:
        for p in procs:
            p.kill()


class _KeepOpen:
    """Lets camera.run close its chunk without closing the cameras."""

    def __init__(self, st):
        self.st, self.model = st, st.model

    def ev_bounds(self):
        return self.st.ev_bounds()

    def set_exposure(self, ev):
        return self.st.set_exposure(ev)

    def grab(self):
        return self.st.grab()

    def close(self):
        pass


if __name__ == "__main__":
    main()
