"""Did the rod pass through itself between two states? (Without a ``[contact]`` term nothing
prevents it.)

A solver moves the rod in discrete steps. Between two states x⁰ → x¹ take the straight path
x(t) = x⁰ + t (x¹ − x⁰), t ∈ [0, 1]. Two edges A = a₀a₁ and B = b₀b₁ (not neighbours) pass
through each other at a time t where they intersect, so where they are coplanar:

    f(t) = (d_A × d_B) · (a₀ − b₀) = 0,   d_A = a₁ − a₀, d_B = b₁ − b₀,

a cubic in t (each factor is linear in t), and where the two segments meet at that t. f is the
numerator of the Gauss writhe integrand of the pair, so the sign of its change at the root is
the sign of the jump of the writhe: a passage changes the writhe (and the link Tw + Wr of a
ring's material frame) by ±2, while the twist changes continuously. The signed sum of the
passages along the solver's path is therefore a function of the two end states only (for a
ring: ΔLk/2), and a step back along the same path cancels the passage it undid.

Cost per step: O(N) while the nodes have moved, since the last state checked, less than half
its clearance (no two edges can have met); otherwise O(N log N) to find the candidate pairs (a
KD-tree over the bounding spheres of the edges' swept quadrilaterals) and O(1) per pair in a
Numba kernel (kernels/passage.py). Measured under load on the shared machine: a full check of
a slightly moved 1000-edge ring 24 ms, of a 200-edge one 5.5 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from derod.kernels.passage import VANDER_INV, edge_passages
from derod.solvers.contact import near_pairs, segment_distances

BISECTIONS = 60  # bisection steps on a bracketed root of f (t to ~1e-18)
MEET_TOL = 1e-6  # segments at a coplanar instant meet when closer than this × edge length


@dataclass(frozen=True)
class Passage:
    """Edges ``i`` < ``j`` passed through each other ``meets`` times (≤ 3), first at path
    time ``t`` ∈ [0, 1]; ``sign`` is the sum of the signs of the writhe jumps (ΔWr = 2·sign;
    0 if they passed and came back)."""

    i: int
    j: int
    t: float
    sign: int
    meets: int = 1


def _candidates(x0: np.ndarray, x1: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Edge pairs (i < j, not neighbours) whose swept regions may overlap."""
    n = x0.shape[0] - 1
    pts = np.stack([x0[:-1], x0[1:], x1[:-1], x1[1:]], axis=1)  # (n, 4, 3)
    c = pts.mean(axis=1)
    rho = np.max(np.linalg.norm(pts - c[:, None], axis=2), axis=1) * (1 + 1e-12) + 1e-300
    cut = 4.0 * float(np.median(rho))
    small = rho <= cut
    pairs = near_pairs(c, 2.0 * cut)
    scale = float(np.max(np.abs(c))) or 1.0  # order one for the tree (see near_pairs)
    tree = cKDTree(c / scale)
    if pairs.size:
        pairs = pairs[small[pairs[:, 0]] & small[pairs[:, 1]]]
    extra = []
    rho_max = float(rho.max())
    for k in np.flatnonzero(~small):  # edges that moved far: each against every edge near it
        nb = np.asarray(tree.query_ball_point(c[k] / scale, (rho[k] + rho_max) / scale),
                        dtype=np.intp)
        nb = nb[(nb != k) & (small[nb] | (nb > k))]  # big-big pairs once
        extra.append(np.column_stack([np.full(nb.size, k, dtype=np.intp), nb]))
    if extra:
        pairs = np.vstack([pairs.reshape(-1, 2), *extra])
    if not pairs.size:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    i, j = np.minimum(pairs[:, 0], pairs[:, 1]), np.maximum(pairs[:, 0], pairs[:, 1])
    near = np.linalg.norm(c[i] - c[j], axis=1) <= rho[i] + rho[j]
    apart = (j - i > 1) & ~(closed & (i == 0) & (j == n - 1))
    keep = near & apart
    return i[keep], j[keep]


def passages(x0: np.ndarray, x1: np.ndarray, closed: bool) -> list[Passage]:
    """Every passage of two edges through each other on the straight path from the edge
    nodes ``x0`` to ``x1`` (arrays (N+1, 3), as :meth:`Rod.edge_nodes`; a closed rod has
    x_0 repeated at the end), in path order."""
    x0 = np.asarray(x0, dtype=float)
    x1 = np.asarray(x1, dtype=float)
    if x0.shape != x1.shape or x0.shape[0] < 4 or not (np.isfinite(x0).all()
                                                      and np.isfinite(x1).all()):
        return []
    i, j = _candidates(x0, x1, closed)
    if not i.size:
        return []
    t_out = np.empty(i.size)
    sign_out = np.zeros(i.size, dtype=np.int64)
    meets = np.zeros(i.size, dtype=np.int64)
    if edge_passages(x0, x1, i.astype(np.int64), j.astype(np.int64), VANDER_INV, BISECTIONS,
                     MEET_TOL, t_out, sign_out, meets) == 0:
        return []
    found = [Passage(int(i[k]), int(j[k]), float(t_out[k]), int(sign_out[k]), int(meets[k]))
             for k in np.flatnonzero(meets)]
    found.sort(key=lambda p: p.t)
    return found


def clearance(x: np.ndarray, closed: bool) -> float:
    """A lower bound of the smallest distance between non-neighbouring edges of the edge
    nodes ``x`` (N+1, 3): exact for the pairs whose midpoints are within 2 h_max, h_max for
    the rest (their distance is at least |m_i − m_j| − h_max)."""
    e = np.diff(x, axis=0)
    h = float(np.max(np.linalg.norm(e, axis=1)))
    if not np.isfinite(h):
        return 0.0  # edges too long to measure: every step is checked
    mid = 0.5 * (x[:-1] + x[1:])
    pairs = near_pairs(mid, 2.0 * h)
    best = h
    if pairs.size:
        i, j = np.minimum(pairs[:, 0], pairs[:, 1]), np.maximum(pairs[:, 0], pairs[:, 1])
        n = e.shape[0]
        keep = (j - i > 1) & ~(closed & (i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]
        if i.size:
            best = min(best, float(np.min(segment_distances(x[i], x[i + 1], x[j], x[j + 1]))))
    return best


class PassageWatch:
    """Follows a solver's accepted states and counts the passages between consecutive ones.

    ``net`` is the signed sum (≠ 0: the rod's self-linking changed, the state is not in the
    start's topological class); ``first`` the first passage, with the iteration it happened
    before. O(N) per state while the nodes have moved, in all, less than half the clearance
    (:func:`clearance`) of the last state checked: no two edges can have met; otherwise the
    path since that state is checked (:func:`passages`) and the clearance renewed.

    Only a ring is watched: the passages of an open rod change no invariant of it (an open
    rod with a free end can undo any of them), and checking the path of a step that moves
    many edges far costs O(N · move / h) pairs — 44 s a Newton step for a 20,000-edge
    cantilever bent from straight — for a warning with no consequence."""

    def __init__(self, edge_nodes: np.ndarray, closed: bool):
        self.closed = closed
        self.last = np.array(edge_nodes, dtype=float)
        self.count = 0
        self.net = 0
        self.first: tuple[int, Passage] | None = None
        finite = bool(np.isfinite(self.last).all())
        self.clear = (clearance(self.last, closed) if finite else 0.0) if closed else np.inf
        self.prev = self.last.copy()  # the last state seen (the path since .last goes by it)
        self.moved = 0.0  # sum of the largest node moves since .last

    def see(self, edge_nodes: np.ndarray, iteration: int) -> None:
        """The solver is now at ``edge_nodes`` (iteration ``iteration``)."""
        if not self.closed:
            return
        x = np.asarray(edge_nodes, dtype=float)
        if not np.isfinite(x).all() or x.shape != self.last.shape:
            return  # a NaN state is not a state (the solver goes back to the last finite)
        self.moved += float(np.max(np.linalg.norm(x - self.prev, axis=1)))
        self.prev = x.copy()
        if 2.0 * self.moved < self.clear:
            return  # every edge stayed within a ball no other edge reached
        # the straight path from .last: its passages are those of the solver's path (the
        # signed count is a function of the end states), except for a pair of them that
        # cancel
        for p in passages(self.last, x, self.closed):
            self.count += p.meets
            self.net += p.sign
            if self.first is None:
                self.first = (iteration, p)
        self.last = x.copy()
        self.moved = 0.0
        self.clear = clearance(x, self.closed)
