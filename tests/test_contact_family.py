"""∂g/∂λ of a family continuation with self-contact (derod.analysis.branch_parameter): the
contact part goes through its exact coupling to the held unknowns, so a pair just short of
the barrier at λ does not leak the barrier's force into the column through the difference
step (issue 28: on fig1b's bifurcating branch that tilted the tangent one step before
contact and the continuation stopped there)."""

from __future__ import annotations

import numpy as np
from polylines import resample

from derod.analysis.branch_parameter import FamilyParameter
from derod.energy.contact import contact_parameters, enable_contact
from derod.energy.free_dofs import free_dofs
from derod.energy.rod_energy import RodEnergy
from derod.model.boundary import Boundary
from derod.model.rod import Rod

A = 0.02  # contact radius
H0 = 2.5 * A  # height of the end edge above strand A at λ = 0 (gap 0.5 a)


BASE = resample([(-1, 0, 0), (1, 0, 0), (1, -1, H0), (0, -1, H0), (0, 0.005, H0)], 0.01)


def family(value: float, edges: int | None = None) -> tuple[Rod, Boundary]:
    """Strand A along x at z = 0; the rod comes back over it and ends, clamped, with its last
    edge across A; the member at λ has that edge lowered by λ (its clamp moves, nothing else)."""
    x = BASE.copy()
    x[-2:, 2] -= value
    return Rod.from_nodes(x, 1.0, 1.0, d1_first=(0.0, 0.0, 1.0), radius=A), Boundary.clamped()


def _state(lam: float) -> Rod:
    rod, _ = family(lam)
    enable_contact(rod, radius=A)
    return rod


def _column(loaded: FamilyParameter, rod: Rod, lam: float) -> np.ndarray:
    b = loaded.boundary(lam)
    free = free_dofs(b, rod.n_edges, rod.closed)
    r = rod.copy()
    r.refresh_frames()
    ev = RodEnergy(r, b).evaluate(r.q, 2)
    return loaded.dg_dlam(r, ev.hband, free, lam, coupling=ev.coupling)


def _fine_difference(loaded: FamilyParameter, rod: Rod, lam: float, eps: float) -> np.ndarray:
    """(g(λ + ε) − g(λ − ε))/(2ε) of the whole gradient (contact included) at fixed free
    unknowns: the definition, with a step far inside the barrier's scale."""
    free = free_dofs(loaded.boundary(lam), rod.n_edges, rod.closed)
    return (loaded._grad_at(rod, lam + eps, free) - loaded._grad_at(rod, lam - eps, free)) \
        / (2 * eps)


def _strand_a_rows(rod: Rod, lo: int) -> np.ndarray:
    """Free-range indices of the node unknowns of strand A within 0.1 of x = 0 (far along the
    rod from the clamp: the elastic part of ∂g/∂λ is exactly zero there)."""
    from derod.kernels.layout import node_slice

    nodes = np.flatnonzero((np.abs(BASE[:, 0]) < 0.1) & (np.abs(BASE[:, 1]) < 0.01) &
                           (BASE[:, 2] == 0.0))
    return np.concatenate([np.arange(node_slice(i).start, node_slice(i).stop) for i in nodes]) - lo


def test_a_pair_just_short_of_the_barrier_adds_nothing_to_the_column():
    """At λ the end edge sits d/2 above the barrier (d the difference step), so the exact
    ∂g/∂λ on strand A is 0 (no pair acts at λ, and strand A is far along the rod from the
    moving clamp); the difference of the whole gradient puts the barrier's force at λ + d
    there (what dg_dlam did before)."""
    width = contact_parameters(_state(0.0), radius=A).width
    loaded = FamilyParameter(family, BASE.shape[0] - 1, "lowered")
    d = loaded.rel_step  # rel_step · max(|λ|, 1) with |λ| < 1
    lam = (0.5 * A - width) - 0.5 * d  # gap(λ) = 0.5 a − λ = ĝ + d/2
    rod = _state(lam)
    lo = Boundary.clamped().free_range(rod.n_edges, rod.closed)[0]
    rows = _strand_a_rows(rod, lo)
    col = _column(loaded, rod, lam)
    whole = _fine_difference(loaded, rod, lam, d)
    assert np.max(np.abs(whole[rows])) > 1.0  # the leak: the barrier at λ + d
    assert np.max(np.abs(col[rows])) == 0.0
    # elsewhere the two agree (the rest lengths follow the clamp here, so ∂g/∂λ is at the
    # round-off of the difference quotients, ~1e-7)
    others = np.setdiff1d(np.arange(col.size), rows)
    assert np.max(np.abs(col[others] - whole[others])) < 1e-5


def test_inside_the_barrier_the_column_is_the_derivative_of_the_whole_gradient():
    """Gap ĝ/2: the contact part (coupling × the clamp's ∂q/∂λ) and the elastic part together
    match the central differences of the whole gradient, whose error falls as ε² (Taylor
    remainder slope 2 between ε and ε/2 far above round-off)."""
    width = contact_parameters(_state(0.0), radius=A).width
    loaded = FamilyParameter(family, BASE.shape[0] - 1, "lowered")
    lam = 0.5 * A - 0.5 * width
    rod = _state(lam)
    lo = Boundary.clamped().free_range(rod.n_edges, rod.closed)[0]
    rows = _strand_a_rows(rod, lo)
    col = _column(loaded, rod, lam)
    assert np.max(np.abs(col[rows])) > 1.0  # the contact reaction moves with the clamp
    errs = []
    for eps in (2e-5, 1e-5):
        errs.append(np.max(np.abs(_fine_difference(loaded, rod, lam, eps) - col)))
    assert 3.0 < errs[0] / errs[1] < 5.0, errs
