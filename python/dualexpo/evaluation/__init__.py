"""The one evaluation (``dualexpo eval``): exposure controllers in closed loop on the same videos, the
stereo model on what each captured, ablations, SGBM, the DR-expansion sweep, traces and panels, with
paired 95% intervals. ``runner`` holds the named protocols and the jobs, ``closed_loop`` the loop every
job runs, ``metrics`` the metrics and their aggregation, ``paired`` the intervals, ``merge``
``results.json`` and ``report`` ``report.md``."""

from .metrics import aggregate, image_row
from .paired import paired_difference, verdict
from .runner import PROTOCOLS, EvalConfig, protocol, run

__all__ = ["EvalConfig", "PROTOCOLS", "protocol", "run", "image_row", "aggregate", "paired_difference", "verdict"]
