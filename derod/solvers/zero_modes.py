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

from derod.kernels.assemble import band_matvec
from derod.model.rod import Rod

#: a generator z is a zero mode of H when ‖H z‖ ≤ ZERO_MODE_RTOL · max|H| · ‖z‖
ZERO_MODE_RTOL = 1e-9


def admitted_generators(rod: Rod, lo: int, hi: int) -> np.ndarray:
    """An orthonormal basis (hi − lo, k), k ≤ 7, on the free unknowns of the rigid motions and
    uniform twist (:meth:`Rod.symmetry_generators`) that move no unknown outside ``[lo, hi)``."""
    G = rod.symmetry_generators()
    size = float(np.linalg.norm(G, axis=0).max())  # the generators' scale (nodes move O(1))
    fixed = np.r_[G[:lo], G[hi:]]
    if fixed.size:
        _, sv, vt = np.linalg.svd(fixed, full_matrices=True)
        rank = int(np.sum(sv > 1e-10 * size))
        Z = G[lo:hi] @ vt[rank:].T  # combinations that leave the fixed unknowns where they are
    else:
        Z = G[lo:hi]
    if Z.shape[1] == 0:
        return Z
    # an orthonormal basis of the motions that move the free unknowns at all (a rotation of
    # a straight rod about its own axis with a counter-twist moves nothing: dropped)
    u, sz, _ = np.linalg.svd(Z, full_matrices=False)
    return u[:, sz > 1e-8 * size]


def off_zero_modes(rod: Rod, H: np.ndarray, lo: int, hi: int, d: np.ndarray) -> np.ndarray:
    """``d`` (hi − lo,) minus its least-squares fit by the admitted generators that the
    reduced Hessian ``H`` (upper band of the free unknowns) annihilates; ``d`` itself when
    there are none."""
    Z = admitted_generators(rod, lo, hi)
    if Z.shape[1] == 0 or not np.isfinite(d).all():
        return d
    scale = float(np.max(np.abs(H)))
    hz = np.empty(Z.shape[0])
    keep = []
    for k in range(Z.shape[1]):
        z = np.ascontiguousarray(Z[:, k])
        band_matvec(H, z, hz)
        if np.linalg.norm(hz) <= ZERO_MODE_RTOL * scale * np.linalg.norm(z):
            keep.append(k)
    if not keep:
        return d
    Zk = Z[:, keep]
    coef, *_ = np.linalg.lstsq(Zk, d, rcond=None)
    return d - Zk @ coef
