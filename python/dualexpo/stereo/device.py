"""Where the stereo network runs: the torch device and the precision, checked against this machine."""

from __future__ import annotations

import torch

from ..errors import InvalidValueError

__all__ = ["PRECISIONS", "resolve_device", "native_bf16", "resolve_precision"]

PRECISIONS = ("float32", "bfloat16", "auto")


def resolve_device(device) -> torch.device:
    """``device`` as a torch device this machine has (cpu, cuda, cuda:1 ...), else a named error."""
    try:
        dev = torch.device(device or "cpu")
    except (RuntimeError, TypeError, ValueError):
        raise InvalidValueError(f"device: expected a torch device such as 'cpu' or 'cuda', got {device!r}") from None
    try:
        torch.zeros(1, device=dev)
    except (RuntimeError, AssertionError, ValueError) as e:  # no such device here (no CUDA, index past the count)
        raise InvalidValueError(f"device: {device!r} is not available here ({str(e).splitlines()[0][:100]})") from None
    return dev


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` multiplies bfloat16 in hardware (AMX tiles on a CPU; bf16 support on CUDA)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    if device.type == "cpu":
        probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
        return bool(probe is not None and probe())
    return False


def resolve_precision(precision: str, device: torch.device) -> str:
    if precision not in PRECISIONS:
        raise InvalidValueError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
    if precision == "auto":
        return "bfloat16" if native_bf16(device) else "float32"
    return precision
