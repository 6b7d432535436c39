"""``dualexpo dataset show``: a contact sheet of one frame of a stored video."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ..formation import CameraModel, capture
from ..scenes import base_ev
from .dataset import Video, open_dataset
from .viz import check_figure_path, colour_disparity, colour_flow, contact_sheet, tonemap

__all__ = ["show"]


def show(path: "str | Path", video: int = 0, frame: int = 0, out: Optional["str | Path"] = None) -> Path:
    """A contact sheet of frame ``frame`` of video ``video``: the folder ``video_{video:05d}`` of a
    split folder (an unfinished video before it does not shift the numbers), or the video folder
    ``path`` itself."""
    from ..errors import InvalidValueError

    p = Path(path)
    for name, v in (("video", video), ("frame", frame)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidValueError(f"{name}: expected an integer >= 0, got {v!r}")
    if out is not None:
        check_figure_path("out", out)
    if (p / "done.json").exists():
        vid = Video.open(p)
    else:
        ds = open_dataset(p)
        by_name = {v.path.name: v for v in ds}
        key = f"video_{video:05d}"
        if key not in by_name:
            raise InvalidValueError(
                f"video: {p} has no finished {key} (finished: {', '.join(sorted(by_name)[:5]) or 'none'}"
                f"{', ...' if len(by_name) > 5 else ''})"
            )
        vid = by_name[key]
    if frame >= len(vid):
        raise InvalidValueError(f"frame: expected 0..{len(vid) - 1} for {vid.path.name}, got {frame}")
    f = vid[frame]
    cam = CameraModel()
    # Two exposures around the one that puts the median at 18% of full scale, 2.5 EV apart (a
    # dual-exposure pair at ADEC's gap).
    ev0 = base_ev(f.radiance_left, cam)
    lo, hi = (capture(f.radiance_left, ev, cam, seed=frame) for ev in (ev0 - 1.25, ev0 + 1.25))
    dmax = float(np.nanpercentile(np.where(np.isfinite(f.disparity_left), f.disparity_left, np.nan), 99)) or 1.0
    rows = [
        [tonemap(f.radiance_left), tonemap(f.radiance_right), lo, hi],
        [
            colour_disparity(f.disparity_left, dmax),
            colour_disparity(f.disparity_right, dmax),
            colour_flow(f.flow_left),
            (f.occlusion_left if f.occlusion_left is not None else np.zeros_like(f.disparity_left)).astype(np.float32),
        ],
    ]
    labels = vid.labels
    titles = [
        [
            "radiance left (log tone map)",
            "radiance right",
            f"8-bit capture at {ev0 - 1.25:+.2f} EV",
            f"8-bit capture at {ev0 + 1.25:+.2f} EV",
        ],
        [f"disparity left (0-{dmax:.0f} px)", "disparity right", "flow left (t -> t+1)", "occluded in the right view"],
    ]
    events = ", ".join(f"{e['type']}@{e['frame']}" for e in labels.get("events", []))
    dr = labels.get("dr_db", [None])[frame] if frame < len(labels.get("dr_db", [])) else None
    sup = f"{labels.get('name', '')} frame {frame}: {labels.get('time_of_day', '')}; {events}; DR {dr} dB"
    target = Path(out) if out else (p / "show.png")
    contact_sheet(rows, titles, target, sup)
    return target
