"""Checks of the relaxation methods (newton, minimize, dynamics) on problems with known answers.

Reference values are derived in the comments (discrete equilibria of the twisted straight rod
and of the linear cantilever, continuum limits) — never stored outputs of derod.

Discretization fact used below (derived, not a tolerance): a clamp fixes the end nodes 0, 1
(resp. N-1, N) and the end angle θ^0 (resp. θ^{N-1}), so the whole end edge is rigid and the
continuum clamp sits at the midpoint of the end edge, s = h/2 (resp. L - h/2). Against
formulas written for clamps at s = 0 and s = L the discrete rod is therefore only first-order
accurate; against the continuum rod clamped at the edge midpoints it is second order.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from derod.energy.rod_energy import RodEnergy, end_reactions
from derod.model.boundary import Boundary, End
from derod.model.rod import _ARRAY_FIELDS, Rod
from derod.solvers import Status
from derod.solvers.relax import relax

METHODS = ("newton", "minimize", "dynamics")
PHI = 1.0  # end rotation (rad); M3 L / B ≈ 1 ≪ 8.99 (first buckling), the straight rod is stable


# ----------------------------------------------------------------------------- helpers
def twisted_start(n_edges: int, seed: int, pert: float = 1e-3, C=1.0) -> Rod:
    """Straight rod L = 1 along z, B = 1, interior nodes (not the clamped ones) moved by
    ``pert`` at random."""
    rng = np.random.default_rng(seed)
    rod = Rod.straight(1.0, n_edges, 1.0, C)
    rod.nodes[2:-2] += pert * rng.standard_normal((n_edges - 3, 3))
    return rod


def edge_midpoints(n_edges: int, L: float = 1.0) -> np.ndarray:
    return (np.arange(n_edges) + 0.5) * L / n_edges


def twist_moments(rod: Rod) -> tuple[np.ndarray, float]:
    """(C̄_i m_i / l̄_i at the interior vertices, the discrete prediction Φ / Σ l̄_i/C̄_i).

    Twisting energy Σ C̄_i m_i² / (2 l̄_i) with Σ_i m_i = Φ (θ^0, θ^{N-1} fixed; straight rod,
    no reference twist): the Lagrange condition is C̄_i m_i / l̄_i = λ for all i, so
    λ = Φ / Σ_i (l̄_i / C̄_i)."""
    cbar = 0.5 * (rod.C[1:] + rod.C[:-1])
    lbar = rod.voronoi_lengths
    m = rod.twist_density() * lbar
    return cbar * m / lbar, PHI / float(np.sum(lbar / cbar))


def same_state(a: Rod, b: Rod) -> tuple[float, float]:
    """(max node distance, max material-frame difference). θ alone is not comparable between
    runs: it is measured from reference directors whose transport depends on the path."""
    da, _ = a.material_frame()
    db, _ = b.material_frame()
    return float(np.abs(a.nodes - b.nodes).max()), float(np.abs(da - db).max())


def cantilever(n_edges: int, force: float) -> tuple[Rod, Boundary]:
    rod = Rod.straight(1.0, n_edges, 1.0, 1.0)
    return rod, Boundary(End("clamp"), End("free", force=(force, 0.0, 0.0)))


# ----------------------------------------------------------------------------- 1. Newton
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_newton_converges_quadratically(seed):
    """Clamped straight rod N = 30, end rotation 1 rad, interior perturbed by 1e-3. In the last
    steps before round-off r_{k+1} ≤ r_k^1.8 (log r_{k+1} / log r_k ≥ 1.8 for r_k < 1e-2,
    r_{k+1} > 1e-12) and r_{k+1} ≤ C r_k² with C = 1 (residuals in units of B/L²)."""
    rod = twisted_start(30, seed)
    res = relax(rod, Boundary.clamped(0.0, PHI), "newton")
    assert res.status == Status.SUCCESS and res.success
    assert res.residual <= 1e-9 and res.positive_definite
    r = res.residual_history
    assert r[-1] == res.residual
    steps = [k for k in range(len(r) - 1) if r[k] < 1e-2 and r[k + 1] > 1e-12]
    assert steps, r
    for k in steps:
        assert np.log(r[k + 1]) / np.log(r[k]) >= 1.8, (k, r)
        assert r[k + 1] <= 1.0 * r[k] ** 2, (k, r)
    assert len(r) - 1 - steps[0] <= 2  # at most two more steps to reach tol


# ----------------------------------------------------------------------------- 2. twisted rod
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("variable_C", [False, True])
def test_twisted_straight_rod_uniform_twisting_moment(method, variable_C):
    """End rotation Φ on a clamped straight rod (interior perturbed by 1e-4): it returns to
    straight, and C̄_i m_i / l̄_i = Φ / Σ l̄_i/C̄_i at every vertex. Constant C: that is
    C Φ / L exactly (the rod, built with nodes at i L/N, is re-placed for its clamps, whose
    edge midpoints are then s = 0 and L: docs/physics.md §4)."""
    n = 40
    C = 1.0 + 0.5 * np.sin(edge_midpoints(n)) if variable_C else 1.0
    rng = np.random.default_rng(5)
    rod = twisted_start(n, 5, pert=1e-4, C=C)
    rod.theta[1:-1] += 1e-2 * rng.standard_normal(n - 2)
    res = relax(rod, Boundary.clamped(0.0, PHI), method)
    assert res.success
    out = res.rod
    assert np.abs(out.nodes[:, :2]).max() < 1e-10  # L = 1
    moment, lam = twist_moments(out)
    assert np.abs(moment - lam).max() <= 1e-9 * lam
    assert np.abs(out.strain()).max() < 1e-12
    if not variable_C:
        assert abs(lam - 1.0 * PHI / 1.0) <= 1e-12 * lam


def test_twisted_rod_moment_converges_to_continuum():
    """C(s) = 1 + 0.5 sin s, the rod built with nodes at i L/N and relaxed under clamps: the
    solve re-places it for them (clamp edges centred on s = 0 and L, C resampled at the new
    midpoints; docs/physics.md §4), so the moment and the twist density m_i/l̄_i converge at
    second order (error ratio ≈ 4 on doubling N) to the continuum rod clamped at 0 and L,
    M3 = Φ / ∫_0^L ds/C. (Before the re-placement: second order only against the rod clamped
    at the old edge midpoints, ∫_{h/2}^{L−h/2}, and first order against this one.)"""

    def inv_c(s):
        return 1.0 / (1.0 + 0.5 * np.sin(s))

    errs_dens, errs_full = [], []
    m3_full = PHI / quad(inv_c, 0.0, 1.0, epsabs=1e-14, epsrel=1e-14)[0]
    for n in (20, 40, 80):
        rod = Rod.straight(1.0, n, 1.0, 1.0 + 0.5 * np.sin(edge_midpoints(n)))
        res = relax(rod, Boundary.clamped(0.0, PHI), "newton")
        assert res.success
        assert abs(res.rod.arclength_edges()[0]) < 1e-15  # re-placed: clamp edge at s = 0
        moment, lam = twist_moments(res.rod)
        k3 = m3_full * inv_c(res.rod.arclength_vertices())
        errs_dens.append(np.abs(res.rod.twist_density() - k3).max() / np.abs(k3).max())
        errs_full.append(np.abs(moment - m3_full).max() / m3_full)
    for errs in (errs_full, errs_dens):
        ratios = np.array(errs[:-1]) / np.array(errs[1:])
        assert ((ratios > 3.5) & (ratios < 4.5)).all(), (errs, ratios)


# ----------------------------------------------------------------------------- 7. reactions
def test_clamp_reactions_of_twisted_rod():
    """grad = ∂E/∂q is the generalized force the supports must apply to hold the fixed
    unknowns (the elastic force on an unknown is -grad). E depends on θ^{N-1} only through
    m_{N-1} = θ^{N-1} - θ^{N-2} (+ reference twist), so ∂E/∂θ^{N-1} = C̄ m/l̄ = +M3: with
    Φ > 0 the end clamp applies the couple +M3 about the end tangent +e_z (the continuum end
    couple M(L) = M3 d3), and the start clamp -M3 (∂E/∂θ^0 = -M3). Free forces vanish."""
    n = 30
    rod = Rod.straight(1.0, n, 1.0, 1.0 + 0.5 * np.sin(edge_midpoints(n)))
    bc = Boundary.clamped(0.0, PHI)
    res = relax(rod, bc, "newton")
    assert res.success
    _, lam = twist_moments(res.rod)
    g = RodEnergy(res.rod, bc).evaluate(res.rod.q, 1).grad
    assert lam > 0
    assert abs(g[4 * n - 1] - lam) <= 1e-9 * lam
    assert abs(g[3] + lam) <= 1e-9 * lam
    lo, hi = bc.free_range(n)
    assert np.abs(g[lo:hi]).max() <= 1e-9
    clamped_nodes = np.concatenate([g[0:3], g[4:7], g[4 * n - 4 : 4 * n - 1], g[4 * n :]])
    assert np.abs(clamped_nodes).max() <= 1e-9 * lam  # pure couples: no clamp forces


def test_end_reactions_of_twisted_rod():
    """end_reactions: on the twisted straight rod the clamps exert pure couples, +M3 e_z at
    the end and -M3 e_z at the start (same sign convention as above), no forces."""
    n = 30
    bc = Boundary.clamped(0.0, PHI)
    res = relax(Rod.straight(1.0, n, 1.0, 1.0 + 0.5 * np.sin(edge_midpoints(n))), bc, "newton")
    _, lam = twist_moments(res.rod)
    R = end_reactions(res.rod, bc)
    ez = np.array([0.0, 0.0, 1.0])
    assert np.abs(R["end_moment"] - lam * ez).max() <= 1e-9 * lam
    assert np.abs(R["start_moment"] + lam * ez).max() <= 1e-9 * lam
    assert np.abs(R["start_force"]).max() <= 1e-9 and np.abs(R["end_force"]).max() <= 1e-9


def _transport(u, t, v):
    b = np.cross(u, t)
    c = u @ t
    return c * v + np.cross(b, v) + (b @ v) * b / (1.0 + c)


def _bent_twisted_equilibrium() -> tuple[Rod, Boundary]:
    """A 3D clamped–clamped equilibrium with bending, twist and end forces: a stress-free
    straight rod whose clamped end is displaced and rotated."""
    n = 40
    s = np.linspace(0.0, 1.0, n + 1)
    x = np.column_stack([0.3 * s**2, 0.1 * s**3, s])
    rod = Rod.from_nodes(x, 1.0, 1.0, d1_first=(1.0, 0.0, 0.0), rest="straight")
    bc = Boundary.clamped(0.0, 2.0)
    res = relax(rod, bc, "newton")
    assert res.success
    return res.rod, bc


def test_end_reactions_balance_globally():
    """The reactions of both clamps balance: ΣF = 0 and ΣM about the origin = 0."""
    rod, bc = _bent_twisted_equilibrium()
    R = end_reactions(rod, bc)
    fs, fe = R["start_force"], R["end_force"]
    # moments are about the clamp points (the midpoints of the centred clamp edges)
    c0, c1 = 0.5 * (rod.nodes[0] + rod.nodes[1]), 0.5 * (rod.nodes[-2] + rod.nodes[-1])
    total_m = R["start_moment"] + np.cross(c0, fs) + R["end_moment"] + np.cross(c1, fe)
    scale = np.abs(R["end_moment"]).max()
    assert np.abs(fs).max() > 0.1 and scale > 0.1  # genuinely loaded
    assert np.abs(fs + fe).max() <= 1e-9 * np.abs(fs).max()
    assert np.abs(total_m).max() <= 1e-9 * scale


def test_end_reactions_do_not_depend_on_stored_frames():
    """BUG (derod/energy.py, end_reactions): the reactions are a property of the configuration,
    but end_reactions reads them from ∂E/∂q for the STORED frames and takes the moment of the
    angle force as ∂E/∂θ · t, which is right only if the frames were refreshed at the current
    configuration (rigid rotation ⇔ δθ = ω·t only at u = t). Same configuration, same energy
    and material frame, stored frames moved: the moments change and ΣM ≠ 0."""
    rod, bc = _bent_twisted_equilibrium()
    moved = rod.copy()
    rng = np.random.default_rng(0)
    for j in range(rod.n_edges):
        t = rod.ref_tangents[j]
        w = rng.standard_normal(3)
        w -= (w @ t) * t
        u = t + 0.2 * w / np.linalg.norm(w)
        u /= np.linalg.norm(u)
        moved.ref_tangents[j] = u  # director transported back: P_{u→t}(a') = a, θ unchanged
        moved.ref_directors[j] = _transport(t, u, rod.ref_directors[j])
    assert np.abs(moved.material_frame()[0] - rod.material_frame()[0]).max() <= 1e-12
    e0 = RodEnergy(rod, bc).evaluate(rod.q, 0).energy
    assert abs(RodEnergy(moved, bc).evaluate(moved.q, 0).energy - e0) <= 1e-12 * e0
    a, b = end_reactions(rod, bc), end_reactions(moved, bc)
    scale = np.abs(a["end_moment"]).max()
    for key in ("start_force", "end_force"):
        assert np.abs(a[key] - b[key]).max() <= 1e-9 * np.abs(a[key]).max(), key
    for key in ("start_moment", "end_moment"):
        assert np.abs(a[key] - b[key]).max() <= 1e-9 * scale, (key, a[key], b[key])


# ----------------------------------------------------------------------------- 3. all methods
def _near_equilibrium(eq: Rod) -> Rod:
    """The equilibrium with a smooth interior bump (clamped nodes and angles untouched)."""
    start = eq.copy()
    s = start.arclength_nodes()
    w = np.sin(np.pi * s) ** 2
    w[:2] = 0.0
    w[-2:] = 0.0
    start.nodes[:, 0] += 0.02 * w
    start.nodes[:, 1] += 0.01 * np.sin(2 * np.pi * s) * w
    start.theta[1:-1] += 0.05
    return start


@pytest.mark.parametrize("near", [False, True])
def test_methods_reach_the_same_equilibrium(near):
    """From the same start, minimize and dynamics reach Newton's equilibrium."""
    bc = Boundary.clamped(0.0, PHI)
    start = twisted_start(30, 0)
    ref = relax(start, bc, "newton")
    if near:
        start = _near_equilibrium(ref.rod)
        ref = relax(start, bc, "newton")
    assert ref.success
    for method, tol in (("minimize", 1e-10), ("dynamics", 1e-8)):
        res = relax(start, bc, method)
        assert res.success, res
        dx, dd = same_state(res.rod, ref.rod)
        assert dx <= tol and dd <= tol, (method, dx, dd)
        assert abs(res.energy - ref.energy) <= 1e-12 * ref.energy


def test_dynamics_never_gains_energy_near_stable_equilibrium():
    """Backward Euler with damping near a stable equilibrium: the total E + ½ vᵀMv never
    increases (to round-off), the rod really moves (kinetic energy), and it comes to rest at
    the equilibrium."""
    bc = Boundary.clamped(0.0, PHI)
    eq = relax(twisted_start(30, 0), bc, "newton").rod
    start = _near_equilibrium(eq)
    res = relax(start, bc, "dynamics", dt=0.01, damping=0.2)
    assert res.status == Status.SUCCESS
    hist = res.energy_history
    assert hist.shape == (res.iterations + 1, 2)
    potential, kinetic = hist[:, 0], hist[:, 1]
    total = potential + kinetic
    assert kinetic[0] == 0.0 and (kinetic >= 0).all()
    assert kinetic.max() > 0.01 * (total[0] - total[-1])
    assert (np.diff(total) <= 1e-12 * np.abs(potential[1:])).all()
    dx, dd = same_state(res.rod, eq)
    assert dx <= 1e-8 and dd <= 1e-8


# ----------------------------------------------------------------------------- 4. cantilever
def test_cantilever_large_deflection_all_methods_agree():
    """L = 1, N = 50, B = C = 1, dead tip force (0.5, 0, 0): same tip to 1e-6."""
    rod, bc = cantilever(50, 0.5)
    tips = {}
    for method in METHODS:
        res = relax(rod, bc, method)
        assert res.success, res
        tips[method] = res.rod.nodes[-1]
    assert tips["newton"][0] > 0.1  # a genuinely large deflection (linear theory: 1/6)
    for method in ("minimize", "dynamics"):
        assert np.abs(tips[method] - tips["newton"]).max() <= 1e-6, tips


def test_cantilever_small_force_linear_beam():
    """F = 1e-4 on `Rod.straight(1, N, 1, 1)` relaxed under a clamp: the solve re-places the
    rod for the clamp (edge 0 centred on s = 0, h = L/(N − 1/2), vertex i at s_i = (i − 1/2) h,
    the tip node at s = L; docs/physics.md §4). Discrete linear solution (derived): the moment
    at vertex i is F (L − s_i), the turning angle φ_i = F (L − s_i) h / B, the clamped edge 0
    stays along z, so w_N = h Σ_{j=1}^{N−1} Σ_{i≤j} φ_i; against the continuum F L³/(3B) that
    is second order. (Before the re-placement: the clamp at s = h/2, first order, 3 % at
    N = 50.)"""
    F = 1e-4
    err_full = []
    for n in (50, 100, 200):
        h = 1.0 / (n - 0.5)
        rod, bc = cantilever(n, F)
        res = relax(rod, bc, "newton")
        assert res.success
        w = res.rod.nodes[-1, 0]
        assert abs(res.rod.nodes[-1, 1]) < 1e-14
        s_i = (np.arange(1, n) - 0.5) * h
        w_discrete = h * np.sum(np.cumsum(F * (1.0 - s_i) * h))
        assert abs(w - w_discrete) <= 1e-6 * w_discrete  # nonlinearity ~ (F L²/B)² = 1e-8
        w_beam = F / 3.0
        err_full.append(abs(w_beam - w) / w_beam)
    assert err_full[0] < 1e-3
    assert all(3.5 < a / b < 4.5 for a, b in zip(err_full[:-1], err_full[1:], strict=True))


# ----------------------------------------------------------------------------- 5. failures
@pytest.mark.parametrize("method", METHODS)
def test_max_iter_is_reported(method):
    res = relax(twisted_start(30, 0), Boundary.clamped(0.0, PHI), method, max_iter=1)
    assert res.status == Status.MAX_ITER and not res.success
    assert res.residual > 1e-9 and "not converged" in res.message


@pytest.mark.parametrize("method", METHODS)
def test_nan_nodes_are_reported_not_finite(method):
    rod = twisted_start(30, 0)
    rod.nodes[10, 1] = np.nan  # after construction: bypasses validation
    res = relax(rod, Boundary.clamped(0.0, PHI), method)
    assert res.status == Status.NOT_FINITE and not res.success


def test_unknown_method_is_named():
    with pytest.raises(ValueError, match="bogus"):
        relax(twisted_start(30, 0), Boundary.clamped(0.0, PHI), method="bogus")


@pytest.mark.parametrize("method", METHODS)
def test_keyboard_interrupt_keeps_a_usable_rod(method):
    """A callback raising KeyboardInterrupt at iteration 2: INTERRUPTED, a finite rod, and
    relaxing from it reaches the same equilibrium (the end rotation is not applied twice)."""
    bc = Boundary.clamped(0.0, PHI)
    start = twisted_start(30, 0)
    seen = []

    def callback(it):
        seen.append(it.iteration)
        if it.iteration == 2:
            raise KeyboardInterrupt

    res = relax(start, bc, method, callback=callback)
    assert res.status == Status.INTERRUPTED and not res.success
    assert seen == [0, 1, 2] and res.iterations == 2
    assert np.isfinite(res.rod.nodes).all() and np.isfinite(res.rod.theta).all()
    assert np.isfinite(res.energy)
    again = relax(res.rod, bc, method)
    ref = relax(start, bc, "newton")
    assert again.success
    dx, dd = same_state(again.rod, ref.rod)
    assert dx <= 1e-8 and dd <= 1e-8


@pytest.mark.parametrize("method", METHODS)
def test_a_callback_sees_the_state_and_stops_the_solver(method):
    """The callback gets the method, iteration, residual, energy and the current rod (the
    state that is evaluated: its residual is the one reported); returning True at iteration 2
    stops the run with STOPPED, the outcome "interrupted", and that state, from which the
    run resumes to the equilibrium."""
    from derod.energy.rod_energy import RodEnergy

    bc = Boundary.clamped(0.0, PHI)
    start = twisted_start(30, 0)
    seen = []

    def callback(it):
        assert it.method == method
        ev = RodEnergy(it.rod, bc).evaluate(it.rod.q, 1)
        lo, hi = bc.free_range(it.rod.n_edges)
        assert np.max(np.abs(ev.grad[lo:hi])) == pytest.approx(it.residual, rel=1e-9)
        assert (it.time is not None) == (method == "dynamics")
        seen.append((it.iteration, it.rod.copy(), it.energy))
        return it.iteration == 2

    res = relax(start, bc, method, callback=callback)
    assert res.status == Status.STOPPED and res.outcome == "interrupted" and not res.accepted
    assert [k for k, _, _ in seen] == [0, 1, 2] and res.iterations == 2
    np.testing.assert_array_equal(res.rod.nodes, seen[-1][1].nodes)
    assert res.energy == pytest.approx(seen[-1][2], rel=1e-12)
    assert "callback" in res.message
    again = relax(res.rod, bc, method)
    assert again.success


# ----------------------------------------------------------------------------- 6. no side effects
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("problem", ["twisted", "cantilever"])
def test_input_rod_is_not_modified(method, problem):
    if problem == "twisted":
        rod, bc = twisted_start(20, 1), Boundary.clamped(0.3, PHI)
    else:
        rod, bc = cantilever(20, 0.5)
    before = rod.copy()
    res = relax(rod, bc, method)
    assert res.success
    assert res.rod is not rod
    for name in _ARRAY_FIELDS:
        assert np.array_equal(getattr(rod, name), getattr(before, name)), name
    assert rod.meta == before.meta


@pytest.mark.parametrize("axis", ["bending", "twisting"])
def test_end_couple_gives_uniform_curvature_or_twist(axis):
    """A small couple on the free end of a clamped rod: pure bending with curvature M/B
    (transverse couple), or uniform twist M/C (axial couple). Finite rotations: see
    tests/test_boundary_orders.py (the circle under an end couple)."""
    n, M = 40, 1e-3
    B, C = 2.0, 0.7
    rod = Rod.straight(1.0, n, B, C)
    couple = (0.0, M, 0.0) if axis == "bending" else (0.0, 0.0, M)
    b = Boundary(End("clamp"), End("free", couple=couple))
    res = relax(rod, b, "newton", tol=1e-10)
    assert res.success, res.message
    if axis == "bending":
        kappa = res.rod.curvature()
        np.testing.assert_allclose(kappa, M / B, rtol=1e-3)
        # bent in the x-z plane by a couple about +y
        assert np.abs(res.rod.nodes[:, 1]).max() < 1e-12
    else:
        np.testing.assert_allclose(res.rod.twist_density(), M / C, rtol=1e-6)
        assert np.abs(res.rod.nodes[:, :2]).max() < 1e-12
