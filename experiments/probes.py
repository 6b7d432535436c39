"""Probes of the stereo model in closed loop (the experiments' shared code, not the product's API:
the product's evaluation is ``dualexpo.evaluation``).

``compare(videos, model)``: for each video, ADEC drives dual exposures through the image-formation
model and the dual-exposure network estimates frame 2k's disparity from frames (2k, 2k + 1);
AverageAE drives a single exposure and the same backbone sees frame 2k alone; the ablations reuse
ADEC's captures with the fusion switches changed (no weights, no motion compensation). Metrics on
pixels with finite ground truth that the right view also sees: MAE (= EPE for disparity), bad-1/2/3
(% of pixels off by more than 1/2/3 px), per-image mean then averaged. ``sgbm=True`` adds OpenCV's
StereoSGBM on Mertens-fused exposures (what a user would otherwise do).
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import numpy as np

from dualexpo._progress import track
from dualexpo.evaluation.closed_loop import ContrastVideo, resample_unit, run_controllers, scored_frames
from dualexpo.evaluation.paired import paired_difference
from dualexpo.evaluation.sgbm import sgbm_mertens
from dualexpo.formation import CameraModel
from dualexpo.scenes import WIDEN, base_ev

__all__ = [
    "metrics",
    "compare",
    "paired_difference",
    "resample_unit",
    "decompose",
    "GAP_BINS",
    "by_exposure_region",
    "REGIONS",
    "exposure_sensitivity",
    "EXPANSIONS",
]


def metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> Dict[str, float]:
    """MAE, EPE, bad-1/2/3 and D1 of one image (``dualexpo.evaluation.metrics``)."""
    from dualexpo.evaluation.metrics import image_values

    return image_values(pred, gt, valid)


def _closed_loop(video, camera: CameraModel, seed: int, warmup: int, every: bool = False):
    """ADEC's and AverageAE's runs through a video, both from the scene's 18% exposure b (where a
    camera's auto exposure would have left it), and the scored frames: (t, frame, valid, gt, dual run,
    single run, b) for t = warmup, warmup + 2, ... (each pair (t, t + 1) once: frame 1 is then the
    same one of ADEC's two exposures in every pair), or with ``every`` for t = warmup, warmup + 1, ...
    (every frame's disparity, as the video mode gives it: frame 1 alternates between the two)."""
    b, caps = run_controllers(video, ("adec", "average"), camera, seed, 1.25)
    dual, single = caps["adec"], caps["average"]
    for t in scored_frames(len(video), warmup, 1 if every else 2):
        f = video[t]
        valid = f.valid_left()
        yield t, f, valid, np.where(valid, f.disparity_left, 0.0), dual, single, b


def compare(
    videos: Sequence,
    model,
    camera: Optional[CameraModel] = None,
    warmup: int = 4,
    sgbm: bool = False,
    seed: int = 0,
    progress: bool = False,
    every: bool = False,
) -> Dict[str, Dict[str, float]]:
    """Mean metrics per method: adec_dual (the paper), average_single, no_weights, no_motion
    (+ sgbm_mertens), on the pairs (t, t + 1), t = warmup, warmup + 2, ... ``adec_dual`` also has
    ``gap_ev``: ADEC's mean exposure gap |e1 - e2| [EV] on the scored pairs, and ``frame1_brighter``
    the share of them whose frame 1 is the brighter exposure. ADEC starts both
    exposures at b and opens the gap by a few tenths of an EV per pair where the scene's DR exceeds
    the camera's (2-2.6 EV after ~30 frames on the renders): short videos score it before it has.
    ``every``: score every pair (t, t + 1), t >= warmup, instead of every other one (``_closed_loop``).
    ``paired_mae_vs_adec_dual``: per method, its MAE minus ADEC + fusion's, image by image, with a 95%
    interval by resampling videos (``paired_difference``): whether the images can tell them apart. The
    resampled unit is the video, or its real scene where ``labels["scene"]`` names one (the Middlebury
    videos of several seeds show one scene under other lights: they are not independent)."""
    camera = camera or CameraModel()
    variants = {"no_weights": model.with_variant(weighted=False), "no_motion": model.with_variant(motion=False)}
    rows: Dict[str, List[Dict]] = {k: [] for k in ("adec_dual", "average_single", "no_weights", "no_motion")}
    if sgbm:
        rows["sgbm_mertens"] = []
    video_of: List[str] = []  # the video (or real scene) of each row
    it = track(list(enumerate(videos)), progress, desc="evaluate", unit="video")
    for vi, video in it:
        for t, f, valid, gt, dual, single, _ in _closed_loop(video, camera, seed + vi, warmup, every):
            video_of.append(resample_unit(video, vi))
            l1, r1, l2, r2 = dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1]
            e1, e2 = dual.exposure_ev[t], dual.exposure_ev[t + 1]
            row = metrics(model(l1, r1, l2, r2, ev1=e1, ev2=e2), gt, valid)
            rows["adec_dual"].append(dict(row, gap_ev=abs(e1 - e2), frame1_brighter=float(e1 > e2)) if row else row)
            for k, m in variants.items():
                rows[k].append(metrics(m(l1, r1, l2, r2, ev1=e1, ev2=e2), gt, valid))
            rows["average_single"].append(metrics(model(single.left[t], single.right[t]), gt, valid))
            if sgbm:
                rows["sgbm_mertens"].append(
                    metrics(
                        sgbm_mertens(
                            l1, r1, l2, r2, int(min(max(np.ceil(gt[valid].max()), 16), model.cfg.max_disp_px))
                        ),
                        gt,
                        valid,
                    )
                )
    out = {}
    for k, rs in rows.items():
        kept = [r for r in rs if r]
        out[k] = {m: round(float(np.mean([r[m] for r in kept])), 4) for m in kept[0]} if kept else {}
        out[k]["images"] = len(kept)
    # Every method scores the same pixels of the same images: an image has metrics for all or none.
    scored = [i for i, r in enumerate(rows["adec_dual"]) if r]
    if scored:
        ref = np.array([rows["adec_dual"][i]["mae_px"] for i in scored])
        groups = [video_of[i] for i in scored]
        out["paired_mae_vs_adec_dual"] = {
            k: paired_difference(np.array([rows[k][i]["mae_px"] for i in scored]) - ref, groups, seed=seed)
            for k in rows
            if k != "adec_dual"
        }
    return out


# ADEC's exposure gap |e1 - e2| [EV] bins of ``decompose``.
GAP_BINS = ((0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 99.0))


def _recapture(frame, ev: float, camera: CameraModel, seed: int, vi: int, t: int, s: int):
    """Frame ``t`` of video ``vi`` captured again (both views) at ``ev``, without motion: the
    seed-``s``-th extra capture of that frame (``decompose``, ``exposure_sensitivity``)."""
    from dualexpo.formation import capture_stereo

    return capture_stereo(
        frame.radiance_left, frame.radiance_right, ev, camera, seed=seed + 7919 * (vi + 1) + 31 * t + s
    )


def _means(rows: List[Dict[str, float]], skip: Sequence[str] = (), digits: Optional[Dict[str, int]] = None) -> Dict:
    """{"images": n, column: mean over the rows (4 decimals, or ``digits[column]``)} without ``skip``."""
    digits = digits or {}
    out: Dict = {"images": len(rows)}
    for key in rows[0] if rows else ():
        if key not in skip:
            out[key] = round(float(np.mean([r[key] for r in rows])), digits.get(key, 4))
    return out


def _gt_flow(frame, view: str) -> np.ndarray:
    """The frame's ground-truth flow of one view, NaN (no match) where the next frame hides it."""
    flow = np.array(getattr(frame, f"flow_{view}"), np.float32)
    occ = getattr(frame, f"flow_occlusion_{view}")
    if occ is not None:
        flow[occ] = np.nan
    return flow


def decompose(
    videos: Sequence,
    model,
    contrasts: Sequence[float] = (1.0,),
    camera: Optional[CameraModel] = None,
    warmup: int = 4,
    seed: int = 0,
    progress: bool = False,
) -> Dict:
    """Where the dual-exposure model gains or loses against a single exposure, on the frames
    ``compare`` scores (videos with their luminance contrast about the median raised to each power in
    ``contrasts``). Per image, from the same closed-loop runs:

    * ``adec_dual``: ADEC + fusion, as ``compare``; ``adec_gt_flow``: the same with the ground-truth
      flow (occlusions: no match) instead of DIS;
    * ``adec_same_frame``: frame 1 fused with frame 1 itself re-captured at ADEC's second exposure,
      without motion compensation (what the second exposure adds when nothing moves);
    * ``adec_frame1``: ADEC's frame 1 alone; ``average_single``: AverageAE's frame, single path;
    * exposure sensitivity, all of the same frame without motion: ``single_b`` (at the scene's 18%
      exposure b), ``single_b-1``, ``single_b+1``, ``bracket_b-1_b+1`` (fused).

    Returns the mean of each per ADEC gap bin (``GAP_BINS``) and over all, with the image counts."""
    camera = camera or CameraModel()
    still = model.with_variant(motion=False)
    rows: List[Dict[str, float]] = []
    jobs = [(k, vi, v) for k in contrasts for vi, v in enumerate(videos)]
    for k, vi, video in track(jobs, progress, desc="decompose", unit="video"):
        if k != 1.0:
            video = ContrastVideo(video, float(k))
        for t, f, valid, gt, dual, single, b in _closed_loop(video, camera, seed + vi, warmup):
            if not valid.any():
                continue
            l1, r1, l2, r2 = dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1]
            e1, e2 = dual.exposure_ev[t], dual.exposure_ev[t + 1]

            def mae(pred):
                return metrics(pred, gt, valid)["mae_px"]

            def cap(ev, s):
                return _recapture(f, ev, camera, seed, vi, t, s)

            row = {
                "contrast": float(k),
                "gap_ev": abs(e1 - e2),
                "adec_dual": mae(model(l1, r1, l2, r2, ev1=e1, ev2=e2)),
            }
            flows = (_gt_flow(f, "left"), _gt_flow(f, "right"))
            row["adec_gt_flow"] = mae(model(l1, r1, l2, r2, ev1=e1, ev2=e2, flows=flows))
            s1, s2 = cap(e2, 1)
            row["adec_same_frame"] = mae(still(l1, r1, s1, s2, ev1=e1, ev2=e2))
            row["adec_frame1"] = mae(model(l1, r1))
            row["average_single"] = mae(model(single.left[t], single.right[t]))
            lo, mid, hi = cap(b - 1.0, 2), cap(b, 3), cap(b + 1.0, 4)
            row["single_b"], row["single_b-1"], row["single_b+1"] = mae(model(*mid)), mae(model(*lo)), mae(model(*hi))
            row["bracket_b-1_b+1"] = mae(still(lo[0], lo[1], hi[0], hi[1], ev1=b - 1.0, ev2=b + 1.0))
            rows.append(row)

    def mean(sel):
        return _means(sel, skip=("contrast",), digits={"gap_ev": 3})

    return {
        "all": mean(rows),
        "by_gap": {f"{lo}-{hi}": mean([r for r in rows if lo <= r["gap_ev"] < hi]) for lo, hi in GAP_BINS},
        "by_contrast": {str(k): mean([r for r in rows if r["contrast"] == float(k)]) for k in contrasts},
    }


# The pixel classes of ``by_exposure_region``, by the trapezoid weights (Eq. 10) of ADEC's two left
# captures at full resolution: frame 1 (the disparity's view) under- or over-exposed (W1 < 1);
# frame 1 well exposed and frame 2 not (W2 < 1 only); both well exposed.
REGIONS = ("frame1_badly_exposed", "frame2_badly_exposed_only", "both_well_exposed")


def by_exposure_region(
    videos: Sequence,
    model,
    camera: Optional[CameraModel] = None,
    warmup: int = 4,
    seed: int = 0,
    gt_flow: bool = True,
    progress: bool = False,
) -> Dict:
    """Where the weighted fusion gains or loses, by pixel class (``REGIONS``), on the frames ``compare``
    scores: the absolute disparity error pooled over the valid pixels of each class (a pixel mean,
    not a mean of image means) of ADEC + fusion (``adec_dual``), the same without weights
    (``no_weights``), AverageAE's single exposure (``average_single``) and, with ``gt_flow``, the two
    fusions with the ground-truth flow (``adec_gt_flow``, ``no_weights_gt_flow``). Each class also has
    ``fraction``: its share of the valid pixels; ``all`` pools every class."""
    import torch

    from dualexpo.stereo.fusion import weight_map

    camera = camera or CameraModel()
    nw = model.with_variant(weighted=False)
    keys = ["adec_dual", "no_weights", "average_single"] + (["adec_gt_flow", "no_weights_gt_flow"] if gt_flow else [])
    sums = {r: {k: 0.0 for k in keys} for r in REGIONS}
    counts = {r: 0 for r in REGIONS}

    def w(img):
        return weight_map(torch.from_numpy(np.asarray(img, np.float32) / 255.0).permute(2, 0, 1)[None])[0, 0].numpy()

    for vi, video in track(list(enumerate(videos)), progress, desc="regions", unit="video"):
        for t, f, valid, gt, dual, single, _ in _closed_loop(video, camera, seed + vi, warmup):
            if not valid.any():
                continue
            l1, r1, l2, r2 = dual.left[t], dual.right[t], dual.left[t + 1], dual.right[t + 1]
            kw = dict(ev1=dual.exposure_ev[t], ev2=dual.exposure_ev[t + 1])
            err = {
                "adec_dual": model(l1, r1, l2, r2, **kw),
                "no_weights": nw(l1, r1, l2, r2, **kw),
                "average_single": model(single.left[t], single.right[t]),
            }
            if gt_flow:
                flows = (_gt_flow(f, "left"), _gt_flow(f, "right"))
                err["adec_gt_flow"] = model(l1, r1, l2, r2, flows=flows, **kw)
                err["no_weights_gt_flow"] = nw(l1, r1, l2, r2, flows=flows, **kw)
            err = {k: np.abs(np.asarray(v, np.float64) - gt) for k, v in err.items()}
            w1, w2 = w(l1) < 1.0, w(l2) < 1.0
            masks = dict(zip(REGIONS, (w1 & valid, ~w1 & w2 & valid, ~w1 & ~w2 & valid)))
            for r, m in masks.items():
                counts[r] += int(m.sum())
                for k in keys:
                    sums[r][k] += float(err[k][m].sum())
    total = sum(counts.values())
    out: Dict = {}
    for r in REGIONS + ("all",):
        n = total if r == "all" else counts[r]
        s_ = {k: sum(sums[q][k] for q in REGIONS) for k in keys} if r == "all" else sums[r]
        out[r] = {"fraction": round(n / total, 4) if total else 0.0, "pixels": n}
        out[r].update({k: round(s_[k] / n, 4) if n else None for k in keys})  # None: no such pixels
    return out


# How ``exposure_sensitivity`` widens a scene's DR (``scenes.WIDEN``): "power" raises the luminance
# about the median to the power k (``scenes.scale_contrast``: texture contrast too), "illumination"
# only the large-scale base layer (``scenes.expand_illumination``: textures kept).
EXPANSIONS = tuple(WIDEN)


def exposure_sensitivity(
    videos: Sequence,
    model,
    expansions: Sequence = (("power", 1.0),),
    offsets: Sequence[float] = (-3, -2, -1, 0, 1, 2, 3),
    brackets: Sequence = ((-1, 1), (-2, 2), (0, 2)),
    fusions: Sequence[str] = ("feature", "image"),
    frames: Sequence[int] = (4, 6, 8),
    camera: Optional[CameraModel] = None,
    seed: int = 0,
    progress: bool = False,
) -> Dict:
    """Whether exposure matters on some data, for a model, without motion: for each frame t of
    ``frames`` (where the video has it), its stereo pair captured at b + o for each offset o (b: the
    scene's 18% exposure, ``base_ev``), scored through the single-exposure path (``single_+o``), with
    the fractions of valid pixels that are dark (every channel <= 3 of 255: ``dark_%_+o``) or clipped
    (>= 252: ``clipped_%_+o``); and each bracket (o1, o2) of those captures fused by each of ``fusions``
    with motion compensation off (the frames are aligned): ``bracket_+o1/+o2_<fusion>``. Each entry of
    ``expansions`` is (mode, k), mode in ``EXPANSIONS``, the videos' DR widened by k about their first
    left view's median luminance. Returns, per expansion "mode:k", the mean of each over the images,
    and their count. The paper's gain needs data where a bracket beats the best single exposure."""
    from dualexpo.errors import InvalidValueError

    for mode, k in expansions:
        if mode not in EXPANSIONS or not (float(k) > 0):
            raise InvalidValueError(f"expansions: expected (mode in {EXPANSIONS}, k > 0) pairs, got {(mode, k)!r}")
    camera = camera or CameraModel()
    still = {f: model.with_variant(fusion=f, motion=False) for f in fusions}
    need = sorted(set(offsets) | {o for br in brackets for o in br})  # the exposures each frame is captured at
    jobs = [(mode, float(k), vi, v) for mode, k in expansions for vi, v in enumerate(videos)]
    rows: Dict[str, List[Dict[str, float]]] = {f"{mode}:{float(k):g}": [] for mode, k in expansions}
    for mode, k, vi, video in track(jobs, progress, desc="exposure sensitivity", unit="video"):
        if k != 1.0:
            video = ContrastVideo(video, k, mode=mode)
        for t in (t for t in frames if t < len(video)):
            f = video[t]
            valid = f.valid_left()
            if not valid.any():
                continue
            gt = np.where(valid, f.disparity_left, 0.0)
            b = base_ev(f.radiance_left, camera)
            caps = {o: _recapture(f, b + o, camera, seed, vi, t, j) for j, o in enumerate(need)}
            row: Dict[str, float] = {}
            for o in offsets:
                img = caps[o][0]
                row[f"single_{o:+g}"] = metrics(model(*caps[o]), gt, valid)["mae_px"]
                row[f"dark_%_{o:+g}"] = 100.0 * float(((img <= 3).all(axis=2) & valid).sum() / valid.sum())
                row[f"clipped_%_{o:+g}"] = 100.0 * float(((img >= 252).all(axis=2) & valid).sum() / valid.sum())
            for o1, o2 in brackets:
                (l1, r1), (l2, r2) = caps[o1], caps[o2]
                for fu, m in still.items():
                    row[f"bracket_{o1:+g}/{o2:+g}_{fu}"] = metrics(
                        m(l1, r1, l2, r2, ev1=b + o1, ev2=b + o2), gt, valid
                    )["mae_px"]
            rows[f"{mode}:{k:g}"].append(row)
    return {key: _means(rs) for key, rs in rows.items()}
