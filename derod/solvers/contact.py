"""Self-intersection check of a rod (derod has no contact model: a rod passing through itself
is not physical, so every result says whether it does).

The rod is a tube of radius r around its centerline. Two pieces of it interpenetrate when
their centerlines come closer than 2r. Pieces close *along* the rod are always that close, so
pairs of edges whose gap in rest arclength is below π r (and edges sharing a node) are not
compared: for a centerline of curvature ≤ 1/r (a tube that does not fold onto itself) points
πr apart along it are more than 2r apart in space.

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


@dataclass(frozen=True)
class SelfContact:
    """Smallest distance between non-neighbouring edges and the threshold 2r it is held to."""

    min_distance: float  # inf if no pair of edges is far enough apart along the rod
    contact_radius: float  # 2 r
    self_intersecting: bool
    pair: tuple[int, int] | None  # the two edges of min_distance


def section_radius(rod: Rod) -> float:
    """r: ``rod.radius``, ``rod.meta["radius"]``, else 2 √(B/EA) (smallest over the edges)."""
    r = getattr(rod, "radius", None)
    if r is None:
        r = rod.meta.get("radius") if isinstance(rod.meta, dict) else None
    if r is None:
        r = float(np.min(2.0 * np.sqrt(rod.B / rod.EA)))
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
    x = np.asarray(rod.nodes)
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
    reach = 2.0 * r + 2.0 * float(spread.max())
    best, pair = np.inf, None
    tree = cKDTree(mid)
    cand = tree.query_pairs(reach, output_type="ndarray")
    if cand.size:
        i, j = cand[:, 0], cand[:, 1]
        i, j = np.minimum(i, j), np.maximum(i, j)
        far = s[starts[j]] - s[ends[i]] > gap_min - 1e-12 * s[-1]
        # chords adjacent along the rod may still hold far-apart edges: keep them, filter below
        keep = far | (s[ends[j]] - s[starts[i]] > gap_min)
        i, j = i[keep], j[keep]
        ei, ej = _expand(starts, ends, i, j)
        if ei.size:
            ok = (ej > ei + 1) & (s[ej] - s[ei + 1] >= gap_min - 1e-12 * s[-1])
            ei, ej = ei[ok], ej[ok]
        if ei.size:
            d = segment_distances(x[ei], x[ei + 1], x[ej], x[ej + 1])
            k = int(np.argmin(d))
            best, pair = float(d[k]), (int(ei[k]), int(ej[k]))
    # no candidate pair: the rod is clear of itself by more than the reach (min_distance inf)
    return SelfContact(best, 2.0 * r, bool(best < 2.0 * r), pair)


def _expand(starts, ends, ci, cj):
    """All (edge of chord ci, edge of chord cj) pairs, flattened."""
    if np.all(ends - starts == 1):
        return starts[ci], starts[cj]
    out_i, out_j = [], []
    for a, b in zip(ci, cj, strict=True):
        ea = np.arange(starts[a], ends[a])
        eb = np.arange(starts[b], ends[b])
        out_i.append(np.repeat(ea, eb.size))
        out_j.append(np.tile(eb, ea.size))
    if not out_i:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(out_i), np.concatenate(out_j)
