"""A sliding clamp: the end frame held along an axis, the end point free along it (and, with
``lateral``, across it) under a dead force. Supports of twisted-DNA experiments: a rod
twisted by Φ and pulled by F.

Checks: the reduced energy's gradient and Hessian through the free unknowns (an index set,
with ties for the lateral slider; Taylor slopes 2 and 3); the straight equilibrium against
the closed forms (end displacement F L/EA, torque C Φ/L, straight); and the buckling of the
twisted rod under tension against the classical thresholds derived here.

Buckling. Linearize the Kirchhoff rod about the straight state along z under tension T and
twisting moment M: with w = x + i y the lateral displacement and N = N_x + i N_y the
(constant) lateral force, moment balance gives i B w''' + M w'' − i T w' + i N = 0. Modes
w' ∝ e^{iks} have B k² − M k + T = 0, k± = (M ± √(M² − 4BT)) / 2B.

* lateral slider (w(0) = w'(0) = 0, w'(L) = 0, no lateral force N = 0): u = w' solves the
  second-order problem with u(0) = u(L) = 0, so e^{ik₊L} = e^{ik₋L}: (k₊ − k₋) L = 2π, i.e.
  M² = 4BT + (2πB/L)² (Greenhill's 2π at T = 0).
* axial slider (w(0) = w'(0) = w(L) = w'(L) = 0): w = a + bs + c e^{ik₊s} + d e^{ik₋s}; the
  determinant of the four conditions, times e^{−i(θ₊+θ₋)/2} (θ± = k± L, Δ = θ₊ − θ₋), is
  the real f(M) = −2 (Δ/L) sin(θ₊/2) sin(θ₋/2) + (L T/B) sin(Δ/2); its first root above
  M = 2√(BT) is the threshold (8.9868 B/L at T → 0, the clamped–clamped Greenhill value).

The prescribed end rotation makes M = C Φ / L on the straight state.
"""

from __future__ import annotations

import classical_checks as cc
import numpy as np
import pytest

from derod import Boundary, End, Rod, relax
from derod.analysis.spectrum import spectrum
from derod.energy.rod_energy import end_reactions
from derod.solvers.problem import Problem

L, B, C, EA = 1.0, 1.0, 0.77, 1e5


def _setup(n, F, phi, lateral):
    b = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, F), rotation=phi,
                                   lateral=lateral))
    return Rod.straight(L, n, B, C, EA, boundary=b), b


def test_thresholds_reduce_to_greenhill_without_tension():
    assert cc.twisted_rod_under_tension_threshold(0.0, True) == pytest.approx(2 * np.pi)
    threshold = cc.twisted_rod_under_tension_threshold
    assert threshold(1e-4, False) == pytest.approx(8.9868, abs=1e-3)


@pytest.mark.parametrize("lateral", (False, True))
def test_sliding_clamp_gradient_and_hessian_taylor_slopes(lateral):
    rod, b = _setup(12, 2.0, 0.7, lateral)
    p = Problem(rod, b)
    if lateral:
        assert p.free_dofs.ties and p.free_dofs.range is None
    rng = np.random.default_rng(5)
    q0 = p.step(p.rod.q, rng.standard_normal(p.free_dofs.size), 0.02)
    ev = p.evaluate(q0, 2)
    E0, g0 = ev.energy, p.free(ev.grad).copy()
    H = p.reduced_hessian(ev).dense()
    v = rng.standard_normal(g0.size)
    hs = 1e-2 * 2.0 ** -np.arange(6)
    r2 = np.array([abs(p.evaluate(p.step(q0, v, h), 0).energy - E0 - h * g0 @ v) for h in hs])
    r3 = np.array([abs(p.evaluate(p.step(q0, v, h), 0).energy - E0 - h * g0 @ v
                       - 0.5 * h * h * v @ H @ v) for h in hs])
    slope = [float(np.polyfit(np.log(hs[-3:]), np.log(r[-3:]), 1)[0]) for r in (r2, r3)]
    assert slope[0] > 1.9 and slope[1] > 2.9


@pytest.mark.parametrize("lateral", (False, True))
def test_twisted_rod_under_tension_stays_straight_and_stretches_by_FL_over_EA(lateral):
    n, F, phi = 30, 3.0, 2.0
    rod, b = _setup(n, F, phi, lateral)
    res = relax(rod, b, "newton")
    assert res.success, res.message
    x = res.rod.nodes
    assert np.max(np.abs(x[:, :2])) < 1e-10
    end_point = 0.5 * (x[-1] + x[-2])
    start_point = 0.5 * (x[0] + x[1])
    # the continuum: F L/EA. Discretely the clamped edge 0 is held (it does not stretch),
    # edges 1 … N−2 carry F and the slider's edge F/2 (the end force acts at its midpoint,
    # half on each node): Δ = (F/EA) h (N − 2 + 1/4), h = L/(N − 1), within h of F L/EA
    h = L / (n - 1)
    stretch = end_point[2] - start_point[2] - L
    assert stretch == pytest.approx(F / EA * h * (n - 1.75), rel=1e-8)
    assert abs(stretch / (F * L / EA) - 1) < h
    assert res.rod.theta[-1] - res.rod.theta[0] == pytest.approx(phi, rel=1e-12)
    r = end_reactions(res.rod, b)
    np.testing.assert_allclose(r["start_force"], (0.0, 0.0, -F), atol=1e-8)
    assert abs(r["start_moment"][2]) == pytest.approx(C * phi / L, rel=1e-8)
    np.testing.assert_allclose(r["start_moment"][:2], 0.0, atol=1e-8)
    # the slider holds only across (or nothing, laterally free): no axial reaction at the end
    assert abs(r["end_force"][2]) < 1e-8


@pytest.mark.parametrize("lateral", (False, True))
def test_twisted_rod_under_tension_buckles_at_the_classical_threshold(lateral):
    n, T = 60, 10.0
    phi_c = cc.twisted_rod_under_tension_threshold(T, lateral) * L / C
    index = {}
    for factor in (0.99, 1.01):
        rod, b = _setup(n, T, factor * phi_c, lateral)
        res = relax(rod, b, "newton")
        assert res.success, res.message
        assert np.max(np.abs(res.rod.nodes[:, :2])) < 1e-9  # the straight branch
        index[factor] = spectrum(res.rod, b, k=4, mass_weighted=False).morse_index
    assert index[0.99] == 0 and index[1.01] >= 1
