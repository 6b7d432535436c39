"""Merging job results into ``results.json`` (pinned keys: ``table1``, ``ablation``; more allowed).

Tables use the per-image mean (the paper's aggregation); each entry also has ``pooled`` (over all
valid pixels) and ``images``. ``traces`` (per video and controller, per frame) go to their own file.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence

import numpy as np

from .metrics import KEYS, aggregate

__all__ = ["merge", "traces", "PAPER", "ABLATION", "EXPOSURE_ABLATION_NAMES"]

# The seed paper's numbers (method notes; the authors' PDF has a later version with other values).
PAPER = {
    "table1": {
        "average": {"mae_px": 2.823, "depth_mae_m": 2.768, "fps": 616.27},
        "gradient": {"mae_px": 2.948, "depth_mae_m": 2.585, "fps": 42.10},
        "neural": {"mae_px": 2.778, "depth_mae_m": 1.923, "fps": 0.25},
        "adec": {"mae_px": 1.355, "depth_mae_m": 1.914, "fps": 124.58},
    },
    "ablation": {"no_adec": 6.28, "no_weights": 3.40, "no_motion": 8.37, "full": 2.90},
    "exposure_ablation": {"gap_2.5": 2.745, "gap_1.5": 2.876, "reduced_rate": 2.763, "unequal_start": 3.252},
    "dr_expansion_pct": 160,
}
ABLATION = {"no_adec": "fixed_dual", "no_weights": "no_weights", "no_motion": "no_motion", "full": "adec"}
EXPOSURE_ABLATION_NAMES = {
    "gap_2.5": "adec",
    "gap_1.5": "adec_gap_1.5",
    "reduced_rate": "adec_reduced_rate",
    "unequal_start": "adec_unequal_start",
}


def _collect(results: Sequence[Dict], kind: str) -> Dict[str, List[Dict]]:
    rows: Dict[str, List[Dict]] = {}
    for r in results:
        if r["kind"] == kind:
            for m, rs in r["rows"].items():
                rows.setdefault(m, []).extend(rs)
    return rows


def _entry(rows: List[Dict]) -> Dict[str, Any]:
    a = aggregate(rows)
    e: Dict[str, Any] = {k: a["per_image"].get(k) for k in KEYS}
    e["pooled"] = {k: a["pooled"].get(k) for k in KEYS}
    e["images"] = a["images"]
    return e


# The metrics every method is compared with ADEC + fusion on, image by image.
PAIRED_METRICS = ("mae_px", "bad2")


def _paired(results: Sequence[Dict], kind: str, metric: str = "mae_px", reference: str = "adec") -> Dict[str, Any]:
    """Per method, its ``metric`` minus ``reference``'s on the same images (``paired.paired_difference``:
    > 0 where the reference is better), resampling the jobs (videos, or Middlebury scenes), with the
    verdict that interval allows."""
    from .metrics import row_values
    from .paired import paired_difference, verdict

    diffs: Dict[str, List[float]] = {}
    groups: Dict[str, List[str]] = {}
    for r in results:
        if r["kind"] != kind or reference not in r["rows"]:
            continue
        ref = r["rows"][reference]
        for m, rs in r["rows"].items():
            if m == reference:
                continue
            for a, b in zip(rs, ref):
                if a and b:
                    diffs.setdefault(m, []).append(row_values(a)[metric] - row_values(b)[metric])
                    groups.setdefault(m, []).append(r["id"])
    out = {}
    for m in diffs:
        d = paired_difference(diffs[m], groups[m])
        out[m] = dict(d, verdict=verdict(d))
    return out


def merge(results: Sequence[Dict], cfg) -> Dict[str, Any]:
    """The merged results (``results`` sorted by job id)."""
    from ..formation import CameraModel
    from .registry import DR_METHODS, TABLE1

    syn = _collect(results, "synthetic")
    mb = _collect(results, "middlebury")
    fps = next((r["fps"] for r in results if r["kind"] == "fps"), {})
    out: Dict[str, Any] = {"config": cfg.as_dict()}
    t1: Dict[str, Any] = {}
    for c in TABLE1:
        if c not in cfg.controllers:
            continue
        e = _entry(syn.get(c, []))
        e["fps"] = fps.get(c)
        if mb.get(c):
            a = aggregate(mb[c])
            e["depth_mae_m"] = a["per_image"].get("depth_mae_m")
            e["middlebury"] = {**{k: a["per_image"].get(k) for k in (*KEYS, "depth_mae_m")}, "images": a["images"]}
        t1[c] = e
    out["table1"] = t1
    out["ablation"] = {v: _entry(syn.get(src, [])) for v, src in ABLATION.items() if src in syn or src == "adec"}
    out["exposure_ablation"] = {
        v: _entry(syn.get(src, [])) for v, src in EXPOSURE_ABLATION_NAMES.items() if src in cfg.controllers
    }
    extra = {
        m: _entry(rows)
        for m, rows in (("synthetic", syn.get("sgbm_mertens")), ("middlebury", mb.get("sgbm_mertens")))
        if rows
    }
    if extra:
        out["sgbm_mertens"] = extra
    if any(k in mb for k in ("no_weights", "no_motion")):
        out["middlebury_ablation"] = {v: _entry(mb.get(src, [])) for v, src in ABLATION.items() if src in mb}
    for m in ("sgm_mertens", "paper_weights", "sgm_alone", "sgm_alone_average"):
        for kind, rows in (("synthetic", syn.get(m)), ("middlebury", mb.get(m))):
            if rows:
                out.setdefault(m, {})[kind] = _entry(rows)
    if mb.get("unrelit") and mb.get("average") and mb.get("adec"):
        # How much of what the relighting cost one exposure the second wins back.
        single, dual, plain = (aggregate(mb[k])["per_image"]["mae_px"] for k in ("average", "adec", "unrelit"))
        out["middlebury_unrelit"] = {
            **_entry(mb["unrelit"]),
            "recovery": round((single - dual) / (single - plain), 4) if single != plain else None,
        }
    # DR expansion: per contrast factor, averaged over the DR videos.
    k_max = CameraModel().max_level
    native = 20.0 * math.log10(k_max)
    points = []
    for k in sorted({r["contrast"] for r in results if r["kind"] == "dr"}):
        rs = [r for r in results if r["kind"] == "dr" and r["contrast"] == k]
        gap = float(np.mean([r["adec_gap_ev"] for r in rs]))
        eff = native + 20.0 * math.log10(2.0**gap)
        rows: Dict[str, List[Dict]] = {}
        for r in rs:
            for m, v in r["rows"].items():
                rows.setdefault(m, []).extend(v)
        points.append(
            {
                "contrast": k,
                "videos": len(rs),
                "scene_dr_db": round(float(np.mean([r["scene_dr_db"] for r in rs])), 2),
                "adec_gap_ev": round(gap, 4),
                "effective_dr_db": round(eff, 2),
                "expansion_pct": round(100.0 * eff / native, 1),
                "mae_px": {m: aggregate(rows.get(m, []))["per_image"].get("mae_px") for m in DR_METHODS},
            }
        )
    out["dr_expansion"] = {"native_dr_db": round(native, 2), "points": points}
    gaps = [r["adec_gap_ev"] for r in results if r["kind"] == "synthetic" and r.get("adec_gap_ev") is not None]
    out["adec_gap_ev"] = round(float(np.mean(gaps)), 4) if gaps else None
    out["per_video"] = {
        r["id"]: {
            "time_of_day": (r.get("labels") or {}).get("time_of_day"),
            "dr_db": round(float(np.mean((r.get("labels") or {}).get("dr_db") or [np.nan])), 1),
            "events": [e["type"] for e in (r.get("labels") or {}).get("events") or []],
            "mae_px": {
                c: aggregate(r["rows"].get(c, []))["per_image"].get("mae_px") for c in TABLE1 if c in cfg.controllers
            },
        }
        for r in results
        if r["kind"] == "synthetic"
    }
    # MAE as "paired_vs_adec", bad-2 as "paired_bad2_vs_adec": the same images, the same resampling.
    for metric, key in zip(PAIRED_METRICS, ("paired_vs_adec", "paired_bad2_vs_adec")):
        out[key] = {k: p for k in ("synthetic", "middlebury") if (p := _paired(results, k, metric))}
    out["paper"] = PAPER
    return out


def traces(results: Sequence[Dict]) -> Dict[str, Any]:
    """Per synthetic video: its labels, the controllers' exposure traces, each Table 1 method's MAE
    on every scored pair ("errors": frame, px) and the panel's pair and ADEC gap there."""
    from .metrics import row_values
    from .registry import TABLE1

    out = {}
    for r in results:
        if r["kind"] != "synthetic":
            continue
        frames = r.get("frames_evaluated") or []
        errors = {
            m: [
                {"frame": int(t), "mae_px": round(row_values(row)["mae_px"], 4)}
                for t, row in zip(frames, r["rows"].get(m, []))
                if row
            ]
            for m in TABLE1
            if m in r["rows"]
        }
        out[r["id"]] = {
            "labels": r.get("labels"),
            "base_ev": r.get("base_ev"),
            "controllers": r["traces"],
            "errors": errors,
            "panel_frame": r.get("panel_frame"),
            "panel_gap_ev": r.get("panel_gap_ev"),
        }
    return out
