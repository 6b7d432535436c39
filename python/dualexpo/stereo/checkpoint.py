"""What every checkpoint of dualexpo carries to prove it is whole: a SHA-256 over its tensors."""

from __future__ import annotations

import hashlib
from typing import Dict

import torch

__all__ = ["tensors_checksum"]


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
