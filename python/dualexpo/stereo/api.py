"""The user-facing stereo model: ``DualExposureStereo.from_pretrained()`` and a call on images."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch

from ..errors import DTypeError, InvalidValueError, ShapeError
from .config import FusionConfig, StereoConfig, get_config, resolve_fusion
from .device import PRECISIONS, native_bf16, resolve_device, resolve_precision  # noqa: F401  (names of this API)
from .fusion import check_flows, flow_upsampling, view_flows
from .model import RAFTStereo

__all__ = ["DualExposureStereo", "weights_path"]

WEIGHTS = Path(__file__).resolve().parent / "weights"


def weights_path(config: str) -> Path:
    return WEIGHTS / f"{config}.pt"


# SHA-256 of the weights that ship in the package: a damaged or replaced file is refused by name
# (a file with flipped bytes can still load, and then gives wrong disparities).
SHIPPED_SHA256 = {"compact": "ec541a051c47c8156557dac833c4a00f8ff83ad16381c5b019f3e276f63dff64"}


def _check_shipped(config: str, path: Path) -> None:
    want = SHIPPED_SHA256.get(config)
    if want is None:
        return
    from ..data.io import file_sha256

    got = file_sha256(path)
    if got != want:
        raise InvalidValueError(
            f"weights: the packaged {path.name} is damaged or was replaced (SHA-256 {got[:12]}..., expected "
            f"{want[:12]}...): reinstall dualexpo"
        )


# The smallest image side the flows (OpenCV DIS) and the 1/8 encoder take.
MIN_SIDE = 16
# The most refinement iterations a call may ask for (RAFT-Stereo infers with up to 32; 10^9 would
# run for days instead of failing).
MAX_ITERS = 256
# The largest exposure difference |ev2 - ev1| a pair may have (a ratio of 2^30).
MAX_GAP_EV = 30.0


def _check_side(arg: str, hw) -> None:
    if min(hw) < MIN_SIDE:
        raise ShapeError(f"{arg}: expected an image at least {MIN_SIDE} px high and wide, got {hw[0]}x{hw[1]}")


def _check_exposures(ev1, ev2) -> None:
    """ev1 and ev2 both None (estimated from the images) or both finite, at most MAX_GAP_EV apart."""
    if (ev1 is None) != (ev2 is None):
        raise InvalidValueError("ev1, ev2: expected both exposures (EV) or neither (then they are estimated)")
    if ev1 is None:
        return
    for name, v in (("ev1", ev1), ("ev2", ev2)):
        ok = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
        try:
            ok = ok and math.isfinite(float(v))
        except OverflowError:  # an int beyond float64
            ok = False
        if not ok:
            raise InvalidValueError(f"{name}: expected a finite exposure in EV, got {v!r}")
    if abs(float(ev2) - float(ev1)) > MAX_GAP_EV:
        raise InvalidValueError(f"ev2: expected at most {MAX_GAP_EV:g} EV from ev1, got {float(ev2) - float(ev1):g}")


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
        raise InvalidValueError(
            "compile: torch.compile's CPU backend needs a C++ compiler (g++ or clang++) on PATH; "
            "none was found (install one, or pass compile=False)"
        )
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
    images. How the two exposures are fused, and the flows between the frames (OpenCV DIS on
    exposure-normalised images), are ``fusion`` (a ``FusionConfig``; ``from_pretrained`` resolves it).

    ``precision``: "float32", "bfloat16" (the network's weights and activations in bfloat16; the
    correlation, the fusion's warping and the disparity stay float32) or "auto" (``from_pretrained``'s
    default: bfloat16 where the hardware multiplies it natively, i.e. CPUs with AMX tiles and CUDA
    devices with bf16 support; float32 elsewhere). The evaluations pin float32, so that their tables
    do not depend on the machine.

    ``compile``: run the convolution-heavy parts (the encoders, the GRUs, the motion encoder and the
    heads) through ``torch.compile`` (inductor); the disparities equal the eager ones to float
    rounding. Each new input size compiles again (seconds to tens of seconds), and torch compiles one
    function at most ``torch._dynamo.config.recompile_limit`` times in a process before it runs it
    eager: it pays in a camera loop at a fixed size. On CPUs inductor needs a C++ compiler.
    docs/benchmarks.md has the measured gain.

    ``runtime``: "torch" (eager, the Rust correlation on CPU), "onnxruntime" or "openvino": the network
    exported to ONNX (``export.export_onnx``, the correlation in standard ops) at each input size on
    first use, cached on disk, and run by ONNX Runtime or OpenVINO on the CPU in float32; the flows and
    the exposure ratio are computed as for torch and fed to the graph."""

    def __init__(
        self,
        net: RAFTStereo,
        device: Optional[str] = None,
        precision: str = "float32",
        compile: bool = False,
        runtime: str = "torch",
    ) -> None:
        from .export import RUNTIMES

        if runtime not in RUNTIMES:
            raise InvalidValueError(f"runtime: expected one of {RUNTIMES}, got {runtime!r}")
        self.device = resolve_device(device)
        self.precision = resolve_precision(precision, self.device)
        dtype = torch.bfloat16 if self.precision == "bfloat16" else torch.float32
        # Channels-last: oneDNN's convolutions run on it without reordering (10x faster in bfloat16).
        self.net = net.to(self.device, dtype=dtype).to(memory_format=torch.channels_last).eval()
        self.cfg: StereoConfig = net.cfg
        self.fusion: FusionConfig = net.fcfg
        if not isinstance(compile, bool):
            raise InvalidValueError(f"compile: expected True or False, got {compile!r}")
        self.compiled = compile
        if compile:
            _compile_parts(self.net, self.device)
        self.runtime = runtime
        self._onnx = None
        if runtime != "torch":
            from .export import OnnxEngine

            if self.device.type != "cpu" or self.precision != "float32" or compile:
                raise InvalidValueError(
                    f"runtime: {runtime} runs float32 on the CPU here (device cpu, precision float32, no compile)"
                )
            self._onnx = OnnxEngine(self.net, runtime=runtime)

    @classmethod
    def from_pretrained(
        cls,
        config: str = "compact",
        weights: Optional[Union[str, Path]] = None,
        device: Optional[str] = None,
        precision: str = "auto",
        preset: Optional[str] = None,
        compile: bool = False,
        runtime: str = "torch",
        max_disp: Optional[int] = None,
        **switches,
    ) -> "DualExposureStereo":
        """The shipped weights of ``config`` (or the checkpoint ``weights``). ``switches`` are
        ``FusionConfig`` fields (e.g. ``fusion="image"``, ``flow_confidence=0``); each one given wins,
        then ``preset`` ("paper" or "shipped") where given, then what the weights file records, then
        the shipped preset. ``compile`` and ``runtime``: see ``DualExposureStereo``. ``max_disp``: the
        widest disparity the correlation band covers, px (default: the config's, 192 for compact; no
        learned layer depends on it, but disparities beyond those trained on are not learned)."""
        from .checkpoint import model_from_state, read_checkpoint

        cfg = get_config(config)
        path = Path(weights) if weights else weights_path(config)
        if weights and not path.is_file():
            what = "is a folder, not a checkpoint" if path.is_dir() else "does not exist"
            raise InvalidValueError(f"weights: {str(weights)!r} {what}")
        if not path.exists():
            raise InvalidValueError(
                f"config: no weights for {config!r} at {path} (only 'compact' ships trained weights;"
                f" train others with `dualexpo train --config {config}`)"
            )
        if not weights:
            _check_shipped(config, path)
        state = read_checkpoint(path)
        fusion = resolve_fusion(FusionConfig.from_checkpoint(state), preset, **switches)
        net = model_from_state(state, path, expect=cfg, fusion=fusion)
        if max_disp is not None:
            if isinstance(max_disp, bool) or not isinstance(max_disp, (int, np.integer)) or not 1 <= max_disp <= 4096:
                raise InvalidValueError(f"max_disp: expected an integer in [1, 4096] px, got {max_disp!r}")
            net.cfg = net.cfg.variant(max_disp_px=int(max_disp))  # checks the band against the pyramid
        if runtime != "torch" and precision == "auto":
            precision = "float32"  # the exported graph is float32
        return cls(net, device, precision, compile, runtime)

    def with_variant(self, **changes) -> "DualExposureStereo":
        """The same weights with other fusion switches (``FusionConfig`` fields: the paper's ablations)."""
        net = RAFTStereo(self.cfg, self.fusion.variant(**changes))
        net.load_state_dict({k: v.float() for k, v in self.net.state_dict().items()})
        return DualExposureStereo(net, str(self.device), self.precision, self.compiled, self.runtime)

    @staticmethod
    def _as_tensor(img, arg: str) -> torch.Tensor:
        """``img`` as a (B, 3, H, W) float tensor in [0, 1]: a numpy uint8 image (H, W, 3) or (H, W), or
        a tensor (B, 3, H, W) / (3, H, W), uint8 or float in [0, 1]; anything else is a named error."""
        if isinstance(img, np.ndarray):
            if img.dtype != np.uint8:
                raise DTypeError(f"{arg}: expected a uint8 image, got dtype {img.dtype}")
            if img.ndim == 2:
                img = np.repeat(img[..., None], 3, axis=2)
            if img.ndim != 3 or img.shape[2] != 3:
                raise ShapeError(f"{arg}: expected (H, W, 3) or (H, W), got {img.shape}")
            _check_side(arg, img.shape[:2])
            # (H, W, 3) as a (1, 3, H, W) view: channels-last, as the network runs.
            return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)[None].float() / 255.0
        if torch.is_tensor(img):
            if img.ndim not in (3, 4) or img.shape[-3] != 3:
                raise ShapeError(f"{arg}: expected a tensor (B, 3, H, W) or (3, H, W), got {tuple(img.shape)}")
            _check_side(arg, tuple(img.shape[-2:]))
            if img.dtype == torch.uint8:
                t = img.float() / 255.0
            elif img.is_floating_point():
                t = img.float()
                lo, hi = (float(v) for v in torch.aminmax(t)) if t.numel() else (0.0, 0.0)
                if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0.0 or hi > 1.0:
                    raise InvalidValueError(
                        f"{arg}: expected finite values in [0, 1] (levels / 255), got {lo:.4g} .. {hi:.4g}"
                    )
            else:
                raise DTypeError(f"{arg}: expected a uint8 or float tensor, got {img.dtype}")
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
            feats = (
                self.net.encode(l.to(self.device), r.to(self.device))
                if self.fusion.fusion == "feature" and self._onnx is None
                else None
            )
            if prev is not None:
                pl, pr, pev, pfeats = prev
                yield self(
                    pl,
                    pr,
                    left,
                    right,
                    ev1=pev,
                    ev2=ev,
                    iters=iters,
                    _features=None if feats is None else (*pfeats, *feats),
                )
            prev = (left, right, ev, feats)

    @staticmethod
    def _ratio(left1: np.ndarray, left2: np.ndarray, ev1: Optional[float], ev2: Optional[float]) -> float:
        """e2 / e1: from the exposures where both are given, else estimated from the left images."""
        return 2.0 ** (ev2 - ev1) if (ev1 is not None and ev2 is not None) else _exposure_ratio(left1, left2)

    def _dis_flows(self, left1, right1, left2, right2, ratio: float, up: int):
        """Both views' DIS flows frame 1 -> frame 2 (8-bit images, exposure ratio e2 / e1, enlargement
        ``up``)."""
        fu = self.fusion
        return view_flows(left1, right1, left2, right2, ratio, fu.flow_preset, fu.flow_check, up)

    def flows(self, left1, right1, left2, right2, ev1: Optional[float] = None, ev2: Optional[float] = None):
        """The flows this model warps frame 2 with when none are given: (flow_left, flow_right), each
        float32 (H, W, 2) px from frame 1 to frame 2, NaN where the check finds no match (DIS with this
        model's preset, check and enlargement)."""
        imgs = [np.asarray(x) for x in (left1, right1, left2, right2)]
        for name, x in zip(("left1", "right1", "left2", "right2"), imgs):
            if x.dtype != np.uint8:
                raise DTypeError(f"{name}: expected a uint8 image, got dtype {x.dtype}")
            if x.shape != imgs[0].shape:
                raise ShapeError(f"{name}: expected left1's shape {imgs[0].shape}, got {x.shape}")
        up = flow_upsampling(imgs[0].shape[1], self.fusion.flow_min_width)
        return self._dis_flows(*imgs, self._ratio(imgs[0], imgs[2], ev1, ev2), up)

    @staticmethod
    def _given_flows(flows, left1: Optional[np.ndarray]):
        """``flows`` checked against the numpy image ``left1`` (None: tensors, which take no flows):
        ``fusion.check_flows``."""
        if left1 is None:
            raise InvalidValueError("flows: given flows need numpy images (one pair, not a batch)")
        return check_flows(flows, left1.shape)

    @torch.no_grad()
    def __call__(
        self,
        left1,
        right1,
        left2=None,
        right2=None,
        ev1: Optional[float] = None,
        ev2: Optional[float] = None,
        iters: Optional[int] = None,
        flows=None,
        _features=None,
        disp_init=None,
    ):
        """``flows``: optional (flow_left, flow_right), each float32 (H, W, 2) px from frame 1 to frame 2
        (img1(x) ~ img2(x + flow(x)); NaN = no match, frame 2 gets no weight there), e.g. from a learned
        flow network or the ground truth, instead of DIS (numpy input only). ``disp_init``: a disparity
        float32 (H, W) px of frame 1's left view (numpy input only; e.g. ``DualExposureSGM``'s) that the
        updates start from instead of 0 (RAFT-Stereo's ``flow_init``; torch runtime only)."""
        numpy_in = isinstance(left1, np.ndarray)
        for name, img in (("right1", right1), ("left2", left2), ("right2", right2)):
            if img is not None and isinstance(img, np.ndarray) != numpy_in:
                raise DTypeError(
                    f"{name}: expected the same kind as left1 ({'numpy' if numpy_in else 'a tensor'}), "
                    f"got {type(img).__name__}"
                )
        if iters is not None and (
            isinstance(iters, bool) or not isinstance(iters, (int, np.integer)) or not 1 <= iters <= MAX_ITERS
        ):
            raise InvalidValueError(
                f"iters: expected an integer in [1, {MAX_ITERS}] (None: the config's), got {iters!r}"
            )
        _check_exposures(ev1, ev2)
        if numpy_in:  # gray and RGB images are not mixed (the flows and the exposure ratio compare them)
            for name, img in (("right1", right1), ("left2", left2), ("right2", right2)):
                if img is not None and img.shape != left1.shape:
                    raise ShapeError(f"{name}: expected left1's shape {left1.shape}, got {img.shape}")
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
            up = flow_upsampling(l1.shape[-1], self.fusion.flow_min_width)  # one factor for the batch's width
            for b in range(l1.shape[0]):
                # DIS works on 8-bit images: numpy input is used as given, tensors are quantised back.
                a8, b8, c8, d8 = (
                    (left1, left2, right1, right2)
                    if numpy_in
                    else (
                        (t[b].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8) for t in (l1, l2, r1, r2)
                    )
                )
                ratio = self._ratio(a8, b8, ev1, ev2)
                pairs.append(given if given is not None else self._dis_flows(a8, c8, b8, d8, ratio, up))
                ratios.append(ratio)
            kw = dict(
                left2=l2.to(self.device),
                right2=r2.to(self.device),
                flow_left=torch.from_numpy(np.stack([f[0] for f in pairs])).permute(0, 3, 1, 2).to(self.device),
                flow_right=torch.from_numpy(np.stack([f[1] for f in pairs])).permute(0, 3, 1, 2).to(self.device),
                ratio=torch.tensor(ratios, device=self.device),
                features=_features,
            )
        if disp_init is not None:
            d0 = np.asarray(disp_init, np.float32) if numpy_in else None
            if d0 is None or d0.shape != tuple(l1.shape[-2:]) or not np.isfinite(d0).all():
                raise InvalidValueError(
                    f"disp_init: expected a finite float32 (H, W) = {tuple(l1.shape[-2:])} map with numpy images"
                )
            if self._onnx is not None:
                raise InvalidValueError("disp_init: the exported graphs start from 0; use runtime='torch'")
            kw["disp_init"] = torch.from_numpy(d0)[None, None].to(self.device)
        if self._onnx is not None:  # the exported graph (the flows and the ratio as computed above)
            kw.pop("features", None)
            out = self._onnx(l1, r1, iters=iters, **kw)
        else:
            out = self.net(l1.to(self.device), r1.to(self.device), iters=iters, final_only=True, **kw)[-1]
        return out[0, 0].cpu().numpy().astype(np.float32) if numpy_in else out
