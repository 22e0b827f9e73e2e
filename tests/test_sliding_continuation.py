"""Continuation with a sliding clamp: the free unknowns an index set (not one range; ties for
the lateral slider). A rod clamped at s = 0, its end at s = L a sliding clamp along z under
the dead tension T, is turned by continuation in the end rotation Φ.

Closed forms, derived here (as in tests/test_sliding_clamp.py): on the straight branch the
twisting moment is M = C Φ / L. Linearized about the straight rod under tension T and moment
M, with w = x + i y, i B w''' + M w'' − i T w' + i N = 0, modes w' ∝ e^{iks} with
B k² − M k + T = 0, k± = (M ± √(M² − 4BT)) / 2B.
* lateral slider (w'(L) = 0, no lateral force): (k₊ − k₋) L = 2π, M² = 4BT + (2πB/L)².
* axial slider (w(L) = w'(L) = 0): the first root above 2√(BT) of
  f(M) = −2 (Δ/L) sin(θ₊/2) sin(θ₋/2) + (L T/B) sin(Δ/2), θ± = k± L, Δ = θ₊ − θ₋.
The continuation must locate the first critical point at Φ_c = M_c L / C.
"""

from __future__ import annotations

import classical_checks as cc
import numpy as np
import pytest

from derod import Boundary, End, Rod
from derod.analysis.continuation import continue_branch
from derod.energy.free_dofs import free_dofs
from derod.energy.rod_energy import end_reactions

L, B, C, EA, T = 1.0, 1.0, 0.77, 1e5, 10.0


@pytest.mark.parametrize("lateral", (False, True))
def test_continuation_of_a_twisted_rod_with_a_sliding_clamp(lateral):
    n = 60
    b = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, T), lateral=lateral))
    rod = Rod.straight(L, n, B, C, EA, boundary=b)
    free = free_dofs(b, n)
    assert free.range is None and bool(free.ties) == lateral  # not one range q[lo:hi]
    phi_c = cc.twisted_rod_under_tension_threshold(T, lateral) * L / C
    res = continue_branch(rod, b, "end_rotation", 0.0, 1.2 * phi_c, steps=30, first_only=True)
    assert res.critical, res.message
    cr = res.critical[0]
    assert cr["resolved"] and cr["kind"] == "bifurcation"
    # O(h²) discretization: within 0.5 % at 60 edges
    print(f"lateral={lateral}: Phi_c {cr['value']:.6f} closed form {phi_c:.6f}")
    assert cr["value"] == pytest.approx(phi_c, rel=5e-3)
    straight = [p for p in res.points if p.morse_index == 0]
    assert len(straight) >= 5
    for p in straight:
        x = p.rod.nodes
        assert np.max(np.abs(x[:, :2])) < 1e-9
        m = end_reactions(p.rod, b)["start_moment"]
        assert abs(m[2]) == pytest.approx(C * p.param / L, rel=1e-8, abs=1e-10)


@pytest.mark.parametrize("param", ("end_rotation", "end_force"))
@pytest.mark.parametrize("lateral", (False, True))
def test_dg_dlam_of_a_sliding_end_against_a_central_difference(param, lateral):
    """∂g/∂λ on the free unknowns (an index set) against (g(λ + d) − g(λ − d))/2d at a bent,
    twisted state: the end angle's column and the end force at the centred end's midpoint."""
    from derod.analysis.branch_parameter import LoadParameter
    from derod.energy.rod_energy import RodEnergy

    n = 16
    b = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, T), rotation=0.0,
                                   lateral=lateral))
    rod = Rod.straight(L, n, B, C, EA, boundary=b)
    rng = np.random.default_rng(3)
    free = free_dofs(b, n)
    rod.set_q(free.step(rod.q, rng.standard_normal(free.size), 0.01))
    rod.refresh_frames()
    loaded = LoadParameter(rod, b, param, None if param == "end_rotation" else (0, 0, 1.0))
    lam = 0.7

    def g(at: float) -> np.ndarray:
        r = rod.copy()
        loaded.apply(r, at)
        r.refresh_frames()
        return free.take(RodEnergy(r, loaded.boundary(at)).evaluate(r.q, 1).grad)

    r = rod.copy()
    loaded.apply(r, lam)
    r.refresh_frames()
    ev = RodEnergy(r, loaded.boundary(lam)).evaluate(r.q, 2)
    exact = loaded.dg_dlam(r, ev.hband, free, ev.coupling)
    d = 1e-5
    fd = (g(lam + d) - g(lam - d)) / (2 * d)
    assert np.max(np.abs(fd)) > 1e-3
    assert np.max(np.abs(exact - fd)) <= 1e-6 * max(np.max(np.abs(fd)), 1.0)
