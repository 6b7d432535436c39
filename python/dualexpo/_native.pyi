# Private stubs of the Rust extension; the public API is the Python package around it.
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

_Roi = Optional[Tuple[int, int, int, int]]
_Metrics = Tuple[float, float, float, float, int]  # S, L, H, mean, n
_Step = Tuple[float, float, str]  # e1, e2, branch
_Update = Tuple[int, float, _Metrics, float, Optional[_Step]]  # frame, ev used, metrics, next ev, step
_Split = Tuple[float, float, float, float, bool]  # ev applied, exposure_s, shutter_s, gain, clamped

def _after_fork_in_child() -> None: ...
def _panic_selftest() -> None: ...
def histogram(img: np.ndarray, bits: Optional[int] = ..., roi: _Roi = ..., stride: int = ...) -> np.ndarray: ...
def metrics(
    img: np.ndarray,
    bits: Optional[int] = ...,
    roi: _Roi = ...,
    stride: int = ...,
    low_threshold: float = ...,
    high_threshold: float = ...,
) -> _Metrics: ...

PAPER: Dict[str, float]

def metrics_from_histogram(hist: np.ndarray, low_threshold: float = ..., high_threshold: float = ...) -> _Metrics: ...
def adec_step_images(
    e1: float,
    e2: float,
    img1: np.ndarray,
    img2: np.ndarray,
    alpha: float = ...,
    tau_h: float = ...,
    gap: float = ...,
    ev_min: float = ...,
    ev_max: float = ...,
    domain: str = ...,
    bits: Optional[int] = ...,
    roi: _Roi = ...,
    stride: int = ...,
    low_threshold: float = ...,
    high_threshold: float = ...,
) -> Tuple[float, float, str, _Metrics, _Metrics]: ...
def adec_step_metrics(
    e1: float,
    e2: float,
    m1: Tuple[float, float, float],
    m2: Tuple[float, float, float],
    alpha: float = ...,
    tau_h: float = ...,
    gap: float = ...,
    ev_min: float = ...,
    ev_max: float = ...,
    domain: str = ...,
) -> _Step: ...
def capture(
    radiance: np.ndarray,
    exposure_ev: float,
    camera: Camera,
    seed: int = ...,
    view: int = ...,
    noise: Optional[np.ndarray] = ...,
    noiseless: bool = ...,
) -> Tuple[np.ndarray, _Split]: ...
def capture_stereo(
    left: np.ndarray,
    right: np.ndarray,
    exposure_ev: float,
    camera: Camera,
    seed: int = ...,
    noise_left: Optional[np.ndarray] = ...,
    noise_right: Optional[np.ndarray] = ...,
    noiseless: bool = ...,
) -> Tuple[np.ndarray, np.ndarray, _Split]: ...
def standard_normal(shape: Sequence[int], seed: int = ..., view: int = ...) -> np.ndarray: ...

class _Controller:
    def exposure_for_next_frame(self) -> float: ...
    def update(self, img: np.ndarray, exposure_ev: Optional[float] = ...) -> _Update: ...

class AdecController(_Controller):
    def __init__(
        self,
        e1: float = ...,
        e2: float = ...,
        alpha: float = ...,
        tau_h: float = ...,
        gap: float = ...,
        ev_min: float = ...,
        ev_max: float = ...,
        domain: str = ...,
        bits: Optional[int] = ...,
        roi: _Roi = ...,
        stride: int = ...,
        low_threshold: float = ...,
        high_threshold: float = ...,
    ) -> None: ...
    def exposures(self) -> Tuple[float, float]: ...
    def update_metrics(self, m: _Metrics, exposure_ev: Optional[float] = ...) -> _Update: ...

class AverageAe(_Controller):
    def __init__(
        self,
        exposure_ev: float = ...,
        target: float = ...,
        k: float = ...,
        ev_min: float = ...,
        ev_max: float = ...,
        bits: Optional[int] = ...,
        roi: _Roi = ...,
        stride: int = ...,
    ) -> None: ...

class GradientAe(_Controller):
    def __init__(
        self,
        exposure_ev: float = ...,
        anchors: Optional[Sequence[float]] = ...,
        lam: float = ...,
        delta: float = ...,
        kp: float = ...,
        d: float = ...,
        ev_min: float = ...,
        ev_max: float = ...,
        bits: Optional[int] = ...,
        roi: _Roi = ...,
        stride: int = ...,
    ) -> None: ...
    @property
    def last_gamma(self) -> Optional[float]: ...

class FixedDual(_Controller):
    def __init__(self, e1: float, e2: float, bits: Optional[int] = ..., roi: _Roi = ..., stride: int = ...) -> None: ...

class Camera:
    def __init__(
        self,
        recipe: str,
        bits: int,
        exposure_ref_s: float,
        shutter_min_s: float,
        shutter_max_s: float,
        gain_max: float,
        sigma_pre: float,
        sigma_post: float,
        shot_noise: bool,
        full_well_e: float,
        electrons_per_unit: float,
        black_level: float,
        dr_range: float,
    ) -> None: ...
    def split(self, exposure_ev: float) -> _Split: ...
    def ev_bounds(self) -> Tuple[float, float]: ...
    def ev_for_level(self, phi: float, phi_max: float, level: float) -> float: ...

# Ray casting (synthetic videos) and the band correlation (stereo network).
def cast_first(
    origins: np.ndarray, dirs: np.ndarray, boxes: np.ndarray, plane_y: Optional[float] = ..., t_min: float = ...
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def cast_any(
    origins: np.ndarray, dirs: np.ndarray, t_max: np.ndarray, boxes: np.ndarray, t_min: float = ...
) -> np.ndarray: ...
def cast_prims_first(
    kinds: np.ndarray,
    xforms: np.ndarray,
    params: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    t_min: float = ...,
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]: ...
def cast_prims_any(
    kinds: np.ndarray,
    xforms: np.ndarray,
    params: np.ndarray,
    origins: np.ndarray,
    dirs: np.ndarray,
    t_max: np.ndarray,
    t_min: float = ...,
) -> np.ndarray: ...
def corr_volume(fmap1: np.ndarray, fmap2: np.ndarray, max_disp: int, channels_first: bool = ...) -> np.ndarray: ...
def corr_volume_backward(
    fmap1: np.ndarray, fmap2: np.ndarray, grad: np.ndarray, max_disp: int, channels_first: bool = ...
) -> Tuple[np.ndarray, np.ndarray]: ...
def corr_pool(volume: np.ndarray) -> np.ndarray: ...
def corr_pool_backward(grad: np.ndarray, disp: int) -> np.ndarray: ...
def corr_lookup(
    volumes: Sequence[np.ndarray], disparity: np.ndarray, radius: int, channels_last: bool = ...
) -> np.ndarray: ...
def corr_lookup_backward(
    grad: np.ndarray, disparity: np.ndarray, disps: Sequence[int], radius: int, channels_last: bool = ...
) -> Sequence[np.ndarray]: ...
