"""Checkpoints of the stereo network: writing, reading (refusing damaged or foreign files), building the
model from one, adapting weights of another scale; and the checksums a checkpoint carries to prove it
is whole (``tensors_checksum``) or that replicas agree (``weights_checksum``)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Dict, Optional, Tuple

import torch

from ..errors import InvalidValueError
from .config import FusionConfig, StereoConfig, resolve_fusion
from .model import RAFTStereo

__all__ = [
    "tensors_checksum",
    "weights_checksum",
    "save_checkpoint",
    "read_checkpoint",
    "load_checkpoint",
    "model_from_state",
    "adapt_state",
]


def tensors_checksum(state: Dict[str, torch.Tensor]) -> str:
    """SHA-256 over a state dict's names, shapes, dtypes and bytes, in name order (entries that are
    not tensors are left out)."""
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k]
        if not torch.is_tensor(t):
            continue
        t = t.detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str((tuple(t.shape), str(t.dtype))).encode())
        raw = t.view(torch.int16) if t.dtype == torch.bfloat16 else t
        h.update(raw.numpy().tobytes())
    return h.hexdigest()


def save_checkpoint(
    path: "str | Path", model: RAFTStereo, step: int, train_cfg, opt=None, sched=None, replicas=None
) -> None:
    """``replicas``: the data-parallel ranks' ``weights_checksum(buffers=False)`` at the end of
    training (recorded in the final weights; all equal)."""
    from ..data.io import atomic_path

    weights = model.state_dict()
    state = {
        "model": weights,
        "checksum": tensors_checksum(weights),
        "config": model.cfg.as_dict(),
        "fusion": model.fcfg.as_dict(),
        "train": train_cfg.as_dict(),
        "step": step,
    }
    if opt is not None:
        state["optimizer"] = opt.state_dict()
    if sched is not None:
        state["scheduler"] = sched.state_dict()
    if replicas is not None:
        state["replicas"] = list(replicas)
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def read_checkpoint(path: "str | Path", map_location="cpu") -> Dict:
    """A checkpoint's dict (weights_only: no code in the file runs); a clear error if it is not a
    dualexpo checkpoint."""
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except FileNotFoundError:
        raise InvalidValueError(f"checkpoint: no file {str(path)!r}") from None
    except Exception as e:  # tampered or not a torch file: weights_only refuses to run code
        raise InvalidValueError(f"checkpoint: {str(path)!r} is not a loadable weights-only checkpoint ({e})") from None
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise InvalidValueError(f"checkpoint: {str(path)!r} has no model and config")
    # A checkpoint that carries its tensors' checksum is checked against it: a file with flipped bytes
    # can still load, and then gives wrong disparities. One without a checksum loads unchecked.
    want = state.get("checksum")
    if want is not None and tensors_checksum(state["model"]) != want:
        raise InvalidValueError(
            f"checkpoint: {str(path)!r} is damaged (its tensors' SHA-256 differs from the one it carries)"
        )
    bad = [
        k
        for k, v in state["model"].items()
        if torch.is_tensor(v) and v.is_floating_point() and not torch.isfinite(v).all()
    ]
    if bad:
        raise InvalidValueError(
            f"checkpoint: {str(path)!r} holds non-finite weights in {len(bad)} tensors ({', '.join(bad[:3])}"
            f"{', ...' if len(bad) > 3 else ''})"
        )
    return state


def load_checkpoint(
    path: "str | Path", expect: Optional[StereoConfig] = None, map_location="cpu", fusion: Optional[FusionConfig] = None
) -> Tuple[RAFTStereo, Dict]:
    """A model from a checkpoint; a clear error if it belongs to another configuration than
    ``expect`` (None: any). It fuses as ``fusion`` says, else as the checkpoint records (its ablation
    switches included: a training checkpoint of the single stage runs with fusion "none")."""
    state = read_checkpoint(path, map_location)
    return model_from_state(state, path, expect, fusion), state


def model_from_state(
    state: Dict, path: "str | Path", expect: Optional[StereoConfig] = None, fusion: Optional[FusionConfig] = None
) -> RAFTStereo:
    """``load_checkpoint``'s model from a checkpoint dict read from ``path``."""
    try:
        cfg = StereoConfig.from_dict(state["config"])
    except (KeyError, TypeError, ValueError) as e:
        raise InvalidValueError(
            f"checkpoint: {str(path)!r} has a config entry that is not a StereoConfig ({e!r})"
        ) from None
    if expect is not None and cfg.as_dict() != expect.as_dict():
        raise InvalidValueError(
            f"checkpoint: {str(path)!r} is for config {cfg.name!r} with other layers, not {expect.name!r}"
        )
    if fusion is None:
        where = state["fusion"] if isinstance(state.get("fusion"), dict) else state["config"]
        ablations = {k: where[k] for k in FusionConfig.ABLATIONS if k in where}
        fusion = resolve_fusion(FusionConfig.from_checkpoint(state), **ablations)
    model = RAFTStereo(cfg, fusion)
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as e:
        raise InvalidValueError(f"checkpoint: {str(path)!r} does not fit the {model.cfg.name!r} network: {e}") from None
    return model


def adapt_state(state: Dict[str, torch.Tensor], model: RAFTStereo) -> Dict[str, torch.Tensor]:
    """Weights of another scale for ``model``: every tensor whose shape fits is taken as it is; the
    convex-upsampling mask of a 2^n-times finer factor f is taken at every 2^n-th sub-pixel (the
    mask is (9, f, f) per pixel), so that a 1/4 network starts from a 1/8 one's weights. A tensor
    that fits neither way is a named error."""
    own = model.state_dict()
    out = {}
    f = model.cfg.factor
    for k, v in own.items():
        w = state.get(k)
        if w is None:
            raise InvalidValueError(f"init: the weights have no {k!r} for the {model.cfg.name!r} network")
        if w.shape == v.shape:
            out[k] = w
        elif k.startswith("mask_head.2.") and w.shape[0] % 9 == 0 and w.shape[1:] == v.shape[1:]:
            g = int(round(math.sqrt(w.shape[0] // 9)))
            if g % f or g * g * 9 != w.shape[0]:
                raise InvalidValueError(f"init: {k!r} of shape {tuple(w.shape)} does not reduce to factor {f}")
            step = g // f
            out[k] = w.view(9, g, g, *w.shape[1:])[:, ::step, ::step].reshape(v.shape).clone()
        else:
            raise InvalidValueError(
                f"init: {k!r} is {tuple(w.shape)} in the weights, {tuple(v.shape)} in the {model.cfg.name!r} network"
            )
    return out


def weights_checksum(model: torch.nn.Module, buffers: bool = True) -> str:
    """SHA-256 of a model's parameters (and buffers: the batch-norm statistics), bit for bit (names,
    dtypes, shapes, values)."""
    import hashlib

    h = hashlib.sha256()
    tensors = model.state_dict() if buffers else dict(model.named_parameters())
    for name, t in sorted(tensors.items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()
