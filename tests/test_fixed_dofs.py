"""Held unknowns away from the ends (derod/model/constraints.py): one component of an interior
node (a roller support), a prescribed interior displacement, and an interior edge angle.
Each against linear beam or torsion theory derived here. The free unknowns are then an index
set, not a range."""

from __future__ import annotations

import pytest

from derod import Boundary, End, Rod, relax
from derod.energy.free_dofs import free_dofs
from derod.energy.rod_energy import end_reactions
from derod.errors import DerodError
from derod.model.constraints import Fixed

L, B = 1.0, 1.0


def _cantilever(n, fixed, force=(0.0, 0.0, 0.0)):
    b = Boundary(End("clamp"), End("free", force=force), fixed=fixed)
    return Rod.straight(L, n, B, B, 1e6, boundary=b), b


def test_roller_under_an_overhang():
    """Clamped at 0, a roller (x held) at node i (s = a), tip force P along x at L. Beam
    theory: the overhang's moment P (L − a) turns the propped span's end by
    θ_a = P (L − a) a / (4B) (a clamped–pinned span under an end moment), so the tip moves by
    δ = θ_a (L − a) + P (L − a)³ / (3B)."""
    n, P = 80, 1e-4
    i = n // 2
    rod, b = _cantilever(n, (Fixed(node=i, components=("x",)),), force=(P, 0.0, 0.0))
    free = free_dofs(b, n)
    assert free.range is None and free.size == rod.n_dofs - 7 - 1
    with pytest.raises(DerodError, match="not one range"):
        b.free_range(n)
    res = relax(rod, b, "newton")
    assert res.success, res.message
    a = float(rod.arclength_nodes()[i])
    delta = P * (L - a) ** 2 * a / (4 * B) + P * (L - a) ** 3 / (3 * B)
    assert res.rod.nodes[i, 0] == 0.0
    assert res.rod.nodes[-1, 0] / delta == pytest.approx(1.0, abs=2e-3)


def test_prescribed_interior_displacement():
    """Node i of a cantilever moved to x = d (a prescribed motion): the rod beyond it is
    unloaded and straight, with the slope of a cantilever under a point load at a:
    tip x = d (1 + 3 (L − a) / (2a))."""
    n, d = 80, 1e-4
    i = n // 2
    rod, b = _cantilever(n, (Fixed(node=i, components=(0,), at=(d,)),))
    res = relax(rod, b, "newton")
    assert res.success, res.message
    a = float(rod.arclength_nodes()[i])
    assert res.rod.nodes[i, 0] == d
    assert res.rod.nodes[-1, 0] / (d * (1 + 3 * (L - a) / (2 * a))) == pytest.approx(1, abs=2e-3)


def test_held_interior_angle_splits_the_twist():
    """Clamped–clamped, end rotation Φ, the angle of edge j held at 0: the part before edge j
    is untwisted, the rest carries Φ over the distance from edge j's midpoint to L: torques
    0 at the start and C Φ / (L − s_j) at the end."""
    n, phi, C = 40, 0.8, 0.7
    j = n // 3
    b = Boundary(End("clamp"), End("clamp", rotation=phi), fixed=(Fixed(edge=j),))
    rod = Rod.straight(L, n, B, C, 1e4, boundary=b)
    res = relax(rod, b, "newton")
    assert res.success, res.message
    s = rod.arclength_nodes()
    s_j = 0.5 * (s[j] + s[j + 1])
    r = end_reactions(res.rod, b)
    assert abs(r["start_moment"][2]) < 1e-10
    assert abs(r["end_moment"][2]) == pytest.approx(C * phi / (L - s_j), rel=1e-9)
    assert res.rod.theta[j] == 0.0


def test_bad_fixed_input_names_the_field():
    with pytest.raises(DerodError, match="components"):
        Fixed(node=1, components=(3,))
    with pytest.raises(DerodError, match="exactly one"):
        Fixed(node=1, edge=2)
    with pytest.raises(DerodError, match="at"):
        Fixed(node=1, components=(0, 1), at=(1.0,))
    with pytest.raises(DerodError, match="out of range"):
        Fixed(node=99).dofs(10)
    with pytest.raises(DerodError, match="Fixed"):
        Boundary(fixed=("node 3",))
