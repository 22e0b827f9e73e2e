"""The exact Lancret helix of an inextensible Kirchhoff rod, written from the physics.

Scaled units; arclength s. Inputs: bending and twisting stiffness B(s), C(s) (callables
accepting floats), the torsional moment M3, the curvature at the start kappa0 = kF(0) and the
amount K0 of helical intrinsic curvature (0 <= K0 <= kappa0 B(0)). The deformed shape is
that of the intrinsically straight rod with the same (M3, kappa0):

    kF = kappa0 B(0) / B,  tauF = M3 / B,  tan(alpha) = kappa0 B(0) / M3.

Material frame at angle xi to the Frenet frame, d1 = cos xi n + sin xi b,
d2 = -sin xi n + cos xi b, d3 = t, so that the body strains are
k = (kF sin xi, kF cos xi, xi' + tauF).

Rest shape (natural strains): k°F = K0/B, tau°F = T0/B, rest frame twist free
(k3° = xi' + tau°F = 0), so k° = (k°F sin xi, k°F cos xi, 0) with the same xi(s).
With Kc = kappa0 B(0) - K0 the body moment is M = (Kc sin xi, Kc cos xi, m3) = Kc b + m3 t,
and F = 0 needs m' = 0, i.e. (README.md) Kc' = 0, m3' = 0 and m3 kF = Kc tauF:

    m3 = M3 Kc / (kappa0 B(0)),  k3 = m3 / C,  xi' = m3 / C - M3 / B.

K0 = 0 gives m3 = M3 and xi' = M3 (B - C) / (B C), the paper's intrinsically straight rod.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

Stiffness = Callable[[float], float]


def constant(value: float) -> Stiffness:
    """A constant stiffness profile s -> value."""
    return lambda s: value + 0.0 * s


@dataclass(frozen=True)
class LancretHelix:
    """The clamped-free-standing Lancret helix (F = 0, constant moment m) of a Kirchhoff rod.

    ``B``, ``C``: stiffness profiles (callables of s). ``M3``: torsional moment of the
    intrinsically straight rod with the same shape (T + T0 = M3). ``kappa0``: kF(0).
    ``K0``: helical intrinsic curvature, 0 <= K0 <= kappa0 B(0).
    """

    B: Stiffness
    C: Stiffness
    M3: float
    kappa0: float
    K0: float = 0.0

    def __post_init__(self) -> None:
        if self.M3 <= 0.0:
            raise ValueError(f"M3 must be > 0, got {self.M3}")
        if self.kappa0 < 0.0:
            raise ValueError(f"kappa0 must be >= 0, got {self.kappa0}")
        if not 0.0 <= self.K0 <= self.kappa0 * self.B(0.0) + 1e-15:
            raise ValueError(f"K0 must be in [0, kappa0 B(0)], got {self.K0}")

    # --- constants of the solution ---------------------------------------------------------
    @property
    def B0(self) -> float:
        return float(self.B(0.0))

    @property
    def beta(self) -> float:
        """tan(alpha) = kF(0) B(0) / M3."""
        return self.kappa0 * self.B0 / self.M3

    @property
    def Kc(self) -> float:
        """Bending part of the moment, |m - m3 t| = kF B - K0 (constant)."""
        return self.kappa0 * self.B0 - self.K0

    @property
    def m3(self) -> float:
        """Torsional moment C k3 of the rod with intrinsic curvature (= M3 for K0 = 0)."""
        if self.kappa0 == 0.0:
            return self.M3
        return self.M3 * self.Kc / (self.kappa0 * self.B0)

    @property
    def r0(self) -> float:
        """Radius at s = 0: 1/k_perp(0) = kF(0) B(0)^2 / (M3^2 + kF(0)^2 B(0)^2)."""
        return self.kappa0 * self.B0**2 / (self.M3**2 + (self.kappa0 * self.B0) ** 2)

    @property
    def length_scale(self) -> float:
        """1/|Frenet Darboux vector| at s = 0 = B(0)/sqrt(M3^2 + (kF(0) B(0))^2)."""
        return self.B0 / np.hypot(self.M3, self.kappa0 * self.B0)

    # --- fields along s --------------------------------------------------------------------
    def kF(self, s):
        return self.kappa0 * self.B0 / self.B(s)

    def tauF(self, s):
        return self.M3 / self.B(s)

    def xi_prime(self, s):
        return self.m3 / self.C(s) - self.M3 / self.B(s)

    def strains(self, s, xi):
        """Body strains k = (k1, k2, k3) at arclength s where the frame angle is xi."""
        kf = self.kF(s)
        return np.array([kf * np.sin(xi), kf * np.cos(xi), self.m3 / self.C(s)])

    def natural_strains(self, s, xi):
        """Body natural strains k° = (K0/B sin xi, K0/B cos xi, 0)."""
        k0f = self.K0 / self.B(s)
        return np.array([k0f * np.sin(xi), k0f * np.cos(xi), 0.0])

    def body_moment(self, s, xi):
        """Body components of m: (B(k1-k1°), B(k2-k2°), C k3) = (Kc sin xi, Kc cos xi, m3)."""
        k = self.strains(s, xi)
        k0 = self.natural_strains(s, xi)
        b, c = self.B(s), self.C(s)
        return np.array([b * (k[0] - k0[0]), b * (k[1] - k0[1]), c * (k[2] - k0[2])])

    def initial_frame(self) -> np.ndarray:
        """R(0) = [d1 d2 d3] as columns: d1 = n(0) = (-1,0,0), d2 = b(0), d3 = t(0)."""
        alpha = np.arctan(self.beta)
        t = np.array([0.0, np.sin(alpha), np.cos(alpha)])
        n = np.array([-1.0, 0.0, 0.0])
        b = np.array([0.0, -np.cos(alpha), np.sin(alpha)])
        return np.column_stack([n, b, t])


@dataclass(frozen=True)
class Curve:
    """Dense solution of the closed form: x(s), Frenet frame (t, n, b), xi(s), material R(s)."""

    sol: object  # scipy OdeSolution for y = (x, t, n, b, xi)
    helix: LancretHelix

    def __call__(self, s):
        """(x, t, n, b, xi, R) at s (scalar); R has the material directors as columns."""
        y = self.sol(s)
        x, t, n, b, xi = y[0:3], y[3:6], y[6:9], y[9:12], y[12]
        d1 = np.cos(xi) * n + np.sin(xi) * b
        d2 = -np.sin(xi) * n + np.cos(xi) * b
        return x, t, n, b, xi, np.column_stack([d1, d2, t])


def centerline(helix: LancretHelix, length: float, rtol: float = 1e-11,
               atol: float = 1e-13) -> Curve:
    """Integrate Frenet–Serret t' = kF n, n' = -kF t + tauF b, b' = -tauF n, x' = t and
    xi' from x(0) = (r0, 0, 0) and the initial Frenet frame of the paper (PHYSICS §2)."""
    r0 = helix.r0 if helix.kappa0 > 0 else 0.0
    R0 = helix.initial_frame()
    y0 = np.concatenate([[r0, 0.0, 0.0], R0[:, 2], R0[:, 0], R0[:, 1], [0.0]])

    def rhs(s, y):
        t, n, b = y[3:6], y[6:9], y[9:12]
        kf, tf = helix.kF(s), helix.tauF(s)
        return np.concatenate([t, kf * n, -kf * t + tf * b, -tf * n, [helix.xi_prime(s)]])

    sol = solve_ivp(rhs, (0.0, length), y0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=True)
    if not sol.success:
        raise RuntimeError(f"closed-form integration failed: {sol.message}")
    return Curve(sol.sol, helix)
