"""Clamps at s = 0 and s = L, end loads, moving clamps: against classical solutions
(docs/physics.md §4, §7). Every reference value is computed here, independently of derod:
solve_bvp for the (extensible) elastica, closed forms for the Euler loads, the cos·cosh
frequencies, the circle under an end couple and the torsional mode.

Axial stretching: derod's rod is extensible (EA = 4B/r²). Where a prestress enters, the
classical solution used is the extensible, shear-rigid one (x' = (1 + ε) t, ε = n·t/EA, bending
moment B ψ' in the reference arclength), so the measured error is the discretization error.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import quad, solve_bvp
from scipy.optimize import brentq

from derod.analysis.continuation import continue_branch
from derod.analysis.spectrum import spectrum
from derod.energy.rod_energy import RodEnergy, dense_from_band, end_reactions
from derod.errors import DerodError
from derod.model.boundary import Boundary, End, EndError, clamp_frame
from derod.model.rod import Rod
from derod.solvers.relax import relax

L = 1.0
B = 1.0
CANTILEVER = Boundary(End("clamp"), End("free"))
NS = (100, 200, 400)


def _ratios(errs):
    return [abs(a) / abs(b) for a, b in zip(errs[:-1], errs[1:], strict=True)]


def _load_steps(rod, make_boundary, steps):
    for k in range(1, steps + 1):
        res = relax(rod, make_boundary(k / steps), "newton", tol=1e-10, max_iter=100)
        assert res.success or res.residual <= 10 * res.residual_floor, res.message
        rod = res.rod
    return rod


# ------------------------------------------------------------------ elastica cantilever
def elastica_tip(alpha: float, EA: float) -> tuple[float, float]:
    """Tip (x, z) of a cantilever along +z clamped at 0 with a dead tip force P x̂,
    α = P L²/B: B ψ'' + (1 + ε) P cos ψ = 0, ε = P sin ψ / EA, ψ(0) = 0, ψ'(L) = 0."""
    P = alpha * B / L**2

    def f(s, y):
        eps = P * np.sin(y[0]) / EA
        return np.vstack([y[1], -(1 + eps) * P / B * np.cos(y[0])])

    s = np.linspace(0, L, 201)
    sol = solve_bvp(f, lambda a, b: np.array([a[0], b[1]]), s, np.zeros((2, s.size)),
                    tol=1e-11, max_nodes=200000)
    assert sol.success

    def stretch(t):
        return 1 + P * np.sin(sol.sol(t)[0]) / EA

    x = quad(lambda t: stretch(t) * np.sin(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    z = quad(lambda t: stretch(t) * np.cos(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    return x, z


@pytest.mark.parametrize("alpha", [1.0, 10.0])
@pytest.mark.slow
def test_elastica_cantilever_tip_is_second_order(alpha):
    r = 0.005  # EA = 1.6e5 B: the unstrained outer half of the clamp edge is negligible
    xe, ze = elastica_tip(alpha, 4 * B / r**2)
    errs = []
    for n in NS:
        rod = Rod.straight(L, n, B, B, radius=r, boundary=CANTILEVER)
        rod = _load_steps(rod, lambda f: Boundary(End("clamp"),
                                                  End("free", force=(f * alpha, 0, 0))), 8)
        errs.append(np.hypot(rod.nodes[-1, 0] - xe, rod.nodes[-1, 2] - ze))
    assert errs[-1] < 1e-4  # (required: < 1e-3 at N = 400)
    assert all(q >= 3.5 for q in _ratios(errs)), errs


# ------------------------------------------------------------------ frequencies
def test_clamped_free_frequencies_cos_cosh():
    """λ = ω² = (βL)⁴ B/(ρ L⁴), cos βL cosh βL = −1 (each eigenvalue double: two planes)."""
    beta = [brentq(lambda b: np.cos(b) * np.cosh(b) + 1, lo, hi, xtol=1e-14)
            for lo, hi in ((1.5, 2.5), (4.0, 5.0))]
    assert abs(beta[0] - 1.8751040687) < 1e-9 and abs(beta[1] - 4.6940911330) < 1e-9
    exact = [b**4 * B / L**4 for b in beta]  # density ρ = 1
    errs = {1: [], 2: []}
    for n in (50, 100, 200):
        rod = Rod.straight(L, n, B, B, boundary=CANTILEVER)
        ev = spectrum(rod, CANTILEVER, k=4, vectors=False, density=1.0).eigenvalues
        assert abs(ev[0] - ev[1]) < 1e-8 * ev[0] and abs(ev[2] - ev[3]) < 1e-8 * ev[2]
        errs[1].append(ev[0] / exact[0] - 1)
        errs[2].append(ev[2] / exact[1] - 1)
    for k in (1, 2):
        assert abs(errs[k][-1]) < 5e-3, errs[k]
        assert all(q >= 3.5 for q in _ratios(errs[k])), (k, errs[k])


def test_twist_inertia_is_that_of_the_rods_own_radius():
    """First torsional mode of a clamped-free rod: ω² = C (π/2L)² / J, J = ρ r²/2."""
    C, r = 0.01, 0.1
    rod = Rod.straight(L, 200, B, C, radius=r, boundary=CANTILEVER)
    sp = spectrum(rod, CANTILEVER, k=6, density=1.0)
    exact = C * (np.pi / (2 * L)) ** 2 / (0.5 * r**2)
    twist = [lam for j, lam in enumerate(sp.eigenvalues)
             if np.max(np.abs(sp.mode_displacement(rod, j))) < 1e-6]
    assert len(twist) >= 2  # ω² of the modes (2k − 1)² ω₁²
    assert abs(twist[0] / exact - 1) < 5e-3
    assert abs(twist[1] / (9 * exact) - 1) < 5e-3


# ------------------------------------------------------------------ Euler loads
def _extensible_euler(c: float, EA: float) -> float:
    """P with P (1 − P/EA) = c (the column stays straight and shortens by P/EA)."""
    return 0.5 * EA * (1 - np.sqrt(1 - 4 * c / EA))


def test_clamped_free_buckling_load_pi2_over_4():
    r = 0.05
    EA = 4 * B / r**2
    exact = _extensible_euler(np.pi**2 * B / (4 * L**2), EA)
    errs = []
    for n in (50, 100, 200):
        rod = Rod.straight(L, n, B, B, radius=r, boundary=CANTILEVER)

        def lowest(P, rod=rod):
            b = Boundary(End("clamp"), End("free", force=(0, 0, -P)))
            res = relax(rod, b, "newton", tol=1e-11, max_iter=50)
            return spectrum(res.rod, b, k=1, vectors=False, warn=False).eigenvalues[0]

        errs.append(brentq(lowest, 2.0, 3.0, xtol=1e-13) / exact - 1)
    assert abs(errs[-1]) < 5e-3
    assert all(q >= 3.5 for q in _ratios(errs)), errs


def _clamped_clamped_load(n: int, r: float) -> float:
    """Compressive end force at which a clamped–clamped rod loses stability when its end
    clamp is pushed along −z (displacement control, bisection on the lowest eigenvalue)."""
    bc = Boundary.clamped()
    rod = Rod.straight(L, n, B, B, radius=r, boundary=bc)
    state = {}

    def lowest(d):
        b = Boundary(End("clamp"), End("clamp", position=(0, 0, L - d)))
        res = relax(rod, b, "newton", tol=1e-11, max_iter=50)
        state["rod"] = res.rod
        return spectrum(res.rod, b, k=1, vectors=False, warn=False).eigenvalues[0]

    EA = 4 * B / r**2
    d_guess = 4 * np.pi**2 * B / EA * L
    brentq(lowest, 0.8 * d_guess, 1.2 * d_guess, xtol=1e-15)
    b = Boundary(End("clamp"), End("clamp"))
    return -float(end_reactions(state["rod"], b)["end_force"][2])


@pytest.mark.slow
def test_clamped_clamped_buckling_4pi2_under_displacement_control_is_second_order():
    r = 0.01  # EA = 4e4 B: ε ≈ 1e-3 at the critical load
    exact = _extensible_euler(4 * np.pi**2 * B / L**2, 4 * B / r**2)
    errs = [_clamped_clamped_load(n, r) / exact - 1 for n in (50, 100, 200)]
    assert abs(errs[-1]) < 5e-3
    assert all(q >= 3.5 for q in _ratios(errs)), errs


def test_continuation_in_end_displacement_buckles_at_4pi2():
    r, n = 0.01, 200
    EA = 4 * B / r**2
    exact = _extensible_euler(4 * np.pi**2 * B / L**2, EA)
    bc = Boundary.clamped()
    rod = Rod.straight(L, n, B, B, radius=r, boundary=bc)
    stop = 1.4 * exact / EA * L
    c = continue_branch(rod, bc, "end_displacement", 0.0, stop, ds=stop / 25,
                        direction=(0, 0, -1), switch=False)
    assert c.status == "done", c.message
    first = c.critical[0]
    assert first["morse_before"] == 0 and first["morse_after"] == 2
    lo, hi = first["bracket"]
    pts = {p.param: p for p in c.points}
    forces = [-end_reactions(pts[v].rod, bc)["end_force"][2] for v in (lo, hi)]
    w = (first["value"] - lo) / (hi - lo)
    P_c = forces[0] + w * (forces[1] - forces[0])  # the straight branch: P linear in λ
    assert abs(P_c / exact - 1) < 5e-3, (P_c, exact)


# ------------------------------------------------------------------ end couples
@pytest.mark.parametrize("mlb", [1.0, 3.0])
def test_end_couple_bends_a_cantilever_into_a_circle(mlb):
    """Curvature M/B: tip at (B/M)(1 − cos(ML/B), 0, sin(ML/B)), end rotation ML/B; and the
    couple stretches nothing (no axial force anywhere)."""
    M = mlb * B / L
    xe, ze = (1 - np.cos(mlb)) / mlb * L, np.sin(mlb) / mlb * L
    errs = []
    for n in NS:
        rod = Rod.straight(L, n, B, B, boundary=CANTILEVER)
        rod = _load_steps(rod, lambda f: Boundary(End("clamp"),
                                                  End("free", couple=(0, f * M, 0))), 6)
        errs.append(np.hypot(rod.nodes[-1, 0] - xe, rod.nodes[-1, 2] - ze))
        assert np.max(np.abs(rod.strain())) < 1e-9
        t = rod.tangents()[-1]
        phi_end = np.arctan2(t[0], t[2])  # at s = L − h/2: M (L − h/2)/B
        assert abs(phi_end - M * (L - 0.5 * rod.rest_lengths[-1]) / B) < 1e-3 * mlb
        kappa = rod.curvature()
        assert np.ptp(kappa) < 1e-8 * M
    assert errs[-1] < 1e-4
    assert all(q >= 3.5 for q in _ratios(errs)), errs


TAYLOR_H = np.logspace(-2, -5, 7)


def _slope(r):
    return float(np.polyfit(np.log(TAYLOR_H[-3:]), np.log(r[-3:]), 1)[0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_end_couple_energy_gradient_and_hessian_taylor_slopes(seed, make_random_rod):
    rng = np.random.default_rng(seed)
    rod = make_random_rod(rng, 6)
    couples = (tuple(rng.standard_normal(3)), tuple(rng.standard_normal(3)))
    en = RodEnergy(rod, Boundary(End("free", couple=couples[0]),
                                 End("free", couple=couples[1], force=(0.3, 0, 0))))
    # evaluate away from the configuration where the couple axes were set
    q = rod.q + 0.05 * rng.standard_normal(rod.n_dofs)
    v = rng.standard_normal(rod.n_dofs)
    E0 = en.evaluate(q, 0).energy
    g0 = en.evaluate(q, 1).grad.copy()
    Hv = dense_from_band(en.evaluate(q, 2).hband) @ v
    r1 = np.array([abs(en.evaluate(q + h * v, 0).energy - E0 - h * g0 @ v) for h in TAYLOR_H])
    r2 = np.array([np.linalg.norm(en.evaluate(q + h * v, 1).grad - g0 - h * Hv)
                   for h in TAYLOR_H])
    assert _slope(r1) > 1.9 and _slope(r2) > 1.9, (r1, r2)
    # the couple part alone is not trivially zero
    plain = RodEnergy(rod, Boundary())
    assert abs(plain.evaluate(q, 0).energy - E0) > 1e-3


def test_couple_potential_is_minus_m_phi_in_the_plane():
    rod = Rod.straight(L, 10, B, B, boundary=CANTILEVER)
    en = RodEnergy(rod, Boundary(End("clamp"), End("free", couple=(0, 2.0, 0))))
    base = en.evaluate(rod.q, 0)
    q = rod.q
    phi = 2.5  # rotate the last edge about y by φ (about its inner node)
    e = rod.nodes[-1] - rod.nodes[-2]
    c, s = np.cos(phi), np.sin(phi)
    q[-3:] = rod.nodes[-2] + np.array([s * e[2], 0, c * e[2]])
    ev = en.evaluate(q, 0)
    assert abs((ev.work - base.work) - (-2.0 * phi)) < 1e-12


# ------------------------------------------------------------------ moving clamps
def test_rotating_a_clamp_by_2pi_about_its_tangent_and_back_returns_to_the_start():
    n = 40
    bc0 = Boundary(End("clamp"), End("clamp", position=(0.25, 0.0, 0.9)))
    rod = Rod.straight(L, n, B, B, boundary=Boundary.clamped())
    start = relax(rod, bc0, "newton", tol=1e-10)
    assert start.success, start.message
    point, frame = clamp_frame(start.rod, "end")
    axis = tuple(frame[:, 2])
    there = continue_branch(start.rod, bc0, "end_turn", 0.0, 2 * np.pi, ds=0.3,
                            direction=axis, switch=False)
    assert there.status == "done", there.message
    at = Boundary(End("clamp"), End("clamp", position=tuple(point), orientation=frame))
    mid = relax(there.points[-1].rod, at, "newton", tol=1e-10)
    assert mid.success
    # twisted by a full turn: a different equilibrium, same clamp
    assert abs(mid.rod.theta[-1] - start.rod.theta[-1] - 2 * np.pi) < 1e-9
    assert mid.energy > start.energy + 1.0
    back = continue_branch(mid.rod, at, "end_turn", 0.0, -2 * np.pi, ds=0.3, direction=axis,
                           switch=False)
    assert back.status == "done", back.message
    final = relax(back.points[-1].rod, at, "newton", tol=1e-10)
    assert final.success
    d1s, _ = start.rod.material_frame()
    d1f, _ = final.rod.material_frame()
    assert np.max(np.abs(final.rod.nodes - start.rod.nodes)) < 1e-8
    assert np.max(np.abs(d1f - d1s)) < 1e-8
    assert abs(final.rod.theta[-1] - start.rod.theta[-1]) < 1e-9
    assert abs(final.energy - start.energy) < 1e-9


def test_clamp_position_and_orientation_are_imposed():
    bc = Boundary.clamped()
    rod = Rod.straight(L, 30, B, B, boundary=bc)
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # t → +x
    target = Boundary(End("clamp"), End("clamp", position=(0.5, 0.0, 0.6), orientation=R))
    c = continue_branch(rod, bc, "end_turn", 0.0, np.pi / 2, ds=0.1, direction=(0, 1, 0),
                        switch=False)
    assert c.status == "done"
    res = relax(c.points[-1].rod, target, "newton", tol=1e-10, max_iter=100)
    assert res.success, res.message
    point, frame = clamp_frame(res.rod, "end")
    np.testing.assert_allclose(point, (0.5, 0.0, 0.6), atol=1e-12)
    np.testing.assert_allclose(frame, R, atol=1e-10)
    # the clamp reactions balance (moments about the clamp points)
    reac = end_reactions(res.rod, target)
    c0 = clamp_frame(res.rod, "start")[0]
    np.testing.assert_allclose(reac["start_force"] + reac["end_force"], 0, atol=1e-7)
    total = (reac["start_moment"] + np.cross(c0, reac["start_force"]) + reac["end_moment"]
             + np.cross(point, reac["end_force"]))
    np.testing.assert_allclose(total, 0, atol=1e-7)


# ------------------------------------------------------------------ placement and bad input
def test_placement_puts_the_clamp_points_at_0_and_L():
    for bc, n in ((Boundary.clamped(), 10), (CANTILEVER, 7), (Boundary(End("pin"),
                                                                        End("free")), 5)):
        rod = Rod.straight(L, n, B, B, boundary=bc)
        s = rod.arclength_nodes()
        np.testing.assert_allclose(s, rod.nodes[:, 2], atol=1e-15)
        for side, kind, where in (("start", bc.start.kind, 0.0), ("end", bc.end.kind, L)):
            if kind == "clamp":
                assert abs(clamp_frame(rod, side)[0][2] - where) < 1e-15
            else:
                node = 0 if side == "start" else -1
                assert abs(s[node] - where) < 1e-15


@pytest.mark.parametrize("kwargs, field", [
    ({"kind": "clamp", "couple": (0, 1, 0)}, "couple"),
    ({"kind": "clamp", "force": (1, 0, 0)}, "force"),
    ({"kind": "free", "position": (0, 0, 1)}, "position"),
    ({"kind": "pin", "orientation": np.eye(3)}, "orientation"),
    ({"kind": "free", "rotation": 1.0}, "rotation"),
    ({"kind": "clamp", "orientation": np.diag([1.0, 1.0, 2.0])}, "orientation"),
    ({"kind": "clamp", "position": (0, np.nan, 1)}, "position"),
])
def test_conflicting_end_specifications_name_the_field(kwargs, field):
    with pytest.raises(EndError, match=field) as info:
        End(**kwargs)
    assert info.value.field == field and isinstance(info.value, DerodError)


def test_scene_displacement_on_a_free_end_names_the_key():
    from derod.scene.setup import _moved

    rod = Rod.straight(L, 10, B, B, boundary=CANTILEVER)
    scene = SimpleNamespace(boundary=SimpleNamespace(end_displacement=(0.0, 0.0, 0.1)))
    with pytest.raises(DerodError, match=r"^boundary\.end_displacement: "):
        _moved(CANTILEVER, rod, scene)
    ok = SimpleNamespace(boundary=SimpleNamespace(start_displacement=(0.1, 0.0, 0.0),
                                                  start_turn=(0.0, 0.0, 0.3)))
    moved = _moved(CANTILEVER, rod, ok)
    np.testing.assert_allclose(moved.start.position, (0.1, 0.0, 0.0), atol=1e-15)
