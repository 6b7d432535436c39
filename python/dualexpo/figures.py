"""The one place figures get matplotlib: pyplot on the Agg backend (files, no display), imported when
a figure is first drawn (matplotlib is an optional extra)."""

from __future__ import annotations

__all__ = ["pyplot"]


def pyplot():
    """``matplotlib.pyplot`` with the Agg backend selected."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
