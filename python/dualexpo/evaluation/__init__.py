"""The paper's tables and figures from one command (``dualexpo eval``): every exposure controller in
closed loop on the same videos, the stereo model on what each captured, ablations, the DR-expansion
sweep, traces and panels. See ``runner`` for the jobs, ``metrics`` for the metrics and their
aggregation, ``merge`` for ``results.json`` and ``report`` for ``report.md``."""

from .metrics import aggregate, image_row
from .runner import EvalConfig, run

__all__ = ["EvalConfig", "run", "image_row", "aggregate"]
