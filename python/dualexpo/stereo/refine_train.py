"""Training the SGM refinement (``stereo.refine``) on a CPU budget.

1. ``build_cache``: for each rendered video of a split (``dualexpo dataset generate``), a few captures
   at random exposures (one exposure, or two ``gap`` EV apart with frame 2 moved, as ADEC would leave
   them), matched once by ``DualExposureSGM`` and stored with the ground truth: one ``.npz`` a sample,
   written atomically, so a killed build resumes where it stopped. ``cache.json`` records what made
   the cache (version, SGM settings, camera, seed, the split's generation record); a cache made
   otherwise is an error, not a mix.
2. ``train``: the network on random crops of the cached samples, with photometric augmentation of
   its image input (gain, gamma, colour balance) and vertical flips; L1 on the ground truth's valid
   pixels; AdamW with a cosine schedule; ``last.pt`` every ``checkpoint_every`` steps with the
   optimiser, the scheduler and the step (resume: the same samples are drawn, the log is cut back to
   the checkpoint); ``final.pt`` at the end, with a checksum of its tensors.

Run as ``python -m dualexpo.stereo.refine_train cache|train ...`` (``--help``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from ..errors import InvalidValueError
from .checkpoint import tensors_checksum
from .refine import RefineConfig, RefineNet, refine_inputs
from .sgm import DualExposureSGM, SGMConfig

__all__ = ["CACHE_VERSION", "CacheConfig", "RefineTrainConfig", "build_cache", "train", "load_cache"]

# Bump when what a cached sample holds, or how it is made, changes.
CACHE_VERSION = 1


@dataclass(frozen=True)
class CacheConfig:
    """How the cached samples are captured and matched."""

    samples_per_video: int = 2
    # Share of samples with one exposure (frame 1 alone); the rest are dual-exposure pairs.
    single_fraction: float = 0.34
    # e1 = b + U(-ev_range, ev_range) about the scene's 18 % exposure b; |e2 - e1| = U(gap) EV, either sign.
    ev_range: float = 2.0
    gap: Tuple[float, float] = (0.5, 3.0)
    max_disp: int = SGMConfig.max_disp  # the matcher's own default range
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.samples_per_video, int) or self.samples_per_video < 1:
            raise InvalidValueError(f"samples_per_video: expected a positive integer, got {self.samples_per_video!r}")
        if not 0.0 <= self.single_fraction <= 1.0:
            raise InvalidValueError(f"single_fraction: expected a fraction in [0, 1], got {self.single_fraction!r}")
        if not (0.0 <= self.gap[0] <= self.gap[1] < math.inf):
            raise InvalidValueError(f"gap: expected (lo, hi) EV with 0 <= lo <= hi, got {self.gap!r}")


def _sample_name(v: int, j: int) -> str:
    return f"v{v:05d}_{j}.npz"


def _manifest(root: Path, cfg: CacheConfig, sgm: SGMConfig, camera) -> Dict:
    gen = root / "generation.json"
    return {
        "version": CACHE_VERSION,
        "cache": {**asdict(cfg), "gap": list(cfg.gap)},
        "sgm": sgm.as_dict(),
        "camera": repr(camera),
        "split": str(root.resolve()),
        "generation": json.loads(gen.read_text()) if gen.is_file() else None,
    }


def _one_sample(video, rng: np.random.Generator, cfg: CacheConfig, sgm: DualExposureSGM, camera, rcfg) -> Dict:
    from ..formation import capture_stereo
    from ..scenes import base_ev

    f1 = video[0]
    single = len(video) < 2 or rng.random() < cfg.single_fraction
    b = base_ev(f1.radiance_left, camera)
    e1 = b + rng.uniform(-cfg.ev_range, cfg.ev_range)
    seed = int(rng.integers(1 << 62))
    l1, r1 = capture_stereo(f1.radiance_left, f1.radiance_right, e1, camera, seed=seed)
    if single:
        res = sgm.match(l1, r1, parts=True)
        e2 = None
    else:
        f2 = video[1]
        e2 = e1 + rng.uniform(*cfg.gap) * (1.0 if rng.random() < 0.5 else -1.0)
        l2, r2 = capture_stereo(f2.radiance_left, f2.radiance_right, e2, camera, seed=seed + 1)
        res = sgm.match(l1, r1, l2, r2, ev1=e1, ev2=e2, parts=True)
    x = refine_inputs(res, rcfg)
    gt = f1.disparity_left.astype(np.float32)
    valid = np.isfinite(gt) & (gt < cfg.max_disp) & f1.valid_left()
    return {
        "x": x.astype(np.float16),
        "gt": np.where(valid, gt, 0.0).astype(np.float32),
        "valid": valid,
        "dual": np.bool_(not single),
        "ev": np.array([e1 - b, np.nan if e2 is None else e2 - b], np.float32),
    }


def build_cache(
    split: "str | Path",
    out: "str | Path",
    cfg: Optional[CacheConfig] = None,
    rcfg: Optional[RefineConfig] = None,
    sgm: Optional[SGMConfig] = None,
    videos: Optional[int] = None,
    progress: bool = True,
) -> int:
    """Caches ``cfg.samples_per_video`` samples of each video of the rendered ``split`` folder (the first
    ``videos`` of them) under ``out``; returns the number of samples now there. Resumable; a cache made
    with other settings is an ``InvalidValueError`` (use another folder)."""
    from .._progress import track
    from ..data.dataset import open_dataset
    from ..data.io import atomic_path
    from ..formation import CameraModel

    cfg = cfg or CacheConfig()
    rcfg = rcfg or RefineConfig()
    scfg = (sgm or SGMConfig()).variant(max_disp=cfg.max_disp)
    root, out = Path(split), Path(out)
    ds = open_dataset(root)
    camera = CameraModel()
    man = {**_manifest(root, cfg, scfg, camera), "refine_inputs": rcfg.as_dict()}
    mpath = out / "cache.json"
    if mpath.is_file():
        have = json.loads(mpath.read_text())
        if have != man:
            diff = sorted(k for k in set(have) | set(man) if have.get(k) != man.get(k))
            raise InvalidValueError(
                f"out: {str(out)!r} holds a cache made otherwise (differs in {', '.join(diff)}); choose another folder"
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        if any(out.iterdir()):
            raise InvalidValueError(f"out: {str(out)!r} is not empty and holds no cache.json; choose another folder")
        with atomic_path(mpath) as tmp:
            tmp.write_text(json.dumps(man, indent=1))
    atomic_path.remove_stale(out)
    n = len(ds) if videos is None else min(int(videos), len(ds))
    matcher = DualExposureSGM(scfg)
    jobs = [(v, j) for v in range(n) for j in range(cfg.samples_per_video)]
    todo = [(v, j) for v, j in jobs if not (out / _sample_name(v, j)).is_file()]
    for v, j in track(todo, progress, desc="SGM cache", unit="sample"):
        rng = np.random.default_rng([cfg.seed, v, j])
        s = _one_sample(ds[v], rng, cfg, matcher, camera, rcfg)
        with atomic_path(out / _sample_name(v, j)) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, **s)
    return sum(1 for v, j in jobs if (out / _sample_name(v, j)).is_file())


def load_cache(out: "str | Path") -> Tuple[List[Dict[str, np.ndarray]], Dict]:
    """The cached samples (in name order) and the cache's record."""
    out = Path(out)
    mpath = out / "cache.json"
    if not mpath.is_file():
        raise InvalidValueError(f"cache: {str(out)!r} holds no cache.json (build it with `refine_train cache`)")
    man = json.loads(mpath.read_text())
    if man.get("version") != CACHE_VERSION:
        raise InvalidValueError(f"cache: {str(out)!r} is of version {man.get('version')}, expected {CACHE_VERSION}")
    samples = []
    for p in sorted(out.glob("v*_*.npz")):
        with np.load(p) as z:
            samples.append({k: z[k] for k in z.files})
    if not samples:
        raise InvalidValueError(f"cache: {str(out)!r} holds no samples")
    return samples, man


def _opt(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RefineTrainConfig:
    steps: int = _opt(4000, "optimiser steps")
    batch: int = _opt(8, "samples per step")
    crop: Tuple[int, int] = _opt((192, 256), "crop (height, width)")
    lr: float = _opt(1e-3, "peak learning rate (AdamW, cosine)")
    weight_decay: float = _opt(1e-4, "AdamW weight decay")
    seed: int = _opt(0, "seed of the crops, augmentation and initial weights")
    checkpoint_every: int = _opt(200, "steps between checkpoints (last.pt)")

    def __post_init__(self) -> None:
        for k in ("steps", "batch", "checkpoint_every"):
            v = getattr(self, k)
            if not isinstance(v, int) or v < 1:
                raise InvalidValueError(f"{k}: expected a positive integer, got {v!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise InvalidValueError(f"lr: expected a positive number, got {self.lr!r}")

    def as_dict(self) -> Dict:
        d = asdict(self)
        d["crop"] = list(self.crop)
        return d


def _augment(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Gain U(0.6, 1.6), gamma U(0.6, 1.6) (the renders are linear, real images gamma-encoded), each
    channel x U(0.85, 1.15), on the image channels; the rest as they are."""
    x = x.copy()
    img = np.clip(x[:3], 0.0, 1.0)
    img = np.clip(img * rng.uniform(0.6, 1.6), 0.0, 1.0) ** rng.uniform(0.6, 1.6)
    img = img * rng.uniform(0.85, 1.15, size=(3, 1, 1))
    x[:3] = np.clip(img, 0.0, 1.0)
    return x


def _batch(samples, rng: np.random.Generator, cfg: RefineTrainConfig):
    xs, gts, vs = [], [], []
    for _ in range(cfg.batch):
        s = samples[int(rng.integers(len(samples)))]
        _, h, w = s["x"].shape
        ch, cw = min(cfg.crop[0], h), min(cfg.crop[1], w)
        y, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
        x = _augment(s["x"][:, y : y + ch, x0 : x0 + cw].astype(np.float32), rng)
        gt = s["gt"][y : y + ch, x0 : x0 + cw]
        v = s["valid"][y : y + ch, x0 : x0 + cw]
        if rng.random() < 0.5:  # a vertical flip keeps the rows' epipolar geometry
            x, gt, v = x[:, ::-1], gt[::-1], v[::-1]
        xs.append(np.ascontiguousarray(x))
        gts.append(np.ascontiguousarray(gt))
        vs.append(np.ascontiguousarray(v))
    return (
        torch.from_numpy(np.stack(xs)),
        torch.from_numpy(np.stack(gts))[:, None],
        torch.from_numpy(np.stack(vs))[:, None],
    )


def _save(path: Path, net: RefineNet, step: int, cfg: RefineTrainConfig, cache: Dict, opt=None, sched=None) -> None:
    from ..data.io import atomic_path

    model = net.state_dict()
    state = {
        "model": model,
        "checksum": tensors_checksum(model),
        "config": net.cfg.as_dict(),
        "train": cfg.as_dict(),
        "cache": cache,
        "step": step,
    }
    if opt is not None:
        state["optimizer"] = opt.state_dict()
        state["scheduler"] = sched.state_dict()
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def train(
    cache: "str | Path",
    out: "str | Path",
    cfg: Optional[RefineTrainConfig] = None,
    net_cfg: Optional[RefineConfig] = None,
    progress: bool = True,
) -> Dict:
    """Trains the refinement on the cached samples, resuming from ``out/last.pt``; returns the last
    logged metrics. A ``last.pt`` from other settings, or one already past ``cfg.steps``, is an error."""
    cfg = cfg or RefineTrainConfig()
    samples, man = load_cache(cache)
    rcfg = net_cfg or RefineConfig.from_dict(
        {**RefineConfig().as_dict(), "cue_radius": man["refine_inputs"]["cue_radius"]}
    )
    if rcfg.cue_radius != man["refine_inputs"]["cue_radius"]:
        raise InvalidValueError("net_cfg: its cue_radius differs from the cache's inputs")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    net = RefineNet(rcfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.steps + 1, pct_start=0.05, cycle_momentum=False, anneal_strategy="cos"
    )
    record = {"dir": str(Path(cache).resolve()), "version": man["version"], "samples": len(samples)}
    last, logp = out / "last.pt", out / "log.jsonl"
    start = 0
    if last.is_file():
        state = torch.load(last, map_location="cpu", weights_only=True)
        if state.get("train") != cfg.as_dict() or state.get("config") != rcfg.as_dict():
            raise InvalidValueError(
                f"out: {str(last)!r} was trained with other settings ({state.get('train')}); choose another folder"
            )
        if tensors_checksum(state["model"]) != state.get("checksum"):
            raise InvalidValueError(f"out: {str(last)!r} is damaged (its checksum differs); remove it to restart")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start = int(state["step"])
    elif logp.exists() or (out / "final.pt").exists():
        raise InvalidValueError(f"out: {str(out)!r} holds a run's files but no last.pt; choose another folder")
    # The log keeps the lines up to the checkpoint's step (a killed run wrote past it).
    lines = []
    if logp.is_file():
        lines = [ln for ln in logp.read_text().splitlines() if ln.strip() and json.loads(ln)["step"] <= start]
    logp.write_text("".join(ln + "\n" for ln in lines))
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, initial=start, desc="train refine", unit="step")
        except ImportError:
            pass
    metrics: Dict = {}
    net.train()
    t0 = time.time()
    with open(logp, "a") as log:
        for step in range(start, cfg.steps):
            rng = np.random.default_rng([cfg.seed, step])
            x, gt, v = _batch(samples, rng, cfg)
            pred = net(x)
            sgm_err = (x[:, 3:4] * rcfg.disp_scale - gt).abs()[v]
            err = (pred - gt).abs()[v]
            loss = err.mean() if err.numel() else pred.sum() * 0.0
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            sched.step()
            metrics = {
                "step": step + 1,
                "loss": round(float(loss.detach()), 5),
                "sgm_epe": round(float(sgm_err.mean()), 5) if sgm_err.numel() else None,
                "lr": sched.get_last_lr()[0],
                "s_per_step": round((time.time() - t0) / (step + 1 - start), 3),
            }
            log.write(json.dumps(metrics) + "\n")
            log.flush()
            if bar is not None:
                bar.update(1)
                bar.set_postfix(epe=f"{metrics['loss']:.3f}", sgm=f"{metrics['sgm_epe'] or 0:.3f}")
            if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.steps:
                _save(last, net, step + 1, cfg, record, opt, sched)
    if bar is not None:
        bar.close()
    _save(out / "final.pt", net, cfg.steps, cfg, record)
    return metrics


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dualexpo.stereo.refine_train", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("cache", help="match the rendered videos once and cache SGM's outputs")
    c.add_argument("--split", required=True, help="a rendered split folder (dualexpo dataset generate)")
    c.add_argument("--out", required=True, help="the cache folder")
    c.add_argument("--videos", type=int, default=None, help="the first N videos (default: all)")
    c.add_argument("--samples-per-video", type=int, default=CacheConfig.samples_per_video)
    c.add_argument("--seed", type=int, default=CacheConfig.seed)
    c.add_argument("--no-progress", action="store_true")
    t = sub.add_parser("train", help="train the refinement on a cache (resumes from OUT/last.pt)")
    t.add_argument("--cache", required=True)
    t.add_argument("--out", required=True)
    d = RefineTrainConfig()
    t.add_argument("--steps", type=int, default=d.steps)
    t.add_argument("--batch", type=int, default=d.batch)
    t.add_argument("--lr", type=float, default=d.lr)
    t.add_argument("--seed", type=int, default=d.seed)
    t.add_argument("--width", type=int, default=RefineConfig.width)
    t.add_argument("--disparity", choices=("relative", "absolute"), default=RefineConfig.disparity)
    t.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    t.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    try:
        if a.cmd == "cache":
            n = build_cache(
                a.split,
                a.out,
                CacheConfig(samples_per_video=a.samples_per_video, seed=a.seed),
                videos=a.videos,
                progress=not a.no_progress,
            )
            print(f"{n} samples cached in {a.out}")
        else:
            if a.threads:
                torch.set_num_threads(a.threads)
            m = train(
                a.cache,
                a.out,
                RefineTrainConfig(steps=a.steps, batch=a.batch, lr=a.lr, seed=a.seed),
                RefineConfig(width=a.width, disparity=a.disparity),
                progress=not a.no_progress,
            )
            print(json.dumps(m))
    except InvalidValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
