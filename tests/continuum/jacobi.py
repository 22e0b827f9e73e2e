"""Conjugate points of the clamped Lancret helix from the linearised Kirchhoff equations.

Written from the physics (README.md in this folder has the derivation); numpy/scipy only.

Unknowns along s, 12 first-order ODEs (lab-frame vectors; the body-frame version uses their
components on d1, d2, d3): the small rotation psi (delta d_i = psi x d_i), the displacement
delta x, the moment and force perturbations delta m, delta F.

    psi'     = R D^-1 R^T (delta m - psi x m)              (constitutive law)
    delta x' = psi x d3 + (d3 . delta F / EA) d3            (unshearable; EA = inf: inextensible)
    delta m' = -d3 x delta F - (psi x d3) x F  (F = 0 here) (moment balance)
    delta F' = 0                                            (force balance)

with D = diag(B, B, C). Clamped at both ends: psi = delta x = 0 at s = 0 and s = L. From
s = 0 the six solutions with unit delta m(0), delta F(0) give the 6x6 map
S(L): (delta m(0), delta F(0)) -> (psi(L), delta x(L)); L is a conjugate point (critical
length) where S(L) is singular, with multiplicity the nullity of S(L).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .helix import LancretHelix, Stiffness, constant

E3 = np.array([0.0, 0.0, 1.0])


def hat(v: np.ndarray) -> np.ndarray:
    """Skew matrix with hat(v) w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def body_matrix(helix: LancretHelix, s: float, xi: float, EA: float | None) -> np.ndarray:
    """A(s) of Y' = A Y in body-frame components (Psi, dX, dM, dF), 12 x 12.

    A lab vector v = R V has v' = R (V' + K x V), so each lab equation gains -K x V."""
    K = helix.strains(s, xi)
    M = helix.body_moment(s, xi)
    Dinv = np.diag([1.0 / helix.B(s), 1.0 / helix.B(s), 1.0 / helix.C(s)])
    hK = hat(K)
    A = np.zeros((12, 12))
    A[0:3, 0:3] = Dinv @ hat(M) - hK          # -D^-1 (Psi x M) - K x Psi
    A[0:3, 6:9] = Dinv                        # D^-1 dM
    A[3:6, 0:3] = -hat(E3)                    # Psi x e3
    A[3:6, 3:6] = -hK
    if EA is not None:
        A[3:6, 9:12] = np.outer(E3, E3) / EA  # axial stretch dF3 / EA along d3
    A[6:9, 6:9] = -hK
    A[6:9, 9:12] = -hat(E3)                   # -e3 x dF
    A[9:12, 9:12] = -hK
    return A


def lab_matrix(helix: LancretHelix, s: float, xi: float, R: np.ndarray,
               EA: float | None) -> np.ndarray:
    """A(s) of Y' = A Y in lab components (psi, dx, dm, dF), 12 x 12, given the frame R."""
    m = R @ helix.body_moment(s, xi)
    G = R @ np.diag([1.0 / helix.B(s), 1.0 / helix.B(s), 1.0 / helix.C(s)]) @ R.T
    d3 = R[:, 2]
    A = np.zeros((12, 12))
    A[0:3, 0:3] = G @ hat(m)                  # -G (psi x m)
    A[0:3, 6:9] = G
    A[3:6, 0:3] = -hat(d3)                    # psi x d3
    if EA is not None:
        A[3:6, 9:12] = np.outer(d3, d3) / EA
    A[6:9, 9:12] = -hat(d3)                   # -d3 x dF
    return A


@dataclass
class Shooting:
    """Dense solution of the six Jacobi fields from the clamp at s = 0 up to ``L_max``."""

    helix: LancretHelix
    L_max: float
    EA: Callable[[float], float] | None = None
    frame: str = "body"  # "body" or "lab"
    rtol: float = 1e-11
    atol: float = 1e-13

    def __post_init__(self) -> None:
        if self.frame not in ("body", "lab"):
            raise ValueError(f"frame must be 'body' or 'lab', got {self.frame!r}")
        self.ell = self.helix.length_scale
        Y0 = np.zeros((12, 6))
        Y0[6:9, 0:3] = np.eye(3)              # unit delta m(0)
        Y0[9:12, 3:6] = np.eye(3) / self.ell  # delta F(0), scaled to moment units
        self._off = 1 if self.frame == "body" else 10
        # Straight rod (kF = 0, d3 = e3 fixed): the axial problem decouples. A constant axial
        # force delta F = f d3 gives psi = 0 and dx = (f L / EA) d3: for an inextensible rod a
        # multiplier of inextensibility, not a Jacobi field (S has the kernel (0, e3)), for a
        # finite EA a stiff axial mode that is never singular. Drop that column and row.
        straight = self.helix.kappa0 == 0.0
        self._keep = [0, 1, 2, 3, 4] if straight else [0, 1, 2, 3, 4, 5]
        y0 = np.concatenate([[0.0] if self.frame == "body" else
                             np.concatenate([self.helix.initial_frame().ravel(), [0.0]]),
                             Y0.ravel()])
        self.sol = self._integrate(y0, self.L_max, dense=True)

    def _rhs(self, s: float, y: np.ndarray) -> np.ndarray:
        ea = None if self.EA is None else float(self.EA(s))
        o = self._off
        Y = y[o:].reshape(12, 6)
        if self.frame == "body":
            xi = y[0]
            A = body_matrix(self.helix, s, xi, ea)
            return np.concatenate([[self.helix.xi_prime(s)], (A @ Y).ravel()])
        R = y[0:9].reshape(3, 3)
        xi = y[9]
        K = self.helix.strains(s, xi)
        dR = hat(R @ K) @ R                   # d_i' = k x d_i, k = R K
        A = lab_matrix(self.helix, s, xi, R, ea)
        return np.concatenate([dR.ravel(), [self.helix.xi_prime(s)], (A @ Y).ravel()])

    def _integrate(self, y0: np.ndarray, L: float, dense: bool):
        sol = solve_ivp(self._rhs, (0.0, L), y0, method="DOP853", rtol=self.rtol,
                        atol=self.atol, dense_output=dense)
        if not sol.success:
            raise RuntimeError(f"Jacobi integration failed: {sol.message}")
        return sol.sol if dense else sol.y[:, -1]

    def _map(self, y: np.ndarray) -> np.ndarray:
        Y = y[self._off:].reshape(12, 6)
        S = np.vstack([Y[0:3], Y[3:6] / self.ell])
        if self.frame == "lab":               # lab -> body components at L (det unchanged)
            R = y[0:9].reshape(3, 3)
            S = np.vstack([R.T @ S[0:3], R.T @ S[3:6]])
        return S[np.ix_(self._keep, self._keep)]

    def matrix(self, L: float) -> np.ndarray:
        """Scaled 6x6 map S(L): (delta m(0), ell delta F(0)) -> (psi(L), delta x(L)/ell), in
        body components at L, from the dense output (5x5 for a straight rod, see above)."""
        return self._map(self.sol(L))

    def matrix_direct(self, L: float) -> np.ndarray:
        """The same map from a fresh integration ending exactly at L (no interpolation)."""
        return self._map(self._integrate(self.sol(0.0), L, dense=False))

    def det(self, L: float) -> float:
        return float(np.linalg.det(self.matrix(L)))

    def sigma(self, L: float) -> np.ndarray:
        """Singular values of S(L), ascending."""
        return np.linalg.svd(self.matrix(L), compute_uv=False)[::-1]


@dataclass(frozen=True)
class ConjugatePoint:
    L: float                # conjugate point (critical length)
    multiplicity: int       # nullity of S(L)
    sigma: tuple            # the smallest singular values of S(L) / the largest (ascending)
    sign_change: bool       # det S changes sign there (odd multiplicity)


def _golden_min(f: Callable[[float], float], a: float, b: float, xtol: float) -> float:
    """Golden-section minimum of f on [a, b]. sigma_min is V-shaped (|L - L*|) at a root of
    even multiplicity, so comparisons stay decisive down to round-off, unlike the sqrt(eps)
    relative limit of scipy's bounded Brent."""
    g = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    while b - a > xtol:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _nullity(sig: np.ndarray, tol: float) -> int:
    return int(np.sum(sig / sig[-1] < tol))


def _point(shoot: Shooting, r: float, null_tol: float, change: bool) -> ConjugatePoint:
    sig = shoot.sigma(r)
    return ConjugatePoint(float(r), max(1, _nullity(sig, null_tol)),
                          tuple(float(x) for x in sig[:3] / sig[-1]), change)


def find_conjugate_points(shoot: Shooting, n: int | None = None, L_min: float | None = None,
                          step: float | None = None, null_tol: float = 1e-6
                          ) -> list[ConjugatePoint]:
    """Conjugate points in (L_min, L_max] of the shooting, ascending (the first ``n``).

    Scan det S and the smallest singular value on a grid (``step``, default ell/40); each
    sign change of det is bracketed and refined by brentq; each interior local minimum of
    sigma_min/sigma_max without a sign change (a root of even multiplicity, where det only
    touches zero) is refined by minimisation and kept if it falls below ``null_tol``.
    The multiplicity is the number of singular values below ``null_tol`` sigma_max."""
    ell = shoot.ell
    L_min = 0.25 * ell if L_min is None else L_min
    step = ell / 40.0 if step is None else step
    grid = np.linspace(L_min, shoot.L_max, int(np.ceil((shoot.L_max - L_min) / step)) + 1)
    ys = shoot.sol(grid)
    dets = np.empty(grid.size)
    smin = np.empty(grid.size)
    for i in range(grid.size):
        S = shoot._map(ys[:, i])
        dets[i] = np.linalg.det(S)
        sv = np.linalg.svd(S, compute_uv=False)
        smin[i] = sv[-1] / sv[0]

    def rel_smin(L: float) -> float:
        sv = shoot.sigma(L)
        return sv[0] / sv[-1]

    roots: list[ConjugatePoint] = []
    for i in range(grid.size - 1):
        a, b = grid[i], grid[i + 1]
        if dets[i] == 0.0:
            r, change = a, True
        elif np.sign(dets[i]) != np.sign(dets[i + 1]):
            r = brentq(shoot.det, a, b, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)
            change = True
        elif (0 < i and smin[i] < smin[i - 1] and smin[i] <= smin[i + 1]
              and np.sign(dets[i - 1]) == np.sign(dets[i])):
            r = _golden_min(rel_smin, grid[i - 1], b, xtol=1e-13 * ell)
            if rel_smin(r) > null_tol:
                continue
            sig = shoot.sigma(r)
            if _nullity(sig, null_tol) == 1:
                # a simple root always changes the sign of det: two simple roots within one
                # grid cell; find them on a finer grid
                fine = np.linspace(grid[i - 1], b, 401)
                fd = [shoot.det(x) for x in fine]
                for j in range(fine.size - 1):
                    if np.sign(fd[j]) != np.sign(fd[j + 1]):
                        rj = brentq(shoot.det, fine[j], fine[j + 1], xtol=1e-14,
                                    rtol=4 * np.finfo(float).eps, maxiter=200)
                        roots.append(_point(shoot, rj, null_tol, True))
                continue
            change = False
        else:
            continue
        roots.append(_point(shoot, r, null_tol, change))
    # a touching minimum found next to a sign change of the same root: keep one
    out: list[ConjugatePoint] = []
    for p in sorted(roots, key=lambda p: p.L):
        if out and abs(p.L - out[-1].L) < 1e-6 * ell:
            continue
        out.append(p)
    return out if n is None else out[:n]


def conjugate_points(B: Stiffness | float, C: Stiffness | float, M3: float, kappa0: float,
                     K0: float = 0.0, L_max: float = 130.0, n: int | None = 5,
                     EA: Stiffness | float | None = None, frame: str = "body",
                     rtol: float = 1e-11, atol: float = 1e-13) -> list[tuple[float, int]]:
    """The first ``n`` conjugate points of the clamped Lancret helix, [(L, multiplicity)].

    ``B``, ``C``: bending/twisting stiffness, callables of s or constants. ``M3``, ``kappa0``
    = kF(0), ``K0`` (helical intrinsic curvature, 0 <= K0 <= kappa0 B(0)) as in
    :class:`continuum.helix.LancretHelix`; ``kappa0 = 0`` is the straight twisted rod.
    ``L_max``: the largest length searched. ``EA``: axial stiffness (None: inextensible).
    L is a critical length: the clamped helix of length L has a nontrivial Jacobi field,
    and for L past the first one it is unstable (its Morse index is the sum of the
    multiplicities of the conjugate points below L)."""
    Bf = B if callable(B) else constant(float(B))
    Cf = C if callable(C) else constant(float(C))
    EAf = EA if (EA is None or callable(EA)) else constant(float(EA))
    helix = LancretHelix(Bf, Cf, M3, kappa0, K0)
    shoot = Shooting(helix, L_max, EA=EAf, frame=frame, rtol=rtol, atol=atol)
    return [(p.L, p.multiplicity) for p in find_conjugate_points(shoot, n=n)]
