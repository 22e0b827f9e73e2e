"""The continuation never steps a rod through itself when it has self-contact (issue 28):
the predictor and the corrector updates are capped by the time-of-impact guard."""

from __future__ import annotations

import numpy as np
from polylines import resample

from derod.analysis.branch_corrector import _moved, guarded_fraction
from derod.analysis.branch_parameter import LoadParameter
from derod.analysis.continuation import continue_branch
from derod.analysis.writhe import held_link
from derod.energy.contact import build, contact_summary, enable_contact
from derod.energy.free_dofs import free_dofs
from derod.model.boundary import Boundary
from derod.model.rod import Rod

A = 0.02  # contact radius
H0 = 2.5 * A  # height of the end edge above strand A at the start (gap 0.5 a)


def _crossing_rod(contact: bool) -> Rod:
    """Strand A along x at z = 0; the rod comes back over it and ends, clamped, with its last
    edge across A at height H0 (x = 0, y ∈ ±0.005)."""
    x = resample([(-1, 0, 0), (1, 0, 0), (1, -1, H0), (0, -1, H0), (0, 0.005, H0)], 0.01)
    rod = Rod.from_nodes(x, 1.0, 1.0, d1_first=(0.0, 0.0, 1.0), radius=A)
    if contact:
        enable_contact(rod, radius=A)
    return rod


def _end_edge_below_strand_a(rod: Rod) -> bool:
    """The last edge (across A in the x-y projection) lies below z = 0: it passed through A."""
    return bool(np.all(rod.nodes[-2:, 2] < 0.0))


def _setup(contact: bool):
    rod = _crossing_rod(contact)
    boundary = Boundary.clamped()
    loaded = LoadParameter(rod, boundary, "end_displacement", direction=(0.0, 0.0, -1.0))
    free = free_dofs(boundary, rod.n_edges, rod.closed)
    tau = np.zeros(free.size + 1)
    tau[-1] = 1.0  # the predictor moves the end clamp only: down by ds
    return rod, boundary, loaded, free, tau


def test_the_uncapped_predictor_would_pass_the_end_through_strand_a():
    rod, _, loaded, free, tau = _setup(contact=False)
    ds = 4.0 * A
    assert rod.nodes[-1, 2] > 0
    pred = _moved(rod, free, ds * tau[:-1], ds, loaded)
    assert _end_edge_below_strand_a(pred)
    assert guarded_fraction(None, rod, pred.q) == 1.0


def test_with_contact_the_guard_caps_the_predictor_before_contact():
    rod, _, loaded, free, tau = _setup(contact=True)
    ds = 4.0 * A
    pred = _moved(rod, free, ds * tau[:-1], ds, loaded)
    cap = guarded_fraction(build(rod, None), rod, pred.q)
    # straight down from gap 0.5 a: contact at a drop of 0.5 a, i.e. τ = 0.125 of the step
    assert 0.0 < cap < 0.5 * A / ds


def test_a_continuation_pushing_the_end_into_strand_a_never_passes_through():
    """The clamped end is pushed down onto strand A and on, 3 a past first contact: A gives
    way. At every accepted point the link of the rod closed far along its end tangents
    (Tw + Wr, which a passage changes by ±2) is the start's within 0.05, and min_gap ≥ −0.02.
    (Before ∂g/∂λ carried the contact coupling, this branch stopped at first contact.)"""
    rod, boundary, _, _, _ = _setup(contact=True)
    lk0 = held_link(rod)["link_turns"]
    c = continue_branch(rod, boundary, "end_displacement", 0.0, 3.5 * A, ds=4.0 * A,
                        direction=(0.0, 0.0, -1.0), locate=False, switch=False,
                        max_points=60)
    assert c.points[-1].param > 3.0 * A, c.message
    for p in c.points:
        assert abs(held_link(p.rod)["link_turns"] - lk0) < 0.05
        assert contact_summary(p.rod)["min_gap"] >= -0.02
    assert contact_summary(c.points[-1].rod)["pairs"] > 0
