"""The learned half of dual-exposure stereo (torch): a RAFT-Stereo network with motion-aware
dual-exposure feature fusion, its band correlation volume (Rust on CPU, torch on CUDA), training, and
the user-facing ``DualExposureStereo``; and the classical engine beside it, ``DualExposureSGM``
(cost-level fusion and semi-global matching in the Rust core)."""

from .api import DualExposureStereo
from .config import CONFIGS, StereoConfig, get_config
from .corr import CorrBlock1D, CorrPyramid, corr_pyramid
from .sgm import DualExposureSGM, SGMConfig, SGMResult

__all__ = [
    "DualExposureStereo",
    "DualExposureSGM",
    "SGMConfig",
    "SGMResult",
    "CONFIGS",
    "StereoConfig",
    "get_config",
    "CorrBlock1D",
    "CorrPyramid",
    "corr_pyramid",
]
