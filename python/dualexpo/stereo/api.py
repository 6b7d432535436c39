"""The user-facing stereo model: ``DualExposureStereo.from_pretrained()`` and a call on images."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch

from ..errors import DTypeError, InvalidValueError, ShapeError
from .config import StereoConfig, get_config
from .fusion import check_min_width, check_motion_gate, check_preset, flow_between, flow_quantile, flow_upsampling
from .model import RAFTStereo

__all__ = ["DualExposureStereo", "weights_path"]

WEIGHTS = Path(__file__).resolve().parent / "weights"


def weights_path(config: str) -> Path:
    return WEIGHTS / f"{config}.pt"


PRECISIONS = ("float32", "bfloat16", "auto")
# The fusions ``from_pretrained`` offers (the paper's ablations "disparity" and "none" stay reachable
# through ``with_variant``).
FUSIONS = ("feature", "image")
# The flows between the two frames (see ``DualExposureStereo``): OpenCV DIS preset 2 (medium) and
# the forward-backward consistency check (frame 2 gets no weight where it fails), chosen on the
# validation split (docs/stereo_model.md).
FLOW_PRESET = 2
FLOW_CHECK = True
# DIS runs on images at least this wide: smaller inputs are enlarged by an integer factor first
# (``fusion.flow_upsampling``; 320x96 -> 640x192), chosen on the validation split (docs/stereo_model.md,
# "Flows"). 0: DIS at the input's size (as before 2026-12-15).
FLOW_MIN_WIDTH = 640
# How the feature fusion compensates motion (``StereoConfig.warp``): frame 2's image warped to frame 1
# before encoding, instead of the paper's resampling of its features at 1/8 ("features"), chosen on
# the validation split and the first 8 Middlebury scenes (docs/stereo_model.md). Costs one more
# encoding per pair in video mode (frame 2's features depend on the flow).
WARP = "images"
# A pair whose DIS flows are all small (the 95th percentile of |flow| of both views below this many
# px) is fused with frame 2 unwarped (``motion_gate``; 0: off, the default, the paper's warp of every
# pair). On Middlebury, whose clips move by 1-2 px, an unwarped frame 2 is a second sampling of the
# scene for the stride-8 encoder and beats an aligned one (docs/stereo_model.md, "Middlebury under
# several lightings"); 4 px was probed there, not yet validated as a default.
MOTION_GATE = 0.0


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


def _exposure_ratio(i1: np.ndarray, i2: np.ndarray) -> float:
    """e2 / e1 from two captures of (nearly) the same scene: the ratio of means over pixels that are
    neither dark nor clipped in both."""
    a, b = i1.astype(np.float64), i2.astype(np.float64)
    ok = (a > 10) & (a < 245) & (b > 10) & (b < 245)
    if ok.sum() < 64:
        return 1.0
    return float(b[ok].mean() / a[ok].mean())


def _compile_parts(net: RAFTStereo, device: torch.device) -> None:
    """``torch.compile`` (in place: the state dict keeps its keys) on the parts of ``net`` where the
    time goes; the correlation (Rust), the fusion and the iteration loop stay eager."""
    import shutil

    if device.type == "cpu" and not any(shutil.which(c) for c in ("g++", "clang++", "c++")):
        raise InvalidValueError("compile: torch.compile's CPU backend needs a C++ compiler (g++ or clang++) on PATH; "
                                "none was found (install one, or pass compile=False)")
    parts = [net.fnet, net.motion, net.disp_head, net.mask_head, *net.grus]
    if net.cnet is not None:
        parts.append(net.cnet)
    for part in parts:
        part.compile(dynamic=False)


class DualExposureStereo:
    """Disparity from two successive stereo pairs taken at different exposures (or from one pair).

    ``model(left1, right1, left2, right2)``: uint8 images (H, W, 3) or (H, W) (numpy) -> float32
    (H, W) disparity in px of the first frame's left view. Tensors (B, 3, H, W) in [0, 1] work too and
    give (B, 1, H, W). ``ev1``/``ev2`` (EV) give the exposures; else their ratio is estimated from the
    images. The flows between the frames are DIS on exposure-normalised images (``flow_preset``: 2 =
    medium, 1 = fast, 0 = ultrafast), checked forward against backward (``flow_check``): where the
    backward flow does not bring a pixel back, or it leaves the view, frame 2 has no match and gets no
    weight in the fusion (an addition to the paper, which warps every pixel: on the validation split it
    took ADEC + fusion from 0.357 to 0.340 px with the same weights). ``flow_min_width``: DIS runs
    on images enlarged by an integer factor to at least this width (0: at the input's size).
    ``motion_gate`` (px; 0: off, the default): a pair whose DIS flows have their 95th percentile of
    |flow| below it in both views is fused with frame 2 unwarped (flow 0, every pixel a match), as if
    the camera had not moved; given ``flows`` are used as given. An addition to the paper, probed on
    Middlebury (``MOTION_GATE``).

    ``precision``: "float32", "bfloat16" (the network's weights and activations in bfloat16; the
    correlation, the fusion's warping and the disparity stay float32) or "auto" (``from_pretrained``'s
    default: bfloat16 where the hardware multiplies it natively, i.e. CPUs with AMX tiles and CUDA
    devices with bf16 support; float32 elsewhere). On this project's 2-core AMX machine bfloat16 is
    about 2x faster at 640x384 with the same accuracy (validation MAE 0.3569 vs 0.3568 px; see
    docs/stereo_model.md). The evaluations pin float32, so that their tables do not depend on the
    machine.

    ``compile``: run the convolution-heavy parts (the encoders, the GRUs, the motion encoder and the
    heads) through ``torch.compile`` (inductor), which fuses each normalisation, activation and
    residual sum into one pass over memory; the disparities equal the eager ones to float rounding.
    Off by default: the first call at each input size compiles (10-35 s on this project's 2 cores),
    so it pays off in a camera loop or a video at a fixed size, not for a few images. Each size
    compiles the encoders for each batch they see (4 images in a pair, 2 or 1 in the video mode) and
    each GRU level for its resolution, and torch compiles one function at most
    ``torch._dynamo.config.recompile_limit`` times (8) in a process, then runs it eager with a
    warning: one or two input sizes per process stay compiled. On this project's CPU it gained
    1.2-1.7x, except for ``default`` at 1280x384, where it was slower (README, speed table).
    On CPUs inductor needs a C++ compiler (g++ or clang++). ``benches/bench_stereo.py --compile``
    measures it."""

    def __init__(self, net: RAFTStereo, device: Optional[str] = None, precision: str = "float32",
                 flow_preset: int = FLOW_PRESET, flow_check: bool = FLOW_CHECK,
                 flow_min_width: int = FLOW_MIN_WIDTH, motion_gate: float = MOTION_GATE,
                 compile: bool = False) -> None:
        self.flow_preset, self.flow_check = check_preset(flow_preset), bool(flow_check)
        self.flow_min_width = check_min_width(flow_min_width)
        self.motion_gate = check_motion_gate(motion_gate)
        self.device = torch.device(device or "cpu")
        self.precision = resolve_precision(precision, self.device)
        dtype = torch.bfloat16 if self.precision == "bfloat16" else torch.float32
        # Channels-last: oneDNN's convolutions run on it without reordering (10x faster in bfloat16).
        self.net = net.to(self.device, dtype=dtype).to(memory_format=torch.channels_last).eval()
        self.cfg: StereoConfig = net.cfg
        if not isinstance(compile, bool):
            raise InvalidValueError(f"compile: expected True or False, got {compile!r}")
        self.compiled = compile
        if compile:
            _compile_parts(self.net, self.device)

    @classmethod
    def from_pretrained(cls, config: str = "compact", weights: Optional[Union[str, Path]] = None,
                        device: Optional[str] = None, precision: str = "auto",
                        flow_preset: int = FLOW_PRESET, flow_check: bool = FLOW_CHECK,
                        flow_min_width: int = FLOW_MIN_WIDTH, fusion: str = "feature", weight_floor: Optional[float] = None,
                        warp: str = WARP, context: Optional[str] = None,
                        nomatch_fill: Optional[str] = None, flow_confidence: Optional[float] = None,
                        motion_gate: float = MOTION_GATE, compile: bool = False) -> "DualExposureStereo":
        """``fusion``: "feature" (the paper, what the weights were trained for) or "image" (Eq. 11 on
        the images, then the single-exposure encoder: on the real Middlebury scenes the shipped
        weights do better this way, on the renders worse; docs/stereo_model.md). ``weight_floor``: the
        fusion weights f + (1 - f) W (``StereoConfig.weight_floor``; 0 is the paper's); None takes the
        one the weights were trained with. ``warp``: "features" (the paper: frame 2's features
        resampled by the flow) or "images" (frame 2's image warped before encoding;
        ``StereoConfig.warp``). ``context``: "frame1" (the paper's) or "fused" (``StereoConfig.context``);
        None takes the one the weights were trained with. ``nomatch_fill``: "none" or "frame1"
        (``StereoConfig.nomatch_fill``); ``flow_confidence``: the deformation confidence's tau (0: off;
        ``StereoConfig.flow_confidence``); None for either takes the weights' own: the one their file
        chose on validation (the shipped compact weights: ``flow_confidence`` 0.5, docs/stereo_model.md),
        else the one they were trained with. ``compile``: see ``DualExposureStereo``."""
        from .train import load_checkpoint

        if fusion not in FUSIONS:
            raise InvalidValueError(f"fusion: expected one of {FUSIONS}, got {fusion!r}")
        cfg = get_config(config)
        path = Path(weights) if weights else weights_path(config)
        if not path.exists():
            raise InvalidValueError(f"config: no weights for {config!r} at {path} (only 'compact' ships trained weights;"
                                    f" train others with `dualexpo train --config {config}`)")
        given = {"weight_floor": weight_floor, "context": context, "nomatch_fill": nomatch_fill,
                 "flow_confidence": flow_confidence}  # None: the weights' own (their file's choice, or as trained)
        net, _ = load_checkpoint(path, expect=cfg.variant(fusion=fusion, warp=warp, **{k: v for k, v in given.items() if v is not None}),
                                 trained=[k for k, v in given.items() if v is None])
        return cls(net, device, precision, flow_preset, flow_check, flow_min_width, motion_gate, compile)

    def with_variant(self, **changes) -> "DualExposureStereo":
        """The same weights with other fusion switches (the paper's ablations)."""
        net = RAFTStereo(self.cfg.variant(**changes))
        net.load_state_dict({k: v.float() for k, v in self.net.state_dict().items()})
        return DualExposureStereo(net, str(self.device), self.precision, self.flow_preset, self.flow_check,
                                  self.flow_min_width, self.motion_gate, self.compiled)

    @staticmethod
    def _as_tensor(img, arg: str) -> torch.Tensor:
        if isinstance(img, np.ndarray):
            if img.dtype != np.uint8:
                raise DTypeError(f"{arg}: expected a uint8 image, got dtype {img.dtype}")
            if img.ndim == 2:
                img = np.repeat(img[..., None], 3, axis=2)
            if img.ndim != 3 or img.shape[2] != 3:
                raise ShapeError(f"{arg}: expected (H, W, 3) or (H, W), got {img.shape}")
            # (H, W, 3) as a (1, 3, H, W) view: channels-last, as the network runs.
            return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)[None].float() / 255.0
        if torch.is_tensor(img):
            t = img.float() / 255.0 if img.dtype == torch.uint8 else img.float()
            return t if t.ndim == 4 else t[None]
        raise DTypeError(f"{arg}: expected a numpy uint8 image or a torch tensor, got {type(img).__name__}")

    @torch.no_grad()
    def video(self, frames, iters: Optional[int] = None):
        """Disparities of a dual-exposure video: ``frames`` yields (left, right, exposure_ev) of uint8
        images; for each t >= 1 this yields the disparity of frame t-1 from frames (t-1, t). Each
        frame's features are computed once and serve both pairs it belongs to."""
        prev = None
        for left, right, ev in frames:
            l, r = self._as_tensor(left, "left"), self._as_tensor(right, "right")
            feats = self.net.encode(l.to(self.device), r.to(self.device)) if self.cfg.fusion == "feature" else None
            if prev is not None:
                pl, pr, pev, pfeats = prev
                yield self(pl, pr, left, right, ev1=pev, ev2=ev, iters=iters,
                           _features=None if feats is None else (*pfeats, *feats))
            prev = (left, right, ev, feats)

    @staticmethod
    def _ratio(left1: np.ndarray, left2: np.ndarray, ev1: Optional[float], ev2: Optional[float]) -> float:
        """e2 / e1: from the exposures where both are given, else estimated from the left images."""
        return 2.0 ** (ev2 - ev1) if (ev1 is not None and ev2 is not None) else _exposure_ratio(left1, left2)

    def _dis_flows(self, left1, right1, left2, right2, ratio: float, up: int):
        """Both views' DIS flows frame 1 -> frame 2 (8-bit images, exposure ratio e2 / e1, enlargement
        ``up``), zero where ``motion_gate`` gates the pair."""
        de = math.log2(max(ratio, 1e-6))
        fl, fr = (flow_between(x, y, 0.0, de, self.flow_preset, self.flow_check, upsample=up)
                  for x, y in ((left1, left2), (right1, right2)))
        if self.motion_gate > 0 and max(flow_quantile(fl), flow_quantile(fr)) < self.motion_gate:
            fl, fr = np.zeros_like(fl), np.zeros_like(fr)  # frame 2 unwarped, every pixel a match
        return fl, fr

    def flows(self, left1, right1, left2, right2, ev1: Optional[float] = None, ev2: Optional[float] = None):
        """The flows this model warps frame 2 with when none are given: (flow_left, flow_right), each
        float32 (H, W, 2) px from frame 1 to frame 2, NaN where the check finds no match (DIS with this
        model's preset, check and enlargement; zero where ``motion_gate`` gates the pair)."""
        imgs = [np.asarray(x) for x in (left1, right1, left2, right2)]
        for name, x in zip(("left1", "right1", "left2", "right2"), imgs):
            if x.dtype != np.uint8:
                raise DTypeError(f"{name}: expected a uint8 image, got dtype {x.dtype}")
            if x.shape != imgs[0].shape:
                raise ShapeError(f"{name}: expected left1's shape {imgs[0].shape}, got {x.shape}")
        up = flow_upsampling(imgs[0].shape[1], self.flow_min_width)
        return self._dis_flows(*imgs, self._ratio(imgs[0], imgs[2], ev1, ev2), up)

    @staticmethod
    def _given_flows(flows, left1: Optional[np.ndarray]):
        """``flows`` checked against the numpy image ``left1`` (None: tensors, which take no flows):
        (flow_left, flow_right) float32 (H, W, 2), NaN allowed (no match), no infinities."""
        if left1 is None:
            raise InvalidValueError("flows: given flows need numpy images (one pair, not a batch)")
        if not isinstance(flows, (tuple, list)) or len(flows) != 2:
            raise InvalidValueError("flows: expected (flow_left, flow_right)")
        want = (*left1.shape[:2], 2)
        out = []
        for name, f in zip(("flows[0]", "flows[1]"), flows):
            f = np.asarray(f)
            if f.shape != want:
                raise ShapeError(f"{name}: expected (H, W, 2) = {want}, got {f.shape}")
            if not np.issubdtype(f.dtype, np.floating) or np.isinf(f).any():
                raise InvalidValueError(f"{name}: expected finite float flows (NaN = no match)")
            out.append(f.astype(np.float32, copy=False))
        return tuple(out)

    @torch.no_grad()
    def __call__(self, left1, right1, left2=None, right2=None, ev1: Optional[float] = None,
                 ev2: Optional[float] = None, iters: Optional[int] = None, flows=None, _features=None):
        """``flows``: optional (flow_left, flow_right), each float32 (H, W, 2) px from frame 1 to frame 2
        (img1(x) ~ img2(x + flow(x)); NaN = no match, frame 2 gets no weight there), e.g. from a learned
        flow network or the ground truth, instead of DIS (numpy input only)."""
        numpy_in = isinstance(left1, np.ndarray)
        l1, r1 = self._as_tensor(left1, "left1"), self._as_tensor(right1, "right1")
        if l1.shape != r1.shape:
            raise ShapeError(f"right1: expected left1's shape {tuple(l1.shape)}, got {tuple(r1.shape)}")
        kw = {}
        if left2 is not None:
            if right2 is None:
                raise InvalidValueError("right2: expected an image with left2")
            l2, r2 = self._as_tensor(left2, "left2"), self._as_tensor(right2, "right2")
            if l2.shape != l1.shape or r2.shape != l1.shape:
                raise ShapeError(f"left2, right2: expected left1's shape {tuple(l1.shape)}")
            given = None if flows is None else self._given_flows(flows, left1 if numpy_in else None)
            pairs, ratios = [], []
            up = flow_upsampling(l1.shape[-1], self.flow_min_width)  # one factor for the batch's width
            for b in range(l1.shape[0]):
                # DIS works on 8-bit images: numpy input is used as given, tensors are quantised back.
                a8, b8, c8, d8 = ((left1, left2, right1, right2) if numpy_in else
                                  ((t[b].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8)
                                   for t in (l1, l2, r1, r2)))
                ratio = self._ratio(a8, b8, ev1, ev2)
                pairs.append(given if given is not None else self._dis_flows(a8, c8, b8, d8, ratio, up))
                ratios.append(ratio)
            kw = dict(left2=l2.to(self.device), right2=r2.to(self.device),
                      flow_left=torch.from_numpy(np.stack([f[0] for f in pairs])).permute(0, 3, 1, 2).to(self.device),
                      flow_right=torch.from_numpy(np.stack([f[1] for f in pairs])).permute(0, 3, 1, 2).to(self.device),
                      ratio=torch.tensor(ratios, device=self.device), features=_features)
        out = self.net(l1.to(self.device), r1.to(self.device), iters=iters, final_only=True, **kw)[-1]
        return out[0, 0].cpu().numpy().astype(np.float32) if numpy_in else out
