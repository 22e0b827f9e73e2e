"""Short text summaries of arrays for reprs: ``1`` for a uniform array, ``[1, 1.91]`` for a
range (the model is numpy's summarization and scipy's ``OptimizeResult``)."""

from __future__ import annotations

import numpy as np


def span(values) -> str:
    """``"1"`` if all values are equal, else ``"[min, max]"`` (6 significant digits)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return "[]"
    lo, hi = float(np.min(a)), float(np.max(a))
    return f"{lo:.6g}" if lo == hi else f"[{lo:.6g}, {hi:.6g}]"
