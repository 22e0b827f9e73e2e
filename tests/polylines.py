"""Polylines for the tests' hand-built rods."""

from __future__ import annotations

import numpy as np


def resample(points, h: float) -> np.ndarray:
    """The nodes of the polyline through ``points`` with each segment cut into equal edges of
    length at most ``h`` ((n, 3), the corners kept)."""
    out = [np.array(points[0], dtype=float)]
    for p, q in zip(points[:-1], points[1:], strict=True):
        p, q = np.array(p, dtype=float), np.array(q, dtype=float)
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / h)))
        out.extend(p + (q - p) * k / n for k in range(1, n + 1))
    return np.array(out)
