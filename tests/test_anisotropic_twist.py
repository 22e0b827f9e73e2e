"""The critical end twist of a clamped–clamped anisotropic rod against the continuum.

A straight rod (L = 1, B1 = 1, B2 = 3, C = 1) clamped at both ends, the end clamp turned by Φ
about the axis: the straight, uniformly twisted rod (twist rate τ = Φ/L, twisting moment
M = CΦ/L) loses stability where the second variation first has a zero mode. The continuum
threshold is computed here, independently of derod, by shooting the linearised Kirchhoff
equations: with p(s) = (x', y') the small tilt of the tangent and F the (constant) shear force,

    (K J p')' + M p' + J F = 0,   K(s) = R(τs) diag(B1, B2) R(τs)ᵀ,   J = R(π/2),

(moment balance m' + t × n = 0 with m⊥ = K κ + M t⊥, κ = J p'; the M p' term is the
twist–writhe coupling), clamped: x = y = 0 and p = 0 at both ends. The four solutions started
with p'(0) and F as unit vectors give a 4 × 4 matrix of the end values (x, y, p)(L) whose
determinant vanishes at the critical Φ. The isotropic rod (tan(μ/2) = μ/2, μ = ML/B) checks the
same machinery.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from derod.analysis.spectrum import spectrum
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.relax import relax

B1, B2, C, L = 1.0, 3.0, 1.0, 1.0
_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def _shooting_det(phi: float, b1: float, b2: float) -> float:
    """det of the end values (x, y, p)(L) of the four solutions of the linearised equations."""
    tau = phi / L
    M = C * tau
    D = np.diag([b1, b2])

    def rhs(s, y):
        c, sn = np.cos(tau * s), np.sin(tau * s)
        R = np.array([[c, -sn], [sn, c]])
        K = R @ D @ R.T
        Kp = tau * (_J @ K - K @ _J)  # d/ds R D Rᵀ
        p, q, F = y[2:4], y[4:6], y[6:8]
        qq = -np.linalg.solve(K @ _J, Kp @ _J @ q + M * q + _J @ F)
        return np.concatenate([p, q, qq, [0.0, 0.0]])

    cols = []
    for k in range(4):
        y0 = np.zeros(8)
        y0[4 + k] = 1.0
        sol = solve_ivp(rhs, (0.0, L), y0, rtol=1e-12, atol=1e-14, method="DOP853")
        cols.append(sol.y[:4, -1])
    return float(np.linalg.det(np.array(cols).T))


def continuum_critical_twist(b1: float, b2: float, lo: float, hi: float) -> float:
    """The first Φ in [lo, hi] where the shooting determinant changes sign."""
    grid = np.linspace(lo, hi, 11)
    d = [_shooting_det(x, b1, b2) for x in grid]
    k = next(i for i in range(10) if d[i] * d[i + 1] < 0)
    return brentq(_shooting_det, grid[k], grid[k + 1], args=(b1, b2), xtol=1e-12)


def _lowest(rod: Rod, phi: float) -> tuple[float, int]:
    bnd = Boundary.clamped(0.0, phi)
    res = relax(rod, bnd, "newton", tol=1e-11, max_iter=50)
    assert res.accepted, res.message
    sp = spectrum(res.rod, bnd, k=2, vectors=False, warn=False)
    return float(sp.eigenvalues[0]), int(sp.morse_index)


def derod_critical_twist(n: int, b2: float | None, guess: float) -> float:
    rod = Rod.straight(L, n, B1, C, B2=b2, boundary=Boundary.clamped())
    return brentq(lambda p: _lowest(rod, p)[0], guess - 0.4, guess + 0.3, xtol=1e-10)


def test_the_shooting_reproduces_the_isotropic_threshold():
    """B1 = B2: tan(μ/2) = μ/2 (μ = 8.9868) is where the shooting determinant is smallest (the
    isotropic zero mode is double, so the determinant touches zero without changing sign)."""
    mu = 2.0 * brentq(lambda x: np.tan(x) - x, 4.0, 4.6, xtol=1e-14)
    assert abs(mu - 8.98682) < 1e-5
    d = [abs(_shooting_det(x, 1.0, 1.0)) for x in (mu - 0.02, mu, mu + 0.02)]
    assert d[1] < 1e-6 * min(d[0], d[2]), d


@pytest.mark.slow
def test_anisotropic_critical_twist_is_second_order_and_as_accurate_as_isotropic():
    """B1 = 1, B2 = 3: derod's Morse index 0 → 1 crossing against the shooting at N = 50, 100,
    200 (relative error < 2e-3 at N = 100, order ≥ 1.8), and the error constant within twice the
    isotropic rod's at N = 100 (once 7×: the curvature at a vertex was measured in the two edge
    frames, which differ by the twist ψ, shrinking the anisotropy by cos ψ)."""
    exact = continuum_critical_twist(B1, B2, 8.5, 9.8)
    assert 9.0 < exact < 9.3  # above the isotropic 8.9868 (stiffer against the second axis)
    errs = [derod_critical_twist(n, B2, exact) / exact - 1.0 for n in (50, 100, 200)]
    assert abs(errs[1]) < 2e-3, errs
    orders = [np.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert min(orders) >= 1.8, (errs, orders)
    mu = 2.0 * brentq(lambda x: np.tan(x) - x, 4.0, 4.6, xtol=1e-14)
    iso = derod_critical_twist(100, None, mu) / mu - 1.0
    assert abs(errs[1]) <= 2.0 * abs(iso), (errs[1], iso)
    # the crossing is the Morse index 0 → 1 of the straight twisted rod
    rod = Rod.straight(L, 100, B1, C, B2=B2, boundary=Boundary.clamped())
    crit = exact * (1.0 + errs[1])
    assert _lowest(rod, crit - 0.02)[1] == 0 and _lowest(rod, crit + 0.02)[1] == 1
