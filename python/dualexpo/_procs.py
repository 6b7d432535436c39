"""Worker processes that die with their parent: a pool's workers, re-parented to PID 1 after a
``kill -9`` of the process that made them, would otherwise go on writing into the folder a resumed
run is writing into."""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["die_with_parent", "quiet_worker", "stop_executor"]

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """A pool initializer: on Linux, asks the kernel to SIGKILL this worker when its parent exits
    (prctl PR_SET_PDEATHSIG), and exits at once if the parent is already gone. Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # no prctl here: the worker keeps the default behaviour
        return
    if os.getppid() == 1:
        os._exit(1)


def quiet_worker() -> None:
    """A pool initializer: ``die_with_parent``, and SIGINT ignored, so that a Ctrl-C to the terminal's
    process group stops the parent alone (which then stops its workers) instead of printing each
    worker's traceback."""
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def stop_executor(ex) -> None:
    """Stops a ``concurrent.futures.ProcessPoolExecutor`` now: queued jobs cancelled, running workers
    terminated (``shutdown`` alone waits for the running jobs to finish)."""
    procs = list(getattr(ex, "_processes", {}).values())  # CPython's executor keeps its workers here
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)
