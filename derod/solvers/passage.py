"""Did the rod pass through itself between two states? (derod has no contact model.)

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

Cost per step: O(N log N) to find the candidate pairs (a KD-tree over the bounding spheres of
the edges' swept quadrilaterals; at small steps only neighbours along the rod and pairs
already close are candidates), then O(1) per candidate pair. So the check is cheap next to an
O(N) Newton iteration with a banded factorization.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from derod.solvers.contact import segment_distances

BISECTIONS = 60  # bisection steps on a bracketed root of f (t to ~1e-18)
MEET_TOL = 1e-6  # segments at a coplanar instant meet when closer than this × edge length


@dataclass(frozen=True)
class Passage:
    """Edges ``i`` < ``j`` passed through each other at path time ``t`` ∈ [0, 1]; ``sign``
    (±1) is the sign of the writhe jump (ΔWr = 2·sign)."""

    i: int
    j: int
    t: float
    sign: int


def _f(a0, a1, b0, b1) -> np.ndarray:
    """(d_A × d_B)·(a₀ − b₀) for arrays (m, 3)."""
    return np.einsum("ij,ij->i", np.cross(a1 - a0, b1 - b0), a0 - b0)


def _candidates(x0: np.ndarray, x1: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Edge pairs (i < j, not neighbours) whose swept regions may overlap."""
    n = x0.shape[0] - 1
    pts = np.stack([x0[:-1], x0[1:], x1[:-1], x1[1:]], axis=1)  # (n, 4, 3)
    c = pts.mean(axis=1)
    rho = np.max(np.linalg.norm(pts - c[:, None], axis=2), axis=1) * (1 + 1e-12) + 1e-300
    tree = cKDTree(c)
    cut = 4.0 * float(np.median(rho))
    small = rho <= cut
    pairs = tree.query_pairs(2.0 * cut, output_type="ndarray")
    if pairs.size:
        pairs = pairs[small[pairs[:, 0]] & small[pairs[:, 1]]]
    extra = []
    rho_max = float(rho.max())
    for k in np.flatnonzero(~small):  # edges that moved far: each against every edge near it
        nb = np.asarray(tree.query_ball_point(c[k], rho[k] + rho_max), dtype=np.intp)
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
    A0, A1, B0, B1 = x0[i], x0[i + 1], x0[j], x0[j + 1]
    dA0, dA1, dB0, dB1 = x1[i] - A0, x1[i + 1] - A1, x1[j] - B0, x1[j + 1] - B1

    def at(t: np.ndarray):
        tt = t[:, None]
        return A0 + tt * dA0, A1 + tt * dA1, B0 + tt * dB0, B1 + tt * dB1

    def f(t: np.ndarray) -> np.ndarray:
        return _f(*at(t))

    # the cubic's coefficients from four samples; breakpoints of its monotone pieces
    ts = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
    fs = np.stack([f(np.full(i.size, t)) for t in ts], axis=1)  # (m, 4)
    coef = np.linalg.solve(np.vander(np.array(ts), 4, increasing=True), fs.T).T  # c0..c3
    a, b, cc = 3.0 * coef[:, 3], 2.0 * coef[:, 2], coef[:, 1]  # f' = a t² + b t + cc
    disc = b * b - 4.0 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        r1 = np.where(a != 0, (-b - sq) / (2 * a), np.where(b != 0, -cc / b, np.nan))
        r2 = np.where(a != 0, (-b + sq) / (2 * a), np.nan)
    r1 = np.where((disc >= 0) & np.isfinite(r1), np.clip(r1, 0.0, 1.0), 0.0)
    r2 = np.where((disc >= 0) & np.isfinite(r2), np.clip(r2, 0.0, 1.0), 0.0)
    brk = np.sort(np.stack([np.zeros(i.size), r1, r2, np.ones(i.size)], axis=1), axis=1)
    found: list[Passage] = []
    for k in range(3):
        lo, hi = brk[:, k].copy(), brk[:, k + 1].copy()
        flo, fhi = f(lo), f(hi)
        # a strict sign change inside the piece (a root at an end counts once: on the left)
        cross = (hi > lo) & (((flo < 0) & (fhi >= 0)) | ((flo > 0) & (fhi <= 0)))
        if k > 0:
            cross &= flo != 0
        if not cross.any():
            continue
        m = np.flatnonzero(cross)
        lo, hi, flo = lo[m], hi[m], flo[m]
        sub = (A0[m], A1[m], B0[m], B1[m], dA0[m], dA1[m], dB0[m], dB1[m])

        def fm(t, s=sub):
            tt = t[:, None]
            return _f(s[0] + tt * s[4], s[1] + tt * s[5], s[2] + tt * s[6], s[3] + tt * s[7])

        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            fmid = fm(mid)
            left = np.sign(fmid) == np.sign(flo)
            lo = np.where(left, mid, lo)
            flo = np.where(left, fmid, flo)
            hi = np.where(left, hi, mid)
        t = 0.5 * (lo + hi)
        tt = t[:, None]
        pa, qa = sub[0] + tt * sub[4], sub[1] + tt * sub[5]
        pb, qb = sub[2] + tt * sub[6], sub[3] + tt * sub[7]
        dist = segment_distances(pa, qa, pb, qb)
        h = np.minimum(np.linalg.norm(qa - pa, axis=1), np.linalg.norm(qb - pb, axis=1))
        meet = dist <= MEET_TOL * h
        sgn = -np.sign(flo)  # the sign f changes to
        for q in np.flatnonzero(meet):
            found.append(Passage(int(i[m[q]]), int(j[m[q]]), float(t[q]), int(sgn[q])))
    found.sort(key=lambda p: p.t)
    return found


class PassageWatch:
    """Follows a solver's accepted states and counts the passages between consecutive ones.

    ``net`` is the signed sum (≠ 0: the rod's self-linking changed, the state is not in the
    start's topological class); ``first`` the first passage, with the iteration it happened
    before."""

    def __init__(self, edge_nodes: np.ndarray, closed: bool):
        self.closed = closed
        self.last = np.array(edge_nodes, dtype=float)
        self.count = 0
        self.net = 0
        self.first: tuple[int, Passage] | None = None

    def see(self, edge_nodes: np.ndarray, iteration: int) -> None:
        """The solver is now at ``edge_nodes`` (iteration ``iteration``)."""
        x = np.asarray(edge_nodes, dtype=float)
        if not np.isfinite(x).all():
            return  # a NaN state is not a state (the solver goes back to the last finite)
        if x.shape == self.last.shape and not np.array_equal(x, self.last):
            for p in passages(self.last, x, self.closed):
                self.count += 1
                self.net += p.sign
                if self.first is None:
                    self.first = (iteration, p)
        self.last = x.copy()
