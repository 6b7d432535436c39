"""Dual-exposure semi-global matching: the paper's fusion (Eq. 11) applied to matching costs, on a CPU.

``DualExposureSGM`` is called like ``DualExposureStereo``::

    sgm = DualExposureSGM(max_disp=128)
    d = sgm(left1, right1, left2, right2, ev1=0.0, ev2=2.0)  # float32 (H, W), frame 1's left view
    d1 = sgm(left1, right1)                                   # one exposure

For each exposure, census codes of both views give Hamming costs; frame 2's images are first brought
to frame 1 by the optical flow between the frames (OpenCV DIS on exposure-normalised images, the
forward-backward check and the deformation confidence: the network's flows), and its costs weigh
W_2 = W(I_2->1) x match x confidence, frame 1's W_1 = W(I_1), with W the paper's trapezoid (Eq. 10,
box-smoothed over about the census window). C = sum_i W_i H_i / (sum_i W_i + eps), aggregated by SGM
(Hirschmueller, PAMI 2008) along 4, 8 or 16 paths in the Rust core, then the winner, sub-pixel, the
uniqueness and left-right checks, speckle removal (OpenCV), background-favouring hole filling and an
optional median. Every setting is a field of ``SGMConfig``.

The images are linear captures, as the rest of dualexpo assumes (the exposure ratio divides them
for the flows); census costs do not depend on it (a monotone change of intensity leaves the codes
as they are).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Dict, Optional, Tuple

import numpy as np

from .. import _native
from ..errors import DTypeError, InvalidValueError, ShapeError
from .config import PRESETS

__all__ = ["SGMConfig", "SGMResult", "DualExposureSGM", "WEIGHTS", "SUBPIXEL", "fused_image"]

# ``SGMConfig.weights``: the paper's trapezoid; W = 1 (the paper's "no weighted fusion" ablation); or
# the trapezoid times the local contrast over the census window, min(1, std / contrast_levels): an
# exposure whose window holds a few noisy levels (its dark parts) counts less than one where the
# texture spans many (not in the paper).
WEIGHTS = ("paper", "none", "contrast")
SUBPIXEL = ("parabola", "equiangular", "none")
# The core's defaults and bounds (crates/dualexpo-core/src/sgm/mod.rs), the one place they are stated.
_CORE = _native.SGM_DEFAULTS
MAX_DISPARITIES = _CORE["max_disparities"]
MAX_P2 = _CORE["max_p2"]
# The smallest image side the flows between the frames take (OpenCV DIS).
MIN_FLOW_SIDE = 16
_FLOW = PRESETS["shipped"]


def _opt(default, help: str, **meta):
    return field(default=default, metadata={"help": help, **meta})


@dataclass(frozen=True)
class SGMConfig:
    """Every setting of dual-exposure SGM. The matcher's defaults come from the Rust core
    (``_native.SGM_DEFAULTS``), the weight's thresholds are the paper's (``_native.PAPER``);
    docs/models/sgm.md says how the defaults were measured."""

    max_disp: int = _opt(_CORE["max_disp"], "disparities searched: 0 .. max_disp - 1 px")
    census: Tuple[int, int] = _opt(tuple(_CORE["census"]), "census window (width, height), odd sides, at most 64 px")
    blur: int = _opt(_CORE["blur"], "radius of the box filter on the luminance before the census (0: none)")
    paths: int = _opt(_CORE["paths"], "aggregation paths: 4, 8 or 16", choices=(4, 8, 16))
    p1: int = _opt(_CORE["p1"], "SGM penalty of a 1 px disparity change, in census bits")
    p2: int = _opt(_CORE["p2"], f"SGM penalty of a larger change, in census bits (<= {MAX_P2})")
    p2_gradient: float = _opt(
        _CORE["p2_gradient"],
        "lower P2 across edges: P2 / (1 + |dG| / T) with this T in 8-bit guide levels (0: constant P2)",
    )
    uniqueness: int = _opt(
        _CORE["uniqueness"], "reject where a disparity not next to the winner costs < (100 + this)% (0: off)"
    )
    lr_max_diff: Optional[int] = _opt(_CORE["lr_max_diff"], "left-right check tolerance, px (None: no check)")
    subpixel: str = _opt(_CORE["subpixel"], "sub-pixel interpolation of the winner", choices=SUBPIXEL)
    speckle_size: int = _opt(400, "remove disparity regions smaller than this many px (0: off)")
    speckle_range: float = _opt(4.0, "disparities within this many px belong to one region")
    fill: bool = _opt(True, "fill rejected pixels from their row, favouring the background")
    median: int = _opt(5, "median filter of the output: 0 (off), 3 or 5", choices=(0, 3, 5))
    weights: str = _opt("paper", "fusion weights: the paper's trapezoid, or none (W = 1)", choices=WEIGHTS)
    contrast_levels: float = _opt(
        8.0, "weights=contrast: the local std (8-bit levels) at which an exposure's window counts fully"
    )
    alpha: float = _opt(_native.PAPER["weight_alpha"], "the trapezoid's lower threshold (Eq. 10)")
    beta: float = _opt(_native.PAPER["weight_beta"], "the trapezoid's upper threshold (Eq. 10)")
    weight_smooth: int = _opt(9, "box size the weight maps are averaged over, px (1: none)")
    motion: bool = _opt(True, "warp frame 2 to frame 1 by the optical flow (off: flow 0, the ablation)")
    flow_preset: int = _opt(_FLOW.flow_preset, "OpenCV DIS preset: 0 ultrafast, 1 fast, 2 medium", choices=(0, 1, 2))
    flow_check: bool = _opt(_FLOW.flow_check, "forward-backward check: frame 2 gets no weight where it fails")
    flow_min_width: int = _opt(_FLOW.flow_min_width, "DIS on images enlarged to at least this width (0: off)")
    flow_confidence: float = _opt(_FLOW.flow_confidence, "frame 2's weight times exp(-|flow gradient| / TAU)")

    def __post_init__(self) -> None:
        from .fusion import check_flow_confidence, check_min_width, check_preset

        def integer(name, lo, hi=None, choices=None):
            v = getattr(self, name)
            bad = isinstance(v, bool) or not isinstance(v, (int, np.integer))
            bad = bad or v < lo or (hi is not None and v > hi) or (choices is not None and int(v) not in choices)
            if bad:
                want = (
                    f"one of {choices}"
                    if choices is not None
                    else f"an integer >= {lo}"
                    if hi is None
                    else f"an integer in [{lo}, {hi}]"
                )
                raise InvalidValueError(f"{name}: expected {want}, got {v!r}")
            object.__setattr__(self, name, int(v))  # numpy integers stored as plain ints (JSON, arithmetic)

        def number(name, lo, open_lo=False):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            ok = ok and math.isfinite(float(v)) and (float(v) > lo if open_lo else float(v) >= lo)
            if not ok:
                raise InvalidValueError(f"{name}: expected a finite number {'>' if open_lo else '>='} {lo}, got {v!r}")

        def flag(name):
            if not isinstance(getattr(self, name), bool):
                raise InvalidValueError(f"{name}: expected True or False, got {getattr(self, name)!r}")

        integer("max_disp", 1, MAX_DISPARITIES)
        c = self.census
        if (
            not isinstance(c, (tuple, list))
            or len(c) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in c)
            or any(v < 1 or v % 2 == 0 for v in c)
            or not 1 < c[0] * c[1] <= 64
        ):
            raise InvalidValueError(f"census: expected (width, height), odd, with 1 < width x height <= 64, got {c!r}")
        object.__setattr__(self, "census", (int(c[0]), int(c[1])))
        if self.lr_max_diff is not None and not isinstance(self.lr_max_diff, bool):
            if isinstance(self.lr_max_diff, (int, np.integer)):
                object.__setattr__(self, "lr_max_diff", int(self.lr_max_diff))
        integer("blur", 0, 50)
        integer("paths", 4, 16, choices=(4, 8, 16))
        integer("p2", 0, MAX_P2)
        integer("p1", 0, int(self.p2))
        number("p2_gradient", 0.0)
        integer("uniqueness", 0, 100)
        if self.lr_max_diff is not None:
            integer("lr_max_diff", 0, MAX_DISPARITIES)
        if self.subpixel not in SUBPIXEL:
            raise InvalidValueError(f"subpixel: expected one of {SUBPIXEL}, got {self.subpixel!r}")
        integer("speckle_size", 0, 2**31 - 1)
        number("speckle_range", 0.0, open_lo=True)
        flag("fill")
        integer("median", 0, 5, choices=(0, 3, 5))
        if self.weights not in WEIGHTS:
            raise InvalidValueError(f"weights: expected one of {WEIGHTS}, got {self.weights!r}")
        number("contrast_levels", 0.0, open_lo=True)
        for name in ("alpha", "beta"):
            number(name, 0.0, open_lo=True)
        for name in ("p2_gradient", "speckle_range", "contrast_levels", "alpha", "beta"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if not float(self.alpha) < float(self.beta) < 1.0:
            raise InvalidValueError(f"alpha, beta: expected 0 < alpha < beta < 1, got {self.alpha}, {self.beta}")
        integer("weight_smooth", 1, 101)
        if self.weight_smooth % 2 == 0:
            raise InvalidValueError(f"weight_smooth: expected an odd box size, got {self.weight_smooth}")
        flag("motion")
        flag("flow_check")
        check_preset(self.flow_preset)
        check_min_width(self.flow_min_width)
        check_flow_confidence(self.flow_confidence)

    @classmethod
    def names(cls) -> Tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["census"] = list(self.census)
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "SGMConfig":
        names = set(cls.names())
        unknown = sorted(set(d) - names)
        if unknown:
            raise InvalidValueError(f"sgm: unknown settings {unknown}; expected names from {sorted(names)}")
        kw = dict(d)
        if "census" in kw:
            kw["census"] = tuple(kw["census"])
        return cls(**kw)

    def variant(self, **changes) -> "SGMConfig":
        bad = sorted(set(changes) - set(self.names()))
        if bad:
            raise InvalidValueError(f"sgm: unknown settings {bad}; expected names from {sorted(self.names())}")
        return replace(self, **changes)


@dataclass(frozen=True)
class SGMResult:
    """What one call found: ``disparity`` float32 (H, W) px of frame 1's left view (dense where
    ``fill``), ``valid`` bool (H, W) where the winner passed the uniqueness, left-right and speckle
    checks, ``confidence`` float32 (H, W) in [0, 1] ((S_2 - S_1) / S_2 of the aggregated costs)."""

    disparity: np.ndarray
    valid: np.ndarray
    confidence: np.ndarray
    # With ``match(..., parts=True)``: what the matching was made of, for a refinement on top of it
    # (``stereo.refine``): ``lefts`` / ``rights`` the census codes (uint64 (H, W), frame 2's warped
    # to frame 1), ``weights`` each exposure's W_i (float32 (H, W); None for one exposure), ``bits``
    # a code's bits, ``image`` the exposures' weighted mean in frame 1's exposure (float32 (H, W, C)
    # in [0, 1], linear; frame 1's image for one exposure).
    parts: Optional[Dict[str, Any]] = None


class DualExposureSGM:
    """Disparity from two successive stereo pairs at different exposures (or from one pair) by
    cost-level fusion and semi-global matching. No weights; the settings are ``SGMConfig``'s
    (``DualExposureSGM(config)``, or its fields as keywords: ``DualExposureSGM(max_disp=64)``).

    A call takes numpy images uint8 or uint16 (``bits``: the sensor's bit depth in a uint16 container;
    default: the container's), or floats in [0, 1]; (H, W) gray or (H, W, 3) RGB, all four alike; or
    torch tensors (B, 3, H, W) / (3, H, W), uint8 or float in [0, 1], which give (B, 1, H, W). Frame 2
    is optional. Thread-safe: calls on one object take turns at its buffers (one set, reused)."""

    def __init__(self, config: Optional[SGMConfig] = None, **changes) -> None:
        if config is not None and not isinstance(config, SGMConfig):
            raise InvalidValueError(f"config: expected an SGMConfig, got {type(config).__name__}")
        self.config = (config or SGMConfig()).variant(**changes) if changes else (config or SGMConfig())
        c = self.config
        self._matcher = _native.SgmMatcher(
            c.max_disp,
            paths=c.paths,
            p1=c.p1,
            p2=c.p2,
            p2_gradient=float(c.p2_gradient),
            uniqueness=c.uniqueness,
            lr_max_diff=c.lr_max_diff,
            subpixel=c.subpixel,
        )

    def with_variant(self, **changes) -> "DualExposureSGM":
        """The same matcher with other settings (the ablations: ``weights="none"``, ``motion=False``)."""
        return DualExposureSGM(self.config.variant(**changes))

    def __repr__(self) -> str:
        c, d = self.config, SGMConfig()
        diff = ", ".join(f"{f}={getattr(c, f)!r}" for f in c.names() if getattr(c, f) != getattr(d, f))
        return f"DualExposureSGM({diff})"

    # --- input ------------------------------------------------------------------------------------

    @staticmethod
    def _image(img, arg: str, bits: Optional[int]) -> Tuple[np.ndarray, int]:
        """(``img`` as uint8/uint16 (H, W) or (H, W, 3), its top level) from numpy input."""
        if not isinstance(img, np.ndarray):
            raise DTypeError(f"{arg}: expected a numpy image or a torch tensor, got {type(img).__name__}")
        if img.ndim == 3 and img.shape[2] == 1:
            img = img[..., 0]
        if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise ShapeError(f"{arg}: expected (H, W) or (H, W, 3), got {img.shape}")
        if img.shape[0] < 1 or img.shape[1] < 1:
            raise ShapeError(f"{arg}: expected a non-empty image, got {img.shape}")
        if not img.dtype.isnative:  # big-endian data: the same values in this machine's order
            img = img.astype(img.dtype.newbyteorder("="))
        if img.dtype == np.uint8 or img.dtype == np.uint16:
            top = 255 if img.dtype == np.uint8 else 65535
            if bits is not None:
                top = (1 << int(bits)) - 1
                if img.dtype == np.uint8 and bits > 8:
                    raise InvalidValueError(f"bits: expected at most 8 for uint8 images, got {bits}")
                hi = int(img.max())
                if hi > top:
                    raise InvalidValueError(f"{arg}: holds level {hi}, above bits={bits}'s top level {top}")
            return img, top
        if np.issubdtype(img.dtype, np.floating):
            lo, hi = (float(img.min()), float(img.max()))
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0.0 or hi > 1.0:
                raise InvalidValueError(f"{arg}: expected finite float values in [0, 1], got {lo:.4g} .. {hi:.4g}")
            return np.round(img.astype(np.float64) * 65535.0).astype(np.uint16), 65535
        raise DTypeError(f"{arg}: expected a uint8, uint16 or float image, got dtype {img.dtype}")

    @staticmethod
    def _to_numpy(t, arg: str):
        """A torch tensor (3, H, W) or (B, 3, H, W), uint8 or float in [0, 1], as B numpy (H, W, 3)."""
        import torch

        if t.ndim == 3:
            t = t[None]
        if t.ndim != 4 or t.shape[1] not in (1, 3):
            raise ShapeError(f"{arg}: expected a tensor (B, 3, H, W) or (3, H, W), got {tuple(t.shape)}")
        if not (t.dtype == torch.uint8 or t.is_floating_point()):
            raise DTypeError(f"{arg}: expected a uint8 or float tensor, got {t.dtype}")
        a = t.detach().cpu()
        a = (a if t.dtype == torch.uint8 else a.float()).permute(0, 2, 3, 1).numpy()
        return [x[..., 0] if x.shape[2] == 1 else x for x in a]

    def _check_call(self, left1, right1, left2, right2, ev1, ev2, bits):
        from .api import _check_exposures

        if bits is not None and (
            isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 16
        ):
            raise InvalidValueError(
                f"bits: expected the sensor's bit depth 1..16 (None: the container's), got {bits!r}"
            )
        _check_exposures(ev1, ev2)
        if (left2 is None) != (right2 is None):
            raise InvalidValueError("left2, right2: expected both images of frame 2 or neither")
        imgs = [left1, right1] + ([left2, right2] if left2 is not None else [])
        names = ("left1", "right1", "left2", "right2")
        out, top = [], None
        for name, img in zip(names, imgs):
            a, t = self._image(img, name, bits)
            if out and (a.shape != out[0].shape or a.dtype != out[0].dtype):
                raise ShapeError(
                    f"{name}: expected left1's shape {out[0].shape} and dtype {out[0].dtype}, got {a.shape} {a.dtype}"
                )
            out.append(a)
            top = t
        return out, top

    # --- flows ------------------------------------------------------------------------------------

    @staticmethod
    def _eight_bit(img: np.ndarray, top: int) -> np.ndarray:
        if img.dtype == np.uint8 and top == 255:
            return img
        return np.clip(np.round(img.astype(np.float32) * (255.0 / top)), 0, 255).astype(np.uint8)

    def _flows(self, imgs, top: int, ev1, ev2):
        """(flow_left, flow_right) frame 1 -> frame 2, float32 (H, W, 2), NaN where the check finds no
        match: DIS as the network computes them (its preset, check and enlargement)."""
        from .api import DualExposureStereo
        from .fusion import flow_upsampling, view_flows

        c = self.config
        l1, r1, l2, r2 = (self._eight_bit(x, top) for x in imgs)
        if min(l1.shape[:2]) < MIN_FLOW_SIDE:
            raise ShapeError(
                f"left1: motion compensation needs images at least {MIN_FLOW_SIDE} px high and wide, got "
                f"{l1.shape[0]}x{l1.shape[1]} (DualExposureSGM(motion=False) matches smaller ones)"
            )
        ratio = DualExposureStereo._ratio(l1, l2, ev1, ev2)
        up = flow_upsampling(l1.shape[1], c.flow_min_width)
        return view_flows(l1, r1, l2, r2, ratio, c.flow_preset, c.flow_check, up)

    def flows(self, left1, right1, left2, right2, ev1: Optional[float] = None, ev2: Optional[float] = None, bits=None):
        """The flows this matcher warps frame 2 with when none are given (see ``_flows``)."""
        if left2 is None or right2 is None:
            raise InvalidValueError("left2, right2: the flows need frame 2's images")
        imgs, top = self._check_call(left1, right1, left2, right2, ev1, ev2, bits)
        return self._flows(imgs, top, ev1, ev2)

    @staticmethod
    def _warp(img: np.ndarray, flow: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``img`` sampled at x + flow(x) (bilinear) and where that is a match inside the image."""
        import cv2

        from .fusion import _grid as grid

        ok = np.isfinite(flow).all(axis=2)
        f = np.where(ok[..., None], flow, 0.0).astype(np.float32)
        if not f.any():
            return img, ok
        h, w = img.shape[:2]
        xs, ys = grid(h, w)
        mx, my = xs + f[..., 0], ys + f[..., 1]
        inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
        out = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(img.shape), ok & inside

    # --- matching ---------------------------------------------------------------------------------

    def _weight(self, img: np.ndarray, top: int) -> np.ndarray:
        c = self.config
        w = _native.sgm_weight_map(img, top, float(c.alpha), float(c.beta))
        w = _native.sgm_box_mean(w, c.weight_smooth) if c.weight_smooth > 1 else w
        if c.weights == "contrast":
            w = w * self._contrast(img, top)
        return w

    def _contrast(self, img: np.ndarray, top: int) -> np.ndarray:
        """min(1, local std / contrast_levels) of the luminance (channel mean, in 8-bit levels) over
        the census window (OpenCV's box filter)."""
        import cv2

        c = self.config
        lum = (img.mean(axis=2) if img.ndim == 3 else img).astype(np.float32) * (255.0 / top)
        k = tuple(c.census)
        m = cv2.blur(lum, k, borderType=cv2.BORDER_REPLICATE)
        m2 = cv2.blur(lum * lum, k, borderType=cv2.BORDER_REPLICATE)
        std = np.sqrt(np.maximum(m2 - m * m, 0.0))
        return np.minimum(1.0, std / float(c.contrast_levels)).astype(np.float32)

    @staticmethod
    def _guide(imgs, weights, ratio: float, top: int) -> np.ndarray:
        """The 8-bit image whose edges lower P2: the exposures' weighted mean luminance (``fused_image``),
        gamma-encoded."""
        g = fused_image([(a.mean(axis=2) if a.ndim == 3 else a) for a in imgs], weights, ratio, top)
        return (255.0 * g ** (1 / 2.2) + 0.5).astype(np.uint8)

    def match(
        self,
        left1,
        right1,
        left2=None,
        right2=None,
        ev1: Optional[float] = None,
        ev2: Optional[float] = None,
        flows=None,
        bits: Optional[int] = None,
        parts: bool = False,
    ) -> SGMResult:
        """Disparity, validity and confidence of frame 1's left view (numpy input; see the class).
        ``flows``: (flow_left, flow_right) float32 (H, W, 2) frame 1 -> frame 2 (NaN: no match)
        instead of DIS. ``parts``: keep the codes, weights and fused image in ``SGMResult.parts``."""
        import torch

        from .fusion import check_flows, deformation_confidence

        c = self.config
        imgs, top = self._check_call(left1, right1, left2, right2, ev1, ev2, bits)
        census = lambda a: _native.sgm_census(a, c.census, c.blur)  # noqa: E731
        lefts, rights = [census(imgs[0])], [census(imgs[1])]
        weights = [None]
        ratio = 1.0
        if len(imgs) == 4:
            from .api import DualExposureStereo

            l2, r2 = imgs[2], imgs[3]
            ratio = DualExposureStereo._ratio(self._eight_bit(imgs[0], top), self._eight_bit(l2, top), ev1, ev2)
            match = np.ones(imgs[0].shape[:2], bool)
            conf = None
            if c.motion:
                fl, fr = check_flows(flows, imgs[0].shape) if flows is not None else self._flows(imgs, top, ev1, ev2)
                l2, match = self._warp(l2, fl)
                r2, _ = self._warp(r2, fr)
                if c.flow_confidence > 0:
                    t = torch.from_numpy(np.ascontiguousarray(fl)).permute(2, 0, 1)[None]
                    conf = deformation_confidence(t, c.flow_confidence)[0, 0].numpy()
            elif flows is not None:
                check_flows(flows, imgs[0].shape)  # checked, then not used (no motion compensation)
            lefts.append(census(l2))
            rights.append(census(r2))
            if c.weights != "none":
                w1, w2 = self._weight(imgs[0], top), self._weight(l2, top)
            else:
                w1 = np.ones(imgs[0].shape[:2], np.float32)
                w2 = np.ones_like(w1)
            w2 = w2 * match
            if conf is not None:
                w2 = w2 * conf
            weights = [np.ascontiguousarray(w1, np.float32), np.ascontiguousarray(w2, np.float32)]
        guide = None
        if c.p2_gradient > 0:
            gi = [imgs[0]] if len(imgs) == 2 else [imgs[0], l2]
            guide = self._guide(gi, weights if len(imgs) == 4 else None, ratio, top)
        bits_ = c.census[0] * c.census[1] - 1
        disp, valid, confidence = self._matcher.match_codes(lefts, rights, weights, bits_, guide)
        out = self._post(disp, valid, confidence)
        if not parts:
            return out
        gi = [imgs[0]] if len(imgs) == 2 else [imgs[0], l2]
        kept = {
            "lefts": lefts,
            "rights": rights,
            "weights": weights if len(imgs) == 4 else None,
            "bits": bits_,
            "image": fused_image(gi, weights if len(imgs) == 4 else None, ratio, top),
        }
        return replace(out, parts=kept)

    def _post(self, disp: np.ndarray, valid: np.ndarray, confidence: np.ndarray) -> SGMResult:
        """Speckles removed (OpenCV's filter on the valid disparities), holes filled, the median."""
        import cv2

        c = self.config
        if c.speckle_size > 0 and valid.any():
            scale = 16 if c.max_disp * 16 < 32767 else 1
            d16 = np.where(valid, np.round(disp * scale), -scale).astype(np.int16)
            cv2.filterSpeckles(d16, -scale, int(c.speckle_size), float(c.speckle_range * scale))
            valid = valid & (d16 != -scale)
        out = _native.sgm_fill_holes(disp, valid) if c.fill else disp
        if c.median:
            out = cv2.medianBlur(np.ascontiguousarray(out, np.float32), c.median)
        return SGMResult(np.ascontiguousarray(out, np.float32), valid, confidence)

    def video(self, frames, bits: Optional[int] = None):
        """Disparities of a dual-exposure video: ``frames`` yields (left, right, exposure_ev) (the
        exposure may be None: then the ratio is estimated); for each t >= 1 this yields the disparity
        of frame t-1 from frames (t-1, t)."""
        prev = None
        for item in frames:
            if not isinstance(item, (tuple, list)) or len(item) != 3:
                raise InvalidValueError(
                    "frames: expected (left, right, exposure_ev) per frame (exposure_ev may be None)"
                )
            left, right, ev = item
            if prev is not None:
                pl, pr, pev = prev
                known = pev is not None and ev is not None
                yield self(pl, pr, left, right, ev1=pev if known else None, ev2=ev if known else None, bits=bits)
            prev = (left, right, ev)

    def __call__(
        self,
        left1,
        right1,
        left2=None,
        right2=None,
        ev1: Optional[float] = None,
        ev2: Optional[float] = None,
        flows=None,
        bits: Optional[int] = None,
    ):
        """Disparity float32 (H, W) px of frame 1's left view (numpy input), or (B, 1, H, W) for
        tensors; see ``match`` for the arguments."""
        if not isinstance(left1, np.ndarray) and _is_tensor(left1):
            import torch

            parts = [left1, right1, left2, right2]
            for name, p in zip(("right1", "left2", "right2"), parts[1:]):
                if p is not None and not _is_tensor(p):
                    raise DTypeError(f"{name}: expected a tensor like left1, got {type(p).__name__}")
            if flows is not None:
                raise InvalidValueError("flows: given flows need numpy images (one pair, not a batch)")
            batches = [
                None if p is None else self._to_numpy(p, n)
                for p, n in zip(parts, ("left1", "right1", "left2", "right2"))
            ]
            n = len(batches[0])
            if n == 0:
                raise ShapeError("left1: expected a batch of at least one image, got 0")
            for name, b in zip(("right1", "left2", "right2"), batches[1:]):
                if b is not None and len(b) != n:
                    raise ShapeError(f"{name}: expected left1's batch of {n}, got {len(b)}")
            outs = [
                self.match(*(None if b is None else b[i] for b in batches), ev1=ev1, ev2=ev2, bits=bits).disparity
                for i in range(n)
            ]
            return torch.from_numpy(np.stack(outs))[:, None]
        return self.match(left1, right1, left2, right2, ev1=ev1, ev2=ev2, flows=flows, bits=bits).disparity


def fused_image(imgs, weights, ratio: float, top: int) -> np.ndarray:
    """The exposures' weighted mean in frame 1's exposure, float32 in [0, 1], linear: frame 2
    (already warped to frame 1) divided by the ratio e2 / e1, sum_i W_i I_i / (sum_i W_i + 1e-6),
    scaled by min(1, ratio) so that neither frame clips; frame 1's image alone for one exposure."""
    i1 = imgs[0].astype(np.float32) / float(top)
    if len(imgs) == 1:
        return np.clip(i1, 0.0, 1.0)
    (w1, w2), r = weights, float(ratio)
    i2 = imgs[1].astype(np.float32) / float(top) / r
    if i1.ndim == 3:
        w1, w2 = w1[..., None], w2[..., None]
    g = (w1 * i1 + w2 * i2) / (w1 + w2 + 1e-6) * min(1.0, r)
    return np.clip(g, 0.0, 1.0).astype(np.float32)


def _is_tensor(x) -> bool:
    try:
        import torch
    except ImportError:  # no torch: nothing is a tensor
        return False
    return torch.is_tensor(x)
