"""A learned refinement on top of dual-exposure SGM (issue 35's lighter alternative): a small edge-aware
residual network at full resolution, in the manner of StereoNet's refinement (Khamis et al. 2018) and
HITNet's (Tankovich et al. 2021), that corrects what the matcher gets wrong.

In: the exposures' fused left image (``SGMResult.parts["image"]``: sum_i W_i I_i / sum_i W_i in frame 1's
exposure), SGM's disparity (holes filled), its validity and confidence, and the fused census cost around
the estimate (``cost_cue``: the matcher's own cost sum_i W_i H_i / sum_i W_i at round(d) - r .. round(d) + r,
recomputed from the codes, so the network sees how distinct SGM's minimum is and where it leans). Out: a
correction, added to SGM's disparity. The last layer starts at zero: an untrained network returns SGM's
disparity exactly.

``RefinedSGM`` runs both: ``RefinedSGM.from_pretrained()`` (weights in the package, when they ship) or
``RefinedSGM(net, sgm)``; called like ``DualExposureSGM``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import InvalidValueError, WeightsError
from .checkpoint import tensors_checksum
from .sgm import DualExposureSGM, SGMConfig, SGMResult

__all__ = ["RefineConfig", "RefineNet", "RefinedSGM", "cost_cue", "refine_inputs", "WEIGHTS_FILE"]

# The refinement's weights as the package ships them (absent until a trained network beats SGM alone
# on the real test scenes: docs/models/refine.md).
WEIGHTS_FILE = Path(__file__).parent / "weights" / "refine.pt"


def _opt(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RefineConfig:
    """The network's layers."""

    width: int = _opt(16, "channels of every layer")
    # One residual block (two 3x3 convolutions) per dilation, at half resolution: StereoNet's
    # (1, 2, 4, 8, 1, 1), which reach ~140 px of the full image: across the widest occlusions of the
    # real scenes' disparities.
    dilations: Tuple[int, ...] = _opt((1, 2, 4, 8, 1, 1), "dilation of each residual block (half resolution)")
    cue_radius: int = _opt(2, "the cost cue's disparities either side of SGM's estimate")
    disp_scale: float = _opt(64.0, "disparities are fed as d / disp_scale")
    # "relative": the network sees d minus its image mean, so that what it learns cannot depend on the
    # range of the training worlds' disparities (the rendered worlds' are mostly far; real scenes' near);
    # "absolute": d itself.
    disparity: str = _opt("relative", "what the network sees of SGM's disparity: relative or absolute")

    def __post_init__(self) -> None:
        if not isinstance(self.width, int) or not 1 <= self.width <= 256:
            raise InvalidValueError(f"width: expected channels 1..256, got {self.width!r}")
        if not self.dilations or any(not isinstance(d, int) or d < 1 for d in self.dilations):
            raise InvalidValueError(f"dilations: expected positive integers, got {self.dilations!r}")
        if not isinstance(self.cue_radius, int) or not 0 <= self.cue_radius <= 8:
            raise InvalidValueError(f"cue_radius: expected 0..8, got {self.cue_radius!r}")
        if self.disparity not in ("relative", "absolute"):
            raise InvalidValueError(f"disparity: expected 'relative' or 'absolute', got {self.disparity!r}")
        if not (self.disp_scale > 0 and np.isfinite(self.disp_scale)):
            raise InvalidValueError(f"disp_scale: expected a positive number, got {self.disp_scale!r}")

    @property
    def in_channels(self) -> int:
        # image (3), d / scale, d - round(d), valid, confidence, the cue (2 r + 1)
        return 3 + 4 + 2 * self.cue_radius + 1

    def as_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["dilations"] = list(self.dilations)
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "RefineConfig":
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        known.setdefault("disparity", "absolute")  # a record without the field: the network saw d itself
        if "dilations" in known:
            known["dilations"] = tuple(known["dilations"])
        return cls(**known)


def cost_cue(parts: Dict[str, Any], disparity: np.ndarray, radius: int) -> np.ndarray:
    """The fused census cost at round(d) + k, k = -radius .. radius, as float32 (2 radius + 1, H, W) in
    [0, 1] (Hamming distance / the code's bits): sum_i W_i H_i / (sum_i W_i + 1e-6) over the exposures,
    the matcher's fusion; a candidate whose match lies outside the right image costs 0.5 (the core's
    half of the bits)."""
    lefts, rights, weights, bits = parts["lefts"], parts["rights"], parts["weights"], float(parts["bits"])
    h, w = disparity.shape
    d0 = np.rint(np.nan_to_num(disparity, nan=0.0, posinf=0.0, neginf=0.0)).astype(np.int64)
    xs = np.arange(w, dtype=np.int64)[None, :]
    out = np.empty((2 * radius + 1, h, w), np.float32)
    ws = [np.ones((h, w), np.float32)] if weights is None else weights
    total = ws[0] + ws[1] + 1e-6 if len(ws) == 2 else ws[0]
    for j, k in enumerate(range(-radius, radius + 1)):
        xr = xs - (d0 + k)
        inside = (xr >= 0) & (xr < w)
        xr = np.clip(xr, 0, w - 1)
        acc = np.zeros((h, w), np.float32)
        for L, R, wi in zip(lefts, rights, ws):
            ham = np.bitwise_count(np.bitwise_xor(L, np.take_along_axis(R, xr, axis=1))).astype(np.float32)
            acc += wi * np.where(inside, ham / bits, 0.5)
        out[j] = acc / total
    return out


def refine_inputs(result: SGMResult, cfg: RefineConfig) -> np.ndarray:
    """The network's input, float32 (C, H, W), from one ``match(..., parts=True)`` result."""
    if result.parts is None:
        raise InvalidValueError("result: expected an SGMResult from match(..., parts=True)")
    img = result.parts["image"]
    img = np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img
    d = result.disparity.astype(np.float32)
    chans = [
        np.moveaxis(img, 2, 0),
        (d / cfg.disp_scale)[None],
        (d - np.rint(d))[None],
        result.valid.astype(np.float32)[None],
        result.confidence.astype(np.float32)[None],
        cost_cue(result.parts, d, cfg.cue_radius),
    ]
    return np.ascontiguousarray(np.concatenate(chans, axis=0), np.float32)


class _Block(nn.Module):
    def __init__(self, ch: int, dilation: int) -> None:
        super().__init__()
        self.c1 = nn.Conv2d(ch, ch, 3, padding=dilation, dilation=dilation)
        self.c2 = nn.Conv2d(ch, ch, 3, padding=dilation, dilation=dilation)

    def forward(self, x):
        return F.leaky_relu(x + self.c2(F.leaky_relu(self.c1(x), 0.2)), 0.2)


class RefineNet(nn.Module):
    """Input (B, C, H, W) from ``refine_inputs``; output the refined disparity (B, 1, H, W) in px:
    SGM's (channel 3 x disp_scale) plus the correction. The image channels are standardised per image
    (mean 0, std 1 of the three channels), so a gain or a gamma of the input changes little.

    Layers: a full-resolution head, the residual blocks at half resolution (a stride-2 convolution
    down; 4x fewer pixels, twice the reach: StereoNet's dilations reach ~140 px of the full image),
    bilinear back up, joined with the head's features by two full-resolution convolutions, the last
    of which starts at zero."""

    def __init__(self, cfg: Optional[RefineConfig] = None) -> None:
        super().__init__()
        self.cfg = cfg or RefineConfig()
        c = self.cfg
        self.head = nn.Conv2d(c.in_channels, c.width, 3, padding=1)
        self.down = nn.Conv2d(c.width, c.width, 3, stride=2, padding=1)
        self.blocks = nn.Sequential(*[_Block(c.width, d) for d in c.dilations])
        self.join = nn.Conv2d(2 * c.width, c.width, 3, padding=1)
        self.out = nn.Conv2d(c.width, 1, 3, padding=1)
        nn.init.zeros_(self.out.weight)
        assert self.out.bias is not None  # nn.Conv2d's default: a bias
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        img = x[:, :3]
        mu = img.mean(dim=(1, 2, 3), keepdim=True)
        sd = img.std(dim=(1, 2, 3), keepdim=True).clamp_min(1e-3)
        d = x[:, 3:4] * self.cfg.disp_scale
        rel = x[:, 3:4] - x[:, 3:4].mean(dim=(2, 3), keepdim=True) if self.cfg.disparity == "relative" else x[:, 3:4]
        x = torch.cat([(img - mu) / sd, rel, x[:, 4:]], dim=1)
        f = F.leaky_relu(self.head(x), 0.2)
        y = self.blocks(F.leaky_relu(self.down(f), 0.2))
        y = F.interpolate(y, size=f.shape[-2:], mode="bilinear", align_corners=False)
        y = F.leaky_relu(self.join(torch.cat([f, y], dim=1)), 0.2)
        return d + self.out(y)


def load_refine(path: "str | Path") -> Tuple[RefineNet, Dict[str, Any]]:
    """A network and its checkpoint's record from a file ``refine_train`` wrote; a damaged file (its
    tensors' checksum differs from the one it carries) is a ``WeightsError``."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"weights: {str(path)!r} does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001  (a torn or foreign file: say which)
        raise WeightsError(f"weights: {str(path)!r} is not a refinement checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise WeightsError(f"weights: {str(path)!r} is not a refinement checkpoint (no model / config)")
    net = RefineNet(RefineConfig.from_dict(state["config"]))
    want = state.get("checksum")
    if want is not None and tensors_checksum(state["model"]) != want:
        raise WeightsError(f"weights: {str(path)!r} is damaged (its tensors' checksum differs from the one it carries)")
    try:
        net.load_state_dict(state["model"])
    except RuntimeError as e:
        raise WeightsError(f"weights: {str(path)!r} does not fit RefineNet({net.cfg}): {e}") from e
    net.eval()
    return net, {k: v for k, v in state.items() if k not in ("model", "optimizer")}


class RefinedSGM:
    """``DualExposureSGM`` followed by ``RefineNet``: called like the matcher (numpy images; see
    ``DualExposureSGM``), returning the refined disparity float32 (H, W); ``match`` returns an
    ``SGMResult`` whose disparity is refined (validity and confidence are SGM's)."""

    def __init__(self, net: RefineNet, sgm: Optional[DualExposureSGM] = None, record: Optional[Dict] = None) -> None:
        if not isinstance(net, RefineNet):
            raise InvalidValueError(f"net: expected a RefineNet, got {type(net).__name__}")
        if sgm is not None and not isinstance(sgm, DualExposureSGM):
            raise InvalidValueError(f"sgm: expected a DualExposureSGM, got {type(sgm).__name__}")
        self.net = net.eval().to(memory_format=torch.channels_last)
        self.sgm = sgm if sgm is not None else DualExposureSGM(SGMConfig())
        self.record = record or {}

    @classmethod
    def from_pretrained(cls, weights: "str | Path | None" = None, sgm: Optional[DualExposureSGM] = None):
        """The shipped refinement (``weights`` None) or a checkpoint of ``dualexpo.stereo.refine_train``."""
        path = Path(weights) if weights is not None else WEIGHTS_FILE
        if weights is None and not path.is_file():
            raise NotImplementedError(
                "no refinement ships: trained on the renders it did not beat SGM alone on the real test "
                "scenes (docs/models/refine.md); pass weights= a checkpoint to run one"
            )
        net, record = load_refine(path)
        return cls(net, sgm, record)

    def match(self, left1, right1, left2=None, right2=None, ev1=None, ev2=None, flows=None, bits=None) -> SGMResult:
        r = self.sgm.match(left1, right1, left2, right2, ev1=ev1, ev2=ev2, flows=flows, bits=bits, parts=True)
        x = torch.from_numpy(refine_inputs(r, self.net.cfg))[None].to(memory_format=torch.channels_last)
        with torch.inference_mode():
            d = self.net(x)[0, 0].contiguous().numpy()
        hi = float(self.sgm.config.max_disp - 1)
        return SGMResult(np.clip(d, 0.0, hi).astype(np.float32), r.valid, r.confidence)

    @property
    def config(self) -> SGMConfig:
        """The matcher's settings (its disparity range is the refinement's)."""
        return self.sgm.config

    def with_variant(self, **changes) -> "RefinedSGM":
        """The same network on the matcher with other settings (``DualExposureSGM.with_variant``)."""
        return RefinedSGM(self.net, self.sgm.with_variant(**changes), self.record)

    def __call__(self, left1, right1, left2=None, right2=None, ev1=None, ev2=None, flows=None, bits=None):
        return self.match(left1, right1, left2, right2, ev1, ev2, flows, bits).disparity

    def __repr__(self) -> str:
        return f"RefinedSGM({self.net.cfg}, {self.sgm!r})"
