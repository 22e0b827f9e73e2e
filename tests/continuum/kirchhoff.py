"""The nonlinear Kirchhoff initial-value problem, to check the Jacobi equations by finite
differences (the linearisation of this map is what :mod:`continuum.jacobi` integrates).

State (lab frame): material directors R = [d1 d2 d3], centerline x, moment m, force F.

    K  = D^-1 R^T m + K°(s)        (constitutive law m = R D (K - K°), D = diag(B, B, C))
    R' = hat(R K) R                 (d_i' = k x d_i)
    x' = (1 + d3 . F / EA) d3       (unshearable; EA = None: inextensible)
    m' = -x' x F,  F' = 0           (balance laws)

The natural strains K°(s) are the helix's (a material property: a fixed function of s).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .helix import LancretHelix
from .jacobi import hat


def _base_xi(helix: LancretHelix, L: float) -> Callable[[float], float]:
    sol = solve_ivp(lambda s, y: [helix.xi_prime(s)], (0.0, L), [0.0], method="DOP853",
                    rtol=1e-13, atol=1e-15, dense_output=True)
    return lambda s: float(sol.sol(s)[0])


def shoot(helix: LancretHelix, L: float, dm0: np.ndarray, dF0: np.ndarray,
          EA: Callable[[float], float] | None = None, rtol: float = 1e-12,
          atol: float = 1e-14) -> tuple[np.ndarray, np.ndarray]:
    """(R(L), x(L)) of the rod clamped at s = 0 on the helix (R(0), x(0) = 0) with the
    moment m(0) = m_helix + dm0 and the force F = dF0 there (lab components)."""
    xi = _base_xi(helix, L)
    R0 = helix.initial_frame()
    m0 = R0 @ helix.body_moment(0.0, 0.0) + np.asarray(dm0, float)

    def rhs(s, y):
        R = y[0:9].reshape(3, 3)
        m, F = y[12:15], y[15:18]
        b, c = helix.B(s), helix.C(s)
        K = np.diag([1.0 / b, 1.0 / b, 1.0 / c]) @ (R.T @ m) + helix.natural_strains(s, xi(s))
        d3 = R[:, 2]
        stretch = 1.0 if EA is None else 1.0 + d3 @ F / float(EA(s))
        xp = stretch * d3
        return np.concatenate([(hat(R @ K) @ R).ravel(), xp, -np.cross(xp, F), np.zeros(3)])

    y0 = np.concatenate([R0.ravel(), np.zeros(3), m0, np.asarray(dF0, float)])
    sol = solve_ivp(rhs, (0.0, L), y0, method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"Kirchhoff integration failed: {sol.message}")
    y = sol.y[:, -1]
    return y[0:9].reshape(3, 3), y[9:12]


def rotation_vector_difference(R1: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """psi with R1 R0^T ~ exp(hat(psi)) (to first order: the axial vector of its skew part)."""
    W = R1 @ R0.T
    A = 0.5 * (W - W.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])
