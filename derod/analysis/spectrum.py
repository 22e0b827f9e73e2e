"""Stability of an equilibrium: spectrum of the exact Hessian, Morse index (docs/physics.md §6).

At an equilibrium with conservative boundary conditions the rod is stable iff the Hessian on
the free unknowns is positive definite. The Morse index (number of negative eigenvalues) comes
from the inertia of a banded LDLᵀ factorization (Sylvester), cross-checked against the signs
of the computed lowest eigenvalues. Eigenvalues are mass-weighted by default: the generalized
problem H v = λ M v with the lumped mass of :mod:`derod.solvers.dynamics`, i.e. λ = ω² are
squared angular frequencies of small oscillations.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from derod.analysis.symmetry import eigenvalue_scale, find_symmetries, roundoff_eigenvalue
from derod.energy.free_dofs import FreeDofs, free_dofs
from derod.energy.linalg import Hessian, as_hessian
from derod.energy.rod_energy import RodEnergy
from derod.errors import DerodError, DerodWarning
from derod.kernels.layout import node_dof, unpack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.dynamics import lumped_mass
from derod.solvers.problem import force_scale

#: floor of the zero window, relative to the elastic eigenvalue scale (see ``spectrum``)
ZERO_WINDOW_RTOL = 1e-10


@dataclass(frozen=True)
class Spectrum:
    """Lowest eigenpairs of the (mass-weighted) Hessian on the free unknowns ``free`` (an
    index set; ``lo``, ``hi``: its range q[lo:hi] when it is one, else −1).

    ``modes`` are displacements of the free unknowns (columns, M-orthonormal when mass
    weighted), M-orthogonal to the ``nullity`` exact zero modes that symmetry forces
    (``symmetries`` names them; :mod:`derod.analysis.symmetry`). ``morse_index``: negative
    directions on the complement of those modes, from the LDLᵀ inertia at the shift
    −``zero_window``; ``negative_eigenvalues`` how many of the k computed eigenvalues are
    negative, and ``inertia_consistent`` whether the two agree (equal when the index is below
    k, all k negative otherwise). ``singular``: an eigenvalue within the zero window that no
    symmetry explains (a critical state), or an exactly zero pivot.
    """

    eigenvalues: np.ndarray  # (k,) ascending, on the complement of the zero modes
    modes: np.ndarray | None = field(repr=False)  # (hi - lo, k)
    morse_index: int
    negative_eigenvalues: int
    inertia_consistent: bool
    singular: bool
    residual: float
    equilibrium: bool
    mass_weighted: bool
    lo: int
    hi: int
    nullity: int = 0
    symmetries: tuple[str, ...] = ()
    #: (hi - lo, nullity) displacements of the zero modes, M-orthonormal when mass weighted
    zero_modes: np.ndarray | None = field(default=None, repr=False)
    zero_window: float = 0.0  # the symmetry eigenvalues lie in [−zero_window, zero_window]
    free: FreeDofs | None = field(default=None, repr=False)

    @property
    def stable(self) -> bool:
        """Positive definite on the complement of the symmetry zero modes."""
        return self.equilibrium and self.morse_index == 0 and not self.singular

    def mode_displacement(self, rod: Rod, j: int = 0) -> np.ndarray:
        """Node displacements (N+1, 3) of mode j (zero at fixed nodes); (N, 3) for a closed
        rod."""
        free = self.free if self.free is not None else FreeDofs(
            rod.n_dofs, np.setdiff1d(np.arange(rod.n_dofs), np.arange(self.lo, self.hi)))
        dq = free.expand(self.modes[:, j])
        return np.array(unpack_q(dq, rod.closed)[0])


def free_hessian(rod: Rod, boundary: Boundary) -> tuple[Hessian, float, FreeDofs]:
    """(H on the free unknowns: band + the terms' coupling, residual max|g_free|, the free
    unknowns), after a frame refresh of a copy of ``rod``."""
    r = rod.copy()
    r.refresh_frames()
    ev = RodEnergy(r, boundary).evaluate(r.q, 2)
    free = free_dofs(boundary, r.n_edges, r.closed)
    g = free.take(ev.grad)
    return (free.hessian(ev.hband, ev.coupling), float(np.max(np.abs(g))) if g.size else 0.0,
            free)


def reduced_hessian(rod: Rod, boundary: Boundary) -> tuple[np.ndarray, float, int, int]:
    """(upper band of H on the free unknowns q[lo:hi], residual, lo, hi) when the Hessian is
    banded and the free unknowns one range (:func:`free_hessian` in general)."""
    H, res, free = free_hessian(rod, boundary)
    if H.coupling is not None:
        raise DerodError("reduced_hessian: this Hessian has a coupling part (a term couples "
                         "distant unknowns); use free_hessian")
    return H.band, res, free.lo, free.hi


def _mass_scale(rod: Rod, free: FreeDofs, density: float, rot_inertia: float) -> np.ndarray:
    return 1.0 / np.sqrt(free.take(lumped_mass(rod, density, rot_inertia)))


def inertia(H: Hessian | np.ndarray, shift: float = 0.0) -> tuple[int, int]:
    """(number of eigenvalues below ``shift``, zero pivots) of H (a :class:`Hessian` or an
    upper band), exactly (:meth:`Hessian.inertia`)."""
    return as_hessian(H).inertia(shift)


def spectrum(
    rod: Rod,
    boundary: Boundary,
    k: int = 6,
    mass_weighted: bool = True,
    density: float = 1.0,
    rot_inertia: float | None = None,
    residual_tol: float = 1e-6,
    vectors: bool = True,
    warn: bool = True,
) -> Spectrum:
    """The k lowest eigenpairs and the Morse index of the Hessian at ``rod``.

    ``residual_tol``: the state counts as an equilibrium when max |free force| ≤ it; otherwise
    a :class:`DerodWarning` says the spectrum describes a non-equilibrium state (``warn=False``
    silences this and the inertia cross-check warning, e.g. inside root finding where
    near-singular Hessians are expected).
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k!r}")
    hb, res, free = free_hessian(rod, boundary)
    n = free.size
    k = min(k, n)
    if rot_inertia is None:
        rot_inertia = 0.5 * density * rod.radius**2  # J = ρ r²/2, solid disk
    w = _mass_scale(rod, free, density, rot_inertia) if mass_weighted else np.ones(n)
    A = hb.scaled(w) if mass_weighted else hb
    equilibrium = res <= residual_tol
    if not equilibrium and warn:
        warnings.warn(f"the state is not an equilibrium (residual {res:.2e} > {residual_tol:.0e})"
                      ": its spectrum says nothing about stability; relax it first",
                      DerodWarning, stacklevel=2)
    ix = _index(rod, boundary, A, free, w, mass_weighted, density, rot_inertia)
    neg, m, window = ix.morse_index, ix.nullity, ix.zero_window
    vals, modes = lowest_eigenpairs(A, k, neg, deflate=ix.basis if m else None)
    if vectors:
        modes = modes * w[:, None]  # back to displacements: v = W y
    else:
        modes = None
    n_neg = int(np.sum(vals < 0))
    consistent = n_neg == neg if neg < len(vals) else n_neg == len(vals)
    if not consistent and warn:
        warnings.warn(f"Morse index from LDLᵀ ({neg}) disagrees with the {len(vals)} lowest "
                      f"eigenvalues ({n_neg} negative): the Hessian is close to singular",
                      DerodWarning, stacklevel=2)
    lo, hi = free.range if free.range is not None else (-1, -1)
    return Spectrum(eigenvalues=np.asarray(vals), modes=modes, morse_index=neg,
                    negative_eigenvalues=n_neg, inertia_consistent=consistent,
                    singular=ix.singular, residual=res, equilibrium=equilibrium,
                    mass_weighted=mass_weighted, lo=lo, hi=hi, nullity=m,
                    symmetries=ix.symmetries, zero_modes=ix.basis * w[:, None] if m else None,
                    zero_window=window, free=free)


@dataclass(frozen=True)
class Index:
    """Morse index on the complement of the symmetry zero modes (see :class:`Spectrum`);
    ``basis``: the zero modes in the scaled unknowns (orthonormal)."""

    morse_index: int
    nullity: int
    symmetries: tuple[str, ...]
    singular: bool
    zero_window: float
    basis: np.ndarray = field(repr=False)

    @property
    def stable(self) -> bool:
        return self.morse_index == 0 and not self.singular


def morse_index(rod: Rod, boundary: Boundary, mass_weighted: bool = True,
                density: float = 1.0, rot_inertia: float | None = None) -> Index:
    """The Morse index, nullity and symmetries at ``rod`` without eigenpairs: O(N) (a few
    banded LDLᵀ inertia counts and products with at most 7 symmetry generators; one banded LU
    more for the slide of a uniform ring, :mod:`derod.analysis.symmetry`)."""
    hb, _, free = free_hessian(rod, boundary)
    if rot_inertia is None:
        rot_inertia = 0.5 * density * rod.radius**2
    w = _mass_scale(rod, free, density, rot_inertia) if mass_weighted else np.ones(free.size)
    A = hb.scaled(w) if mass_weighted else hb
    return _index(rod, boundary, A, free, w, mass_weighted, density, rot_inertia)


def _index(rod, boundary, A: Hessian, free: FreeDofs, w, mass_weighted, density,
           rot_inertia) -> Index:
    node_mass = 1.0
    if mass_weighted:
        m_all = lumped_mass(rod, density, rot_inertia)
        node_mass = float(np.mean(m_all[node_dof(np.arange(rod.n_edges))]))
    scale = eigenvalue_scale(rod, force_scale(rod, boundary), node_mass)
    sym = find_symmetries(_refreshed(rod), A, free, w, scale)
    m = sym.nullity
    # the m symmetry eigenvalues lie within 2‖A Z‖₂ of zero (Kahan's theorem, docs/physics.md
    # §6); the floors keep the window above round-off and far below every elastic eigenvalue
    window = max(2.0 * sym.residual, ZERO_WINDOW_RTOL * scale, roundoff_eigenvalue(A.band))
    neg, zero = A.inertia(-window)
    near_zero = A.inertia(window)[0] - neg
    # more eigenvalues in the window than symmetries: a zero that nothing explains
    singular = zero > 0 or near_zero > m
    return Index(int(neg), m, sym.names, bool(singular), float(window), sym.basis)


def _refreshed(rod: Rod) -> Rod:
    r = rod.copy()
    r.refresh_frames()
    return r


def lowest_eigenpairs(A: Hessian | np.ndarray, k: int, morse: int | None = None,
                      deflate: np.ndarray | None = None):
    """The k algebraically lowest eigenpairs of the symmetric A (a :class:`Hessian`, band
    plus coupling, or an upper band), on the
    orthogonal complement of the orthonormal columns ``deflate`` (near null vectors of A; at
    most n − m pairs then).

    Shift-invert Lanczos with a banded LU at a shift σ just below the spectrum: σ is placed by
    bisection on LDLᵀ inertia counts (no eigenvalue below σ, and σ close to λ_1 compared with
    the spread of the k lowest), so the wanted eigenvalues are well separated after the
    inversion. O(n) work per count and per Lanczos step; no dense or tridiagonal reduction.
    """
    A = as_hessian(A)
    n = A.n
    m = 0 if deflate is None else deflate.shape[1]
    k = min(k, n - m)
    if k + m >= n - 1 or n <= 40:
        H = A.dense()
        if m:
            Qf, _ = np.linalg.qr(deflate, mode="complete")
            basis = Qf[:, m:]  # the complement
            w, v = np.linalg.eigh(basis.T @ H @ basis)
            return w[:k], basis @ v[:, :k]
        w, v = np.linalg.eigh(H)
        return w[:k], v[:, :k]
    sigma = _shift_below_spectrum(A, k + m)
    return _eigsh_shift_invert(A, k, sigma, deflate)


def _count(A: Hessian, sigma: float) -> int:
    return A.inertia(sigma)[0]


def _first(holds, start: float, grow) -> float:
    """The first of ``start``, ``grow(start)``, ``grow(grow(start))``, … where the monotone
    ``holds`` is true: galloping (every fourth term) then bisection on the term number, so
    about log₂ of the number of terms in counts instead of one count per term."""
    terms = [start]

    def term(j: int) -> float:
        while len(terms) <= j:
            terms.append(grow(terms[-1]))
        return terms[j]

    if holds(start):
        return start
    lo_j, j = 0, 4  # holds is false at lo_j
    while not holds(term(j)):
        lo_j, j = j, j + 4
    while j - lo_j > 1:  # false at lo_j, true at j
        mid = (lo_j + j) // 2
        lo_j, j = (lo_j, mid) if holds(term(mid)) else (mid, j)
    return term(j)


def _shift_below_spectrum(A: Hessian, k: int) -> float:
    """A shift σ < λ_1 at a distance about half the width of [λ_1, λ_k] (inertia bisection)."""
    scale = max(A.diagonal_max(), 1e-300)
    step = 1e-14 * scale
    # hi: the first of 0, step, 2 step, 4 step, … with at least k eigenvalues below
    hi = _first(lambda t: _count(A, t) >= k, 0.0, lambda t: step if t <= 0 else 2.0 * t)
    # lo: the first of hi − step, hi − 2 step, … (at most −step) with no eigenvalue below
    lo = _first(lambda t: _count(A, t) == 0, min(-step, hi - step),
                lambda t: hi - 2.0 * (hi - t))
    # bisection for λ_1 ∈ (lo, hi] until the bracket of λ_1 is small against hi − lo
    a, b = lo, hi
    for _ in range(60):
        m = 0.5 * (a + b)
        if _count(A, m) == 0:
            a = m
        else:
            b = m
        if b - a <= 0.05 * (hi - a):
            break
    return a - 0.5 * (hi - a)


def _eigsh_shift_invert(A: Hessian, k: int, sigma: float, deflate: np.ndarray | None = None):
    """Eigenpairs of A nearest σ by shift-invert Lanczos with a banded LU of A − σI (and the
    Woodbury correction of a coupling, :meth:`Hessian.factor`); with ``deflate``
    (orthonormal Z, A Z ≈ 0) on the complement: the operator P (A − σI)⁻¹ P, P = I − Z Zᵀ,
    maps Z to 0, so its largest eigenvalues are those of the complement."""
    n = A.n
    inv = A.factor(sigma)
    if inv is None:
        raise np.linalg.LinAlgError(f"shift-invert factorization failed at σ = {sigma!r}")

    def solve(x):
        if deflate is not None:
            x = x - deflate @ (deflate.T @ x)
        y = inv(x)
        if deflate is not None:
            y = y - deflate @ (deflate.T @ y)
        return y

    op = spla.LinearOperator((n, n), matvec=solve, dtype=float)
    amat = spla.LinearOperator((n, n), matvec=A.matvec, dtype=float)
    v0 = np.random.default_rng(0).standard_normal(n)
    if deflate is not None:
        v0 -= deflate @ (deflate.T @ v0)
    lam, vec = spla.eigsh(amat, k=k, sigma=sigma, OPinv=op, which="LM", v0=v0, tol=1e-13,
                          ncv=min(n, max(2 * k + 1, 20)))
    order = np.argsort(lam)
    return lam[order], vec[:, order]


@dataclass(frozen=True)
class DynamicCheck:
    """Damped dynamics started from an equilibrium displaced along one of its modes.

    Distances are max over nodes of |x(t) − x_eq|. ``returned``: the rod came back (final
    distance below half the initial one); ``departed``: it moved away (beyond ten times).
    """

    mode: int
    eigenvalue: float
    amplitude: float
    times: np.ndarray
    distance: np.ndarray
    returned: bool
    departed: bool
    frames: list = field(default_factory=list, repr=False)


def dynamic_confirmation(
    rod: Rod,
    boundary: Boundary,
    sp: Spectrum,
    mode: int = 0,
    amplitude: float | None = None,
    periods: float = 40.0,
    steps: int = 400,
    damping_ratio: float = 0.05,
    density: float = 1.0,
    frame_every: int = 4,
) -> DynamicCheck:
    """Perturb ``rod`` (an equilibrium) along mode ``mode`` and run damped dynamics.

    Time scale τ = 1/sqrt(|λ|) of that (mass-weighted) eigenvalue: the run lasts
    ``periods``·τ in ``steps`` implicit-Euler steps, with viscous damping rate
    ``damping_ratio``/τ. ``amplitude`` (default 1e-3 of the rod's extent) is the largest node
    displacement of the start.
    """
    from derod.solvers.dynamics import dynamics

    if sp.modes is None:
        raise ValueError("the spectrum has no modes: compute it with vectors=True")
    lam = float(sp.eigenvalues[mode])
    tau = 1.0 / np.sqrt(max(abs(lam), 1e-300))
    dx = sp.mode_displacement(rod, mode)
    scale = float(np.max(np.linalg.norm(dx, axis=1)))
    if amplitude is None:
        amplitude = 1e-3 * float(np.ptp(rod.nodes, axis=0).max())
    dq = sp.free.expand(sp.modes[:, mode] * (amplitude / scale))
    start = rod.copy()
    start.set_q(rod.q + dq)
    res = dynamics(start, boundary, tol=1e-12, max_iter=steps, dt=periods * tau / steps,
                   damping=damping_ratio / tau, density=density, frame_every=frame_every)
    times = np.array([f[0] for f in res.frames] + [res.frames[-1][0] if res.frames else 0.0])
    dist = [float(np.max(np.linalg.norm(f[1].nodes - rod.nodes, axis=1))) for f in res.frames]
    dist.append(float(np.max(np.linalg.norm(res.rod.nodes - rod.nodes, axis=1))))
    dist = np.array(dist)
    times[-1] = periods * tau
    d0 = dist[0] if dist.size else amplitude
    return DynamicCheck(mode=mode, eigenvalue=lam, amplitude=amplitude, times=times,
                        distance=dist, returned=bool(dist[-1] < 0.5 * d0),
                        departed=bool(dist.max() > 10 * d0), frames=res.frames)
