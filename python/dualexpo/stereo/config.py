"""Configurations of the dual-exposure stereo network, one object per concern (frozen; both saved in
every checkpoint):

* ``StereoConfig``: the layers (what a weights file is for).
* ``FusionConfig``: how the two exposures are fused and the flows between them (what the same
  weights can be run with). ``FusionConfig()`` is the paper's form; ``FusionConfig.preset("shipped")``
  what the shipped weights run with. docs/departures.md says where and why the two differ.

One precedence for every fusion switch, in the API, the CLI, the evaluation and training: an
argument (a switch, or a preset naming them all), then the weights file, then the ``shipped`` preset.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Dict, Mapping, Optional, Tuple

__all__ = [
    "StereoConfig",
    "FusionConfig",
    "CONFIGS",
    "PRESETS",
    "FUSIONS",
    "WARPS",
    "CONTEXTS",
    "get_config",
    "resolve_fusion",
]

# ``FusionConfig.fusion``: where the two exposures meet.
FUSIONS = ("feature", "image", "disparity", "none")
# ``FusionConfig.warp``: how the feature fusion compensates motion.
WARPS = ("features", "images")
# ``FusionConfig.context``: what the context encoder sees in feature fusion.
CONTEXTS = ("frame1", "fused")


@dataclass(frozen=True)
class StereoConfig:
    """A RAFT-Stereo architecture: encoder widths (stem + stages), feature and context channels,
    ``n_downsample`` (features at 1/2^n), GRU ``hidden_dims`` (finest first; one entry per GRU level),
    correlation pyramid ``corr_levels`` x radius ``corr_radius`` over a band of ``max_disp_px``
    pixels, ``iters`` refinement steps at inference, ``shared_backbone`` (context from the feature
    encoder), ``slow_fast`` (RAFT-Stereo's slow-fast GRU schedule)."""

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

    def __post_init__(self) -> None:
        from ..errors import InvalidValueError

        if not 2 <= self.n_downsample <= 3:
            raise InvalidValueError(f"n_downsample: expected 2 or 3, got {self.n_downsample}")
        if len(self.widths) != 4 or not self.hidden_dims or self.iters < 1:
            raise InvalidValueError("widths: expected 4 encoder widths, at least one GRU level and iters >= 1")
        band = self.max_disp_px // 2**self.n_downsample
        if band < 2 ** (self.corr_levels - 1):
            raise InvalidValueError(
                f"max_disp_px: a band of {band} feature px is too narrow for {self.corr_levels} levels"
            )

    @property
    def factor(self) -> int:
        return 2**self.n_downsample

    @property
    def band(self) -> int:
        return self.max_disp_px // self.factor

    def as_dict(self) -> Dict:
        d = asdict(self)
        d["widths"], d["hidden_dims"] = list(self.widths), list(self.hidden_dims)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "StereoConfig":
        """From a checkpoint's ``config`` entry; keys that are not layers (the fusion switches that
        older checkpoints kept here) are left to ``FusionConfig.from_checkpoint``."""
        names = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if k in names}
        d["widths"], d["hidden_dims"] = tuple(d["widths"]), tuple(d["hidden_dims"])
        return cls(**d)

    def variant(self, **changes) -> "StereoConfig":
        return replace(self, **changes)


def _switch(default, help: str, **meta):
    return field(default=default, metadata={"help": help, **meta})


@dataclass(frozen=True)
class FusionConfig:
    """How the same weights fuse two exposures (paper Sec. 5), with the paper's form as defaults.

    ``fusion``, ``weighted`` and ``motion`` are the paper's ablations: the evaluator's choice, never
    taken from a weights file. The others describe what the weights were trained for (a weights file
    records them) or how the flows are computed."""

    fusion: str = _switch(
        "feature",
        "where the exposures are fused: feature (the paper), image, disparity, or none (frame 1 alone)",
        choices=FUSIONS,
    )
    weighted: bool = _switch(True, "the trapezoid intensity weights of Eq. 10 (off: W = 1, the ablation)")
    motion: bool = _switch(True, "warp frame 2 to frame 1 by the optical flow (off: flow 0, the ablation)")
    weight_floor: float = _switch(0.0, "fusion weights f + (1 - f) W, f in [0, 1) (0: Eq. 10 itself)")
    warp: str = _switch(
        "features",
        "motion compensation of the feature fusion: resample frame 2's features (the "
        "paper) or warp its images before encoding",
        choices=WARPS,
    )
    context: str = _switch(
        "frame1",
        "the context encoder's input: frame 1's left image (the paper) or the left images fused at image level",
        choices=CONTEXTS,
    )
    flow_confidence: float = _switch(0.0, "frame 2's weight times exp(-|flow gradient| / TAU) (0: off)")
    flow_preset: int = _switch(
        1, "OpenCV DIS preset of the flows between the frames: 0 ultrafast, 1 fast, 2 medium", choices=(0, 1, 2)
    )
    flow_check: bool = _switch(False, "forward-backward check of the flows: frame 2 gets no weight where it fails")
    flow_min_width: int = _switch(
        0, "DIS on the images enlarged by an integer factor to at least this width (0: as they are)"
    )

    def __post_init__(self) -> None:
        from ..errors import InvalidValueError
        from .fusion import check_flow_confidence, check_min_width, check_preset

        if self.fusion not in FUSIONS:
            raise InvalidValueError(f"fusion: expected one of {FUSIONS}, got {self.fusion!r}")
        if self.warp not in WARPS:
            raise InvalidValueError(f"warp: expected one of {WARPS}, got {self.warp!r}")
        if self.context not in CONTEXTS:
            raise InvalidValueError(f"context: expected one of {CONTEXTS}, got {self.context!r}")
        for name in ("weighted", "motion", "flow_check"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidValueError(f"{name}: expected True or False, got {getattr(self, name)!r}")
        check_flow_confidence(self.flow_confidence)
        check_preset(self.flow_preset)
        check_min_width(self.flow_min_width)
        floor = self.weight_floor
        if isinstance(floor, bool) or not (isinstance(floor, (int, float)) and 0.0 <= floor < 1.0):
            raise InvalidValueError(f"weight_floor: expected a number in [0, 1), got {floor!r}")

    # The ablation switches: a weights file never sets them.
    ABLATIONS = ("fusion", "weighted", "motion")

    @classmethod
    def names(cls) -> Tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def preset(cls, name: str) -> "FusionConfig":
        """``"paper"`` (Sec. 5 as written, with DIS for the paper's flow network) or ``"shipped"``
        (what the shipped weights were trained and chosen for)."""
        from ..errors import InvalidValueError

        if name not in PRESETS:
            raise InvalidValueError(f"preset: expected one of {sorted(PRESETS)}, got {name!r}")
        return PRESETS[name]

    def as_dict(self) -> Dict[str, Any]:
        return asdict(self)

    def variant(self, **changes) -> "FusionConfig":
        return replace(self, **changes)

    @classmethod
    def from_checkpoint(cls, state: Mapping) -> Dict[str, Any]:
        """The switches a checkpoint records (no ablation switch): its ``fusion`` entry, or, in
        checkpoints written before that entry existed, the switch keys of its ``config`` overridden
        by its ``inference`` entry. Only the keys the file has."""
        from ..errors import InvalidValueError

        names = set(cls.names()) - set(cls.ABLATIONS)
        if "fusion" in state:
            rec = state["fusion"]
            if not isinstance(rec, Mapping) or not set(rec) <= set(cls.names()):
                raise InvalidValueError(f"checkpoint: its fusion entry is not a dict of {cls.names()}: {rec!r}")
            return {k: v for k, v in rec.items() if k in names}
        old = {k: v for k, v in state.get("config", {}).items() if k in names}
        inference = state.get("inference", {})
        if not isinstance(inference, Mapping) or not set(inference) <= set(cls.names()):
            raise InvalidValueError(
                f"checkpoint: its inference entry is not a dict of switches {cls.names()}: {inference!r}"
            )
        old.update({k: v for k, v in inference.items() if k in names})
        if state.get("config", {}).get("nomatch_fill", "none") != "none":
            raise InvalidValueError("checkpoint: it was trained with nomatch_fill, which this version no longer has")
        return old


PRESETS: Dict[str, FusionConfig] = {
    "paper": FusionConfig(),
    "shipped": FusionConfig(
        weight_floor=0.1,
        warp="images",
        context="fused",
        flow_confidence=0.5,
        flow_preset=2,
        flow_check=True,
        flow_min_width=640,
    ),
}


def resolve_fusion(recorded: Optional[Mapping] = None, preset: Optional[str] = None, **given) -> FusionConfig:
    """The one precedence: ``given`` switches (None: not given), then the named ``preset`` if one is
    given (it names every switch, so the weights file's record is not consulted), then ``recorded``
    (``FusionConfig.from_checkpoint``), then the ``shipped`` preset."""
    from ..errors import InvalidValueError

    unknown = set(given) - set(FusionConfig.names())
    if unknown:
        raise InvalidValueError(f"{sorted(unknown)[0]}: not a fusion switch (expected one of {FusionConfig.names()})")
    if preset is not None:
        base = FusionConfig.preset(preset)
    else:
        base = PRESETS["shipped"].variant(**dict(recorded or {}))
    return base.variant(**{k: v for k, v in given.items() if v is not None})


CONFIGS = {
    # Made for CPUs: narrow encoders, features at 1/8, one small GRU, few iterations.
    "compact": StereoConfig(),
    # compact's layers with features, correlation and updates at 1/4 (the paper's RAFT-Stereo scale):
    # every layer has compact's shape but the upsampling mask's, so compact's weights start it
    # (``train.adapt_state``).
    "compact4": StereoConfig(name="compact4", n_downsample=2),
    # RAFT-Stereo's realtime setting: shared backbone, 1/8, two GRU levels, slow-fast, 7 iterations.
    "realtime": StereoConfig(
        name="realtime",
        widths=(64, 64, 96, 128),
        feat_dim=256,
        context_dim=128,
        hidden_dims=(128, 128),
        n_downsample=3,
        iters=7,
        shared_backbone=True,
        slow_fast=True,
    ),
    # RAFT-Stereo's default: features at 1/4, three GRU levels.
    "default": StereoConfig(
        name="default",
        widths=(64, 64, 96, 128),
        feat_dim=256,
        context_dim=128,
        hidden_dims=(128, 128, 128),
        n_downsample=2,
        iters=12,
    ),
}


def get_config(name: str) -> StereoConfig:
    from ..errors import InvalidValueError

    if name not in CONFIGS:
        raise InvalidValueError(f"config: expected one of {sorted(CONFIGS)}, got {name!r}")
    return CONFIGS[name]
