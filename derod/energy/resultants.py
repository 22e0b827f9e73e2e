"""Internal force and moment resultants of a discrete rod, from the elastic gradient.

Cut the rod at edge ``j`` (between nodes ``j`` and ``j+1``). The elastic energy is a sum of
stencil energies, each invariant under rigid motions, so only the stencils that straddle the
cut transmit anything across it, and the force that the part beyond the cut exerts on the part
before it is

    n_j = Σ_{k > j} ∂E/∂x_k                                        (docs/physics.md §8)

(the stencils entirely beyond the cut sum to zero by translation invariance). Likewise, cut
at vertex ``i``: a rigid rotation ω of everything beyond it (nodes ``k > i``, edges ``j ≥ i``)
moves ``δx_k = ω × (x_k − x_i)`` and turns each edge's material frame by ``δθ^j = ω·t^j``, so
the moment about ``x_i`` that the part beyond exerts on the part before is

    m_i = Σ_{k > i} (x_k − x_i) × ∂E/∂x_k + Σ_{j ≥ i} (∂E/∂θ^j) t^j.

These hold at any configuration; at an equilibrium they are Kirchhoff's internal force and
moment (n = 0 and |m| = M3 / cos α on a free-standing Lancret helix). Dead loads are not part
of E here: a load on a node between two cuts shows as the jump of n there. The end vertices
have nothing beyond (``m_N``) or nothing before (``m_0``) the cut; they take the value of the
support or load there: the adjacent interior value, extrapolated linearly (exact for the
linear moment of a cantilever under an end force). A clamped end edge lies inside its support
(the support holds both of its nodes): its force is that of the first free edge.
"""

from __future__ import annotations

import numpy as np

from derod.energy.rod_energy import RodEnergy
from derod.errors import DerodError
from derod.kernels.layout import unpack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod


def internal_resultants(rod: Rod, boundary: Boundary | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """(force (N, 3) per edge, moment (N+1, 3) per vertex) in the lab frame: what the part of
    the rod beyond each cut exerts on the part before it."""
    if rod.closed:
        raise DerodError("internal resultants: a closed rod cut once stays connected, so its "
                         "force and moment are not sums over one side of the cut")
    r = rod.copy()
    r.refresh_frames()  # ∂E/∂θ is then the torque about the current tangents
    ev = RodEnergy(r, Boundary()).evaluate(r.q, 1)
    n = r.n_edges
    gx, gth = unpack_q(ev.grad)  # forces on the nodes, torques on the edge angles
    x = r.nodes
    t = r.tangents()
    # suffix sums: S[k] = Σ_{k' ≥ k} gx[k'], T[k] = Σ_{k' ≥ k} x_k' × gx[k']
    S = np.cumsum(gx[::-1], axis=0)[::-1]
    T = np.cumsum(np.cross(x, gx)[::-1], axis=0)[::-1]
    tw = np.cumsum((gth[:, None] * t)[::-1], axis=0)[::-1]  # Σ_{j' ≥ j} (∂E/∂θ^j') t^j'
    force = S[1:].copy()  # edge j: Σ_{k > j}
    if boundary is not None and n >= 3:
        if boundary.centred[0]:
            force[0] = force[1]
        if boundary.centred[1]:
            force[n - 1] = force[n - 2]
    moment = np.zeros((n + 1, 3))
    i = np.arange(1, n)
    # Σ_{k>i} (x_k − x_i) × g_k = T[i+1] − x_i × S[i+1]
    moment[1:n] = T[i + 1] - np.cross(x[i], S[i + 1]) + tw[i]
    if n >= 3:  # the end vertices: linear extrapolation from the interior
        moment[0] = 2.0 * moment[1] - moment[2]
        moment[n] = 2.0 * moment[n - 1] - moment[n - 2]
    else:
        moment[0], moment[n] = moment[1], moment[n - 1]
    return force, moment
