"""The twisted anisotropic ring (docs/physics.md §9 "Anisotropic rings"): its continuum
second variation, solved here independently of derod, and derod's discrete threshold.

Units: L = 2π, so κ = 1 and R = 1. The base state is the circle of Lk = 0 of a naturally
twisted rod (rest twist τ0 = 2π·T/L, T in turns), twisting moment M3 = −C τ0: with B1 ≠ B2
no circle with Lk ≠ 0 is an equilibrium. Shared by tests/test_anisotropic_ring.py and the
table of docs/validation.md (tests/classical_checks.py).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from derod.analysis.spectrum import spectrum
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.relax import relax

L = 2.0 * math.pi
EA = 1e6  # nearly inextensible: the continuum threshold is Kirchhoff's inextensible rod's


# ----------------------------------------------------------------------------- continuum
def second_variation_integrand(w: np.ndarray, B1: float, B2: float, C: float,
                               M3: float) -> float:
    """The integrand of ½δ²(E − n·∫d3) at the circle (κ = 1, d1 = binormal, so the ring's own
    curvature is k1 = κ against B1; twisting moment M3 = C(τ − τ0); internal force
    n = M3 κ d1), for w = (a, b, c, a', b', c'): the frame turned by the small body rotation
    a d1 + b d2 + c d3. Strain δu = (a', b' − κc, c' + κb); the second-order strain and the
    closure constraint give the last three terms (docs/physics.md §9)."""
    a, b, c, da, db, dc = w
    k = 1.0
    return 0.5 * (B1 * da**2 + B2 * (db - k * c) ** 2 + C * (dc + k * b) ** 2
                  - B1 * k**2 * (b**2 + c**2) - B1 * k * (b * dc - c * db)
                  - M3 * (a * db - b * da))


def mode_matrix(j: int, B1: float, B2: float, C: float, M3: float) -> np.ndarray:
    """3×3 Hermitian form of the second variation on the Fourier mode e^{ijs}: with
    S = ∂²(integrand)/∂w² (exact: the integrand is quadratic) and w = P v, P = [I; ij I],
    H_j = Pᴴ S P."""
    S = np.empty((6, 6))
    eye = np.eye(6)
    f = [second_variation_integrand(eye[k], B1, B2, C, M3) for k in range(6)]
    for k in range(6):
        for m in range(6):
            S[k, m] = (second_variation_integrand(eye[k] + eye[m], B1, B2, C, M3)
                       - f[k] - f[m]) if k != m else 2.0 * f[k]
    P = np.vstack([np.eye(3), 1j * j * np.eye(3)])
    H = P.conj().T @ S @ P
    return 0.5 * (H + H.conj().T)


def mode_spectrum(j: int, B1: float, B2: float, C: float, M3: float) -> np.ndarray:
    """Eigenvalues of H_j on the admissible amplitudes: the closure ∫ d3 ds = 0 removes b
    at j = 0 (∫ b ds = 0) and a at j = 1 (∫ a n ds = 0)."""
    keep = {0: [0, 2], 1: [1, 2]}.get(j, [0, 1, 2])
    H = mode_matrix(j, B1, B2, C, M3)[np.ix_(keep, keep)]
    return np.linalg.eigvalsh(H)


def continuum_index(B1, B2, C, T, j_max=30, tol=1e-9) -> int:
    """Morse index of the circle: negative eigenvalues of every mode, twice for j ≥ 1 (cos
    and sin); rest twist T turns, M3 = −C·T (κ = 1)."""
    M3 = -C * T
    return sum((1 if j == 0 else 2) * int(np.sum(mode_spectrum(j, B1, B2, C, M3) < -tol))
               for j in range(j_max + 1))


def continuum_threshold(B1, B2, C, j_max=12) -> float:
    """The smallest rest twist T (turns) at which a mode j ≥ 2 loses positivity, by Brent on
    the lowest eigenvalue of each H_j (the circle must be stable at T = 0: B1 ≤ B2)."""
    roots = []
    for j in range(2, j_max + 1):
        def low(T, j=j):
            return mode_spectrum(j, B1, B2, C, -C * T)[0]
        hi = 1.0
        while low(hi) > 0:
            hi *= 2.0
        roots.append(brentq(low, 0.0, hi, xtol=1e-14))
    return min(roots)


def closed_form_threshold(B1, B2, C, j=2) -> float:
    """det H_j = 0: M3² = B1 (j² − 1)(B2 C j² − (C − B1)(B2 − B1)) / (C j² + B2 − B1) (κ = 1);
    T = |M3|/C turns."""
    m2 = B1 * (j * j - 1) * (B2 * C * j * j - (C - B1) * (B2 - B1)) / (C * j * j + B2 - B1)
    return math.sqrt(m2) / C


# ----------------------------------------------------------------------------- derod
def twisted_ring(n: int, B1: float, B2: float, C: float, T: float) -> Rod:
    """Rod.ring of Lk = 0 with the rest twist T turns (m̄_i = 2πT/N): d1 = e_z, the ring's
    curvature is k1 against B1."""
    rod = Rod.ring(L, n, B1, C, EA, twist=0.0, B2=B2)
    rod.rest_twist = np.full(n, 2.0 * math.pi * T / n)
    return rod


def relaxed_lowest(T: float, n: int, B1: float, B2: float, C: float):
    """The spectrum (2 lowest) of derod's relaxed :func:`twisted_ring`."""
    res = relax(twisted_ring(n, B1, B2, C, T), Boundary())
    if not res.success:
        raise RuntimeError(f"relax of the twisted ring failed: {res.message}")
    return spectrum(res.rod, Boundary(), k=2, vectors=False, warn=False)


def derod_threshold(n: int, B1: float, B2: float, C: float, guess: float) -> float:
    """The rest twist (turns) where the lowest eigenvalue of the relaxed ring crosses zero,
    by Brent in [0.9, 1.1]·guess."""
    return brentq(lambda T: float(relaxed_lowest(T, n, B1, B2, C).eigenvalues[0]),
                  0.9 * guess, 1.1 * guess, xtol=1e-11)


def checks(Check) -> list:
    """The table rows (:class:`classical_checks.Check`): the threshold for two sections."""
    out = []
    for B1, B2, C in ((1.0, 3.0, 1.0), (1.0, 2.0, 0.7)):
        out.append(Check(
            f"anisotropic ring B1 = {B1:g}, B2 = {B2:g}, C = {C:g} (EA = 1e6), critical rest "
            "twist (turns) of the Lk = 0 circle",
            "Fourier modes of the continuum second variation, mode 2",
            lambda B1=B1, B2=B2, C=C: continuum_threshold(B1, B2, C),
            lambda n, B1=B1, B2=B2, C=C: derod_threshold(n, B1, B2, C,
                                                         continuum_threshold(B1, B2, C)),
            (32, 64, 128)))
    return out
