"""Self-intersection check of a rod (without a ``[contact]`` term nothing keeps a rod from
passing through itself, which is not physical, so every result says whether it does).

The rod is a tube of radius r around its centerline. Two pieces of it interpenetrate when
their centerlines come closer than 2r. Pieces close *along* the rod are always that close, so
a pair of edges counts only if the rod has come back towards itself between them: their gap g
in rest arclength is at least π r (for a centerline of curvature ≤ 1/r, points πr apart along
it are 2r apart in space) and their distance is below g/2 (on a circle that needs a turn of
more than 217°; on a straight piece the distance is g). ``min_distance`` is the smallest
distance over the pairs that count (∞ if none within the search reach).

r is ``rod.radius`` or ``rod.meta["radius"]`` where given, else the radius of the solid
circular section with the rod's stiffnesses, r = 2 √(B / EA) (EA = 4B/r², as the default
stretching stiffness), the smallest over the edges.

Cost O(N log N): candidate pairs from a KD-tree (scipy.spatial.cKDTree) over the midpoints of
chords of about r/2 (groups of edges when the edges are much shorter than r), then exact
segment–segment distances between the edges of the close chords.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from derod.model.rod import Rod

MAX_DOUBLINGS = 4
"""The search reach starts at 2r (plus the chord slack) and doubles up to this many times:
``min_distance`` is exact below about 32 r, and ``inf`` (clear) beyond."""


@dataclass(frozen=True)
class SelfContact:
    """Smallest distance between non-neighbouring edges and the threshold 2r it is held to."""

    min_distance: float  # inf if no pair of edges is far enough apart along the rod
    contact_radius: float  # 2 r
    self_intersecting: bool
    pair: tuple[int, int] | None  # the two edges of min_distance



def near_pairs(points: np.ndarray, radius: float) -> np.ndarray:
    """Index pairs (k, 2) of ``points`` (n, 3) closer than ``radius`` (a KD-tree query).

    The tree squares distances, so points and radius are first scaled to order one: a state
    at 1e200 (an overflowing start, reported by the solver) does not overflow the query."""
    scale = float(np.max(np.abs(points))) if points.size else 1.0
    if not np.isfinite(scale) or not np.isfinite(radius):
        n = points.shape[0]
        i, j = np.triu_indices(n, 1)
        return np.stack([i, j], axis=1)  # nothing can be told apart: every pair
    scale = scale or 1.0
    return cKDTree(points / scale).query_pairs(radius / scale, output_type="ndarray")

def section_radius(rod: Rod) -> float:
    """r: ``rod.radius``, ``rod.meta["radius"]``, else 2 √(B/EA) (smallest over the edges)."""
    r = getattr(rod, "radius", None)
    if r is None:
        r = rod.meta.get("radius") if isinstance(rod.meta, dict) else None
    if r is None:
        r = float(np.min(2.0 * np.sqrt(np.minimum(*rod.bending_pair()) / rod.EA)))
    return float(r)


def segment_distances(p1, q1, p2, q2) -> np.ndarray:
    """Distances (m,) between segments [p1, q1] and [p2, q2] (arrays (m, 3))."""
    d1, d2, w = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d1, w)
    f = np.einsum("ij,ij->i", d2, w)
    den = a * e - b * b
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / np.maximum(den, tiny), 0, 1),
                     0.0)
        t = (b * s + f) / np.maximum(e, tiny)
        s = np.where(t < 0, np.clip(-c / np.maximum(a, tiny), 0, 1),
                     np.where(t > 1, np.clip((b - c) / np.maximum(a, tiny), 0, 1), s))
        t = np.clip(t, 0, 1)
    diff = w + s[:, None] * d1 - t[:, None] * d2
    return np.sqrt(np.einsum("ij,ij->i", diff, diff))


def self_contact(rod: Rod, radius: float | None = None) -> SelfContact:
    """Smallest distance between edges more than π r apart along the rod (see module doc)."""
    r = section_radius(rod) if radius is None else float(radius)
    x = np.asarray(rod.edge_nodes())  # a closed rod: x_0 repeated, arc gaps taken both ways
    if not np.isfinite(x).all() or not np.all(np.abs(x) < 1e100):
        return SelfContact(float("nan"), 2.0 * r, False, None)  # no geometry to check
    n = rod.n_edges
    s = np.concatenate([[0.0], np.cumsum(rod.rest_lengths)])
    gap_min = np.pi * r
    h_mean = float(s[-1] / n)
    m = max(1, int(0.5 * r / h_mean))  # edges per chord
    starts = np.arange(0, n, m)
    ends = np.minimum(starts + m, n)
    mid = 0.5 * (x[starts] + x[ends])
    half = 0.5 * np.linalg.norm(x[ends] - x[starts], axis=1)
    # the chord polygon is within max sagitta of the edges; bound it by the node spread
    spread = np.array([np.max(np.linalg.norm(x[a:b + 1] - mid[k], axis=1))
                       for k, (a, b) in enumerate(zip(starts, ends, strict=True))]) \
        if m > 1 else half
    slack = 2.0 * float(spread.max())  # midpoint distance ≤ edge distance + slack
    reach = 2.0 * r + slack
    best, pair = np.inf, None
    tree = cKDTree(mid)
    for _ in range(MAX_DOUBLINGS + 1):
        best, pair = _closest_far_pair(tree, reach, starts, ends, x, s, gap_min, mid, spread,
                                       float(s[-1]) if rod.closed else np.inf)
        if best <= reach - slack:  # every pair closer than best was among the candidates
            break
        reach *= 2.0
    else:
        best, pair = np.inf, None  # clear of itself by more than the last reach
    return SelfContact(best, 2.0 * r, bool(best < 2.0 * r), pair)


def _closest_far_pair(tree, reach, starts, ends, x, s, gap_min, mid, spread, period=np.inf):
    """(distance, edge pair) of the closest far-apart edges among chords within ``reach``.

    ``period``: the length of a closed rod (the arc gap is the shorter way round), else inf.
    """
    best, pair = np.inf, None
    cand = tree.query_pairs(reach, output_type="ndarray")
    if cand.size:
        i, j = np.minimum(cand[:, 0], cand[:, 1]), np.maximum(cand[:, 0], cand[:, 1])
        # chords that may hold a pair that counts: far enough apart along the rod, and
        # closer (at least) than half their largest arc gap
        span = np.minimum(s[ends[j]] - s[starts[i]], period - s[starts[j]] + s[ends[i]])
        low = np.linalg.norm(mid[i] - mid[j], axis=1) - spread[i] - spread[j]
        keep = (span > gap_min) & (low < 0.5 * span)
        ei, ej = _expand(starts, ends, i[keep], j[keep])
        if ei.size:
            gap = np.minimum(s[ej] - s[ei + 1], period - s[ej + 1] + s[ei])
            ok = (ej > ei + 1) & (gap >= gap_min - 1e-12 * s[-1])
            ei, ej, gap = ei[ok], ej[ok], gap[ok]
        if ei.size:
            d = segment_distances(x[ei], x[ei + 1], x[ej], x[ej + 1])
            d = np.where(d < 0.5 * gap, d, np.inf)  # the rod came back
            k = int(np.argmin(d))
            if np.isfinite(d[k]):
                best, pair = float(d[k]), (int(ei[k]), int(ej[k]))
    return best, pair


def _expand(starts, ends, ci, cj):
    """All (edge of chord ci, edge of chord cj) pairs, flattened (vectorized)."""
    m = int(np.max(ends - starts)) if starts.size else 1
    k = np.arange(m)
    ea = starts[ci][:, None] + k  # (P, m)
    eb = starts[cj][:, None] + k
    va = ea < ends[ci][:, None]
    vb = eb < ends[cj][:, None]
    ei = np.broadcast_to(ea[:, :, None], (ci.size, m, m))
    ej = np.broadcast_to(eb[:, None, :], (ci.size, m, m))
    valid = va[:, :, None] & vb[:, None, :]
    return ei[valid], ej[valid]
