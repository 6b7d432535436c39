"""One progress-bar helper: tqdm where it is installed and wanted, the plain iterable otherwise."""

from __future__ import annotations

from typing import Iterable, Optional


def track(
    it: Iterable, enabled: bool = True, desc: str = "", unit: str = "it", total: Optional[int] = None
) -> Iterable:
    if not enabled:
        return it
    try:
        from tqdm import tqdm
    except ImportError:
        return it
    return tqdm(it, desc=desc, unit=unit, total=total)
