"""Where the nodes of an open rod go follows from its supports (docs/physics.md §4).

An end whose frame is held (a clamp) has its end edge *centred* on the end point
(:attr:`Boundary.centred`); other ends end on a node. A rod remembers the placement it was
built for in ``rod.meta["placement"]`` (``(start centred, end centred)``, set by
:meth:`Rod.straight` and :func:`~derod.model.discretize.rod_on_helix`), so a rod and its
supports make one model however they are put together: :func:`fit_to` (called by every
solve) re-places a rod built for other supports — ``Rod.straight(1, N, 1, 1)`` relaxed under a
clamp is the rod ``Rod.straight(1, N, 1, 1, boundary=b)`` — or refuses one it cannot re-place.
A rod without the record (``Rod.from_nodes``, a state file) is taken as placed by its author.
"""

from __future__ import annotations

import numpy as np

from derod.errors import DerodError
from derod.model.boundary import Boundary
from derod.model.rod import Rod

PLACEMENT = "placement"
"""Key of ``rod.meta``: (start centred, end centred), the placement a rod was built for."""


def placement_of(rod: Rod) -> tuple[bool, bool] | None:
    """The recorded placement of ``rod`` (None: not recorded, or a closed rod)."""
    p = rod.meta.get(PLACEMENT)
    return None if p is None or rod.closed else (bool(p[0]), bool(p[1]))


def record(rod: Rod, boundary: Boundary | None) -> None:
    """Record on ``rod`` the placement of ``boundary`` (None: nodes at s_i = i L/N)."""
    rod.meta[PLACEMENT] = (False, False) if boundary is None else boundary.centred


def continuum_length(rod: Rod, placement: tuple[bool, bool]) -> float:
    """L: the rest length minus the half edges beyond centred ends."""
    le = rod.rest_lengths
    return float(np.sum(le) - 0.5 * le[0] * placement[0] - 0.5 * le[-1] * placement[1])


def _along(s_old: np.ndarray, values: np.ndarray, s_new: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of ``values`` (n, …) given at ``s_old`` (n,, increasing)
    at ``s_new``, extended linearly beyond both ends (exact on straight lines)."""
    v = np.asarray(values, dtype=float)
    k = np.clip(np.searchsorted(s_old, s_new) - 1, 0, s_old.size - 2)
    w = (s_new - s_old[k]) / (s_old[k + 1] - s_old[k])
    w = w.reshape((-1,) + (1,) * (v.ndim - 1))
    return (1.0 - w) * v[k] + w * v[k + 1]


def _per_edge(values: np.ndarray, s_old: np.ndarray, s_new: np.ndarray) -> np.ndarray:
    if np.ptp(values) == 0.0:
        return np.full(s_new.size, float(values[0]))
    return _along(s_old, values, s_new)


def fit_to(rod: Rod, boundary: Boundary) -> Rod:
    """``rod`` placed for ``boundary``: the rod itself when its recorded placement is that of
    ``boundary`` (or not recorded), else a re-placed copy with the same number of edges.

    Re-placing resamples the current shape along the rest arclength s ∈ [0, L]: nodes by
    linear interpolation (extended along the end edge beyond a centred end; exact for a
    straight rod), material directors likewise (beyond the end edges' midpoints, the end edge's
    own frame), per-edge stiffness at the new edge midpoints, rest lengths the new uniform h.
    Only a rod with a straight, untwisted rest shape and uniform rest lengths can be
    re-placed; any other raises a DerodError that says how to build it.
    """
    want = boundary.centred
    have = placement_of(rod)
    if have is None or have == want or not rod.is_finite():
        return rod  # (a rod that is not finite is the solver's to report)
    n = rod.n_edges
    le = rod.rest_lengths
    if np.any(rod.rest_kappa) or np.any(rod.rest_twist) or np.ptp(le) > 1e-12 * le[0]:
        raise DerodError(
            f"the rod was built for ends centred {have} but the boundary "
            f"{boundary.start.kind}/{boundary.end.kind} centres {want}, and a rod with a curved "
            "or twisted rest shape or non-uniform edges cannot be re-placed: build it with "
            "boundary= (Rod.straight(..., boundary=b), rod_on_helix(..., boundary=b))")
    boundary.check(n)
    L = continuum_length(rod, have)
    s_old = rod.arclength_nodes()  # from s_start: −h/2 after a centred start
    s_new = boundary.node_arclengths(L, n)
    m_old, m_new = 0.5 * (s_old[:-1] + s_old[1:]), 0.5 * (s_new[:-1] + s_new[1:])
    x = _along(s_old, rod.nodes, s_new)
    d1, _ = rod.material_frame()
    # beyond the old end edges' midpoints the frame is the end edge's own, not extrapolated:
    # a clamp held "where the rod is" keeps the frame of the rod's end edge
    m_in = np.clip(m_new, m_old[0], m_old[-1])
    B1, B2 = rod.B, rod.B2
    out = Rod.from_nodes(
        x, _per_edge(B1, m_old, m_new), _per_edge(rod.C, m_old, m_new),
        _per_edge(rod.EA, m_old, m_new), d1=_along(m_old, d1, m_in), rest="straight",
        radius=rod.radius, B2=None if B2 is None else _per_edge(B2, m_old, m_new))
    out.rest_lengths = np.full(n, float(s_new[1] - s_new[0]))
    out.s_start = float(s_new[0])
    out.meta = dict(rod.meta)
    out.meta[PLACEMENT] = want
    return out
