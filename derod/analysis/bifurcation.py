"""The buckled branch of a twisted ring, switched to at its bifurcation point by amplitude
control (docs/physics.md §9).

At a symmetric (pitchfork) bifurcation of the circle the new branch leaves along the critical
mode φ. Parametrizing it by the amplitude ε = φᵀ(q − q_c) (q_c the circle at the critical
link) instead of the load turns the branch into a regular curve through the bifurcation point:
at each ε, Newton solves for (q, Lk)

    g(q, Lk) = 0,   φᵀ (q − q_c) = ε

on the bordered system [H, ∂g/∂Lk; φᵀ, 0] by two banded solves (Keller's block elimination).
This finds the branch whether it bends towards larger or smaller links and whether it is
stable or not (an energy descent would not: Michell's branch is unstable, and a descent from
the unstable circle passes through itself). The seven zero modes of the ring (rigid motions,
uniform twist) are removed by a phase condition: one unknown per zero mode is held (the pivots
of a column-pivoted QR of the zero modes), which keeps the system banded. ∂g/∂Lk = 2π ∂g/∂Φ
is exact (:func:`derod.kernels.periodic.closure_gradient_column`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from derod.analysis.spectrum import spectrum
from derod.analysis.writhe import total_twist, writhe
from derod.energy.banded import lu_solve
from derod.energy.rod_energy import RodEnergy
from derod.kernels.periodic import closure_gradient_column
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.contact import self_contact


@dataclass(frozen=True)
class RingPoint:
    """One equilibrium of the buckled branch: amplitude ε, link Lk (turns), twist Tw and
    writhe Wr (turns; Lk = Tw + Wr), energy, Morse index and nullity on it (from
    :func:`~derod.analysis.spectrum.spectrum`; the buckled ring also has a near-zero eigenvalue,
    |λ| ≲ 3e-9 at N = 100, from sliding the material along the curve, which can make both
    uncertain), residual, and whether the rod passes through itself."""

    amplitude: float
    link: float
    twist: float
    writhe: float
    energy: float
    morse_index: int
    nullity: int
    residual: float
    self_intersecting: bool
    rod: Rod = field(repr=False)


def _pin_rows(hband: np.ndarray, pins: np.ndarray) -> np.ndarray:
    """Upper band with the rows and columns ``pins`` replaced by those of the identity."""
    out = np.array(hband)
    ku = out.shape[0] - 1
    n = out.shape[1]
    for i in pins:
        out[:, i] = 0.0
        for c in range(i + 1, min(n, i + ku + 1)):
            out[ku + i - c, c] = 0.0
        out[ku, i] = 1.0
    return out


def _evaluate(rod: Rod, link: float):
    """(g, H band, ∂g/∂Lk) of the closed ``rod`` with closure 2π·link (frames refreshed)."""
    rod.closure = 2.0 * np.pi * link
    rod.refresh_frames()
    q = rod.q
    ev = RodEnergy(rod, Boundary()).evaluate(q, 2)
    b = np.empty(q.size)
    B1, B2 = rod.bending_pair()
    closure_gradient_column(q, rod.ref_tangents, rod.ref_directors, rod.ref_twist,
                            rod.rest_lengths, B1, B2, rod.C, rod.rest_kappa, rod.rest_twist,
                            rod.closure, b)
    return ev.grad.copy(), ev.hband.copy(), 2.0 * np.pi * b, ev.energy


def _corrector(rod: Rod, link: float, phi: np.ndarray, q_c: np.ndarray, eps: float,
               pins: np.ndarray, tol: float, max_iter: int = 30):
    """Newton on (q, Lk) at amplitude ε from the predictor (rod, link); (rod, link, residual)
    or None."""
    r = rod.copy()
    for _ in range(max_iter):
        g, H, b, _ = _evaluate(r, link)
        g[pins] = 0.0
        b[pins] = 0.0
        q = r.q
        amp = float(phi @ (q - q_c)) - eps
        res = float(np.max(np.abs(g)))
        if res <= tol and abs(amp) <= 1e-12 * max(abs(eps), 1.0):
            return r, link, res
        Hp = _pin_rows(H, pins)
        y1 = lu_solve(Hp, -g)
        y2 = lu_solve(Hp, -b)
        if y1 is None or y2 is None:
            return None
        den = float(phi @ y2)
        if den == 0.0 or not np.isfinite(den):
            return None
        dlink = (-amp - float(phi @ y1)) / den
        dq = y1 + dlink * y2
        if not np.isfinite(dq).all():
            return None
        r.set_q(q + dq)
        link += dlink
    return None


def buckled_ring_branch(rod: Rod, link_c: float, amplitudes, tol: float = 1e-9,
                        mode: int = 0) -> list[RingPoint]:
    """Equilibria of the buckled branch of the closed ``rod`` (an isotropic ring on the circle
    branch), leaving the circle at the critical link ``link_c`` (turns) along its critical
    mode ``mode``, at the amplitudes ``amplitudes`` (increasing, > 0; node displacements of
    the mass-normalized mode). Stops early if the corrector fails or the rod passes through
    itself (the point that does is kept and flagged)."""
    if not rod.closed:
        raise ValueError("buckled_ring_branch: the rod must be closed")
    c = rod.copy()
    c.closure = 2.0 * np.pi * link_c
    c.refresh_frames()
    sp = spectrum(c, Boundary(), k=mode + 2, vectors=True, warn=False)
    if sp.zero_modes is None:
        raise ValueError("buckled_ring_branch: no zero modes found at the circle")
    phi = np.array(sp.modes[:, mode])
    phi /= np.linalg.norm(phi)
    _, _, piv = sla.qr(sp.zero_modes.T, mode="economic", pivoting=True)
    pins = np.sort(piv[: sp.zero_modes.shape[1]])
    q_c = c.q
    points: list[RingPoint] = []
    prev: list[tuple[float, np.ndarray, float]] = []  # (ε, q, Lk) of the last two points
    for eps in amplitudes:
        eps = float(eps)
        start = c.copy()
        if len(prev) >= 2:  # secant predictor in ε
            (e0, q0, l0), (e1, q1, l1) = prev[-2], prev[-1]
            w = (eps - e1) / (e1 - e0)
            start.set_q(q1 + w * (q1 - q0))
            lk = l1 + w * (l1 - l0)
        elif prev:
            e1, q1, l1 = prev[-1]
            start.set_q(q1 + (eps - e1) * phi)
            lk = l1
        else:
            start.set_q(q_c + eps * phi)
            lk = link_c
        got = _corrector(start, lk, phi, q_c, eps, pins, tol)
        if got is None:
            break
        r, lk, res = got
        spp = spectrum(r, Boundary(), k=3, vectors=False, warn=False)
        sc = self_contact(r)
        tw, wr = total_twist(r), writhe(r)
        e = float(RodEnergy(r, Boundary()).evaluate(r.q, 0).energy)
        points.append(RingPoint(eps, float(lk), tw, wr, e, spp.morse_index, spp.nullity, res,
                                sc.self_intersecting, r))
        prev.append((eps, r.q, float(lk)))
        if sc.self_intersecting:
            break
    return points
