"""Configurations of the dual-exposure stereo network (frozen; saved inside every checkpoint)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Dict, Tuple

__all__ = ["StereoConfig", "CONFIGS", "SWITCHES", "WARPS", "CONTEXTS", "NOMATCH_FILLS", "get_config"]

# The fields that switch how the same weights are used (the dual-exposure fusion and its ablations),
# as opposed to the layers: a checkpoint loads into any setting of them.
SWITCHES = ("fusion", "weighted", "motion", "weight_floor", "warp", "context", "nomatch_fill", "flow_confidence")
# ``StereoConfig.warp``: how the feature fusion compensates motion.
WARPS = ("features", "images")
# ``StereoConfig.context``: what the context encoder sees in feature fusion.
CONTEXTS = ("frame1", "fused")
# ``StereoConfig.nomatch_fill``: what frame 2's image holds, after ``warp="images"``, where it has no match.
NOMATCH_FILLS = ("none", "frame1")


@dataclass(frozen=True)
class StereoConfig:
    """A RAFT-Stereo architecture and the dual-exposure switches.

    Architecture: encoder widths (stem + stages), feature and context channels, ``n_downsample``
    (features at 1/2^n), GRU ``hidden_dims`` (finest first; one entry per GRU level), correlation
    pyramid ``corr_levels`` x radius ``corr_radius`` over a band of ``max_disp_px`` pixels,
    ``iters`` refinement steps, ``shared_backbone`` (context from the feature encoder).

    Dual exposure (paper Sec. 5 and its ablations): ``fusion`` = "feature" (the paper), "image",
    "disparity" or "none" (single exposure: frame 1 only); ``weighted`` (the trapezoid weights, else
    W = 1); ``motion`` (warp frame 2 by optical flow, else flow = 0); ``weight_floor`` f: the weights
    used are f + (1 - f) W (0, the default, is the paper's Eq. 10; with f > 0 a clipped or black input
    keeps a little weight, so the fused feature does not switch between the two frames' features at
    every clip boundary: an addition to the paper, off by default); ``warp``: how feature fusion
    compensates motion: "features" (the paper: frame 2's features and weights resampled at every
    feature scale) or "images" (frame 2's image warped to frame 1 at full resolution before it is
    encoded, then fused without resampling: a stride-8 encoder is not shift-equivariant below a cell,
    so resampling features at 1/8 costs accuracy; see docs/stereo_model.md); ``context``: what the
    context encoder (the GRU's initial state and its per-iteration inputs) sees with feature fusion:
    "frame1" (RAFT-Stereo's, the paper's: frame 1's left image) or "fused" (the two left images fused
    by Eq. 11 at image level, frame 2 warped to frame 1, in the brighter frame's units: once ADEC's
    exposures have diverged, frame 1 is the darker one every other pair, and a context encoder
    that sees only it has little to go on where it is black; an addition to the paper, off in these
    configurations, on in the shipped stage-12 and -13 weights, which ``from_pretrained`` takes it from; see
    docs/stereo_model.md); ``nomatch_fill`` (with ``warp="images"``): what the warped frame 2 holds
    where it has no match (the flow's consistency check failed, or the sample left the image; these
    pixels have no weight in the fusion either way): "none" (what the warp leaves: frame 2's own
    pixel where the check removed the flow, which is how DIS's checked flows mark samples that leave
    the image too; with a given flow, zeros outside the image and the occluder where it hides the
    point) or "frame1" (frame 1's image there, brought to frame 2's exposure: times r = e2 / e1,
    clipped), so that frame 2's stride-8 encoder does not see another part of the scene (or zeros)
    there, which spills into its valid neighbours' features (on the furnished renders a fifth of
    frame 1's pixels have no match in the next frame; an addition to the paper, whose warp resamples
    features); ``flow_confidence`` tau (0: off, the default): frame 2's weight times
    exp(-sum |d flow / d x| / tau), the flow's local deformation (a pixel whose neighbours move
    differently: scale changes under forward motion near the camera, occlusion borders, flow errors;
    no-match pixels count as flow 0, so their neighbours lose weight too), where the warped frame 2 is
    least like frame 1 at another exposure. It joins the no-match mask, so it applies with and without
    the intensity weights (W = 1), and not without motion compensation. An addition to the paper; see
    docs/stereo_model.md. Checkpoints keep the switches they were trained with; a weights file may
    also name inference-only choices (``inference``: the shipped compact weights run with
    ``flow_confidence`` 0.5, chosen on validation), which ``from_pretrained`` applies where its
    argument is None.
    """

    name: str = "compact"
    widths: Tuple[int, ...] = (32, 32, 48, 64)
    feat_dim: int = 64
    context_dim: int = 64
    hidden_dims: Tuple[int, ...] = (64,)
    n_downsample: int = 3
    corr_levels: int = 4
    corr_radius: int = 4
    max_disp_px: int = 192
    iters: int = 6
    shared_backbone: bool = False
    slow_fast: bool = False
    fusion: str = "feature"
    weighted: bool = True
    motion: bool = True
    weight_floor: float = 0.0
    warp: str = "features"
    context: str = "frame1"
    nomatch_fill: str = "none"
    flow_confidence: float = 0.0

    def __post_init__(self) -> None:
        from ..errors import InvalidValueError
        from .fusion import check_flow_confidence

        if self.fusion not in ("feature", "image", "disparity", "none"):
            raise InvalidValueError(f"fusion: expected feature, image, disparity or none, got {self.fusion!r}")
        if self.warp not in WARPS:
            raise InvalidValueError(f"warp: expected features or images, got {self.warp!r}")
        if self.context not in CONTEXTS:
            raise InvalidValueError(f"context: expected one of {CONTEXTS}, got {self.context!r}")
        if self.nomatch_fill not in NOMATCH_FILLS:
            raise InvalidValueError(f"nomatch_fill: expected one of {NOMATCH_FILLS}, got {self.nomatch_fill!r}")
        if self.nomatch_fill != "none" and self.warp != "images":
            raise InvalidValueError(f"nomatch_fill: {self.nomatch_fill!r} fills the warped frame 2's image, which needs "
                                    f"warp='images' (got warp={self.warp!r})")
        check_flow_confidence(self.flow_confidence)
        if not (isinstance(self.weight_floor, (int, float)) and 0.0 <= self.weight_floor < 1.0):
            raise InvalidValueError(f"weight_floor: expected a number in [0, 1), got {self.weight_floor!r}")
        if not 2 <= self.n_downsample <= 3:
            raise InvalidValueError(f"n_downsample: expected 2 or 3, got {self.n_downsample}")
        if len(self.widths) != 4 or not self.hidden_dims or self.iters < 1:
            raise InvalidValueError("widths: expected 4 encoder widths, at least one GRU level and iters >= 1")
        band = self.max_disp_px // 2 ** self.n_downsample
        if band < 2 ** (self.corr_levels - 1):
            raise InvalidValueError(f"max_disp_px: a band of {band} feature px is too narrow for {self.corr_levels} levels")

    @property
    def factor(self) -> int:
        return 2 ** self.n_downsample

    @property
    def band(self) -> int:
        return self.max_disp_px // self.factor

    def as_dict(self) -> Dict:
        d = asdict(self)
        d["widths"], d["hidden_dims"] = list(self.widths), list(self.hidden_dims)
        return d

    @classmethod
    def from_dict(cls, d: Dict) -> "StereoConfig":
        d = dict(d)
        d["widths"], d["hidden_dims"] = tuple(d["widths"]), tuple(d["hidden_dims"])
        return cls(**d)

    def layers(self) -> Dict:
        """``as_dict`` without the ``SWITCHES``: equal for configurations that share weights."""
        return {k: v for k, v in self.as_dict().items() if k not in SWITCHES}

    def variant(self, **changes) -> "StereoConfig":
        return replace(self, **changes)


CONFIGS = {
    # Made for CPUs: narrow encoders, features at 1/8, one small GRU, few iterations.
    "compact": StereoConfig(),
    # RAFT-Stereo's realtime setting: shared backbone, 1/8, two GRU levels, slow-fast, 7 iterations.
    "realtime": StereoConfig(name="realtime", widths=(64, 64, 96, 128), feat_dim=256, context_dim=128,
                             hidden_dims=(128, 128), n_downsample=3, iters=7, shared_backbone=True, slow_fast=True),
    # RAFT-Stereo's default: features at 1/4, three GRU levels, 32 iterations in training.
    "default": StereoConfig(name="default", widths=(64, 64, 96, 128), feat_dim=256, context_dim=128,
                            hidden_dims=(128, 128, 128), n_downsample=2, iters=12),
}


def get_config(name: str) -> StereoConfig:
    from ..errors import InvalidValueError

    if name not in CONFIGS:
        raise InvalidValueError(f"config: expected one of {sorted(CONFIGS)}, got {name!r}")
    return CONFIGS[name]
