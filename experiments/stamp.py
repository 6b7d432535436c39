"""Provenance of an experiment's result: the commit, the weights' SHA-256, the command line and the
date, stamped into every result JSON the experiments write (``write_result``)."""

from __future__ import annotations

import datetime
import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, Dict, Optional

ROOT = Path(__file__).resolve().parents[1]


def sha256(path: "str | Path") -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def commit() -> str:
    """HEAD, with "-dirty" where the working tree has uncommitted changes (the result is then not
    reproducible from the commit alone)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + ("-dirty" if dirty else "")


def provenance(weights: Optional["str | Path"] = None) -> Dict[str, Any]:
    """What made a result: ``weights`` (None: the shipped compact weights) by path and SHA-256."""
    from dualexpo.stereo.api import weights_path

    w = Path(weights) if weights else weights_path("compact")
    return {
        "commit": commit(),
        "weights": str(w.relative_to(ROOT) if w.is_relative_to(ROOT) else w),
        "weights_sha256": sha256(w) if w.exists() else None,
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def write_result(path: "str | Path", res: Dict[str, Any], weights: Optional["str | Path"] = None) -> Path:
    """``res`` with its ``_provenance`` first, as JSON at ``path`` (folders made)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"_provenance": provenance(weights), **res}, indent=1) + "\n")
    return path
