"""Exact zero modes of the Hessian forced by symmetry (docs/physics.md §6, "Zero modes").

The elastic energy of a discrete rod is invariant under rigid motions, and for special states
under more: a uniform shift of all θ (isotropic bending, no intrinsic curvature) and a rotation
about the axis of an axisymmetric state (a rigid rotation, so already among the rigid ones).
At an equilibrium every such one-parameter group gives a null vector of the Hessian. The
candidates are built from the actual state (``generators``):

* 3 translations: δx_i = e_k, δθ = 0;
* 3 infinitesimal rotations about the centroid c: δx_i = e_k × (x_i − c), and δθ^j = e_k · t^j,
  the spin of the material frame about the tangent that the time-parallel-transported
  reference frame does not carry (the same rule as the moving clamps of
  :mod:`derod.analysis.continuation`);
* 1 uniform twist: δθ^j = 1;
* for a uniform closed ring (every per-edge and per-vertex parameter the same), the slide of
  the material along the curve, a symmetry of the continuum ring that the discrete ring keeps
  only approximately (:func:`slide_mode`): recognised when the chord of the discrete slide,
  refined by one inverse iteration, is a null vector within the same test.

A combination is *admissible* when it vanishes on every fixed unknown (the boundary conditions
hold it), and a *symmetry* when, in addition, H v ≈ 0 relative to the elastic eigenvalue scale
of the rod. The admissible space is found by an SVD of the fixed rows, the symmetric subspace by
the singular vectors of H restricted to it; both are a handful of vectors, so the cost is
O(N). Any boundary works the same way: a free–free rod keeps the six rigid motions, a pinned
one the rotation about the line through its pins, a closed ring (no fixed unknowns) the six
rigid motions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from derod.model.rod import Rod

#: a candidate is a symmetry when |A v| ≤ SYMMETRY_RTOL · (elastic eigenvalue scale) |v|, or
#: within the round-off of A (below)
SYMMETRY_RTOL = 1e-6
#: round-off of A v and of the eigenvalues near 0: ROUNDOFF_EIG · ε · max |A_ii|. Measured on
#: free–free straight rods (N 100–2000, L 1–100): the computed zero eigenvalues stay below
#: 1 · ε · max |A_ii|; the factor 10 is the margin
ROUNDOFF_EIG = 10.0
#: a combination of generators vanishes on the fixed unknowns below this relative size
ADMISSIBLE_RTOL = 1e-9
#: generators closer than this (relative singular value) to dependent ones are dropped
DEPENDENT_RTOL = 1e-7

NAMES = ("translation x", "translation y", "translation z", "rotation x", "rotation y",
         "rotation z", "twist")


@dataclass(frozen=True)
class Symmetries:
    """Zero modes of the (scaled) Hessian on the free unknowns.

    ``basis`` (n_free, m): orthonormal in the scaled unknowns y = M^{1/2} v (Euclidean when not
    mass weighted); ``names`` (m,): what each mode is; ``residual``: ‖A basis‖₂, the distance
    of the modes from exact null vectors (the zero eigenvalues lie within 2·residual of 0).
    """

    basis: np.ndarray = field(repr=False)
    names: tuple[str, ...]
    residual: float
    scale: float  # the elastic eigenvalue scale used for the relative test

    @property
    def nullity(self) -> int:
        return len(self.names)


def rod_extent(rod: Rod) -> float:
    """Largest distance of a node from the centroid (the length unit of the rotations)."""
    x = rod.nodes
    return max(float(np.max(np.linalg.norm(x - x.mean(axis=0), axis=1))), 1e-300)


def generators(rod: Rod) -> np.ndarray:
    """The 7 candidate generators (n_dofs, 7) at the state of ``rod``: translations x, y, z,
    rotations about x, y, z through the centroid (unit angular rate times the rod's extent, so
    that node moves are O(1)), uniform twist. Frames are those of the last refresh.
    (:meth:`Rod.symmetry_generators`, their one home.)"""
    return rod.symmetry_generators()


def find_symmetries(rod: Rod, A, free, w: np.ndarray, scale: float) -> Symmetries:
    """Zero modes of the scaled Hessian ``A`` = W H W (a :class:`~derod.energy.linalg.Hessian`
    on the free unknowns ``free``, a :class:`~derod.energy.free_dofs.FreeDofs`; W = diag(w))
    of ``rod`` that symmetry explains. ``scale``: the elastic eigenvalue scale of A (see
    :func:`eigenvalue_scale`)."""
    G = generators(rod)
    n_free = free.size
    pos = free.positions()
    held = G[pos < 0]
    tied = np.array([G[j] - G[i] for i, j in free.ties]).reshape(-1, G.shape[1])
    fixed = np.concatenate([held, tied])  # an admissible motion vanishes on these rows
    if fixed.shape[0]:
        # admissible combinations: the null space of the fixed rows
        _, s, vt = np.linalg.svd(fixed, full_matrices=True)
        s_full = np.zeros(7)
        s_full[: s.size] = s
        ref = max(float(s_full.max()), 1.0)
        C = vt[s_full <= ADMISSIBLE_RTOL * ref].T  # (7, a)
    else:
        C = np.eye(7)
    if C.shape[1] == 0 or n_free == 0:
        return Symmetries(np.zeros((n_free, 0)), (), 0.0, scale)
    Gf = free.values(G)
    Y = (Gf @ C) / w[:, None]  # scaled coordinates y = W^{-1} v
    u, s, _ = np.linalg.svd(Y, full_matrices=False)
    if s.size == 0 or s.max() == 0:
        return Symmetries(np.zeros((n_free, 0)), (), 0.0, scale)
    Q = u[:, s > DEPENDENT_RTOL * s.max()]  # orthonormal, independent candidates
    R = np.column_stack([A.matvec(Q[:, j]) for j in range(Q.shape[1])])
    # the directions of span(Q) that A maps least: right singular vectors of A Q
    _, sr, vr = np.linalg.svd(R, full_matrices=False)
    keep = sr <= max(SYMMETRY_RTOL * scale, 10.0 * roundoff_eigenvalue(A.band))
    if not np.any(keep):
        return Symmetries(np.zeros((n_free, 0)), (), 0.0, scale)
    Z = Q @ vr[keep].T
    Z, _ = np.linalg.qr(Z)
    names = _names(Gf / w[:, None], Z, rod)
    slide = slide_mode(rod, A, free, w, Z, scale) if not fixed.shape[0] else None
    if slide is not None:
        Z = np.column_stack([Z, slide])
        names = names + ("slide",)
    AZ = np.column_stack([A.matvec(Z[:, j]) for j in range(Z.shape[1])])
    resid = float(np.linalg.norm(AZ, 2))
    return Symmetries(Z, names, resid, scale)


#: the slide chord must point along its refinement to within this (1 − cos)
SLIDE_ALIGN_TOL = 1e-3


def uniform_ring(rod: Rod) -> bool:
    """A closed rod whose stiffness, rest lengths and rest strains are the same at every edge
    and vertex: its continuum limit is invariant under sliding the material along itself."""
    if not rod.closed:
        return False
    per_edge = [rod.B, rod.C, rod.EA, rod.rest_lengths] + ([] if rod.B2 is None else [rod.B2])
    return (all(float(np.ptp(a)) == 0.0 for a in per_edge)
            and float(np.ptp(rod.rest_twist)) == 0.0
            and bool(np.all(np.ptp(rod.rest_kappa, axis=0) == 0.0)))


def slide_chord(rod: Rod) -> np.ndarray:
    """(n_dofs,) the central chord of the discrete slide by one edge: δx_i = (x_{i+1} −
    x_{i−1})/2, δθ^j = (m_j + m_{j+1})/2 (edge j takes its neighbours' frames; the twists
    m measure them against the transported frame), in the folded layout."""
    from derod.kernels.layout import pack_q

    x = rod.nodes
    _, m, _ = rod.strains()
    return pack_q(0.5 * (np.roll(x, -1, axis=0) - np.roll(x, 1, axis=0)),
                  0.5 * (m + np.roll(m, -1)), closed=True)


def slide_mode(rod: Rod, A, free, w: np.ndarray, Z: np.ndarray, scale: float
               ) -> np.ndarray | None:
    """The slide of a uniform ring as a unit vector in the scaled unknowns, orthogonal to
    ``Z``, when it is a null vector of ``A`` within the symmetry test; None otherwise (not a
    uniform ring, the slide is a rigid motion as on a circle, or no near-null vector lies along
    it). One inverse iteration with A + σI (σ = the test's bound) removes the chord's O(h²)
    error, which the stiff modes of A amplify; the chord must already point along the result
    (1 − cos ≤ SLIDE_ALIGN_TOL), so the refinement cannot turn it into another mode."""
    if not uniform_ring(rod):
        return None
    y0 = free.values(slide_chord(rod)[:, None])[:, 0] / w
    size = float(np.linalg.norm(y0))
    y0 = y0 - Z @ (Z.T @ y0)
    if size == 0.0 or np.linalg.norm(y0) <= 1e-6 * size:
        return None
    y0 /= np.linalg.norm(y0)
    bound = max(SYMMETRY_RTOL * scale, 10.0 * roundoff_eigenvalue(A.band))
    solve = A.factor(-bound)
    if solve is None:
        return None
    y = solve(y0)
    y = y - Z @ (Z.T @ y)
    ny = float(np.linalg.norm(y))
    if not np.isfinite(ny) or ny == 0.0:
        return None
    y /= ny
    if 1.0 - abs(float(y @ y0)) > SLIDE_ALIGN_TOL:
        return None
    if np.linalg.norm(A.matvec(y)) > bound:
        return None
    return y


def roundoff_eigenvalue(A: np.ndarray) -> float:
    """The size below which an eigenvalue of the banded A (upper band) is round-off."""
    return ROUNDOFF_EIG * float(np.spacing(1.0)) * float(np.max(np.abs(A[-1])))


def _names(Gs: np.ndarray, Z: np.ndarray, rod: Rod) -> tuple[str, ...]:
    """Names of the modes spanning Z: the pure generators (translations, twist) that lie in
    span(Z), in that order, then rotations named by their axis."""
    names: list[str] = []
    named = np.zeros((Z.shape[0], 0))
    for k in (0, 1, 2, 6):
        g = Gs[:, k]
        ng = np.linalg.norm(g)
        if ng == 0:
            continue
        g = g / ng
        inside = g - Z @ (Z.T @ g)
        if np.linalg.norm(inside) > 1e-6:
            continue
        rest = g - named @ (named.T @ g)
        if np.linalg.norm(rest) < 1e-6:
            continue
        named = np.column_stack([named, rest / np.linalg.norm(rest)])
        names.append(NAMES[k])
    m = Z.shape[1]
    if len(names) < m:
        # the remaining modes are rotations: the angular rate ω of a least-squares fit of
        # the rotational generators to each remaining direction gives its axis
        rest = Z - named @ (named.T @ Z)
        u, s, _ = np.linalg.svd(rest, full_matrices=False)
        for j in range(m - len(names)):
            coef, *_ = np.linalg.lstsq(Gs, u[:, j], rcond=None)
            om = coef[3:6]
            if np.linalg.norm(om) == 0:
                names.append("rotation")
                continue
            om = om / np.linalg.norm(om)
            om = om * np.sign(om[np.argmax(np.abs(om))])
            om = np.where(np.abs(om) < 1e-9, 0.0, om)
            twist = abs(coef[6]) > 1e-6 * float(np.linalg.norm(coef[3:6])) / rod_extent(rod)
            names.append("rotation about ({:.3g}, {:.3g}, {:.3g})".format(*om)
                         + (" with a uniform counter-twist" if twist else ""))
    return tuple(names)


def eigenvalue_scale(rod: Rod, force: float, node_mass: float) -> float:
    """Scale of the soft elastic eigenvalues of the (scaled) Hessian: force / (μ L²), with
    ``force`` the force scale B/L² + |F| and μ = node_mass·(N+1)/L the translational mass per
    unit length (node_mass 1 when not mass weighted), i.e. B/(μ L⁴) + |F|/(μ L²)."""
    L = float(np.sum(rod.rest_lengths))
    mu = node_mass * (rod.n_edges + 1) / L
    return force / (mu * L**2)
