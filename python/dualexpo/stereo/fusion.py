"""Motion-aware dual-exposure feature fusion (paper Sec. 5, Eq. 10-11).

* ``weight_map``: the trapezoidal intensity weight W(I) = I/a for I < a, 1 for a <= I <= b,
  1 - (I - b)/(1 - b) for I > b (a = 0.02, b = 0.98): clipped pixels carry no weight.
* ``flow_between``: optical flow from frame 1 to frame 2 of one camera, robust to the exposure
  difference: OpenCV's DIS on exposure-normalised images (frame 2 divided by the exposure ratio in
  the linear domain, then both gamma-encoded to 8 bits). With ``check``, pixels whose forward flow
  the backward flow does not bring back (occluded next frame, leaving the view, or mismatched) are
  NaN: "no match in frame 2" (an addition to the paper, which warps every pixel; ``flow_validity``
  turns the NaNs into the zero weight the fusion gives frame 2 there). With ``upsample`` (see
  ``flow_upsampling``), DIS runs on the images enlarged by an integer factor: its patches (8 px,
  medium's finest scale at half the resolution) are coarse on small images.
* ``warp``: frame-2 maps (features, weights) resampled at x + flow(x), bilinear, with a validity mask
  for samples that leave the image.
* ``fuse``: F = (W1 F1 + W2->1 F2->1) / (W1 + W2->1 + eps), per feature scale.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import InvalidValueError

__all__ = [
    "weight_map",
    "flow_between",
    "flow_upsampling",
    "flow_validity",
    "check_preset",
    "check_min_width",
    "warp",
    "fuse",
    "resize_flow",
    "check_flow_confidence",
    "deformation_confidence",
    "view_flows",
    "check_flows",
]

DIS_PRESETS = {0: "ultrafast", 1: "fast", 2: "medium"}


def check_preset(preset) -> int:
    """``preset`` if it is an OpenCV DIS preset (0, 1, 2), else a named error."""
    if isinstance(preset, bool) or preset not in DIS_PRESETS:
        raise InvalidValueError(
            f"flow_preset: expected an OpenCV DIS preset 0 (ultrafast), 1 (fast) or 2 (medium), got {preset!r}"
        )
    return int(preset)


# The largest factor DIS's images are enlarged by (tiny images stay small: larger factors gave DIS
# nothing more on the validation split).
MAX_UPSAMPLE = 4


def check_min_width(min_width) -> int:
    """``min_width`` (``flow_min_width``) as an int if it is a width in px >= 0, else a named error."""
    if isinstance(min_width, bool) or not isinstance(min_width, (int, np.integer)) or min_width < 0:
        raise InvalidValueError(
            f"flow_min_width: expected a width in px >= 0 (0: DIS at the input's size), got {min_width!r}"
        )
    return int(min_width)


def check_flow_confidence(tau) -> float:
    """``tau`` (``flow_confidence``, px of flow per px) as a float if it is >= 0 and finite, else a named error."""
    if isinstance(tau, bool) or not isinstance(tau, (int, float, np.integer, np.floating)) or not 0 <= tau < np.inf:
        raise InvalidValueError(f"flow_confidence: expected a tau >= 0 in px of flow per px (0: off), got {tau!r}")
    return float(tau)


def flow_upsampling(width: int, min_width: int) -> int:
    """The integer factor that brings an image ``width`` px wide to at least ``min_width`` px (1 where
    it is already as wide, or ``min_width`` is 0), at most ``MAX_UPSAMPLE``."""
    min_width = check_min_width(min_width)
    return min(MAX_UPSAMPLE, max(1, -(-min_width // int(width)))) if min_width else 1


def weight_map(img: torch.Tensor, a: Optional[float] = None, b: Optional[float] = None) -> torch.Tensor:
    """W(I) for intensities in [0, 1]: (B, 1, H, W) from (B, 3, H, W) (the mean over channels) or
    (B, 1, H, W); ``a``, ``b``: the thresholds (default: the paper's, ``_native.PAPER``). The torch form
    (gradients, any device) of the core's ``sgm_weight_map``; tests/test_sgm.py keeps them equal."""
    from .. import _native

    a = _native.PAPER["weight_alpha"] if a is None else a
    b = _native.PAPER["weight_beta"] if b is None else b
    i = img.mean(dim=1, keepdim=True) if img.shape[1] > 1 else img
    return torch.where(i < a, i / a, torch.where(i > b, 1.0 - (i - b) / (1.0 - b), torch.ones_like(i))).clamp(0.0, 1.0)


def flow_between(
    img1: np.ndarray,
    img2: np.ndarray,
    ev1: float = 0.0,
    ev2: float = 0.0,
    preset: int = 1,
    check: bool = False,
    tol_px: float = 1.0,
    tol_rel: float = 0.1,
    upsample: int = 1,
) -> np.ndarray:
    """Flow (H, W, 2) float32 from ``img1`` to ``img2`` (8-bit linear captures at ``ev1``, ``ev2``):
    img1(x) ~ img2(x + flow(x)). DIS (OpenCV, ``preset`` 0/1/2 = ultrafast/fast/medium) on
    exposure-normalised, gamma-encoded gray images, enlarged ``upsample`` times (bicubic; the flow is
    shrunk back by area averaging and divided by the factor). ``check``: the forward-backward
    consistency test at the input's size; where |flow(x) + back(x + flow(x))| > tol_px + tol_rel
    |flow(x)|, or x + flow(x) leaves the image, the flow is NaN (no match)."""
    import cv2

    if isinstance(upsample, bool) or not isinstance(upsample, (int, np.integer)) or not 1 <= upsample <= MAX_UPSAMPLE:
        raise InvalidValueError(f"upsample: expected an integer factor 1..{MAX_UPSAMPLE}, got {upsample!r}")
    k = int(upsample)
    dis = cv2.DISOpticalFlow_create(check_preset(preset))
    a, b = _encode(img1, 1.0), _encode(img2, 2.0 ** (ev2 - ev1))  # frame 2 into frame 1's exposure
    h, w = a.shape[:2]
    if k > 1:  # enlarged once, for the forward and the backward flow alike
        a, b = (cv2.resize(x, (w * k, h * k), interpolation=cv2.INTER_CUBIC) for x in (a, b))

    def calc(x, y):
        f = dis.calc(x, y, None)
        return (f if k == 1 else cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) / float(k)).astype(np.float32)

    fw = calc(a, b)
    if not check:
        return fw
    bw = calc(b, a)
    xs, ys = _grid(h, w)
    fx, fy = cv2.split(fw)
    px, py = xs + fx, ys + fy
    bx, by = cv2.split(cv2.remap(bw, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    err = cv2.magnitude(fx + bx, fy + by)
    bad = (err > tol_px + tol_rel * cv2.magnitude(fx, fy)) | (px < 0) | (px > w - 1) | (py < 0) | (py > h - 1)
    fw[bad] = np.nan
    return fw


def view_flows(left1, right1, left2, right2, ratio: float, preset: int, check: bool, upsample: int):
    """(flow_left, flow_right): ``flow_between`` of each view frame 1 -> frame 2 (8-bit linear
    captures, frame 2 at ``ratio`` = e2 / e1 times frame 1's exposure)."""
    de = math.log2(max(ratio, 1e-6))
    return tuple(
        flow_between(x, y, 0.0, de, preset, check, upsample=upsample) for x, y in ((left1, left2), (right1, right2))
    )


def check_flows(flows, shape) -> Tuple[np.ndarray, np.ndarray]:
    """Given ``flows`` checked against an image of ``shape`` (H, W[, C]): (flow_left, flow_right)
    float32 (H, W, 2), NaN allowed (no match), no infinities; anything else a named error."""
    from ..errors import ShapeError

    if not isinstance(flows, (tuple, list)) or len(flows) != 2:
        raise InvalidValueError("flows: expected (flow_left, flow_right)")
    want = (*shape[:2], 2)
    out = []
    for name, f in zip(("flows[0]", "flows[1]"), flows):
        f = np.asarray(f)
        if f.shape != want:
            raise ShapeError(f"{name}: expected (H, W, 2) = {want}, got {f.shape}")
        if not np.issubdtype(f.dtype, np.floating) or np.isinf(f).any():
            raise InvalidValueError(f"{name}: expected finite float flows (NaN = no match)")
        out.append(f.astype(np.float32, copy=False))
    return tuple(out)


@lru_cache(maxsize=8)
def _grid(h: int, w: int) -> Tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (x, y), each (h, w) float32 (read-only: shared between calls)."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    xs.setflags(write=False)
    ys.setflags(write=False)
    return xs, ys


def _encode(img: np.ndarray, ratio: float) -> np.ndarray:
    """8-bit gamma-encoded gray of a linear 8-bit capture divided by ``ratio``: 255 clip(g / 255 /
    ratio)^(1/2.2) for the channel mean g, by a table over the channel sums (0..765 for RGB)."""
    img = np.asarray(img)
    n = img.shape[2] if img.ndim == 3 else 1
    levels = np.arange(255 * n + 1, dtype=np.float32) / np.float32(n)
    lut = (255.0 * np.clip(levels / 255.0 / ratio, 0.0, 1.0) ** (1 / 2.2)).astype(np.uint8)
    idx = img[..., 0].astype(np.uint16) if img.ndim == 3 else img.astype(np.uint16)
    for c in range(1, n):
        idx += img[..., c]
    return lut[idx]


def flow_validity(flow: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """(flow with NaN -> 0, valid (B, 1, H, W) float: 1 where the flow is a match, 0 where NaN)."""
    ok = torch.isfinite(flow).all(dim=1, keepdim=True)
    return torch.where(ok, flow, torch.zeros_like(flow)), ok.to(flow.dtype)


def deformation_confidence(flow: torch.Tensor, tau: float) -> torch.Tensor:
    """exp(-(|dfx/dx| + |dfx/dy| + |dfy/dx| + |dfy/dy|) / tau) (B, 1, H, W) of a flow frame 1 ->
    frame 2 (B, 2, H, W) px: central differences on frame 1's grid (the border rows and columns: 0),
    no-match pixels (NaN) counted as flow 0. Frame 2's weight is multiplied by it where
    ``flow_confidence`` (tau > 0) is on: a stretched or folded flow is a doubtful warp."""
    # Non-finite flows read as 0 with where(isfinite) and the zero borders made by padding: plain
    # operators that every engine of the exported graph evaluates alike (OpenVINO 2026.5 computes
    # nan_to_num's export wrong, and the API refuses infinite flows, so the values are nan_to_num's).
    f = flow.float()
    f = torch.where(torch.isfinite(f), f, torch.zeros_like(f))
    h, w = f.shape[-2:]
    gx = F.pad(0.5 * (f[..., :, 2:] - f[..., :, :-2]), (1, 1, 0, 0))[..., :h, :w]
    gy = F.pad(0.5 * (f[..., 2:, :] - f[..., :-2, :]), (0, 0, 1, 1))[..., :h, :w]
    return torch.exp(-(gx.abs() + gy.abs()).sum(dim=1, keepdim=True) / tau)


def resize_flow(flow: torch.Tensor, size: Tuple[int, int]) -> torch.Tensor:
    """(B, 2, H, W) flow in px to another resolution (values scaled with it)."""
    h, w = flow.shape[-2:]
    out = F.interpolate(flow, size=size, mode="bilinear", align_corners=False)
    return out * torch.tensor([size[1] / w, size[0] / h], dtype=flow.dtype, device=flow.device).view(1, 2, 1, 1)


def warp(x: torch.Tensor, flow: torch.Tensor, mode: str = "bilinear") -> Tuple[torch.Tensor, torch.Tensor]:
    """x (B, C, H, W) sampled at p + flow(p) (flow (B, 2, H, W) px): (warped, valid (B, 1, H, W));
    ``mode``: grid_sample's interpolation (the model's is bilinear; bicubic can overshoot the input's range).
    A zero flow gives x itself: grid_sample's identity is off by ~1e-5 (float32 grid coordinates),
    which the GRU amplifies, and a frame already on frame 1's grid (``warp="images"``, or no motion
    compensation) needs no resampling."""
    b, _, h, w = x.shape
    if not bool(torch.any(flow)):
        return x, x.new_ones(b, 1, h, w)
    ys, xs = torch.meshgrid(
        torch.arange(h, device=x.device, dtype=x.dtype), torch.arange(w, device=x.device, dtype=x.dtype), indexing="ij"
    )
    px = xs + flow[:, 0]
    py = ys + flow[:, 1]
    grid = torch.stack([2 * px / max(w - 1, 1) - 1, 2 * py / max(h - 1, 1) - 1], dim=-1)
    out = F.grid_sample(x, grid, mode=mode, padding_mode="zeros", align_corners=True)
    valid = ((px >= 0) & (px <= w - 1) & (py >= 0) & (py <= h - 1)).unsqueeze(1).to(x.dtype)
    return out, valid


def fuse(
    f1: torch.Tensor, f2_warped: torch.Tensor, w1: torch.Tensor, w2_warped: torch.Tensor, eps: float = 1e-6
) -> torch.Tensor:
    """Eq. 11: (W1 F1 + W2->1 F2->1) / (W1 + W2->1 + eps)."""
    return (w1 * f1 + w2_warped * f2_warped) / (w1 + w2_warped + eps)
