"""``dualexpo demo``: ADEC in closed loop with the image-formation model on a built-in HDR scene.

The scene is Debevec's Memorial Church radiance map where ``shared/data`` is present, a generated
one otherwise. Three acts, each a lighting event a robot's camera meets:

1. the HDR scene from equal exposures: its DR exceeds the 8-bit camera's, so the pair diverges up
   to the gap and holds;
2. the lights dim by 4 stops: both exposures climb;
3. a low-DR view (the same scene with its contrast compressed to a few stops): the pair converges
   to one exposure with a balanced histogram.

Then the full pipeline on a synthetic night drive: ADEC's two exposures into the dual-exposure
stereo network, against the same backbone on AverageAE's single exposure (``depth.png``).

Writes ``exposures.png`` (exposure, branch and metrics per frame), ``frames.png`` (captures),
``depth.png``, ``summary.json`` and ``summary.txt``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from . import _native, scenes
from ._progress import track
from .adec import ADEC
from .formation import CameraModel, capture

__all__ = ["run_demo", "scene_program"]

_BRANCH_COLOURS = {"diverge": "#d95f02", "hold": "#7570b3", "skewness": "#1b9e77"}


def scene_program(base: np.ndarray, frames: int) -> List[Dict]:
    """The three acts as (first frame, name, radiance) over ``frames`` frames."""
    a1, a2 = int(frames * 0.42), int(frames * 0.75)
    y = scenes.luminance(base)
    med = float(np.median(y))
    # Contrast compressed around the median: (Phi/med)^0.2 maps ~15 stops to ~3.
    low = base * ((np.maximum(y, 1e-12) / med) ** (0.2 - 1.0))[..., None]
    return [
        {"start": 0, "name": "HDR scene", "radiance": base},
        {"start": a1, "name": "lights dim 4 stops", "radiance": (base / 16.0).astype(np.float32)},
        {"start": a2, "name": "low-DR view", "radiance": low.astype(np.float32)},
    ]


def run_demo(
    out: "str | Path" = "demo_out",
    frames: int = 200,
    scene: Optional[str] = None,
    seed: int = 0,
    camera: Optional[CameraModel] = None,
    progress: bool = True,
    plot: bool = True,
    depth: bool = True,
    method: str = "sgm",
) -> Dict:
    """Runs the closed loop and writes its figures and summary under ``out``; returns the summary.
    ``method``: what makes the depth of the last part (``evaluation.runner.METHODS``)."""
    from .errors import InvalidValueError

    if frames < 12:
        raise InvalidValueError(f"frames: expected at least 12 frames (three acts), got {frames}")
    from .evaluation.runner import METHODS

    if method not in METHODS:
        raise InvalidValueError(f"method: expected one of {METHODS}, got {method!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    camera = camera or CameraModel()
    if scene in (None, "memorial"):
        base = scenes.memorial()
        source = "memorial (Debevec, shared/data/hdr)"
        if base is None:
            if scene == "memorial":
                raise InvalidValueError("scene: 'memorial' needs shared/data/hdr, which is absent here")
            base, source = scenes.generated(seed=seed), "generated (shared/data absent)"
    elif scene == "generated":
        base, source = scenes.generated(seed=seed), "generated"
    else:
        base, source = scenes.load_radiance(scene), str(scene)
    # Radiance units: median luminance at 18% of the camera's range at EV 0 (the start).
    full_scale = camera.full_well_e / camera.electrons_per_unit if camera.recipe == "physical" else 1.0
    base = scenes.scale_to_median(base, 0.18 * full_scale)
    acts = scene_program(base, frames)

    ctl = ADEC(e1=0.0, e2=0.0, ev_min=camera.ev_bounds()[0], ev_max=camera.ev_bounds()[1])
    log: List[Dict] = []
    keep = {}
    act = 0
    t_ctl = t_cap = 0.0
    it = track(range(frames), progress, desc="demo: ADEC closed loop", unit="frame")
    for f in it:
        while act + 1 < len(acts) and f >= acts[act + 1]["start"]:
            act += 1
        ev = ctl.exposure_for_next_frame()
        t0 = time.perf_counter()
        img = capture(acts[act]["radiance"], ev, camera, seed=seed * 100_003 + f)
        t1 = time.perf_counter()
        u = ctl.update(img)
        t2 = time.perf_counter()
        t_cap += t1 - t0
        t_ctl += t2 - t1
        log.append(
            {
                "frame": f,
                "act": act,
                "exposure_ev": u.exposure_ev,
                "next_exposure_ev": u.next_exposure_ev,
                "branch": u.branch,
                "S": u.metrics.S,
                "L": u.metrics.L,
                "H": u.metrics.H,
                "e1": u.step.e1 if u.step else None,
                "e2": u.step.e2 if u.step else None,
            }
        )
        nxt = acts[act + 1]["start"] if act + 1 < len(acts) else frames
        if f in (acts[act]["start"], acts[act]["start"] + 1, nxt - 2, nxt - 1):
            keep[f] = img

    summary = _summarise(log, acts, frames, source, base, camera, t_ctl, t_cap)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.txt").write_text(_text(summary))
    with open(out / "frames.jsonl", "w") as fh:
        for row in log:
            fh.write(json.dumps(row) + "\n")
    if plot:
        _plot(log, acts, summary, out / "exposures.png")
        _frames(keep, log, acts, out / "frames.png")
    if depth:
        summary["depth"] = _depth_part(out, seed, camera, plot, method)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        (out / "summary.txt").write_text(_text(summary))
    summary["files"] = sorted(p.name for p in out.iterdir())
    return summary


def _scene_names():
    from .data.middlebury import scene_names

    return scene_names()


_METHOD_TITLE = {"sgm": "SGM", "refine": "SGM refined"}


def _depth_part(out: Path, seed: int, camera: CameraModel, plot: bool, method: str = "sgm") -> Dict:
    """The full pipeline on a relit real scene (Middlebury, where ../shared has it) or a synthetic
    night drive: ADEC in closed loop, the dual-exposure depth (``method``) on an exposure pair once
    its gap has opened, the same method on AverageAE's single exposure, against the ground truth,
    with the error maps and where the single exposure loses what the dual recovers."""
    from . import capture, control
    from .data import synthetic_video
    from .data.synthetic import sample_spec
    from .evaluation.metrics import image_values as metrics
    from .scenes import base_ev

    if method == "sgm":
        from .stereo import DualExposureSGM

        model = DualExposureSGM()
    elif method == "refine":
        from .stereo.refine import RefinedSGM

        try:
            model = RefinedSGM.from_pretrained()
        except NotImplementedError as e:  # no refinement ships
            return {"skipped": str(e)}
    else:
        from .stereo import DualExposureStereo

        try:
            model = DualExposureStereo.from_pretrained("compact")
        except Exception as e:  # weights absent in a source checkout that has not trained them
            return {"skipped": f"no stereo weights: {e}"}
    from .data import middlebury_videos

    # A real scene where ../shared has it (Baby2, relit: the evaluation's Middlebury video of seed 0,
    # a pair once ADEC's gap has opened); else the rendered night drive (oncoming headlights).
    real = middlebury_videos(frames=16, seed=seed, scenes=["Baby2"]) if "Baby2" in _scene_names() else []
    if real:
        video, t, where = real[0], 10, "Middlebury Baby2, relit"
        vseed = None
    else:
        vseed = next(s for s in range(seed, seed + 500) if sample_spec(s, 12).time_of_day == "night")
        video, where = synthetic_video(vseed, 12, (320, 96)), "synthetic night drive"
        t = len(video) - 2 - (len(video) % 2)
    b = base_ev(video[0].radiance_left, camera)
    dual = capture.run(video, control.ADEC(e1=b, e2=b), camera, seed=seed)
    single = capture.run(video, control.AverageAE(exposure_ev=b), camera, seed=seed)
    f = video[t]
    valid = f.valid_left()
    gt = np.where(valid, f.disparity_left, 0.0)
    t0 = time.perf_counter()
    d_dual = model(
        dual.left[t],
        dual.right[t],
        dual.left[t + 1],
        dual.right[t + 1],
        ev1=dual.exposure_ev[t],
        ev2=dual.exposure_ev[t + 1],
    )
    t_dual = time.perf_counter() - t0
    d_single = model(single.left[t], single.right[t])
    e_dual, e_single = np.abs(d_dual - gt), np.abs(d_single - gt)
    # Where the single exposure loses (error > 3 px) and the dual does not: what the second exposure bought.
    recovered = valid & (e_single > 3.0) & (e_dual <= 3.0)
    res = {
        "method": method,
        "scene": where,
        "video_seed": vseed,
        "frame": t,
        "recovered_pct": round(100.0 * float(recovered.sum()) / max(int(valid.sum()), 1), 2),
        "exposures_ev": [round(dual.exposure_ev[t], 2), round(dual.exposure_ev[t + 1], 2)],
        "single_exposure_ev": round(single.exposure_ev[t], 2),
        "adec_dual": metrics(d_dual, gt, valid),
        "average_single": metrics(d_single, gt, valid),
        "dual_seconds": round(t_dual, 3),
    }
    if plot:
        from .data.viz import colour_disparity, contact_sheet

        vmax = float(np.percentile(gt[valid], 99)) if valid.any() else 1.0
        m1, m2 = res["adec_dual"], res["average_single"]

        def err_map(e):
            return colour_disparity(np.where(valid, np.minimum(e, 8.0), 0.0), 8.0)

        won = np.where(recovered, 255, np.where(valid, 60, 0)).astype(np.uint8)
        contact_sheet(
            [
                [dual.left[t], dual.left[t + 1], single.left[t]],
                [colour_disparity(d_dual, vmax), colour_disparity(d_single, vmax), colour_disparity(gt, vmax)],
                [err_map(e_dual), err_map(e_single), np.repeat(won[..., None], 3, axis=2)],
            ],
            [
                [
                    f"ADEC frame 1 ({res['exposures_ev'][0]:+.2f} EV)",
                    f"ADEC frame 2 ({res['exposures_ev'][1]:+.2f} EV)",
                    f"AverageAE ({res['single_exposure_ev']:+.2f} EV)",
                ],
                [
                    f"dual-exposure disparity (MAE {m1.get('mae_px', float('nan')):.2f} px)",
                    f"single-exposure disparity (MAE {m2.get('mae_px', float('nan')):.2f} px)",
                    "ground truth",
                ],
                [
                    "dual-exposure |error| (0 .. 8 px)",
                    "single-exposure |error| (0 .. 8 px)",
                    f"white: lost to one exposure, recovered by two ({res['recovered_pct']:.1f}%)",
                ],
            ],
            out / "depth.png",
            f"dualexpo demo: depth from dual exposures ({_METHOD_TITLE.get(method, 'network')}, {where})",
        )
    return res


def _summarise(log, acts, frames, source, base, camera, t_ctl, t_cap) -> Dict:
    res = []
    for i, a in enumerate(acts):
        rows = [r for r in log if r["act"] == i]
        steps = [r for r in rows if r["e1"] is not None]
        last = steps[-1]
        branches = {b: sum(r["branch"] == b for r in rows) for b in _BRANCH_COLOURS}
        res.append(
            {
                "act": a["name"],
                "frames": [rows[0]["frame"], rows[-1]["frame"]],
                "scene_dr_stops": round(scenes.dynamic_range_stops(a["radiance"]), 2),
                "final_e1_ev": round(last["e1"], 3),
                "final_e2_ev": round(last["e2"], 3),
                "final_gap_ev": round(abs(last["e1"] - last["e2"]), 3),
                "branches": branches,
                "final_S": [round(r["S"], 3) for r in rows[-2:]],
            }
        )
    return {
        "scene": source,
        "size": list(base.shape[:2]),
        "frames": frames,
        "camera": asdict(camera),
        "acts": res,
        "adec_update_us_per_frame": round(1e6 * t_ctl / frames, 1),
        "capture_ms_per_frame": round(1e3 * t_cap / frames, 2),
    }


def _text(s: Dict) -> str:
    lines = [
        f"dualexpo demo: ADEC closed loop on {s['scene']} ({s['size'][1]}x{s['size'][0]}), {s['frames']} frames",
        f"camera: {s['camera']['recipe']} recipe, {s['camera']['bits']}-bit",
    ]
    for a in s["acts"]:
        b = ", ".join(f"{k} {v}" for k, v in a["branches"].items() if v)
        lines.append(
            f"- {a['act']} (frames {a['frames'][0]}-{a['frames'][1]}, scene DR {a['scene_dr_stops']} stops): "
            f"e1 {a['final_e1_ev']:+.2f} EV, e2 {a['final_e2_ev']:+.2f} EV, gap {a['final_gap_ev']:.2f} EV; {b}"
        )
    lines.append(f"ADEC update {s['adec_update_us_per_frame']} us/frame, capture {s['capture_ms_per_frame']} ms/frame")
    d = s.get("depth")
    if d and "skipped" not in d:
        lines.append(
            f"depth ({d.get('scene', 'synthetic night drive')}, frame {d['frame']}): "
            f"dual exposure {d['exposures_ev']} EV -> MAE "
            f"{d['adec_dual'].get('mae_px', float('nan')):.2f} px, "
            f"bad-3 {d['adec_dual'].get('bad3', float('nan')):.1f}%; single exposure {d['single_exposure_ev']} EV -> "
            f"MAE {d['average_single'].get('mae_px', float('nan')):.2f} px ({d.get('method', 'network')}); "
            f"{d.get('recovered_pct', float('nan')):.1f}% of the pixels lost to one exposure recovered by two"
        )
    elif d:
        lines.append(f"depth: {d['skipped']}")
    return "\n".join(lines) + "\n"


def _plot(log, acts, summary, path: Path) -> None:
    from .figures import pyplot

    plt = pyplot()

    f = np.array([r["frame"] for r in log])
    ev = np.array([r["exposure_ev"] for r in log])
    fig, ax = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1, 1]})
    for i in range(len(f)):
        b = log[i]["branch"]
        if b:  # a step completes a pair: shade both of its frames
            ax[0].axvspan(f[i] - 1.5, f[i] + 0.5, color=_BRANCH_COLOURS[b], alpha=0.12, lw=0)
    ax[0].plot(f[0::2], ev[0::2], "o-", ms=3, color="#1f77b4", label="e1 (even frames)")
    ax[0].plot(f[1::2], ev[1::2], "s-", ms=3, color="#d62728", label="e2 (odd frames)")
    ax[0].set_ylabel("exposure [EV]")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.3) for c in _BRANCH_COLOURS.values()]
    leg1 = ax[0].legend(loc="lower right", fontsize=8)
    ax[0].add_artist(leg1)
    ax[0].legend(handles, [f"branch: {b}" for b in _BRANCH_COLOURS], loc="lower left", fontsize=8)
    ax[1].plot(f, [r["L"] for r in log], color="#444", label="L (dark)")
    ax[1].plot(f, [r["H"] for r in log], color="#e6ab02", label="H (bright)")
    ax[1].axhline(_native.PAPER["tau_h"], ls=":", color="k", lw=0.8)
    ax[1].set_ylabel("ratio")
    ax[1].legend(fontsize=8, loc="upper right")
    ax[2].plot(f, [r["S"] for r in log], color="#666")
    ax[2].axhline(0.0, ls=":", color="k", lw=0.8)
    ax[2].set_ylabel("skewness S")
    ax[2].set_xlabel("frame")
    for a in acts:
        for x in ax:
            x.axvline(a["start"] - 0.5, color="k", lw=0.8, alpha=0.5)
        ax[0].text(
            a["start"] + 1.0,
            0.98,
            a["name"],
            va="top",
            fontsize=8,
            transform=ax[0].get_xaxis_transform(),
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8),
        )
    fig.suptitle(f"ADEC closed loop: {summary['scene']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _frames(keep, log, acts, path: Path) -> None:
    from .figures import pyplot

    plt = pyplot()

    ids = sorted(keep)
    cols = 4
    rows = int(np.ceil(len(ids) / cols))
    fig, ax = plt.subplots(rows, cols, figsize=(3 * cols, 2.4 * rows))
    for a in np.ravel(ax):
        a.axis("off")
    for a, i in zip(np.ravel(ax), ids):
        a.imshow(keep[i])
        r = log[i]
        a.set_title(
            f"frame {i} ({acts[r['act']]['name']})\n{r['exposure_ev']:+.2f} EV, L {r['L']:.2f}, H {r['H']:.2f}",
            fontsize=7,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
