"""The live camera loop: a stereo pair driven frame by frame by an exposure controller.

Backends: ``sim`` (the image-formation model over a stereo video) and ``aravis`` (GenICam cameras
through Aravis 0.8). ``run`` logs one JSON line per frame to ``frames.jsonl`` and saves every k-th
pair; an update takes effect only on frames whose read-back exposure matches the command (others are
skipped and counted), a camera that stops answering ends the run with a clear error and the log
intact, and Ctrl-C stops cleanly.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Dict, Optional

import numpy as np

from .base import CameraError, Commanded, StereoCamera

__all__ = ["CameraError", "Commanded", "StereoCamera", "open_stereo", "run"]


def open_stereo(backend: str, **kw) -> StereoCamera:
    """``open_stereo("aravis", left_id=..., right_id=...)`` or ``open_stereo("sim", video=...)``."""
    from .backends import AravisStereo, SimStereo

    if backend == "aravis":
        return AravisStereo(**kw)
    if backend == "sim":
        return SimStereo(**kw)
    from ..errors import InvalidValueError

    raise InvalidValueError(f"backend: expected 'sim' or 'aravis', got {backend!r}")


def _save_pair(out: Path, frame: int, left: np.ndarray, right: np.ndarray) -> None:
    from ..data.io import write_png
    from ..outputs import writing_file

    for name, img in (("left", left), ("right", right)):
        path = out / f"pair_{frame:06d}_{name}.png"
        with writing_file(path):  # a full disk: an OSError with its reason, named by the file
            write_png(path, img[..., ::-1] if img.ndim == 3 else img)


def run(
    stereo: StereoCamera,
    controller,
    frames: int,
    out: "str | Path",
    save_every: int = 0,
    progress: bool = True,
    overwrite: bool = False,
) -> Dict:
    """Runs the loop for ``frames`` frames; returns (and writes to ``run.json``) a summary. A
    CameraError, or any other error that stops the loop (a full disk, memory), is recorded in the
    summary (``stopped``, ``error``) and re-raised after it is written. A folder that holds an earlier run's log
    is refused unless ``overwrite`` (its frames.jsonl and saved pairs are then deleted first, so the
    new run's files never mix with the old)."""
    from ..errors import InvalidValueError

    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise InvalidValueError(f"frames: expected an integer >= 1, got {frames!r}")
    out = Path(out)
    old = [p for p in (out / "frames.jsonl", out / "run.json") if p.exists()] + sorted(out.glob("pair_*.png"))
    if old and not overwrite:
        raise InvalidValueError(
            f"out: {out} holds an earlier run ({len(old)} files: {old[0].name}, ...); pass overwrite "
            f"(--overwrite) to replace it, or another folder"
        )
    for p in old:
        p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "frames.jsonl", "w", buffering=1)
    summary = {"frames_requested": frames, "frames": 0, "skipped": 0, "stopped": "completed", "error": None}
    error: Optional[BaseException] = None
    it = range(frames)
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=frames, desc="camera loop", unit="frame")
        except ImportError:
            pass
    try:
        for f in it:
            t0 = time.perf_counter()
            ev = controller.exposure_for_next_frame()
            cmd = stereo.set_exposure(ev)
            t1 = time.perf_counter()
            left, right = stereo.grab()
            t2 = time.perf_counter()
            row = {
                "frame": f,
                "exposure_ev": cmd.exposure_ev,
                "exposure_us": cmd.exposure_us,
                "gain_db": cmd.gain_db,
                "readback_us": cmd.readback_us[0],
                "readback_us_right": cmd.readback_us[1],
                "readback_gain_db": cmd.readback_gain_db[0],
                "clamped": cmd.clamped,
                "skipped": not cmd.matches(),
                "branch": None,
                "S": None,
                "L": None,
                "H": None,
            }
            if row["skipped"]:
                summary["skipped"] += 1
            else:
                # The exposure the cameras report, as EV, is what the controller is told.
                applied = math.log2(
                    cmd.readback_us[0] * 1e-6 * 10 ** (cmd.readback_gain_db[0] / 20) / stereo.model.exposure_ref_s
                )
                upd = controller.update(left, exposure_ev=applied)
                row.update(branch=upd.branch, S=upd.metrics.S, L=upd.metrics.L, H=upd.metrics.H, applied_ev=applied)
            t3 = time.perf_counter()
            row["timings_ms"] = {
                "set": round(1e3 * (t1 - t0), 3),
                "grab": round(1e3 * (t2 - t1), 3),
                "control": round(1e3 * (t3 - t2), 3),
            }
            log.write(json.dumps(row) + "\n")
            if save_every and f % save_every == 0:
                _save_pair(out, f, left, right)
            summary["frames"] += 1
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        summary["stopped"] = "interrupted"
    except CameraError as e:
        summary["stopped"], summary["error"] = "camera error", str(e)
        error = e
    except Exception as e:  # the disk, memory, a bug: the run did not complete, and run.json says why
        summary["stopped"], summary["error"] = "error", _reason(e)
        error = e
    finally:
        if bar is not None:
            bar.close()
        try:
            log.close()  # flushes: on a full disk the log's last line fails here
        except OSError as e:
            if error is None:
                summary["stopped"], summary["error"] = "error", _reason(e)
                error = e
        stereo.close()
        from ..data.io import write_json

        try:
            write_json(out / "run.json", summary)
        except OSError as e:
            if error is None:
                raise
            import logging

            logging.getLogger("dualexpo").warning("camera: could not write run.json either: %s", _reason(e))
    if error is not None:
        raise error
    return summary


def _reason(e: BaseException) -> str:
    """One line for the summary's ``error``: the file and the system's reason for an OSError."""
    from ..outputs import os_error_text

    if isinstance(e, OSError):
        return os_error_text(e)
    if isinstance(e, MemoryError):
        return "cannot allocate memory" + (f": {e}" if str(e) else "")
    return f"{type(e).__name__}: {e}"
