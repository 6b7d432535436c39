"""``report.md`` and its figures from ``results.json``, ``traces.json`` and the cached panels."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from .. import _native
from ..figures import pyplot
from .merge import PAPER

__all__ = ["write_report", "figures"]

LABEL = {
    "average": "AverageAE",
    "gradient": "GradientAE",
    "neural": "NeuralAE",
    "fixed_dual": "Fixed dual exposure",
    "adec": "ADEC (ours, dual-exposure fusion)",
    "no_adec": "w/o ADEC (fixed pair)",
    "no_weights": "w/o weighted fusion",
    "no_motion": "w/o motion compensation",
    "full": "full",
    "gap_2.5": "gap 2.5 (full)",
    "gap_1.5": "gap 1.5",
    "reduced_rate": "reduced rate (alpha 0.25)",
    "unequal_start": "unequal start (b -/+ 1.25)",
    "adec_gap_1.5": "ADEC gap 1.5",
    "adec_reduced_rate": "ADEC reduced rate",
    "adec_unequal_start": "ADEC unequal start",
    "sgbm_mertens": "OpenCV SGBM on Mertens-fused exposures",
    "sgm_mertens": "SGM on Mertens-fused exposures",
    "paper_weights": "the paper's weights",
    "sgm_alone": "ADEC + SGM alone (unrefined)",
    "sgm_alone_average": "AverageAE + SGM alone (unrefined)",
    "unrelit": "AverageAE, the scene evenly lit (unrelit)",
}
BRANCH_COLOR = {"diverge": "tab:red", "hold": "tab:orange", "skewness": "tab:blue", None: "tab:gray"}


def _short(key: str) -> str:
    """A label without its parenthesis (for legends and columns)."""
    return LABEL[key].split(" (")[0]


def _f(v: Optional[float], d: int = 3) -> str:
    return "-" if v is None else f"{v:.{d}f}"


_plt = pyplot  # the figures' pyplot (dualexpo.figures), by its former name


# One colour per controller in every figure.
CONTROLLER_COLOURS = (
    ("adec", "tab:red"),
    ("average", "tab:blue"),
    ("gradient", "tab:purple"),
    ("neural", "tab:green"),
    ("fixed_dual", "tab:gray"),
)


def figures(out: Path, res: Dict[str, Any], traces: Dict[str, Any], max_traces: int = 3) -> List[str]:
    plt = _plt()
    files: List[str] = []
    # Table 1 as bars.
    t1 = res["table1"]
    names = [c for c in t1 if t1[c].get("mae_px") is not None]
    if names:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        vals = np.array([t1[c]["mae_px"] for c in names])
        # Each controller's bar with the 95% interval of its paired difference to ADEC + fusion,
        # drawn about its own value: a bar whose interval does not reach ADEC's line differs from it.
        pv = (res.get("paired_vs_adec") or {}).get("synthetic") or {}
        err = np.array(
            [
                [vals[k] - (t1["adec"]["mae_px"] + pv[c]["lo"]), t1["adec"]["mae_px"] + pv[c]["hi"] - vals[k]]
                if c in pv and "adec" in t1
                else [0.0, 0.0]
                for k, c in enumerate(names)
            ]
        ).T.clip(min=0)
        cols = [
            {"worse": "tab:green", "better": "tab:red"}.get(pv.get(c, {}).get("verdict"), "tab:blue") for c in names
        ]
        axes[0].bar([_short(c) for c in names], vals, color=cols, yerr=err, capsize=4, ecolor="k")
        lo, hi = float((vals - err[0]).min()), float((vals + err[1]).max())
        pad = 0.15 * max(hi - lo, 1e-3)
        axes[0].set_ylim(lo - pad, hi + pad)  # the differences, not the common level: the axis does not start at 0
        if "adec" in t1:
            axes[0].axhline(t1["adec"]["mae_px"], color="tab:red", ls=":", lw=1)
        for k, v in enumerate(vals):
            axes[0].annotate(f"{v:.3f}", (k, v), textcoords="offset points", xytext=(0, 3), ha="center", fontsize=7)
        axes[0].set_ylabel("disparity MAE [px]")
        axes[0].set_title(
            "synthetic test split (bars: paired 95% interval to ADEC; green: ADEC better, not 0-based)", fontsize=8
        )
        dm = [c for c in names if t1[c].get("depth_mae_m") is not None]
        if dm:
            dv = [t1[c]["depth_mae_m"] for c in dm]
            axes[1].bar([_short(c) for c in dm], dv, color="tab:green")
            axes[1].set_ylim(0.97 * min(dv), 1.02 * max(dv))
            axes[1].set_ylabel("depth MAE [m]")
            axes[1].set_title("Middlebury-based scenes")
        else:
            axes[1].axis("off")
        for a in axes:
            a.tick_params(axis="x", rotation=30)
        fig.tight_layout()
        fig.savefig(out / "table1.png", dpi=110)
        plt.close(fig)
        files.append("table1.png")
    # Every method against ADEC + fusion, image by image, with its 95% interval.
    paired = {k: v for k, v in (res.get("paired_vs_adec") or {}).items() if v}
    if paired:
        fig, axes = plt.subplots(
            1, len(paired), figsize=(5.2 * len(paired), 0.45 * max(map(len, paired.values())) + 1.4)
        )
        for a, (kind, p) in zip(np.atleast_1d(axes), paired.items()):
            names = list(p)[::-1]
            y = np.arange(len(names))
            mean = np.array([p[m]["mean"] for m in names])
            err = np.array([[p[m]["mean"] - p[m]["lo"] for m in names], [p[m]["hi"] - p[m]["mean"] for m in names]])
            cols = [{"worse": "tab:green", "better": "tab:red", "level": "tab:gray"}[p[m]["verdict"]] for m in names]
            for k in range(len(names)):
                a.errorbar(mean[k], y[k], xerr=err[:, k : k + 1], fmt="o", color=cols[k], capsize=3)
            a.axvline(0, color="k", lw=0.8)
            a.set_yticks(y, [_short(m) if m in LABEL else m for m in names], fontsize=8)
            a.set_xlabel("MAE minus ADEC + fusion [px]", fontsize=9)
            a.set_title(kind, fontsize=9)
        fig.suptitle("paired 95% intervals; green: ADEC + fusion better, red: worse, grey: not told apart", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "paired.png", dpi=110)
        plt.close(fig)
        files.append("paired.png")
    # DR expansion.
    pts = res["dr_expansion"]["points"]
    if pts:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        # (a) How much of each scene's range ADEC's two exposures cover, against the scene's range:
        # the camera alone covers its native range (flat line), the pair more as the scene needs it.
        native = res["dr_expansion"]["native_dr_db"]
        sd = [p["scene_dr_db"] for p in pts]
        covered = [native * p["expansion_pct"] / 100.0 for p in pts]
        axes[0].plot(sd, covered, "o-", color="tab:red", label="ADEC's two exposures")
        axes[0].axhline(native, color="tab:blue", ls="--", lw=1, label=f"one exposure ({native:.0f} dB native)")
        lim = [min(sd + covered + [native]) * 0.95, max(sd + covered + [native]) * 1.05]
        axes[0].plot(lim, lim, color="k", ls=":", lw=0.8, label="all of the scene")
        axes[0].set_xlabel("scene dynamic range [dB]")
        axes[0].set_ylabel("dynamic range covered [dB]")
        axes[0].set_title("(a) DR covered by ADEC vs the scene's")
        axes[0].legend(fontsize=8)
        for m, col in CONTROLLER_COLOURS[:4]:  # the closed-loop controllers (not the fixed pair)
            axes[1].plot(
                [p["scene_dr_db"] for p in pts], [p["mae_px"].get(m) for p in pts], "o-", color=col, label=_short(m)
            )
        axes[1].set_xlabel("scene dynamic range [dB]")
        axes[1].set_ylabel("disparity MAE [px]")
        axes[1].set_title("(b) every controller vs scene DR")
        axes[1].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "dr_expansion.png", dpi=110)
        plt.close(fig)
        files.append("dr_expansion.png")
    # Per-video traces: videos with lighting events first.
    ids = sorted(traces, key=lambda i: (not (traces[i].get("labels") or {}).get("events"), i))[:max_traces]
    for vid in ids:
        tr = traces[vid]
        fig, axes = plt.subplots(4, 1, figsize=(10.5, 8.6), sharex=True)
        for name, col in CONTROLLER_COLOURS[1:]:  # ADEC's two exposures are drawn below
            rows = tr["controllers"].get(name)
            if rows:
                axes[0].plot(
                    [r["frame"] for r in rows],
                    [r["exposure_ev"] for r in rows],
                    "-",
                    color=col,
                    lw=1,
                    label=_short(name),
                )
        ad = tr["controllers"].get("adec", [])
        for par, mk in ((0, "o"), (1, "s")):
            rr = [r for r in ad if r["frame"] % 2 == par]
            axes[0].plot([r["frame"] for r in rr], [r["exposure_ev"] for r in rr], "k-", lw=0.8)
            # Each pair's branch is decided at its second frame: colour both frames by it.
            br = {r["frame"]: r["branch"] for r in ad if r["branch"]}
            cols = [BRANCH_COLOR.get(br.get(r["frame"] - r["frame"] % 2 + 1), "k") for r in rr]
            axes[0].scatter([r["frame"] for r in rr], [r["exposure_ev"] for r in rr], c=cols, marker=mk, s=18, zorder=3)
            axes[0].scatter([], [], c="k", marker=mk, s=18, label=f"ADEC e{par + 1}")
        axes[0].set_ylabel("exposure [EV]")
        axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside, not over, the markers
        axes[0].set_title(
            f"{vid}: {(tr.get('labels') or {}).get('time_of_day', '')} (ADEC markers: red diverge, "
            "orange hold, blue skewness)",
            fontsize=9,
        )
        axes[1].plot([r["frame"] for r in ad], [r["L"] for r in ad], "-", color="tab:blue", label="L (dark ratio)")
        axes[1].plot([r["frame"] for r in ad], [r["H"] for r in ad], "-", color="tab:red", label="H (bright ratio)")
        axes[1].axhline(_native.PAPER["tau_h"], color="k", ls=":", lw=0.8)
        axes[1].set_ylabel("ADEC L, H")
        axes[1].legend(fontsize=7)
        axes[2].plot([r["frame"] for r in ad], [r["S"] for r in ad], "-", color="tab:green")
        axes[2].axhline(0, color="k", lw=0.5)
        axes[2].set_ylabel("ADEC S")
        # The error of each scored pair, per controller: where the second exposure pays.
        for name, col in CONTROLLER_COLOURS:
            e = (tr.get("errors") or {}).get(name) or []
            if e:
                axes[3].plot(
                    [r["frame"] for r in e], [r["mae_px"] for r in e], "o-", color=col, ms=3, lw=1, label=_short(name)
                )
        if tr.get("panel_frame") is not None:
            axes[3].axvline(tr["panel_frame"], color="k", ls=":", lw=0.8)
        axes[3].set_ylabel("MAE [px]")
        axes[3].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        axes[3].set_xlabel("frame")
        for ev in (tr.get("labels") or {}).get("events") or []:
            for a in axes:
                a.axvline(ev["frame"], color="tab:orange", ls="--", lw=0.8)
            axes[0].annotate(ev["type"], (ev["frame"], axes[0].get_ylim()[1]), fontsize=7, va="top")
        fig.tight_layout()
        fig.savefig(out / f"traces_{vid}.png", dpi=100)
        plt.close(fig)
        files.append(f"traces_{vid}.png")
    # Qualitative panels.
    # Panels of the videos where ADEC's gap is widest at the panel's pair (of those that kept one).
    candidates = sorted((out / "cache").glob("synthetic_*_panel.npz"))
    gap = {p: (traces.get(p.name.replace("_panel.npz", "")) or {}).get("panel_gap_ev") or 0.0 for p in candidates}
    n_panels = int((res.get("config") or {}).get("panels", 2))
    for p in sorted(sorted(candidates, key=lambda q: -gap[q])[:n_panels]):
        z = np.load(p)
        vid = p.name.replace("_panel.npz", "")
        preds = [k for k in ("pred_adec", "pred_average", "pred_gradient", "pred_neural", "pred_fixed_dual") if k in z]
        gt = z["gt"]
        vmax = float(np.nanpercentile(gt, 99)) if np.isfinite(gt).any() else 1.0
        fig, axes = plt.subplots(4, 4, figsize=(14, 7.2))
        ims = [
            ("ADEC frame 1", z["adec_1"]),
            ("ADEC frame 2", z["adec_2"]),
            ("AverageAE frame", z["average"]),
            ("ground truth", gt),
        ]
        for a, (t, im) in zip(axes[0], ims):
            a.imshow(
                im,
                cmap="magma" if im.ndim == 2 else None,
                vmin=0 if im.ndim == 2 else None,
                vmax=vmax if im.ndim == 2 else None,
            )
            a.set_title(t, fontsize=9)
        for a, k in zip(axes[1], preds[:4]):
            a.imshow(z[k], cmap="magma", vmin=0, vmax=vmax)
            err = np.nanmean(np.abs(z[k] - gt))
            a.set_title(f"{_short(k[5:])}: MAE {err:.2f} px", fontsize=9)
        for a, k in zip(axes[2], preds[:4]):
            a.imshow(np.abs(z[k] - gt), cmap="inferno", vmin=0, vmax=3)
            a.set_title(f"|error| {_short(k[5:])} (0-3 px)", fontsize=9)
        # Where the dual exposure wins: each single-exposure controller's |error| minus ADEC's.
        if "pred_adec" in z:
            ea = np.abs(z["pred_adec"] - gt)
            for a, k in zip(axes[3], [k for k in preds if k != "pred_adec"][:4]):
                a.imshow(np.abs(z[k] - gt) - ea, cmap="RdBu_r", vmin=-2, vmax=2)
                a.set_title(f"|err| {_short(k[5:])} - |err| ADEC (red: ADEC better, +-2 px)", fontsize=8)
        gap_text = f"; ADEC gap {traces[vid]['panel_gap_ev']:.2f} EV" if traces.get(vid, {}).get("panel_gap_ev") else ""
        frame_text = f"frame {traces[vid]['panel_frame']}" if traces.get(vid, {}).get("panel_frame") is not None else ""
        fig.suptitle(f"{vid} {frame_text}{gap_text}", fontsize=9)
        for a in axes.ravel():
            a.axis("off")
        fig.tight_layout()
        fig.savefig(out / f"panel_{vid}.png", dpi=100)
        plt.close(fig)
        files.append(f"panel_{vid}.png")
    return files


def _table(rows: List[List[str]], head: List[str]) -> str:
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _every(stride: int) -> str:
    return "every pair" if stride == 1 else f"every {stride}th pair"


def _switches(c: Dict[str, Any]) -> str:
    """The stereo model's fusion switches as the report names them."""
    given = c.get("fusion") or {}
    preset = c.get("preset")
    base = f"preset {preset}" if preset else "the weights' own fusion switches"
    return base + "".join(f", {k} = {v}" for k, v in sorted(given.items()))


def _method(c: Dict[str, Any]) -> str:
    """What made the depth, as the report names it."""
    if c.get("method", "network") == "sgm":
        given = c.get("sgm") or {}
        return (
            "depth by dual-exposure SGM ("
            + (", ".join(f"{k} = {v}" for k, v in sorted(given.items())) or "SGMConfig's defaults")
            + ")"
        )
    return f"stereo model `{c['stereo']}` ({_switches(c)})"


def write_report(out: "str | Path", res: Dict[str, Any], run_info: Dict[str, Any]) -> Path:
    out = Path(out)
    tr_path = out / "traces.json"
    traces = json.loads(tr_path.read_text()) if tr_path.exists() else {}
    files = figures(out, res, traces)
    c = res["config"]
    t1 = res["table1"]
    pt = PAPER["table1"]
    md = [
        f"# dualexpo evaluation: protocol `{c.get('protocol', 'full')}`\n",
        f"Split `{c['split']}` (seed {c['split_seed']}): {c['videos']} synthetic videos of {c['frames']} frames at "
        f"{c['size'][0]}x{c['size'][1]}; {c['middlebury']} Middlebury-based videos of {c['middlebury_frames']} frames; "
        f"{_method(c)}; every controller starts from the scene's 18% exposure; "
        f"scored: frame pairs (t, t + 1) from the first even t >= {c['warmup']} (synthetic) and "
        f">= {c.get('middlebury_warmup', c['warmup'])} (Middlebury), {_every(c['pair_stride'])}; ADEC's mean "
        f"exposure gap on the scored synthetic pairs: {_f(res.get('adec_gap_ev'), 2)} EV. Metrics on valid pixels "
        f"(finite ground truth visible in the right view); the tables "
        f"give the mean of per-image values, `results.json` also the pooled value over all pixels. "
        f"Run: engine {run_info['engine']}, {run_info['workers']} workers, {run_info['wall_s']} s wall.\n",
        "## Table 1: controllers\n",
    ]
    rows = []
    for k, v in t1.items():
        p = pt.get(k, {})
        rows.append(
            [
                LABEL[k],
                _f(v.get("mae_px")),
                _f(p.get("mae_px")),
                _f(v.get("bad1"), 2),
                _f(v.get("bad2"), 2),
                _f(v.get("bad3"), 2),
                _f(v.get("d1"), 2),
                _f(v.get("depth_mae_m")),
                _f(p.get("depth_mae_m")),
                _f(v.get("fps"), 1),
                _f(p.get("fps"), 2),
            ]
        )
    md.append(
        _table(
            rows,
            [
                "controller",
                "MAE px (ours)",
                "MAE px (paper)",
                "bad-1 %",
                "bad-2 %",
                "bad-3 %",
                "D1 %",
                "depth MAE m (ours)",
                "depth MAE m (paper)",
                f"FPS {c['fps_size'][0]}x{c['fps_size'][1]} (ours)",
                "FPS (paper)",
            ],
        )
    )
    md.append(
        "\nEPE equals MAE for a 1-D disparity. Fixed dual exposure is not in the paper's Table 1 (it is its "
        'ablation "w/o ADEC"). FPS: one update of the exposure module on an RGB frame, this machine '
        "(2 cores); NeuralAE includes its histograms and network on the CPU.\n"
    )
    md.append("## Table 2: ablations\n")
    ab = res["ablation"]
    md.append(
        _table(
            [
                [LABEL[k], _f(v.get("mae_px")), _f(PAPER["ablation"].get(k)), _f(v.get("bad3"), 2)]
                for k, v in ab.items()
            ],
            ["variant", "MAE px (ours)", "MAE px (paper)", "bad-3 %"],
        )
    )
    if res.get("middlebury_ablation"):
        md.append("\nOn the Middlebury-based videos:\n")
        md.append(
            _table(
                [
                    [LABEL[k], _f(v.get("mae_px")), _f(v.get("bad2"), 2), _f(v.get("bad3"), 2)]
                    for k, v in res["middlebury_ablation"].items()
                ],
                ["variant", "MAE px", "bad-2 %", "bad-3 %"],
            )
        )
    for kind, e in (res.get("sgbm_mertens") or {}).items():
        md.append(
            f"\n{LABEL['sgbm_mertens']}, {kind}: MAE {_f(e.get('mae_px'))} px, bad-2 {_f(e.get('bad2'), 2)} %, "
            f"bad-3 {_f(e.get('bad3'), 2)} % ({e.get('images')} images).\n"
        )
    md.append("\nExposure-control ablation:\n")
    ea = res["exposure_ablation"]
    md.append(
        _table(
            [
                [LABEL[k], _f(v.get("mae_px")), _f(PAPER["exposure_ablation"].get(k)), _f(v.get("bad3"), 2)]
                for k, v in ea.items()
            ],
            ["setting", "MAE px (ours)", "MAE px (paper)", "bad-3 %"],
        )
    )
    md.append("\n## Dynamic-range expansion\n")
    dr = res["dr_expansion"]
    if dr["points"]:
        md.append(
            f"Scenes of growing DR: the first {c['dr_videos']} test videos with their log-luminance contrast scaled "
            f"by {', '.join(str(p['contrast']) for p in dr['points'])}. Native DR of the 8-bit camera: "
            f"20 log10(255) = {dr['native_dr_db']} dB (the paper says 42 dB); the two exposures cover "
            f"native + 20 log10(2^gap) dB, gap = ADEC's mean |e1 - e2| over the evaluated pairs.\n"
        )
        md.append(
            _table(
                [
                    [
                        str(p["contrast"]),
                        _f(p["scene_dr_db"], 1),
                        _f(p["adec_gap_ev"], 2),
                        _f(p["effective_dr_db"], 1),
                        _f(p["expansion_pct"], 0),
                    ]
                    + [_f(p["mae_px"].get(m)) for m in ("adec", "average", "gradient", "neural")]
                    for p in dr["points"]
                ],
                [
                    "contrast",
                    "scene DR dB",
                    "ADEC gap EV",
                    "covered DR dB",
                    "expansion %",
                    "MAE ADEC",
                    "MAE AverageAE",
                    "MAE GradientAE",
                    "MAE NeuralAE",
                ],
            )
        )
        md.append("\n![DR expansion](dr_expansion.png)\n")
    pv = res.get("per_video") or {}
    if pv:
        md.append("\n## Per video (synthetic test split)\n")
        names = list(res["table1"])
        rows = []
        for vid, v in pv.items():
            maes = v["mae_px"]
            best = min((m for m in names if maes.get(m) is not None), key=lambda m: maes[m], default=None)
            rows.append(
                [vid, str(v["time_of_day"]), _f(v["dr_db"], 0), ", ".join(v["events"]) or "-"]
                + [("**" + _f(maes.get(m)) + "**") if m == best else _f(maes.get(m)) for m in names]
            )
        md.append(_table(rows, ["video", "time", "DR dB", "events"] + [_short(m) for m in names]))
        wins = sum(
            1
            for v in pv.values()
            if v["mae_px"].get("adec") is not None
            and v["mae_px"]["adec"] <= min(x for x in v["mae_px"].values() if x is not None)
        )
        md.append(f"\nADEC is best on {wins} of {len(pv)} videos.\n")
    md.append("## Paired differences to ADEC + fusion\n")
    md.extend(_paired_table(res))
    if "paired.png" in files:
        md.append("\n![paired differences](paired.png)\n")
    md.append("\n## How this compares with the paper\n")
    md.extend(_words(res))
    md.append("\n## Figures\n")
    md.extend(f"![{f}]({f})\n" for f in files if f not in ("dr_expansion.png", "paired.png"))
    text = "\n".join(md) + "\n"
    from ..data.io import atomic_path

    with atomic_path(out / "report.md") as tmp:
        Path(tmp).write_text(text)
    return out / "report.md"


# The paired comparisons of results.json: its key, the metric, and its unit.
PAIRED = (("paired_vs_adec", "MAE", "px"), ("paired_bad2_vs_adec", "bad-2", "points"))
VERDICT = {"worse": "ADEC + fusion better", "better": "ADEC + fusion worse", "level": "not told apart"}


def _paired_table(res: Dict[str, Any]) -> List[str]:
    """Every method minus ADEC + fusion, image by image, in MAE and bad-2, with 95% intervals and what
    they allow."""
    md: List[str] = []
    for kind, title in (("synthetic", "synthetic test videos"), ("middlebury", "Middlebury-based videos")):
        tables = [(res.get(key) or {}).get(kind) or {} for key, _, _ in PAIRED]
        if not tables[0]:
            continue
        first = next(iter(tables[0].values()))
        md.append(f"\n{title} ({first['images']} images, {first['groups']} resampled units):\n")
        head = ["method"]
        for _, name, unit in PAIRED:
            head += [f"{name} minus ADEC + fusion [{unit}]", "95% interval", "verdict"]
        rows = []
        for m in tables[0]:
            row = [LABEL.get(m, m)]
            for t in tables:
                d = t.get(m)
                row += (
                    [f"{d['mean']:+.4f}", f"[{d['lo']:+.4f}, {d['hi']:+.4f}]", VERDICT[d["verdict"]]]
                    if d
                    else ["-"] * 3
                )
            rows.append(row)
        md.append(_table(rows, head))
    return md


def _words(res: Dict[str, Any]) -> List[str]:
    """What the numbers say, computed from them: "beats" or "beaten" only where a paired interval
    excludes 0."""
    w: List[str] = []
    for kind, where in (("synthetic", "on the rendered videos"), ("middlebury", "on the Middlebury-based videos")):
        for key, name, _ in PAIRED:
            p = (res.get(key) or {}).get(kind, {})
            for verdict, text in (
                ("worse", "ADEC + fusion beats, outside the 95% interval,"),
                ("better", "ADEC + fusion is **beaten**, outside the interval,"),
                ("level", "Not told apart from ADEC + fusion (the interval holds 0)"),
            ):
                names = [LABEL.get(m, m) for m, d in p.items() if d["verdict"] == verdict]
                if names:
                    w.append(f"- {text} in {name} {where}: " + ", ".join(names) + ".")
    fps = {c: v.get("fps") for c, v in res["table1"].items() if v.get("fps") is not None}
    paper = {c: v.get("fps") for c, v in PAPER["table1"].items()}
    faster = [c for c in fps if paper.get(c) and fps[c] > paper[c]]
    slower = [c for c in fps if paper.get(c) and fps[c] <= paper[c]]
    if fps:
        w.append(
            "- FPS of the exposure modules on this machine against the paper's: "
            + ", ".join(f"{_short(c)} {fps[c]:.1f} vs {paper[c]:.2f}" for c in fps if paper.get(c))
            + (f"; faster than the paper's: {', '.join(_short(c) for c in faster)}" if faster else "")
            + (f"; not faster: {', '.join(_short(c) for c in slower)}" if slower else "")
            + "."
        )
    w.append(
        "- Absolute numbers differ from the paper's by construction: our synthetic scenes and our compact "
        "CPU-trained network are not the paper's CARLA videos and GPU-trained RAFT-Stereo; compare orderings "
        "with their intervals, not values."
    )
    return w
