"""The evaluation: exposure controllers in closed loop on the same videos, the stereo model on what
each captured, merged into tables with paired intervals. One runner for every named protocol
(``PROTOCOLS``: ``quick``, ``acceptance``, ``middlebury``, ``full``).

The unit of work is one video (a controller carries state from frame to frame). Jobs:

* ``synthetic_NNNNN``: a video of the synthetic split. ``EvalConfig.controllers`` run in closed loop
  with the image-formation model from the same start (``closed_loop``). Single-exposure controllers
  feed the single-exposure path with frame t; dual controllers feed the dual-exposure model with
  frames (t, t + 1); the fusion ablations (no weights, no motion compensation) and SGBM on
  Mertens-fused exposures reuse ADEC's captures. Scored: the pairs (t, t + 1) from the first even
  t >= ``warmup``, every ``pair_stride``-th pair (ADEC opens its gap over its first ~20-30 frames).
* ``middlebury_NAME``: the Table-1 controllers on a Middlebury-based video (real images and
  disparities), with depth errors from f B / d; scored from ``middlebury_warmup``.
* ``dr_NNNNN_kK``: a synthetic video whose log-luminance contrast about its median is scaled by K
  (Y' = m (Y / m)^K, colours kept): the scene's DR in dB grows by the factor K. ADEC's gap gives the
  dynamic range its two exposures cover: native + 20 log10(2^gap) dB.
* ``fps``: each exposure module's update time at 1440x928 on this machine (run last, alone, in the
  main process).

Each job's result is written to ``OUT/cache/<id>.json`` (temporary name, then rename) with a key of
the settings and the weights' hashes; a rerun skips finished jobs, so a killed run resumes. Merging
sorts by job id, so the result does not depend on the engine or the order jobs finish in.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..errors import InvalidValueError
from .closed_loop import CONTROLLERS, DUAL, ContrastVideo, run_controllers, scored_frames
from .registry import DR_METHODS, ENGINES, EXPOSURE_ABLATION, METHODS, SGM_METHODS, TABLE1  # noqa: F401

__all__ = [
    "EvalConfig",
    "PROTOCOLS",
    "protocol",
    "run",
    "jobs_for",
    "run_job",
    "TABLE1",
    "EXPOSURE_ABLATION",
    "ContrastVideo",
]


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate. The defaults are the ``full`` protocol (the paper's test split: 200 videos
    of 100 frames at 1280x384, all 15 Middlebury scenes); ``PROTOCOLS`` names the others."""

    split: str = "test"
    videos: int = 200
    frames: int = 100
    size: Tuple[int, int] = (1280, 384)
    seed: Optional[int] = None
    warmup: int = 20
    pair_stride: int = 1
    middlebury: int = 15
    middlebury_frames: int = 20
    middlebury_warmup: int = 4
    middlebury_ablations: bool = False
    dr_videos: int = 20
    dr_contrasts: Tuple[float, ...] = (0.75, 1.0, 1.5, 2.0, 2.5)
    panels: int = 2
    stereo: str = "compact"
    controllers: Tuple[str, ...] = CONTROLLERS
    sgbm: bool = False
    fixed_half_gap: float = 1.25
    fps_size: Tuple[int, int] = (1440, 928)
    fps_seconds: float = 1.0
    fps: bool = True
    # The synthetic scenes with street furniture (generator version 3); False: version 2's scenes.
    furniture: bool = True
    # The stereo model's fusion switches: a preset ("paper", "shipped"; None: the weights' own) and
    # single ``FusionConfig`` fields over it, as (name, value) pairs.
    preset: Optional[str] = None
    fusion: Tuple[Tuple[str, Any], ...] = ()
    # What makes the depth (``METHODS``), and SGM's settings over SGMConfig's, as (name, value) pairs.
    method: str = "sgm"
    sgm: Tuple[Tuple[str, Any], ...] = ()
    # method "refine": the refinement's checkpoint (None: the shipped weights).
    refine_weights: Optional[str] = None
    # Each Middlebury scene also under one uniform light (the same camera, motion and seeds), scored
    # with AverageAE: the error the relighting adds, which the second exposure should win back.
    middlebury_unrelit: bool = False
    protocol: str = "full"

    @classmethod
    def quick(cls, **changes: Any) -> "EvalConfig":
        return protocol("quick", **changes)

    def __post_init__(self) -> None:
        from ..data.dataset import SPLITS
        from ..stereo.config import FusionConfig, resolve_fusion

        if self.split not in SPLITS:
            raise InvalidValueError(f"split: expected one of {sorted(SPLITS)}, got {self.split!r}")
        for k in ("frames", "middlebury_frames", "pair_stride"):
            if int(getattr(self, k)) < 1:
                raise InvalidValueError(f"{k}: expected >= 1, got {getattr(self, k)}")
        for k in ("videos", "middlebury", "dr_videos", "panels", "warmup", "middlebury_warmup"):
            if int(getattr(self, k)) < 0:
                raise InvalidValueError(f"{k}: expected >= 0, got {getattr(self, k)}")
        if self.frames < self.warmup + 2:
            raise InvalidValueError(
                f"frames: expected at least warmup + 2 = {self.warmup + 2} to evaluate a pair, got {self.frames}"
            )
        if self.middlebury and self.middlebury_frames < self.middlebury_warmup + 2:
            raise InvalidValueError(
                f"middlebury_frames: expected at least middlebury_warmup + 2 = "
                f"{self.middlebury_warmup + 2}, got {self.middlebury_frames}"
            )
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or "adec" not in self.controllers:
            raise InvalidValueError(
                f"controllers: expected names from {CONTROLLERS}, adec among them, got {self.controllers!r}"
            )
        resolve_fusion(None, self.preset, **dict(self.fusion))  # a bad switch is a named error now
        if any(k in FusionConfig.ABLATIONS for k, _ in self.fusion):
            raise InvalidValueError(
                "fusion: the ablation switches (fusion, weighted, motion) are the evaluation's own rows, not settings"
            )
        if self.method not in METHODS:
            raise InvalidValueError(f"method: expected one of {METHODS}, got {self.method!r}")
        if self.method in SGM_METHODS and (self.preset is not None or self.fusion):
            raise InvalidValueError(
                f"preset, fusion: the network's fusion switches; with method {self.method} leave them out "
                "(or use method network)"
            )
        if self.refine_weights is not None and self.method != "refine":
            raise InvalidValueError(f"refine_weights: only method refine reads them, got method {self.method!r}")
        if self.sgm:
            from ..stereo.sgm import SGMConfig

            bad = [k for k, _ in self.sgm if k in ("weights", "motion")]
            if bad:
                raise InvalidValueError(
                    "sgm: the ablation settings (weights, motion) are the evaluation's own rows, not settings"
                )
            SGMConfig().variant(**dict(self.sgm))  # a bad setting is a named error now
        if any(not (math.isfinite(k) and 0 < k <= 5) for k in self.dr_contrasts):
            raise InvalidValueError(f"dr_contrasts: expected factors in (0, 5], got {self.dr_contrasts}")

    @property
    def split_seed(self) -> int:
        from ..data.dataset import SPLITS

        return SPLITS[self.split]["seed"] if self.seed is None else int(self.seed)

    def as_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["size"], d["fps_size"], d["dr_contrasts"] = list(self.size), list(self.fps_size), list(self.dr_contrasts)
        d["controllers"], d["fusion"], d["sgm"] = list(self.controllers), dict(self.fusion), dict(self.sgm)
        d["split_seed"] = self.split_seed
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "EvalConfig":
        names = {f.name for f in fields(cls)}
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names}
        kw["fusion"] = tuple(sorted(dict(d.get("fusion") or {}).items()))
        kw["sgm"] = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in (d.get("sgm") or {}).items()))
        return cls(**kw)


# The named protocols. quick: the paper's tables in minutes; acceptance: ADEC + fusion against the
# single exposure, the ablations and SGBM on the rendered test videos and all Middlebury scenes, once
# ADEC's gap has opened; middlebury: its Middlebury half alone; full: the paper's test split.
_MIDDLEBURY_PAIRED = dict(
    middlebury=15,
    middlebury_frames=16,
    middlebury_warmup=8,
    middlebury_ablations=True,
    middlebury_unrelit=True,
    controllers=("average", "adec"),
    sgbm=True,
    fps=False,
)
PROTOCOLS: Dict[str, Dict[str, Any]] = {
    "quick": dict(videos=12, frames=40, size=(320, 96), pair_stride=4, middlebury=4, middlebury_frames=16, dr_videos=4),
    "acceptance": dict(
        videos=12, frames=40, size=(320, 96), pair_stride=1, dr_videos=0, panels=2, **_MIDDLEBURY_PAIRED
    ),
    "middlebury": dict(videos=0, dr_videos=0, panels=0, **_MIDDLEBURY_PAIRED),
    "full": {},
}


def protocol(name: str, **changes: Any) -> EvalConfig:
    """The ``EvalConfig`` of a named protocol, with ``changes`` over it."""
    if name not in PROTOCOLS:
        raise InvalidValueError(f"protocol: expected one of {sorted(PROTOCOLS)}, got {name!r}")
    return EvalConfig(**{**PROTOCOLS[name], "protocol": name, **changes})


def _file_hash(p: Path) -> str:
    from ..data.io import file_sha256

    return file_sha256(p)[:16]


def _refine_hash(cfg: EvalConfig) -> Optional[str]:
    from ..stereo.refine import WEIGHTS_FILE

    p = Path(cfg.refine_weights) if cfg.refine_weights is not None else WEIGHTS_FILE
    return _file_hash(p) if p.is_file() else None


def settings_key(cfg: EvalConfig) -> str:
    """Changes when the settings, the shipped weights or the Rust core (controllers, image formation)
    change, so that a stale cache is not reused."""
    from .. import _native
    from ..data.dataset import GENERATOR_VERSION
    from ..neural_ae import weights_path as neural_weights
    from ..stereo.api import weights_path
    from ..stereo.config import PRESETS

    parts = {
        "generator": GENERATOR_VERSION,
        "cfg": cfg.as_dict(),
        "stereo": _file_hash(weights_path(cfg.stereo)),
        "neural": _file_hash(neural_weights()),
        "native": _file_hash(Path(_native.__file__)),
        "presets": {k: v.as_dict() for k, v in PRESETS.items()},
        "sgm_defaults": _sgm_config(cfg).as_dict() if cfg.method in SGM_METHODS else None,
        "refine": _refine_hash(cfg) if cfg.method == "refine" else None,
        "version": 5,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:20]


# --- jobs -----------------------------------------------------------------------------------------


def jobs_for(cfg: EvalConfig, data_dir: "str | Path") -> List[Dict[str, Any]]:
    """The job list (synthetic videos, Middlebury scenes, DR sweep, FPS), in a fixed order."""
    root = Path(data_dir) / cfg.split
    jobs: List[Dict[str, Any]] = [
        {"id": f"synthetic_{i:05d}", "kind": "synthetic", "path": str(root / f"video_{i:05d}"), "index": i}
        for i in range(cfg.videos)
    ]
    if cfg.middlebury:
        from ..data.middlebury import scene_names

        for k, name in enumerate(scene_names()[: cfg.middlebury]):
            jobs.append({"id": f"middlebury_{name}", "kind": "middlebury", "scene": name, "index": k})
    for i in range(min(cfg.dr_videos, cfg.videos)):
        for k in cfg.dr_contrasts:
            jobs.append(
                {
                    "id": f"dr_{i:05d}_k{k:g}",
                    "kind": "dr",
                    "path": str(root / f"video_{i:05d}"),
                    "index": i,
                    "contrast": float(k),
                }
            )
    if cfg.fps:
        jobs.append({"id": "fps", "kind": "fps"})
    return jobs


_MODELS: Dict[Any, Any] = {}


def _sgm_config(cfg: EvalConfig):
    from ..stereo.sgm import SGMConfig

    return SGMConfig().variant(**dict(cfg.sgm))


def _models(cfg: EvalConfig):
    """The depth method of ``cfg`` (SGM with its settings, or the network with its config name and
    fusion switches) and its ablations, built once per process."""
    if cfg.method in SGM_METHODS:
        key = (cfg.method, cfg.sgm, cfg.refine_weights)
        if key not in _MODELS:
            from ..stereo import DualExposureSGM

            m = DualExposureSGM(_sgm_config(cfg))
            models = {
                "full": m,
                "no_weights": m.with_variant(weights="none"),
                "no_motion": m.with_variant(motion=False),
            }
            if m.config.weights != "paper":  # the paper's own weights stay a row of their own
                models["paper_weights"] = m.with_variant(weights="paper")
            if cfg.method == "refine":
                from ..stereo.refine import RefinedSGM

                net = RefinedSGM.from_pretrained(cfg.refine_weights, sgm=m)
                models = {k: RefinedSGM(net.net, v, net.record) for k, v in models.items()}
                models["sgm_alone"] = m  # the matcher it refines: the row it must beat
            _MODELS[key] = models
        return _MODELS[key]
    key = (cfg.stereo, cfg.preset, cfg.fusion)
    if key not in _MODELS:
        from ..stereo import DualExposureStereo

        m = DualExposureStereo.from_pretrained(
            cfg.stereo,
            precision="float32",  # tables independent of the machine
            preset=cfg.preset,
            **dict(cfg.fusion),
        )
        _MODELS[key] = {
            "full": m,
            "no_weights": m.with_variant(weighted=False),
            "no_motion": m.with_variant(motion=False),
        }
    return _MODELS[key]


def _disparity_range(gt: np.ndarray, valid: np.ndarray, model) -> int:
    """The disparity range SGBM searches on a frame: up to the ground truth's largest disparity there
    (the range a user would set for the rig; at least 16 px), at most the depth method's own range."""
    band = int(model.config.max_disp) if hasattr(model, "config") else int(model.cfg.max_disp_px)
    g = gt[valid & np.isfinite(gt)]
    top = float(g.max()) if g.size else float(band)
    return int(min(max(np.ceil(top), 16), band))


# Videos that keep a panel, per panel the report shows (it shows those where ADEC's gap is widest).
PANEL_CANDIDATES = 3


def _job_seed(job_id: str) -> int:
    return int(hashlib.sha256(job_id.encode()).hexdigest()[:8], 16)


def _closed_loop(
    video,
    names: Sequence[str],
    cfg: EvalConfig,
    seed: int,
    models,
    warmup: int,
    calib=None,
    panel: bool = False,
    ablations: bool = False,
) -> Dict[str, Any]:
    from ..data.videogen import dynamic_range_db
    from ..formation import CameraModel
    from .metrics import image_row

    b, caps = run_controllers(video, names, CameraModel(), seed, cfg.fixed_half_gap)
    rows: Dict[str, List[Dict]] = {}
    preds_panel: Dict[str, np.ndarray] = {}
    frames = scored_frames(len(video), warmup, 2 * cfg.pair_stride)
    gaps, dr = [], []
    panel_gt = None
    # The panel's pair: the scored pair where ADEC's two exposures are furthest apart (its gap open;
    # without ADEC every gap is 0 and ``max`` keeps the first pair).
    ad = caps.get("adec")

    def adec_gap(t):
        return abs(ad.exposure_ev[t + 1] - ad.exposure_ev[t]) if ad is not None else 0.0

    t_panel = max(frames, key=adec_gap) if frames else None
    fb = dict(focal_px=calib.focal_px, baseline_m=calib.baseline_m) if calib is not None else {}
    for t in frames:
        f = video[t]
        valid = f.valid_left()
        gt = f.disparity_left  # image_row scores finite values under `valid` only
        dr.append(dynamic_range_db(f.radiance_left))
        if panel and t == t_panel:
            panel_gt = np.where(valid, gt, np.nan)

        def add(method, pred):
            rows.setdefault(method, []).append(image_row(pred, gt, valid, **fb))
            if t == t_panel:
                preds_panel[method] = pred

        for n in names:
            c = caps[n]
            if n in DUAL:
                args = (c.left[t], c.right[t], c.left[t + 1], c.right[t + 1])
                kw = dict(ev1=c.exposure_ev[t], ev2=c.exposure_ev[t + 1])
                add(n, models["full"](*args, **kw))
                if n == "adec":
                    gaps.append(abs(c.exposure_ev[t + 1] - c.exposure_ev[t]))
                    if "sgm_alone" in models:  # the refinement's own reference, on the same pair
                        add("sgm_alone", models["sgm_alone"](*args, **kw))
                    if ablations:
                        add("no_weights", models["no_weights"](*args, **kw))
                        add("no_motion", models["no_motion"](*args, **kw))
                        if "paper_weights" in models:
                            add("paper_weights", models["paper_weights"](*args, **kw))
                    if cfg.sgbm:
                        from .sgbm import mertens_pair, sgbm

                        fused = mertens_pair(*args)
                        add("sgbm_mertens", sgbm(*fused, _disparity_range(gt, valid, models["full"])))
                        if cfg.method in SGM_METHODS:  # the same matcher on the image-level fusion
                            add("sgm_mertens", models["full"](*fused))
            else:
                add(n, models["full"](c.left[t], c.right[t]))
                if n == "average" and "sgm_alone" in models:
                    add("sgm_alone_average", models["sgm_alone"](c.left[t], c.right[t]))
    out: Dict[str, Any] = {
        "rows": rows,
        "base_ev": b,
        "adec_gap_ev": float(np.mean(gaps)) if gaps else None,
        "frames_evaluated": frames,
        "scene_dr_db": float(np.mean(dr)) if dr else None,
        "traces": {
            n: [
                {
                    "frame": r["frame"],
                    "exposure_ev": round(r["exposure_ev"], 4),
                    "branch": r["branch"],
                    "S": round(r["S"], 4),
                    "L": round(r["L"], 4),
                    "H": round(r["H"], 4),
                }
                for r in caps[n].table()
            ]
            for n in names
            if n in TABLE1
        },
    }
    if panel and frames:
        t = t_panel
        single = "average" if "average" in caps else None
        out["panel_frame"] = t
        out["panel_gap_ev"] = adec_gap(t) if ad is not None else None
        out["_panel"] = {
            "adec_1": caps["adec"].left[t],
            "adec_2": caps["adec"].left[t + 1],
            **({"average": caps[single].left[t]} if single else {}),
            "gt": panel_gt,
            **{f"pred_{k}": v for k, v in preds_panel.items()},
        }
    return out


def _fps(cfg: EvalConfig) -> Dict[str, float]:
    """Updates per second of each exposure module on one RGB frame of ``fps_size`` (at least 5
    updates and ``fps_seconds`` of them, after 3 untimed ones)."""
    from ..formation import CameraModel, capture
    from ..scenes import base_ev, generated

    w, h = cfg.fps_size
    cam = CameraModel()
    rad = generated(height=h, width=w)
    img = capture(rad, base_ev(rad, cam), cam, seed=0)
    out = {}
    from .closed_loop import controllers

    for name, make in controllers(0.0, cfg.fixed_half_gap).items():
        if name not in TABLE1:
            continue
        c = make()
        for _ in range(3):
            c.update(img)
        n, t0 = 0, time.perf_counter()
        while n < 5 or time.perf_counter() - t0 < cfg.fps_seconds:
            c.update(img)
            n += 1
        out[name] = round(n / (time.perf_counter() - t0), 2)
    return out


def _job_key(job: Dict[str, Any], key: str) -> str:
    """The settings key plus the video's own fingerprint (its done.json, which records the renderer
    version, and its labels), so that re-rendered data is not matched with old results."""
    if "path" not in job:
        return key
    p = Path(job["path"])
    try:
        raw = (p / "done.json").read_bytes() + (p / "labels.json").read_bytes()
    except OSError:
        return key
    return f"{key}-{hashlib.sha256(raw).hexdigest()[:12]}"


def run_job(job: Dict[str, Any], cfg_dict: Dict[str, Any], cache_dir: str, key: str) -> Dict[str, Any]:
    """Runs one job (or reads its cached result). Public so that any engine can call it."""
    import torch

    from ..data.io import atomic_path

    key = _job_key(job, key)
    path = Path(cache_dir) / f"{job['id']}.json"
    if path.exists():
        try:
            cached = json.loads(path.read_text())
            if cached.get("key") == key:
                return cached
        except (OSError, json.JSONDecodeError):
            pass  # a damaged cache entry is recomputed
    cfg = EvalConfig.from_dict(cfg_dict)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread per job: results do not depend on the engine
    t0 = time.perf_counter()
    try:
        res = _compute(job, cfg)
    finally:
        torch.set_num_threads(threads)
    panel = res.pop("_panel", None)
    res.update(id=job["id"], kind=job["kind"], key=key, seconds=round(time.perf_counter() - t0, 2))
    if panel is not None:
        with atomic_path(Path(cache_dir) / f"{job['id']}_panel.npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **panel)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(res))
    return res


def _compute(job: Dict[str, Any], cfg: EvalConfig) -> Dict[str, Any]:
    seed = _job_seed(job["id"])
    if job["kind"] == "fps":
        return {"fps": _fps(cfg)}
    models = _models(cfg)
    if job["kind"] == "synthetic":
        from ..data import Video

        video = Video.open(job["path"])
        res = _closed_loop(
            video,
            cfg.controllers,
            cfg,
            seed,
            models,
            cfg.warmup,
            panel=job["index"] < PANEL_CANDIDATES * cfg.panels,
            ablations=True,
        )
        res["labels"] = {k: video.labels.get(k) for k in ("time_of_day", "events", "dr_db")}
        return res
    if job["kind"] == "middlebury":
        from ..data import middlebury_videos

        vids = middlebury_videos(frames=cfg.middlebury_frames, seed=job["index"], scenes=[job["scene"]])
        if not vids:
            raise InvalidValueError(f"middlebury: scene {job['scene']!r} is not in shared/data")
        v = vids[0]
        names = tuple(c for c in TABLE1 if c in cfg.controllers)
        res = _closed_loop(
            v, names, cfg, seed, models, cfg.middlebury_warmup, calib=v.calib, ablations=cfg.middlebury_ablations
        )
        if cfg.middlebury_unrelit:
            u = middlebury_videos(
                frames=cfg.middlebury_frames, seed=job["index"], scenes=[job["scene"]], lighting="uniform"
            )[0]
            plain = _closed_loop(u, ("average",), cfg, seed, models, cfg.middlebury_warmup, calib=u.calib)
            res["rows"]["unrelit"] = plain["rows"]["average"]
        return res
    if job["kind"] == "dr":
        from ..data import Video

        video = ContrastVideo(Video.open(job["path"]), job["contrast"])
        names = tuple(c for c in DR_METHODS if c in cfg.controllers)
        res = _closed_loop(video, names, cfg, seed, models, cfg.warmup)
        res["contrast"] = job["contrast"]
        res.pop("traces")
        return res
    raise InvalidValueError(f"job: unknown kind {job['kind']!r}")


# --- engines --------------------------------------------------------------------------------------


def _execute(
    jobs: List[Dict], cfg: EvalConfig, cache_dir: Path, key: str, engine: str, workers: int, progress: bool
) -> Dict[str, Dict]:
    from .._progress import track

    cd = dict(cfg.as_dict())
    results: Dict[str, Dict] = {}
    # Timing jobs run last, alone in this process, so that no other job shares the CPU with them.
    timed = [j for j in jobs if j["kind"] == "fps"]
    jobs = [j for j in jobs if j["kind"] != "fps"]
    bar = track(range(len(jobs) + len(timed)), progress, desc="evaluate", unit="video")
    it = iter(bar)
    if not jobs:
        pass
    elif engine == "serial" or workers == 1 and engine != "ray":
        for j in jobs:
            results[j["id"]] = run_job(j, cd, str(cache_dir), key)
            next(it, None)
    elif engine == "process":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        from .._procs import quiet_worker, stop_executor

        ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=quiet_worker)
        try:
            futs = {ex.submit(run_job, j, cd, str(cache_dir), key): j["id"] for j in jobs}
            for fu in as_completed(futs):
                results[futs[fu]] = fu.result()
                next(it, None)
        except BaseException:  # Ctrl-C or a failed job: stop the others now (finished jobs are cached)
            stop_executor(ex)
            raise
        ex.shutdown()
    elif engine == "ray":
        try:
            import ray
        except ImportError:
            raise InvalidValueError(
                "engine: 'ray' needs the optional Ray extra (pip install 'dualexpo[ray]')"
            ) from None
        started = not ray.is_initialized()
        if started and os.environ.get("RAY_ADDRESS"):
            # An existing cluster: its nodes must see the data and cache folders (a shared file system).
            ray.init(log_to_driver=False)
        elif started:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        try:
            remote = ray.remote(num_cpus=1)(run_job)
            pending = {remote.remote(j, cd, str(cache_dir), key): j["id"] for j in jobs}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for r in done:
                    results[pending.pop(r)] = ray.get(r)
                    next(it, None)
        finally:
            if started:
                ray.shutdown()
    else:
        raise InvalidValueError(f"engine: expected one of {list(ENGINES)}, got {engine!r}")
    for j in timed:
        results[j["id"]] = run_job(j, cd, str(cache_dir), key)
        next(it, None)
    if hasattr(bar, "close"):
        bar.close()
    return results


def run(
    out: "str | Path",
    cfg: Optional[EvalConfig] = None,
    data_dir: "str | Path | None" = None,
    engine: str = "process",
    workers: Optional[int] = None,
    progress: bool = True,
    report: bool = True,
    overwrite: bool = False,
) -> Dict[str, Any]:
    """Generates the split if needed, runs every job (resuming from ``out/cache``), merges them into
    ``out/results.json`` and writes ``out/report.md`` with its figures. Returns the results."""
    from ..data import generate
    from ..data.io import atomic_path
    from .merge import merge, traces

    cfg = cfg or EvalConfig()
    if engine not in ENGINES:
        raise InvalidValueError(f"engine: expected one of {list(ENGINES)}, got {engine!r}")
    workers = int(workers or min(2, os.cpu_count() or 1))
    if workers < 1:
        raise InvalidValueError(f"workers: expected >= 1, got {workers}")
    out = Path(out)
    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    # What a killed run left half-written is never a result.
    atomic_path.remove_stale(out)
    atomic_path.remove_stale(cache)
    data_dir = Path(data_dir) if data_dir else out / "data"
    t0 = time.perf_counter()
    if cfg.videos:
        generate(
            data_dir,
            cfg.split,
            videos=cfg.videos,
            frames=cfg.frames,
            size=cfg.size,
            seed=cfg.split_seed,
            workers=workers,
            progress=progress,
            furniture=cfg.furniture,
            overwrite=overwrite,
        )
    key = settings_key(cfg)
    jobs = jobs_for(cfg, data_dir)
    res = _execute(jobs, cfg, cache, key, engine, workers, progress)
    ordered = [res[j["id"]] for j in sorted(jobs, key=lambda j: j["id"])]
    results = merge(ordered, cfg)
    with atomic_path(out / "results.json") as tmp:
        Path(tmp).write_text(json.dumps(results, indent=1) + "\n")
    with atomic_path(out / "traces.json") as tmp:
        Path(tmp).write_text(json.dumps(traces(ordered)) + "\n")
    run_info = {
        "engine": engine,
        "workers": workers,
        "wall_s": round(time.perf_counter() - t0, 1),
        "job_seconds": round(sum(r.get("seconds", 0.0) for r in res.values()), 1),
        "jobs": len(jobs),
    }
    with atomic_path(out / "run.json") as tmp:
        Path(tmp).write_text(json.dumps(run_info, indent=1) + "\n")
    if report:
        from .report import write_report

        write_report(out, results, run_info)
    return results
