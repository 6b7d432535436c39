"""dualexpo: dual-exposure stereo for extended-dynamic-range 3D imaging (Choi et al., CVPR 2025).

The control loop (``dualexpo.adec``, ``dualexpo.control``, ``dualexpo.metrics``) and the
image-formation model (``dualexpo.formation``) run in a Rust core and need only numpy; the learned
parts import torch when used.
"""

import os as _os

from . import _native, adec, capture, control, errors, formation, metrics
from .adec import ADEC, Step, Update
from .errors import DTypeError, DualExpoError, InvalidValueError, ShapeError
from .formation import CameraModel
from .metrics import Metrics

__version__ = "0.1.0"

# rayon's thread pool does not survive fork() (DataLoader workers): children make their own.
if hasattr(_os, "register_at_fork"):
    _os.register_at_fork(after_in_child=_native._after_fork_in_child)

__all__ = [
    "adec",
    "capture",
    "control",
    "errors",
    "formation",
    "metrics",
    "ADEC",
    "Step",
    "Update",
    "Metrics",
    "CameraModel",
    "DualExpoError",
    "ShapeError",
    "InvalidValueError",
    "DTypeError",
    "__version__",
]
