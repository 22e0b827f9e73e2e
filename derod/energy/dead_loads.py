"""Dead loads: the end forces, the distributed load and a compensating load (physics.md §4).

All three are generalized dead forces f (n_dofs,) with the potential −f·q: linear, so the
gradient is −f and the Hessian zero. They are one term (one vector f, summed once) so that
the total is the same sum whichever of them a rod carries.
"""

from __future__ import annotations

import numpy as np

from derod.energy.term import Term
from derod.errors import DerodError
from derod.kernels.layout import node_slice, unpack_q

#: ``rod.meta`` key of a dead generalized load (n_dofs,) on positions and angles that makes a
#: sampled closed form an exact discrete equilibrium (docs/physics.md §6, *The helix's own
#: critical points*; :func:`derod.analysis.helix_critical.compensate`)
COMPENSATING_LOAD = "compensating_load"


class DeadLoads(Term):
    """Potential −f·q of the generalized dead forces f (:func:`load_vector`)."""

    name = "dead_loads"
    parts = ("load",)

    def __init__(self, f: np.ndarray):
        self.f = f

    def add(self, rod, q, want, grad, hband, parts):
        parts["load"] = parts.get("load", 0.0) - float(self.f @ q)
        if want >= 1:
            grad -= self.f

    def fields(self, rod, q):
        return {"dead_force": np.array(unpack_q(self.f)[0])}


def build(rod, boundary) -> DeadLoads | None:
    """The dead loads of ``boundary`` on ``rod``; None when there are none or the rod is
    closed (a ring has no ends and carries no distributed load, :meth:`Boundary.check`)."""
    if rod.closed:
        return None
    f = load_vector(rod, boundary)
    return DeadLoads(f) if np.any(f) else None


def load_vector(rod, boundary) -> np.ndarray:
    """The generalized dead forces f (n_dofs,) of ``boundary`` on ``rod``: the end forces at
    the end points and the distributed load lumped on every node, f_i = w_i q(s_i) (weights
    :meth:`Boundary.load_weights`, s_i the rest arclengths), zero on the angles, plus the
    compensating load ``rod.meta[COMPENSATING_LOAD]`` if the rod carries one."""
    n = rod.n_edges
    f = np.zeros(rod.n_dofs)
    extra = rod.meta.get(COMPENSATING_LOAD)
    if extra is not None:
        extra = np.asarray(extra, dtype=float)
        if extra.shape != f.shape:
            raise DerodError(f"rod.meta[{COMPENSATING_LOAD!r}] has shape {extra.shape}, the rod "
                             f"has {rod.n_dofs} unknowns")
        f += extra
    if rod.closed:  # no ends, no distributed load (Boundary.check)
        return f
    # the end force acts at the end point: the end node, or the midpoint of a centred end
    # edge (half on each of its nodes: the potential −F·(x_a + x_b)/2)
    for end, nodes, centred in ((boundary.start, (0, 1), boundary.centred[0]),
                                (boundary.end, (n, n - 1), boundary.centred[1])):
        on = nodes if centred else nodes[:1]
        for node in on:
            f[node_slice(node)] += np.asarray(end.force) / len(on)
    if boundary.load is not None:
        fx, _ = unpack_q(f)
        fx += lumped_load(rod, boundary)
    return f


def lumped_load(rod, boundary) -> np.ndarray:
    """w_i q(s_i) (N+1, 3): the distributed load lumped on the nodes (zeros without one);
    q is evaluated only where the weight is positive (not at the outer node of a centred
    clamp, which lies outside [0, L])."""
    out = np.zeros((rod.n_nodes, 3))
    if boundary.load is None:
        return out
    w = boundary.load_weights(rod.rest_lengths)
    inside = w > 0
    out[inside] = w[inside, None] * boundary.load.values(rod.arclength_nodes()[inside])
    return out
