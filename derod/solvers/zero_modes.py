"""Newton steps off the exact zero modes of an open rod's free unknowns.

Supports that leave a rigid motion free (two pins leave the rotation about the line through
them; a free end leaves more) and an isotropic, naturally straight rod (a uniform twist) make
the Hessian singular along those motions at an equilibrium. The solve then amplifies round-off
along them, and near convergence the step's components there — rigid rotations of the whole
rod, not corrections — keep the residual from falling below about 1e-7 (a pinned helix at 80
edges stalled at 1.3e-7, its floor 1.4e-10). :func:`off_zero_modes` removes the step's
least-squares fit by the generators the supports admit (those that move no fixed unknown)
and that the Hessian annihilates (docs/physics.md §6, zero modes).
"""

from __future__ import annotations

import numpy as np

from derod.energy.free_dofs import FreeDofs
from derod.energy.linalg import Hessian
from derod.model.rod import Rod

#: a generator z is a zero mode of H when ‖H z‖ ≤ ZERO_MODE_RTOL · max|H| · ‖z‖
ZERO_MODE_RTOL = 1e-9
#: and ‖H z‖ ≤ ZERO_MODE_GRAD · ‖g‖ + ZERO_MODE_ROUNDOFF · max|H| (see :func:`off_zero_modes`)
ZERO_MODE_GRAD = 10.0
ZERO_MODE_ROUNDOFF = 1e4 * float(np.finfo(float).eps)


def admitted_generators(rod: Rod, free: FreeDofs) -> np.ndarray:
    """An orthonormal basis (n_free, k), k ≤ 7, in the free unknowns ``free`` of the rigid
    motions and uniform twist (:meth:`Rod.symmetry_generators`) that move no held unknown
    (and move a tied one as the unknown it follows)."""
    G = rod.symmetry_generators()
    size = float(np.linalg.norm(G, axis=0).max())  # the generators' scale (nodes move O(1))
    held = np.ones(G.shape[0], dtype=bool)
    held[free.index] = False
    tied = [j for _, j in free.ties]
    held[tied] = False
    rows = [G[held]] + [G[[j]] - G[[i]] for i, j in free.ties]
    fixed = np.concatenate(rows) if rows else np.zeros((0, G.shape[1]))
    if fixed.shape[0]:
        _, sv, vt = np.linalg.svd(fixed, full_matrices=True)
        rank = int(np.sum(sv > 1e-10 * size))
        Z = G[free.index] @ vt[rank:].T  # combinations that leave the held unknowns be
    else:
        Z = G[free.index]
    if Z.shape[1] == 0:
        return Z
    # an orthonormal basis of the motions that move the free unknowns at all (a rotation of
    # a straight rod about its own axis with a counter-twist moves nothing: dropped)
    u, sz, _ = np.linalg.svd(Z, full_matrices=False)
    return u[:, sz > 1e-8 * size]


def off_zero_modes(rod: Rod, H: Hessian, free: FreeDofs, d: np.ndarray,
                   g: np.ndarray | None = None) -> np.ndarray:
    """``d`` (n_free,) minus its least-squares fit by the admitted generators that the
    Hessian ``H`` of the free unknowns annihilates; ``d`` itself when there are none.

    With the gradient ``g`` (n_free,) of the state, a generator z counts as annihilated only
    if also ‖H z‖ ≤ ZERO_MODE_GRAD · ‖g‖ + ZERO_MODE_ROUNDOFF · max|H|: differentiating
    g(q)·z(q) = 0 (the energy is invariant along an exact symmetry) gives H z = −(∂z)ᵀ g, so a
    true zero mode is annihilated up to the gradient and round-off. The test against max|H|
    alone grows with N (max|H| ∝ B/h³): at 4000 edges it took the rotation of a clamped
    helix about its clamp edge with a counter-twist (‖H z‖ = 26, 5e-10 of max|H|; no
    symmetry under the loads) for a zero mode, and Newton, its steps cut along it, stalled at
    half the residual of the closed form."""
    if not np.isfinite(d).all():
        return d
    Z = admitted_generators(rod, free)
    if Z.shape[1] == 0:
        return d
    scale = H.diagonal_max()
    bound = ZERO_MODE_RTOL * scale
    if g is not None:
        bound = min(bound, ZERO_MODE_GRAD * float(np.linalg.norm(g))
                    + ZERO_MODE_ROUNDOFF * scale)
    keep = [k for k in range(Z.shape[1]) if np.linalg.norm(H.matvec(Z[:, k])) <= bound]
    if not keep:
        return d
    Zk = Z[:, keep]
    return d - Zk @ (Zk.T @ d)  # Z orthonormal: the least-squares fit is the projection
