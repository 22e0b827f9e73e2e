"""Michell past √3 with self-contact: a twisted ring (B = C = 1, a = 0.01 L, 3 turns) relaxes
from a perturbed circle to a stable self-touching shape, the link conserved; without
contact the same descent passes the rod through itself.

Independent references: the circle's energy ½B(2π/L)²L + ½C(2π Tw/L)²L; the link of the
start (Tw = 3 turns imposed); stability by the dense spectrum of the full Hessian (band +
contact coupling) computed here, the 7 exact zero modes of an isotropic ring (3 translations,
3 rotations, the uniform twist) set apart.
"""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy.contact import contact_term, enable_contact
from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.model.writhe import link
from derod.solvers.minimize import minimize

L, B, C, TWIST, N = 1.0, 1.0, 1.0, 3.0, 100
A = 0.01 * L


def perturbed_ring() -> Rod:
    rod = Rod.ring(L, N, B, C, twist=TWIST, radius=A)
    s = 2 * np.pi * np.arange(N) / N
    R = L / (2 * np.pi)
    rod.nodes = rod.nodes + np.outer(0.02 * R * np.cos(2 * s) + 0.01 * R * np.sin(3 * s),
                                     [0.0, 0.0, 1.0])
    rod.refresh_frames()
    return rod


def circle_energy() -> float:
    return 0.5 * B * (2 * np.pi / L) ** 2 * L + 0.5 * C * (2 * np.pi * TWIST / L) ** 2 * L


@pytest.mark.slow
def test_michell_ring_past_sqrt3_touches_itself_and_is_stable():
    assert TWIST > np.sqrt(3.0) * B / C  # past Michell's threshold: the circle is unstable
    rod = perturbed_ring()
    enable_contact(rod)
    res = minimize(rod, Boundary(), max_iter=500)
    assert res.success, res.message
    r = res.rod
    assert abs(link(r) - TWIST) < 0.05
    assert res.energy < 0.9 * circle_energy()
    energy = RodEnergy(r, Boundary())
    term = contact_term(energy)
    s = term.summary(r, r.q)
    assert s["pairs"] > 0 and s["force"] > 0
    assert s["min_gap"] >= -0.02
    # the full Hessian: 7 zero modes, every other eigenvalue positive (Morse index 0)
    r.refresh_frames()
    ev = energy.evaluate(r.q, 2)
    H = dense_from_band(ev.hband)
    np.add.at(H, (ev.coupling.rows, ev.coupling.cols), ev.coupling.vals)
    w = np.linalg.eigvalsh(H)
    # round-off of the dense eigenvalues: the exact zero modes come out ~1e-9 against
    # max |w| ~ 6e7 (the barrier's stiffness), the lowest physical one ~0.3
    zero = 1e3 * np.finfo(float).eps * np.abs(w).max()
    assert np.sum(np.abs(w) <= zero) == 7
    assert np.sum(w < -zero) == 0
    # the elastic Hessian alone (no contact term) is not stable: the contact holds the shape
    bare = r.copy()
    del bare.meta["contact"]
    elastic = dense_from_band(RodEnergy(bare, Boundary()).evaluate(bare.q, 2).hband)
    assert np.linalg.eigvalsh(elastic)[0] < -zero


def test_without_contact_the_ring_passes_through_itself():
    res = minimize(perturbed_ring(), Boundary(), max_iter=500)
    assert abs(link(res.rod) - TWIST) > 0.5
