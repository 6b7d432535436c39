"""RAFT-Stereo's correlation on the disparity band, with a Rust implementation for CPU tensors and a
plain torch one (the reference, and what CUDA tensors use).

For left/right features F_l, F_r (B, C, H, W) at 1/k resolution and disparities d in [0, D):

    C_0(x, y, d) = <F_l(x, y), F_r(x - d, y)> / sqrt(C)      (0 where x - d < 0)
    C_l(x, y, d) = (C_{l-1}(x, y, 2d) + C_{l-1}(x, y, 2d + 1)) / 2     (levels 1 .. L-1)

and the lookup at the current disparity delta (level-0 px) samples each level at
delta / 2^l + r - j, j = 0..2r (RAFT-Stereo's order: increasing target column), linearly (zero
outside), giving L (2r + 1) channels. This is
RAFT-Stereo's CorrBlock1D restricted to the band a stereo rig can see (D = max disparity / k), with
the pyramid pooled along disparity instead of along the target column (the two agree at level 0).
All three steps have backward passes, so the encoders train through them.
"""

from __future__ import annotations

import math
from typing import List

import torch
import torch.nn.functional as F

from .. import _native

__all__ = ["corr_pyramid", "CorrPyramid", "CorrBlock1D", "volume_torch", "pool_torch", "lookup_torch"]


# ---------------------------------------------------------------------------------------------
# Plain torch (reference; CUDA)


def volume_torch(f1: torch.Tensor, f2: torch.Tensor, max_disp: int) -> torch.Tensor:
    """(B, C, H, W) x 2 -> (B, H, W, D)."""
    b, c, h, w = f1.shape
    out = f1.new_zeros(b, h, w, max_disp)
    scale = 1.0 / math.sqrt(c)
    for d in range(min(max_disp, w)):
        out[:, :, d:, d] = (f1[..., d:] * f2[..., : w - d]).sum(1) * scale
    return out


def pool_torch(vol: torch.Tensor) -> torch.Tensor:
    d2 = vol.shape[-1] // 2
    return 0.5 * (vol[..., 0 : 2 * d2 : 2] + vol[..., 1 : 2 * d2 : 2])


def lookup_torch(vols: List[torch.Tensor], disp: torch.Tensor, radius: int) -> torch.Tensor:
    """Levels (B, H, W, D_l), disparity (B, H, W) -> (B, L (2r + 1), H, W)."""
    # RAFT-Stereo's tap order: increasing target column x - d, i.e. decreasing disparity.
    taps = torch.arange(radius, -radius - 1, -1, device=disp.device, dtype=disp.dtype)
    outs = []
    for l, v in enumerate(vols):
        x = disp.detach().unsqueeze(-1) / 2**l + taps  # (B, H, W, T)
        x0 = torch.floor(x)
        t = (x - x0).to(v.dtype)
        i0 = x0.long()
        dl = v.shape[-1]

        def at(i):
            ok = (i >= 0) & (i < dl)
            return torch.gather(v, -1, i.clamp(0, dl - 1)) * ok

        s = at(i0) * (1 - t) + at(i0 + 1) * t
        outs.append(s.permute(0, 3, 1, 2))
    return torch.cat(outs, dim=1)


# ---------------------------------------------------------------------------------------------
# Rust (CPU tensors), as autograd Functions


def _np(t: torch.Tensor):
    return t.detach().contiguous().numpy()


def _channels_last(t: torch.Tensor) -> bool:
    return t.is_contiguous(memory_format=torch.channels_last) and not t.is_contiguous()


class _Volume(torch.autograd.Function):
    """f1, f2 (B, C, H, W): contiguous ones go to Rust as they are (it gathers each row's channels
    itself), channels-last ones as their (B, H, W, C) view; neither is copied."""

    @staticmethod
    def forward(ctx, f1, f2, max_disp):
        ctx.save_for_backward(f1, f2)
        ctx.max_disp = max_disp
        ctx.last = _channels_last(f1) and _channels_last(f2)
        a, b = (f1.permute(0, 2, 3, 1), f2.permute(0, 2, 3, 1)) if ctx.last else (f1, f2)
        return torch.from_numpy(_native.corr_volume(_np(a), _np(b), max_disp, channels_first=not ctx.last))

    @staticmethod
    def backward(ctx, g):
        f1, f2 = ctx.saved_tensors
        a, b = (f1.permute(0, 2, 3, 1), f2.permute(0, 2, 3, 1)) if ctx.last else (f1, f2)
        g1, g2 = _native.corr_volume_backward(_np(a), _np(b), _np(g), ctx.max_disp, channels_first=not ctx.last)
        g1, g2 = torch.from_numpy(g1), torch.from_numpy(g2)
        if ctx.last:
            g1, g2 = g1.permute(0, 3, 1, 2), g2.permute(0, 3, 1, 2)
        return g1, g2, None


class _Pool(torch.autograd.Function):
    @staticmethod
    def forward(ctx, vol):
        ctx.d = vol.shape[-1]
        return torch.from_numpy(_native.corr_pool(_np(vol)))

    @staticmethod
    def backward(ctx, g):
        return torch.from_numpy(_native.corr_pool_backward(_np(g), ctx.d))


class _Lookup(torch.autograd.Function):
    """The lookup, computed channels-last ((B, H, W, C) in Rust, each pixel's taps contiguous) and
    returned as its (B, C, H, W) view: a channels-last tensor, which the convolutions take as it is."""

    @staticmethod
    def forward(ctx, disp, radius, *vols):
        ctx.save_for_backward(disp)
        ctx.radius, ctx.disps = radius, [v.shape[-1] for v in vols]
        out = _native.corr_lookup([_np(v) for v in vols], _np(disp.to(vols[0].dtype)), radius, channels_last=True)
        return torch.from_numpy(out).permute(0, 3, 1, 2)

    @staticmethod
    def backward(ctx, g):
        (disp,) = ctx.saved_tensors
        grads = _native.corr_lookup_backward(
            _np(g.permute(0, 2, 3, 1)), _np(disp.to(g.dtype)), ctx.disps, ctx.radius, channels_last=True
        )
        return (None, None, *[torch.from_numpy(x) for x in grads])


# The largest band volume a CorrPyramid builds (values; float32: 8 GiB): beyond it a bad max_disp is a
# named error, not a MemoryError from deep inside the allocation.
MAX_VOLUME_CELLS = 1 << 31


class CorrPyramid:
    """The band volume of two feature maps (B, C, H, W) and its pyramid; call with the current
    disparity (B, 1, H, W) or (B, H, W) in level-0 px for the (B, levels (2r + 1), H, W) lookup.
    ``impl``: "rust" (CPU tensors), "torch", or "auto" (Rust on CPU, torch elsewhere)."""

    def __init__(
        self,
        fmap1: torch.Tensor,
        fmap2: torch.Tensor,
        max_disp: int,
        num_levels: int = 4,
        radius: int = 4,
        impl: str = "auto",
    ) -> None:
        from ..errors import InvalidValueError, ShapeError

        if fmap1.shape != fmap2.shape or fmap1.ndim != 4:
            raise ShapeError(
                f"fmap1, fmap2: expected two (B, C, H, W) tensors of one shape, got {tuple(fmap1.shape)} "
                f"and {tuple(fmap2.shape)}"
            )
        if max_disp < 2 ** (num_levels - 1) or num_levels < 1 or radius < 0:
            raise InvalidValueError(
                f"max_disp, num_levels, radius: expected max_disp >= 2^(levels-1), levels >= 1, "
                f"radius >= 0, got {max_disp}, {num_levels}, {radius}"
            )
        b, _, h, w = fmap1.shape
        cells = int(b) * int(h) * int(w) * int(max_disp)
        if cells > MAX_VOLUME_CELLS:
            raise InvalidValueError(
                f"max_disp: the band volume B x H x W x max_disp = {b} x {h} x {w} x {max_disp} holds {cells} values "
                f"({cells * 4 / 2**30:.1f} GiB), above {MAX_VOLUME_CELLS}; a band wider than the feature map "
                f"({w} columns) finds nothing more"
            )
        if impl == "auto":
            impl = "rust" if fmap1.device.type == "cpu" and fmap1.dtype in (torch.float32, torch.float64) else "torch"
        if impl not in ("rust", "torch"):
            raise InvalidValueError(f"impl: expected 'auto', 'rust' or 'torch', got {impl!r}")
        self.impl, self.radius = impl, radius
        if impl == "rust":
            v = _Volume.apply(fmap1, fmap2, max_disp)
            self.levels = [v]
            for _ in range(num_levels - 1):
                self.levels.append(_Pool.apply(self.levels[-1]))
        else:
            v = volume_torch(fmap1, fmap2, max_disp)
            self.levels = [v]
            for _ in range(num_levels - 1):
                self.levels.append(pool_torch(self.levels[-1]))

    def __call__(self, disp: torch.Tensor) -> torch.Tensor:
        if disp.ndim == 4:
            disp = disp[:, 0]
        if self.impl == "rust":
            return _Lookup.apply(disp.detach(), self.radius, *self.levels)
        return lookup_torch(self.levels, disp, self.radius)


def corr_pyramid(fmap1, fmap2, max_disp, num_levels=4, radius=4, impl="auto") -> CorrPyramid:
    return CorrPyramid(fmap1, fmap2, max_disp, num_levels, radius, impl)


class CorrBlock1D:
    """RAFT-Stereo's CorrBlock1D, written here from its description: the full W x W volume per row
    (a batched matrix product), a pyramid pooled along the target column, bilinear lookup at
    x - disparity. The benchmark's reference; at level 0 it equals the band lookup."""

    def __init__(self, fmap1: torch.Tensor, fmap2: torch.Tensor, num_levels: int = 4, radius: int = 4) -> None:
        b, c, h, w = fmap1.shape
        corr = torch.einsum("bchw,bchv->bhwv", fmap1, fmap2) / math.sqrt(c)
        corr = corr.reshape(b * h * w, 1, 1, w)
        self.pyramid = [corr]
        for _ in range(num_levels - 1):
            corr = F.avg_pool2d(corr, [1, 2], stride=[1, 2])
            self.pyramid.append(corr)
        self.radius, self.shape = radius, (b, h, w)

    def __call__(self, disp: torch.Tensor) -> torch.Tensor:
        b, h, w = self.shape
        if disp.ndim == 4:
            disp = disp[:, 0]
        x = torch.arange(w, device=disp.device, dtype=disp.dtype).view(1, 1, w) - disp.detach()
        x = x.reshape(b * h * w, 1, 1, 1)
        dx = torch.arange(-self.radius, self.radius + 1, device=disp.device, dtype=disp.dtype).view(1, 1, -1, 1)
        outs = []
        for l, c in enumerate(self.pyramid):
            xs = x / 2**l + dx  # (N, 1, taps, 1)
            wl = c.shape[-1]
            gx = 2 * xs / max(wl - 1, 1) - 1
            grid = torch.cat([gx, torch.zeros_like(gx)], dim=-1).view(b * h * w, 1, -1, 2)
            s = F.grid_sample(c, grid.to(c.dtype), align_corners=True, padding_mode="zeros")
            outs.append(s.view(b, h, w, -1))
        return torch.cat(outs, dim=-1).permute(0, 3, 1, 2).contiguous()
