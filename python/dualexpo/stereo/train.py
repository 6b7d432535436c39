"""Training of the dual-exposure stereo network (supplement Sec. 4.2), on CPU or CUDA.

Samples: two consecutive frames of a stereo video, captured through the image-formation model at
exposures e1 = 2^U(-2, 2) and e2 = e1 U(0.5, 3) relative to the exposure that puts the scene's
median at 18% of full scale; the flows of both cameras from frame 1 to frame 2 by DIS as
``TrainConfig.fusion`` says (the same ``FusionConfig`` inference reads); random crops. Loss: the
sequence loss over the N iterations with weights gamma^(15 (N - i - 1) / (N - 1)), gamma = 0.9, on
pixels with finite ground truth below the band.
AdamW with a one-cycle schedule; checkpoints hold the model and training configs and resume.
Stage "single" trains on frame 1 alone (fusion "none"); stage "dual" fine-tunes with fusion.
Multi-process training: started by torchrun, each rank draws its own samples and gradients are
averaged by DistributedDataParallel (gloo on CPU, nccl on CUDA).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from ..errors import InvalidValueError
from ..formation import CameraModel, capture_stereo
from ..scenes import WIDEN, base_ev
from .checkpoint import (  # noqa: F401  (checkpoint IO lives in checkpoint.py; its names stay importable here)
    adapt_state,
    load_checkpoint,
    model_from_state,
    read_checkpoint,
    save_checkpoint,
    weights_checksum,
)
from .config import FusionConfig, StereoConfig
from .device import resolve_device
from .fusion import flow_between, flow_upsampling
from .model import RAFTStereo

__all__ = [
    "TrainConfig",
    "sample_batch",
    "sequence_loss",
    "train",
    "load_checkpoint",
    "read_checkpoint",
    "save_checkpoint",
    "weights_checksum",
]


def _opt(default, help: str, **meta):
    return field(default=default, metadata={"help": help, **meta})


@dataclass(frozen=True)
class TrainConfig:
    """One training stage; every field is also a ``dualexpo train`` option (``help`` below)."""

    steps: int = _opt(2000, "optimiser steps")
    batch: int = _opt(4, "samples per step")
    # (height, width); the command line takes WIDTHxHEIGHT as for every size.
    crop: Tuple[int, int] = _opt((96, 256), "WIDTHxHEIGHT of the training crops", parse="WxH")
    lr: float = _opt(4e-4, "peak learning rate of the one-cycle schedule (AdamW)")
    weight_decay: float = _opt(1e-5, "AdamW weight decay")
    gamma: float = _opt(0.9, "the sequence loss's decay over the iterations")
    iters: int = _opt(6, "refinement iterations in training")
    stage: str = _opt("single", "single: frame 1 alone; dual: the dual-exposure fine-tune", choices=("single", "dual"))
    seed: int = _opt(0, "seed of the samples and the initial weights")
    checkpoint_every: int = _opt(200, "steps between checkpoints (last.pt, resumable)")
    # None: the supplement's e2 = e1 U(0.5, 3); (lo, hi): |e2 - e1| = U(lo, hi) EV with a random sign.
    gap_ev: Optional[Tuple[float, float]] = _opt(
        None, "|e2 - e1| = U(LO, HI) EV", parse="LO,HI", default_text="the supplement's e2 = e1 U(0.5, 3)"
    )
    # With probability 0.5 the luminance contrast about the median is raised to a power U(1, max).
    contrast_max: float = _opt(1.0, "contrast augmentation up to this power (1: off)")
    # "power": the luminance to the power (texture contrast too); "illumination": the bilateral base
    # layer only (regions lit differently move apart, textures keep their contrast).
    contrast_mode: str = _opt("power", "what the contrast augmentation widens", choices=("power", "illumination"))
    # How the dual stage fuses and computes its flows (the single stage uses frame 1 alone); saved in
    # the checkpoint, which inference then reads.
    fusion: FusionConfig = field(default_factory=FusionConfig)
    # "update": only the update block learns (the supplement's fine-tune of a pretrained RAFT-Stereo,
    # "to preserve the robustness of the pretrained model"); the encoders and context projections stay
    # as loaded, their batch-norm statistics too.
    trainable: str = _opt(
        "all",
        "which layers learn: all, or the update block only (the supplement's fine-tune)",
        choices=("all", "update"),
    )
    # Dual samples whose frame 2 is frame 1 re-captured at e2: two exposures fused apart from motion.
    still_fraction: float = _opt(
        0.0, "fraction of dual samples whose frame 2 is frame 1 re-captured at e2 (a bracket without motion)"
    )

    def __post_init__(self) -> None:
        for k in ("steps", "batch", "iters", "checkpoint_every"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidValueError(f"{k}: expected an integer >= 1, got {v!r}")
        for k in ("lr", "weight_decay"):
            v = getattr(self, k)
            if not (math.isfinite(v) and (v > 0 if k == "lr" else v >= 0)):
                raise InvalidValueError(f"{k}: expected a finite number {'> 0' if k == 'lr' else '>= 0'}, got {v!r}")
        if not (0.0 < self.gamma <= 1.0):
            raise InvalidValueError(f"gamma: expected a decay in (0, 1], got {self.gamma!r}")
        if len(self.crop) != 2 or any(isinstance(c, bool) or not isinstance(c, int) or c < 8 for c in self.crop):
            raise InvalidValueError(f"crop: expected (height, width) of at least 8 px each, got {self.crop!r}")
        if not isinstance(self.fusion, FusionConfig):
            raise InvalidValueError(f"fusion: expected a FusionConfig, got {type(self.fusion).__name__}")
        if self.gap_ev is not None and (
            len(self.gap_ev) != 2 or not 0.0 <= self.gap_ev[0] <= self.gap_ev[1] < math.inf
        ):
            raise InvalidValueError(f"gap_ev: expected (lo, hi) with 0 <= lo <= hi (EV), got {self.gap_ev!r}")
        if not (1.0 <= self.contrast_max < math.inf):
            raise InvalidValueError(f"contrast_max: expected a power >= 1 (1: off), got {self.contrast_max!r}")
        if self.contrast_mode not in WIDEN:
            raise InvalidValueError(f"contrast_mode: expected one of {sorted(WIDEN)}, got {self.contrast_mode!r}")
        if self.trainable not in ("all", "update"):
            raise InvalidValueError(f"trainable: expected 'all' or 'update', got {self.trainable!r}")
        if not (0.0 <= self.still_fraction <= 1.0):
            raise InvalidValueError(f"still_fraction: expected a fraction in [0, 1], got {self.still_fraction!r}")

    def as_dict(self) -> Dict:
        d = asdict(self)
        d["crop"] = list(self.crop)
        d["gap_ev"] = None if self.gap_ev is None else list(self.gap_ev)
        d["fusion"] = self.fusion.as_dict()
        return d


def make_sample(
    video,
    t: int,
    rng: np.random.Generator,
    camera: CameraModel,
    crop: Tuple[int, int],
    max_disp: float,
    dual: bool,
    cfg: Optional["TrainConfig"] = None,
) -> Dict[str, np.ndarray]:
    """One training sample; exposure gaps, contrast augmentation and flows as ``cfg`` says."""
    cfg = cfg or TrainConfig()
    gap_ev, contrast_max = cfg.gap_ev, cfg.contrast_max
    f1, f2 = video[t], video[t + 1]
    rad = [f1.radiance_left, f1.radiance_right, f2.radiance_left, f2.radiance_right]
    if contrast_max > 1.0 and rng.random() < 0.5:
        from ..scenes import luminance

        k = rng.uniform(1.0, contrast_max)
        med = max(float(np.median(luminance(rad[0]))), 1e-9)
        rad = [WIDEN[cfg.contrast_mode](r, k, med) for r in rad]
    if dual and cfg.still_fraction > 0.0 and rng.random() < cfg.still_fraction:
        rad[2], rad[3] = rad[0], rad[1]
    b = base_ev(rad[0], camera)
    e1 = rng.uniform(-2.0, 2.0)
    if gap_ev is None:
        e2 = e1 + math.log2(rng.uniform(0.5, 3.0))
    else:
        e2 = e1 + rng.uniform(*gap_ev) * (1.0 if rng.random() < 0.5 else -1.0)
    seed = int(rng.integers(1 << 62))
    l1, r1 = capture_stereo(rad[0], rad[1], b + e1, camera, seed=seed)
    out = {"left1": l1, "right1": r1}
    if dual:
        l2, r2 = capture_stereo(rad[2], rad[3], b + e2, camera, seed=seed + 1)
        fu = cfg.fusion
        up = flow_upsampling(l1.shape[1], fu.flow_min_width)
        out.update(
            left2=l2,
            right2=r2,
            flow_left=flow_between(l1, l2, e1, e2, fu.flow_preset, fu.flow_check, upsample=up),
            flow_right=flow_between(r1, r2, e1, e2, fu.flow_preset, fu.flow_check, upsample=up),
            ratio=np.float32(2.0 ** (e2 - e1)),
        )
    gt = f1.disparity_left
    valid = np.isfinite(gt) & (gt < max_disp)
    out["disparity"] = np.where(valid, gt, 0.0).astype(np.float32)
    out["valid"] = valid
    h, w = gt.shape
    ch, cw = min(crop[0], h), min(crop[1], w)
    y, x = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    for k, v in out.items():
        if isinstance(v, np.ndarray) and v.ndim >= 2:
            out[k] = v[y : y + ch, x : x + cw]
    return out


def to_batch(samples: List[Dict], device) -> Dict[str, torch.Tensor]:
    def img(k):
        return torch.from_numpy(np.stack([s[k] for s in samples])).permute(0, 3, 1, 2).float().div(255.0).to(device)

    def chw(k):
        a = np.stack([s[k] for s in samples])
        a = a[..., None] if a.ndim == 3 else a
        return torch.from_numpy(np.ascontiguousarray(a)).permute(0, 3, 1, 2).to(device)

    out = {"left1": img("left1"), "right1": img("right1"), "disparity": chw("disparity"), "valid": chw("valid")}
    if "left2" in samples[0]:
        out.update(
            left2=img("left2"),
            right2=img("right2"),
            flow_left=chw("flow_left").float(),
            flow_right=chw("flow_right").float(),
            ratio=torch.tensor([float(s["ratio"]) for s in samples], device=device),
        )
    return out


def sample_batch(
    videos: Sequence,
    rng: np.random.Generator,
    n: int,
    camera: CameraModel,
    crop,
    max_disp,
    dual,
    device,
    cfg: Optional["TrainConfig"] = None,
):
    samples = []
    for _ in range(n):
        v = videos[int(rng.integers(len(videos)))]
        t = int(rng.integers(len(v) - 1))
        samples.append(make_sample(v, t, rng, camera, crop, max_disp, dual, cfg))
    return to_batch(samples, device)


def sequence_loss(preds: List[torch.Tensor], gt: torch.Tensor, valid: torch.Tensor, gamma: float = 0.9):
    """Sum over iterations of gamma^(15 (N - i - 1) / (N - 1)) x mean |pred_i - gt| on valid pixels."""
    n = len(preds)
    v = valid.bool()
    loss = gt.new_zeros(())
    for i, p in enumerate(preds):
        w = gamma ** (15.0 * (n - i - 1) / max(n - 1, 1))
        loss = loss + w * (p - gt).abs()[v].mean() if v.any() else loss
    epe = (preds[-1] - gt).abs()[v].mean() if v.any() else gt.new_zeros(())
    with torch.no_grad():
        bad3 = float(((preds[-1] - gt).abs()[v] > 3).float().mean()) if v.any() else 0.0
    return loss, {"loss": float(loss.detach()), "epe": float(epe.detach()), "bad3": bad3}


def train(
    videos: Sequence,
    out: "str | Path",
    model_cfg: StereoConfig,
    cfg: TrainConfig,
    init: Optional[str] = None,
    camera: Optional[CameraModel] = None,
    device: Optional[str] = None,
    progress: bool = True,
) -> Dict:
    """Trains (resuming from ``out/last.pt`` if present, else from ``init`` weights) and returns the
    last logged metrics. Writes ``out/last.pt`` every ``checkpoint_every`` steps and ``out/log.jsonl``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    dev = resolve_device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    camera = camera or CameraModel()
    dual = cfg.stage == "dual"
    fu = cfg.fusion
    fu = fu.variant(fusion="feature" if fu.fusion == "none" else fu.fusion) if dual else fu.variant(fusion="none")
    mcfg = model_cfg
    torch.manual_seed(cfg.seed)
    model = RAFTStereo(mcfg, fu).to(dev)
    start = 0
    learn = model.update_block_parameters() if cfg.trainable == "update" else list(model.parameters())
    if cfg.trainable == "update":
        keep = {id(p) for p in learn}
        for p in model.parameters():
            p.requires_grad_(id(p) in keep)
    opt = torch.optim.AdamW(learn, lr=cfg.lr, weight_decay=cfg.weight_decay, eps=1e-8)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.steps + 100, pct_start=0.01, cycle_momentum=False, anneal_strategy="linear"
    )
    last = out / "last.pt"
    if last.exists():
        m, state = load_checkpoint(last)
        if int(state["step"]) > cfg.steps:
            raise InvalidValueError(
                f"steps: {str(last)!r} already holds {int(state['step'])} steps, more than the {cfg.steps} asked; "
                "give --steps of at least that, or another --out"
            )
        model.load_state_dict(m.state_dict())
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start = int(state["step"])
    elif init:
        # Weights of this network, or of one that differs only in scale (compact -> compact4).
        model.load_state_dict(adapt_state(read_checkpoint(init)["model"], model))
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model)
    # Crops fit the smallest video, so that every batch stacks (videos of several sizes may mix).
    hmin = min(v.calib.height for v in videos)
    wmin = min(v.calib.width for v in videos)
    crop = (min(cfg.crop[0], hmin), min(cfg.crop[1], wmin))
    logp = out / "log.jsonl"
    if rank == 0 and logp.is_file():
        # A run killed after its last checkpoint logged steps that the resumed run trains again: the
        # log keeps the lines up to the checkpoint's step, so that each step is logged once.
        kept = []
        for ln in logp.read_text().splitlines():
            try:
                if ln.strip() and int(json.loads(ln)["step"]) <= start:
                    kept.append(ln)
            except (ValueError, KeyError, TypeError):  # a line torn by the kill
                continue
        logp.write_text("".join(ln + "\n" for ln in kept))
    log = open(logp, "a")
    bar = None
    if progress and rank == 0:
        try:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, initial=start, desc=f"train {mcfg.name} ({cfg.stage})", unit="step")
        except ImportError:
            pass
    metrics: Dict = {}
    model.train()
    if cfg.trainable == "update":  # frozen layers keep their batch-norm statistics
        for name, mod in model.named_children():
            if name not in RAFTStereo.UPDATE_BLOCK:
                mod.eval()
    t0 = time.time()
    for step in range(start, cfg.steps):
        # One sample stream per (seed, rank, step): a run resumed from last.pt draws what the
        # uninterrupted run would have drawn, so the two end with the same weights.
        rng = np.random.default_rng([cfg.seed, rank, step])
        batch = sample_batch(videos, rng, cfg.batch, camera, crop, mcfg.max_disp_px, dual, dev, cfg)
        preds = net(
            batch["left1"],
            batch["right1"],
            batch.get("left2"),
            batch.get("right2"),
            batch.get("flow_left"),
            batch.get("flow_right"),
            batch.get("ratio"),
            iters=cfg.iters,
        )
        loss, metrics = sequence_loss(preds, batch["disparity"], batch["valid"], cfg.gamma)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(learn, 1.0)
        opt.step()
        sched.step()
        metrics.update(
            step=step + 1, lr=sched.get_last_lr()[0], s_per_step=round((time.time() - t0) / (step + 1 - start), 3)
        )
        if rank == 0:
            log.write(json.dumps(metrics) + "\n")
            log.flush()
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{metrics['loss']:.2f}", epe=f"{metrics['epe']:.2f}")
            if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.steps:
                save_checkpoint(last, model, step + 1, cfg, opt, sched)
    if bar is not None:
        bar.close()
    log.close()
    replicas = None
    if world > 1:
        # Data-parallel replicas must end with equal parameters: each rank's checksum, compared on
        # every rank. (The batch-norm statistics are each rank's own after the last step, as DDP
        # leaves them; the saved weights carry rank 0's.)
        replicas = [None] * world
        torch.distributed.all_gather_object(replicas, weights_checksum(model, buffers=False))
        if len(set(replicas)) != 1:
            torch.distributed.destroy_process_group()
            raise RuntimeError(f"train: the {world} ranks' parameters differ after training: checksums {replicas}")
    if rank == 0:
        save_checkpoint(out / "final.pt", model, cfg.steps, cfg, replicas=replicas)
    if world > 1:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return metrics
