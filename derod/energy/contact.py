"""Self-contact of a rod: broad phase, exclusions and the step guard (docs/physics.md,
"Self-contact"); the per-pair kernels are :mod:`derod.kernels.contact`.

Nodes are (n_nodes, 3) arrays in node order; an edge j joins nodes j and j+1 (mod N for a
closed rod). Pair lists are two int64 arrays (pair_a, pair_b) with pair_a < pair_b.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from derod.kernels import contact as kc

CCD_SAFETY = 0.1
"""σ of the conservative advancement: a step stops where a pair's gap has fallen to σ of its
value at the start (docs/physics.md, "Self-contact")."""
CCD_MAX_ITER = 200
"""Advancement steps per pair (the τ reached is returned, still before contact)."""
EXCLUSION_ARC = np.pi
"""Pairs of edges closer than EXCLUSION_ARC · a along the rod are excluded."""


def edge_endpoints(nodes: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends), each (N, 3): the end nodes of every edge."""
    nodes = np.asarray(nodes, dtype=float)
    ends = np.roll(nodes, -1, axis=0) if closed else nodes[1:]
    starts = nodes if closed else nodes[:-1]
    return starts, ends


def excluded(pair_a: np.ndarray, pair_b: np.ndarray, rest_lengths: np.ndarray,
             radius: float, closed: bool) -> np.ndarray:
    """Mask (m,) of the pairs closer than πa along the rod: the rest arclength between their
    nearest ends (around the ring for a closed rod) below EXCLUSION_ARC · radius. Edges that
    share a node (arclength 0) are always excluded."""
    s = np.concatenate([[0.0], np.cumsum(rest_lengths)])  # arclength of node i
    total = s[-1]
    lo = np.minimum(pair_a, pair_b)
    hi = np.maximum(pair_a, pair_b)
    between = s[hi] - s[lo + 1]  # from the end of the first edge to the start of the second
    if closed:
        around = total - (s[hi + 1] - s[lo])  # the other way round the ring
        between = np.minimum(between, around)
        shared = (hi - lo == 1) | (hi - lo == rest_lengths.size - 1)
    else:
        shared = hi - lo == 1
    return shared | (between < EXCLUSION_ARC * radius * (1.0 - 1e-12)) | (lo == hi)


def candidate_pairs(nodes: np.ndarray, rest_lengths: np.ndarray, radius: float, reach: float,
                    closed: bool = False, motion: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The non-excluded edge pairs that can come within gap ``reach`` of each other.

    A KD-tree on the edge midpoints returns the pairs with midpoints within
    2a + reach + l_max (l_max the longest edge), O(N log N). ``motion`` (n_nodes, 3): a
    straight step of the nodes; the radius grows by 2 max|motion| so every pair that can
    come within reach during the step is listed. Returns (pair_a, pair_b), sorted.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive, got {radius!r}")
    if not (np.isfinite(reach) and reach >= 0):
        raise ValueError(f"reach must be finite and ≥ 0, got {reach!r}")
    p, e = edge_endpoints(nodes, closed)
    mid = 0.5 * (p + e)
    lmax = float(np.sqrt(((e - p) ** 2).sum(axis=1)).max())
    r = 2.0 * radius + reach + lmax
    if motion is not None:
        r += 2.0 * float(np.sqrt((np.asarray(motion, dtype=float) ** 2).sum(axis=1)).max())
    pairs = cKDTree(mid).query_pairs(r, output_type="ndarray")
    if pairs.shape[0] == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
    b = np.maximum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
    keep = ~excluded(a, b, np.asarray(rest_lengths, dtype=float), radius, closed)
    a, b = a[keep], b[keep]
    order = np.lexsort((b, a))
    return np.ascontiguousarray(a[order]), np.ascontiguousarray(b[order])


def max_step_fraction(x: np.ndarray, dx: np.ndarray, pairs: tuple[np.ndarray, np.ndarray],
                      a: float, closed: bool = False, safety: float = CCD_SAFETY) -> float:
    """The largest fraction τ ∈ [0, 1] of the straight step x + τ dx that keeps every pair
    short of contact (gap d − 2a > 0), by conservative advancement per pair.

    x, dx: nodes and their step (n_nodes, 3); pairs: (pair_a, pair_b) covering the step
    (:func:`candidate_pairs` with ``motion=dx``). τ < 1 is a lower bound of the first time of
    impact at which the closest pair still keeps ``safety`` of its gap; 0 if a pair already
    touches.
    """
    x = np.ascontiguousarray(x, dtype=float)
    dx = np.ascontiguousarray(dx, dtype=float)
    if x.shape != dx.shape or x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x and dx must both have shape (n_nodes, 3), got {x.shape} and "
                         f"{dx.shape}")
    if not 0.0 < safety < 1.0:
        raise ValueError(f"safety must lie in (0, 1), got {safety!r}")
    pa = np.ascontiguousarray(pairs[0], dtype=np.int64)
    pb = np.ascontiguousarray(pairs[1], dtype=np.int64)
    n_edges = x.shape[0] if closed else x.shape[0] - 1
    q = _as_layout(x, closed)  # the kernel finds the nodes through kernels/layout.py
    dq = _as_layout(dx, closed)
    return float(kc.max_step_fraction_pairs(q, dq, n_edges, closed, pa, pb, float(a), safety,
                                            CCD_MAX_ITER))


def _as_layout(nodes: np.ndarray, closed: bool) -> np.ndarray:
    """Nodes (n_nodes, 3) in an unknown vector of the layout (angles zero)."""
    from derod.kernels.layout import pack_q

    n_edges = nodes.shape[0] if closed else nodes.shape[0] - 1
    return pack_q(nodes, np.zeros(n_edges), closed)
