"""Self-contact of a rod: the energy term, broad phase, exclusions and the step guard
(docs/physics.md, "Self-contact"); the per-pair kernels are :mod:`derod.kernels.contact`.

The term applies to a rod whose ``meta["contact"]`` holds its parameters
(:func:`contact_parameters`: ``radius`` a, barrier ``width`` ĝ, ``stiffness`` κ), so copies of
the rod carry them.

Nodes are (n_nodes, 3) arrays in node order; an edge j joins nodes j and j+1 (mod N for a
closed rod). Pair lists are two int64 arrays (pair_a, pair_b) with pair_a < pair_b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from derod.energy.term import Coupling, Term
from derod.kernels import contact as kc
from derod.kernels.layout import pack_q, unpack_q

CCD_SAFETY = 0.1
"""σ of the conservative advancement: a step stops where a pair's gap has fallen to σ of its
value at the start (docs/physics.md, "Self-contact")."""
CCD_MAX_ITER = 200
"""Advancement steps per pair (the τ reached is returned, still before contact)."""
EXCLUSION_ARC = np.pi
"""Pairs of edges closer than EXCLUSION_ARC · a along the rod are excluded."""
DEFAULT_WIDTH = 0.02
"""Default barrier width ĝ as a fraction of the radius a."""
LIST_SKIN = 0.1
"""Skin δ of the term's candidate list as a fraction of the radius a: the list holds the pairs
within gap ĝ + δ of the nodes it was built at, and is rebuilt once a node has moved more
than δ/2 from there (:class:`ContactTerm`)."""
REPORT_REACH = 10.0
"""``min_gap`` of the report is looked for among pairs within this many a of contact."""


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
    n_edges = nodes.shape[0] if closed else nodes.shape[0] - 1
    return pack_q(nodes, np.zeros(n_edges), closed)


@dataclass(frozen=True)
class ContactParameters:
    """a (length), ĝ (length), κ (energy per length²)."""

    radius: float
    width: float
    stiffness: float


def contact_parameters(rod, radius: float | None = None, width: float | None = None,
                       stiffness: float | None = None) -> ContactParameters:
    """The contact parameters of ``rod``: a (default ``rod.radius``), ĝ (default
    DEFAULT_WIDTH · a) and κ (default B̄ ĝ/a⁴, B̄ the mean bending stiffness: a contact force
    per length of the bending scale B/a³ then sits where b′ ~ 1/ĝ, inside the barrier)."""
    a = float(rod.radius if radius is None else radius)
    if not (np.isfinite(a) and a > 0):
        raise ValueError(f"contact.radius must be positive, got {radius!r}")
    w = DEFAULT_WIDTH * a if width is None else float(width)
    if not (np.isfinite(w) and w > 0):
        raise ValueError(f"contact.width must be positive, got {width!r}")
    if stiffness is None:
        b = float(np.mean(np.sqrt(np.prod(rod.bending_pair(), axis=0))))
        k = b * w / a**4
    else:
        k = float(stiffness)
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"contact.stiffness must be positive, got {stiffness!r}")
    return ContactParameters(a, w, k)


def enable_contact(rod, radius: float | None = None, width: float | None = None,
                   stiffness: float | None = None) -> ContactParameters:
    """Turn self-contact on for ``rod`` (its ``meta["contact"]``); returns the parameters."""
    par = contact_parameters(rod, radius, width, stiffness)
    rod.meta["contact"] = {"radius": par.radius, "width": par.width,
                           "stiffness": par.stiffness}
    return par


def nodes_of(rod, q: np.ndarray) -> np.ndarray:
    """Nodes (n_nodes, 3) of unknowns q of ``rod`` (a copy)."""
    return np.array(unpack_q(q, rod.closed)[0], dtype=float)


class ContactTerm(Term):
    """Frictionless self-contact: Σ over non-excluded edge pairs of κ l̄_a l̄_b b(d − 2a).

    **Candidate list.** The pairs are those of a list (the pairs of :func:`candidate_pairs`
    whose gap is at most ĝ + δ, δ = LIST_SKIN · a the skin) built at nodes x⁰ and kept while
    every node is within δ/2 of where it was, max_i |x_i − x⁰_i| ≤ δ/2; else it is built
    again at the current nodes. It holds every pair in reach: the points of an edge are
    convex combinations of its two nodes, so each moves by at most δ/2 when the nodes do,
    and the distance of two edges changes by at most δ; a pair with gap d − 2a < ĝ now had
    a gap below ĝ + δ at x⁰, so :func:`candidate_pairs` listed it and its gap kept it. The
    list is built again as well for other rest lengths or another number of nodes. The
    pairs beyond ĝ add nothing (b = 0 there). The step guard (:meth:`max_step_fraction`)
    finds its pairs afresh.

    The Hessian's 3 × 3 node blocks are summed per node pair into :meth:`coupling` (a
    :class:`Coupling` of 3 × 3 blocks over the node unknowns, the form the linear algebra
    consumes); with ``band_part`` on, those within the band go into the band instead
    (off: the slow Michell descent of tests/test_contact_michell.py then reached its
    iteration limit). ``last`` holds the summary of the last evaluation (the SUM_* entries of
    :mod:`derod.kernels.contact`).
    """

    name = "contact"
    parts = ("contact",)

    def __init__(self, rod, params: ContactParameters):
        self.params = params
        self.last = np.zeros(kc.N_SUMMARY)
        self._coupling: Coupling | None = None
        self._coupling_q: np.ndarray | None = None
        self._table = np.full(0, -1, dtype=np.int64)  # node-pair scratch, kept all −1
        self._blocks = (np.empty(0, dtype=np.int64), np.empty((0, 9)))  # keys, values
        self.band_part = False  # node blocks within the band into the band (else coupling)
        self.skin = LIST_SKIN * params.radius
        # the candidate list: (pair_a, pair_b, nodes it was built at, rest lengths)
        self._list: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.list_builds = 0  # how many times the list was built

    def pairs(self, rod, q: np.ndarray, reach: float | None = None):
        """The candidate pairs at q within gap ``reach`` (default ĝ), found afresh."""
        p = self.params
        return candidate_pairs(nodes_of(rod, q), rod.rest_lengths, p.radius,
                               p.width if reach is None else reach, rod.closed)

    def listed_pairs(self, rod, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pairs of the candidate list at q (class docstring), built again if needed."""
        x = nodes_of(rod, q)
        lst = self._list
        if lst is not None and lst[2].shape == x.shape \
                and np.array_equal(lst[3], rod.rest_lengths):
            moved = float(np.max(np.abs(x - lst[2]).sum(axis=1))) if x.size else 0.0
            # |Δx| ≤ |Δx|₁ (a bound without the square root); nan moves build it again
            if moved <= 0.5 * self.skin:
                return lst[0], lst[1]
        p = self.params
        reach = p.width + self.skin
        pa, pb = candidate_pairs(x, rod.rest_lengths, p.radius, reach, rod.closed)
        # only those within reach by their distance (the broad phase's midpoint test also
        # lists pairs up to an edge length farther); a nan gap is kept
        gap = kc.pair_gaps(np.ascontiguousarray(q, dtype=float), rod.n_edges, rod.closed, pa,
                           pb, p.radius, np.empty(pa.size))
        keep = ~(gap > reach)
        if not keep.all():
            pa, pb = np.ascontiguousarray(pa[keep]), np.ascontiguousarray(pb[keep])
        self._list = (pa, pb, x, np.array(rod.rest_lengths, dtype=float))
        self.list_builds += 1
        return pa, pb

    def _scratch(self, n_pairs: int) -> np.ndarray:
        """The node-pair table for n_pairs pairs (grown to a power of two when needed)."""
        need = kc.TABLE_PER_PAIR * max(n_pairs, 1)
        if self._table.size < need:
            self._table = np.full(1 << (need - 1).bit_length(), -1, dtype=np.int64)
        return self._table

    def evaluate(self, rod, q: np.ndarray, want: int, grad: np.ndarray,
                 hband: np.ndarray | None = None):
        """(energy, coupling, edge_force, summary) of the listed pairs at q; the gradient is
        added into grad (want ≥ 1), the Hessian's blocks within the band into ``hband``
        (want == 2 and ``band_part``) and the rest returned as a :class:`Coupling` of 3 × 3
        node blocks (want == 2; else None)."""
        p = self.params
        pa, pb = self.listed_pairs(rod, q)
        two = want >= 2
        nb = kc.CROSS_BLOCKS_PER_PAIR * pa.size if two else 0
        if hband is None or not self.band_part:
            # all of the Hessian in the coupling (a band of half-width 0 holds no block)
            hband = np.zeros((1, 0))
        table = self._scratch(pa.size) if two else self._table
        if self._blocks[0].size < nb:  # node-pair scratch, kept (fresh memory is slow)
            self._blocks = (np.empty(nb, dtype=np.int64), np.empty((nb, 9)))
        block_key, block_val = self._blocks
        force = np.zeros((rod.n_edges, 3))
        summary = np.empty(kc.N_SUMMARY)
        e = kc.contact_assemble(np.ascontiguousarray(q, dtype=float), rod.n_edges, rod.closed,
                                pa, pb, np.ascontiguousarray(rod.rest_lengths, dtype=float),
                                p.radius, p.width, p.stiffness, want, grad, hband, table,
                                block_key, block_val, force, summary)
        coupling = None
        if two:
            m = int(summary[kc.SUM_N_BLOCKS])
            u = block_key[:m] // q.size
            coupling = Coupling.from_blocks(u, block_key[:m] - u * q.size,
                                            block_val[:m].copy())
        return float(e), coupling, force, summary

    def add(self, rod, q, want, grad, hband, parts):
        e, coupling, _, summary = self.evaluate(rod, q, want, grad,
                                                hband if want >= 2 else None)
        parts["contact"] = parts.get("contact", 0.0) + e
        self.last = summary
        if want >= 2:
            self._coupling = coupling
            self._coupling_q = q.copy()

    def coupling(self, rod, q):
        """The Hessian's node blocks outside the band at q (those within it went into the
        band by :meth:`add` at the same q)."""
        if self._coupling_q is None or not np.array_equal(self._coupling_q, q):
            return self.evaluate(rod, q, 2, np.zeros(q.size))[1]
        return self._coupling

    def fields(self, rod, q):
        """``contact_force`` (n_edges, 3): the contact force on each edge."""
        return {"contact_force": self.evaluate(rod, q, 1, np.zeros(q.size))[2]}

    def max_step_fraction(self, rod, q: np.ndarray, dq: np.ndarray) -> float:
        """The largest τ ∈ [0, 1] of the straight step q + τ dq that keeps every non-excluded
        pair short of contact (:func:`max_step_fraction`)."""
        x = nodes_of(rod, q)
        dx = nodes_of(rod, q + dq) - x
        pairs = candidate_pairs(x, rod.rest_lengths, self.params.radius, 0.0, rod.closed,
                                motion=dx)
        return max_step_fraction(x, dx, pairs, self.params.radius, rod.closed)

    def summary(self, rod, q: np.ndarray) -> dict:
        """The report's ``contact``: active ``pairs``, ``min_gap`` (smallest d − 2a over the
        non-excluded pairs within REPORT_REACH · a, in units of a; None if none is), total
        contact ``force``, and the parameters."""
        p = self.params
        s = self.evaluate(rod, q, 1, np.zeros(q.size))[3]
        pa, pb = self.pairs(rod, q, REPORT_REACH * p.radius)
        gap = np.inf
        if pa.size:  # the smallest gap over these pairs: the energy-only pass's summary
            near = np.empty(kc.N_SUMMARY)
            qq = np.ascontiguousarray(q, dtype=float)
            kc.contact_assemble(qq, rod.n_edges, rod.closed, pa, pb,
                                np.ascontiguousarray(rod.rest_lengths, dtype=float),
                                p.radius, p.width, p.stiffness, 0, np.zeros(0),
                                np.zeros((1, 0)), self._table, np.zeros(0, np.int64),
                                np.zeros((0, 9)), np.zeros((0, 3)), near)
            gap = float(near[kc.SUM_MIN_GAP])
        return {"pairs": int(s[kc.SUM_ACTIVE]),
                "min_gap": float(gap / p.radius) if np.isfinite(gap) else None,
                "force": float(s[kc.SUM_FORCE]), "radius": p.radius, "width": p.width,
                "stiffness": p.stiffness}


def build(rod, boundary) -> ContactTerm | None:
    """The contact term of a rod with ``meta["contact"]`` (None without)."""
    spec = rod.meta.get("contact") if isinstance(rod.meta, dict) else None
    if not spec:
        return None
    return ContactTerm(rod, contact_parameters(rod, spec.get("radius"), spec.get("width"),
                                               spec.get("stiffness")))


def contact_term(energy) -> ContactTerm | None:
    """The contact term of a :class:`~derod.energy.rod_energy.RodEnergy` (None if off)."""
    for t in energy.terms:
        if isinstance(t, ContactTerm):
            return t
    return None


def _term_of(rod) -> ContactTerm | None:
    return build(rod, None)


def contact_summary(rod) -> dict | None:
    """:meth:`ContactTerm.summary` at the rod's own state (None without contact)."""
    term = _term_of(rod)
    return None if term is None else term.summary(rod, rod.q)


def contact_forces(rod) -> np.ndarray | None:
    """The contact force on each edge (n_edges, 3) at the rod's state (None without)."""
    term = _term_of(rod)
    return None if term is None else term.fields(rod, rod.q)["contact_force"]
