"""Clamps at s = 0 and s = L, end loads, moving clamps: against classical solutions
(docs/physics.md §4, §7). Every reference value is computed here or in
tests/classical_checks.py (shared with the table of docs/validation.md), independently of
derod: solve_bvp and shooting for the (extensible) elastica, closed forms for the Euler loads,
the cos·cosh frequencies, the circle under an end couple, the semi-tangential couple's
threshold and the torsional mode.

Axial stretching: derod's rod is extensible (EA = 4B/r²). Where a prestress enters, the
classical solution used is the extensible, shear-rigid one (x' = (1 + ε) t, ε = n·t/EA, bending
moment B ψ' in the reference arclength), so the measured error is the discretization error.
"""

from __future__ import annotations

from types import SimpleNamespace

import classical_checks as cc
import numpy as np
import pytest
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


# ------------------------------------------------------------------ elastica cantilever
@pytest.mark.parametrize("alpha", [1.0, 10.0])
@pytest.mark.slow
def test_elastica_cantilever_tip_is_second_order(alpha):
    """Tip under a dead tip force against solve_bvp of the extensible elastica (both in
    tests/classical_checks.py, shared with docs/validation.md)."""
    errs = [cc.cantilever_tip_error(n, alpha) for n in NS]
    assert errs[-1] < 1e-4  # (required: < 1e-3 at N = 400)
    assert all(q >= 3.5 for q in _ratios(errs)), errs


def test_clamped_free_frequencies_cos_cosh():
    """λ = ω² = (βL)⁴ B/(ρ L⁴), cos βL cosh βL = −1 (each eigenvalue double: two planes)."""
    beta = cc.cos_cosh_roots()
    assert abs(beta[0] - 1.8751040687) < 1e-9 and abs(beta[1] - 4.6940911330) < 1e-9
    exact = [b**4 * B / L**4 for b in beta]  # density ρ = 1
    errs = {1: [], 2: []}
    for n in (50, 100, 200):
        ev = cc.cantilever_eigenvalues(n)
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
    return cc.extensible_euler(c, EA)


def test_clamped_free_buckling_load_pi2_over_4():
    exact = cc.extensible_euler(np.pi**2 * B / (4 * L**2), 4 * B / cc.EULER_RADIUS**2)
    errs = [cc.clamped_free_buckling_load(n) / exact - 1 for n in (50, 100, 200)]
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
    errs = []
    for n in NS:
        rod = cc.circle_rod(n, mlb)
        # the loaded end is centred on s = L (Boundary.centred): the end point is the
        # midpoint of the last edge, whose frame is the end frame
        assert abs(rod.arclength_nodes()[-1] - (L + 0.5 * rod.rest_lengths[-1])) < 1e-12
        errs.append(cc.circle_tip_error(n, mlb))
        assert np.max(np.abs(rod.strain())) < 1e-9
        t = rod.tangents()[-1]
        phi_end = np.arctan2(t[0], t[2])  # at s = L: M L/B, to O(h²) (before: M (L − h/2)/B)
        assert abs(phi_end - M * L / B) < M * L / B * (M * rod.rest_lengths[-1] / B) ** 2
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
    # the straight rod between the moved clamps is a symmetric point: which of the two mirror
    # minima (y -> -y) descent reaches from it is decided by round-off (it changed with the
    # Numba cache's state), so the start leans to one side (the clamp edges kept). The turn
    # breaks the mirror symmetry: from the y < 0 minimum the branch of +2π turns is monotone in
    # the turn, from the y > 0 one it passes folds (111 points) and reaches the same twisted
    # state, so turning back from there returns to the y < 0 minimum, not to its start.
    s = np.linspace(0.0, 1.0, n + 1)[2:-2]
    rod.nodes[2:-2, 1] -= 1e-3 * np.sin(np.pi * s)
    # a stable start (Newton from the straight rod finds a planar saddle of Morse index 2;
    # until the start clamp edge was held exactly, it found a state with that edge tilted)
    start = relax(rod, bc0, "minimize", tol=1e-10, max_iter=2000)
    assert start.success and start.positive_definite, start.message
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


# ------------------------------------------------------------------ moved clamps (issue 25)
@pytest.mark.parametrize("moves", [{"end": (0.0, 0.0, -0.2)}, {"start": (0.0, 0.0, 0.2)},
                                   {"start": (0.05, 0.0, 0.1), "end": (0.0, -0.1, -0.1)}])
@pytest.mark.parametrize("seed, amplitude", [(0, 0.01), (3, 0.05), (7, 0.0)])
def test_the_start_guess_puts_every_held_dof_where_its_clamp_says(moves, seed, amplitude):
    """Both clamps' nodes and edge angles exactly as the clamps say, whatever the start:
    the unmoved clamp where the scene put it, the moved one displaced by its displacement.
    (Before: the ramp moved node 1 of the fixed start clamp by Δ/N, strain −0.196 at N = 50.)"""
    from derod.scene.load import scene_from_dict
    from derod.scene.setup import setup
    from derod.solvers.problem import Problem

    n = 50
    data = {"rod": {"length": 1.0, "edges": n, "bending": 1.0, "twisting": 1.0,
                    "stretching": 1e6, "shape": "straight", "rest": "straight"},
            "boundary": {"start": "clamp", "end": "clamp",
                         **{f"{k}_displacement": list(v) for k, v in moves.items()}},
            "start": {"perturbation": amplitude, "seed": seed}}
    su = setup(scene_from_dict(data))
    p = Problem(su.start, su.boundary)
    d1_rod, _ = su.rod.material_frame()
    d1, _ = p.rod.material_frame()
    for side, nodes, edge in (("start", [0, 1], 0), ("end", [n - 1, n], n - 1)):
        shift = np.asarray(moves.get(side, (0.0, 0.0, 0.0)))
        assert np.max(np.abs(p.rod.nodes[nodes] - (su.rod.nodes[nodes] + shift))) < 1e-14
        assert np.max(np.abs(d1[edge] - d1_rod[edge])) < 1e-14
    # the held edges are unstrained, and so (to the perturbation) is the start
    assert abs(p.rod.strain()[0]) < 1e-13 and abs(p.rod.strain()[-1]) < 1e-13


@pytest.mark.parametrize("side", ["end", "start"])
def test_moved_clamp_post_buckled_elastica_is_second_order(side):
    """`derod relax` on a clamped–clamped scene shortened by 0.2 L through
    boundary.<side>_displacement: the compressive force and the clamp moment against the
    shooting of the planar elastica in tests/classical_checks.py (independent of derod), order
    ≥ 1.8 at N = 50, 100, 200; the clamp edges unstrained, energy.stretch below the axial P²L/2EA.
    (Before: stretch 392, 198, 99.5 and mid-span errors of order 1.)"""
    import classical_checks as cc

    P, M = cc.clamped_clamped_elastica()
    eP, eM = [], []
    for n in (50, 100, 200):
        rep = cc.moved_clamp_run(n, side)
        eP.append(cc.moved_clamp_force(n, side) - P)
        eM.append(cc.moved_clamp_moment(n, side) - M)
        # the stretch energy is that of the elastica's own axial strain −P cos θ/EA, at most
        # P²L/2EA = 9.6e-4 (before: 392 at N = 50, the start clamp edge at strain −0.196)
        assert 0 < rep["energy"]["stretch"] < 0.5 * P**2 * L / cc.EA_STIFF, rep["energy"]
        assert rep["errors"]["max_strain"] < 2 * P / cc.EA_STIFF
    assert abs(eP[-1]) < 1e-2 * P and abs(eM[-1]) < 1e-3 * M, (eP, eM)
    assert cc.order(eP[:2]) >= 1.8 and cc.order(eP) >= 1.8, eP
    assert cc.order(eM[:2]) >= 1.8 and cc.order(eM) >= 1.8, eM


# ------------------------------------------------------------------ one model (issue 27)
def test_api_cantilever_without_boundary_is_second_order_and_equals_the_scene_path():
    """`Rod.straight(1, N, 1, 1)` relaxed under a separate Boundary(clamp, free + tip force):
    the rod records that its nodes sit at i L/N and the solve re-places it for the clamp,
    so the tip converges at second order against the extensible elastica (solve_bvp in
    tests/classical_checks.py) and equals the scene file's answer. (Before: errors 1.5e-2,
    7.5e-3 at N = 100, 200, order 1.)"""
    import classical_checks as cc

    errs = [cc.api_cantilever_error(n) for n in (100, 200, 400)]
    assert errs[-1] < 1e-5, errs
    assert all(q >= 3.5 for q in _ratios(errs)), errs
    rep = cc.relax_scene(
        "[rod]\nlength = 1.0\nedges = 100\nbending = 1.0\ntwisting = 1.0\n"
        "shape = \"straight\"\nrest = \"straight\"\n[boundary]\nstart = \"clamp\"\n"
        f"end = \"free\"\nend_force = [{cc.API_TIP_LOAD}, 0.0, 0.0]\n", 100)
    assert np.max(np.abs(np.asarray(rep["tip"]) - cc.api_cantilever_tip(100))) < 1e-10


def test_a_rod_built_for_other_supports_is_re_placed_or_refused():
    from derod.model.placement import fit_to, placement_of

    bc = Boundary.clamped()
    rod = Rod.straight(L, 20, B, B)
    assert placement_of(rod) == (False, False)
    fitted = fit_to(rod, bc)
    built = Rod.straight(L, 20, B, B, boundary=bc)
    assert placement_of(fitted) == placement_of(built) == (True, True)
    assert np.max(np.abs(fitted.nodes - built.nodes)) < 1e-14
    assert np.max(np.abs(fitted.rest_lengths - built.rest_lengths)) < 1e-15
    assert fitted.s_start == built.s_start
    assert fit_to(built, bc) is built  # placed already: unchanged
    # and back: the free rod again, with a stiffness profile resampled at its midpoints
    graded = Rod.straight(L, 20, lambda s: 1 + s, B, boundary=bc)
    back = fit_to(graded, CANTILEVER.__class__(End("free"), End("free")))
    assert np.max(np.abs(back.B - (1 + back.arclength_edges()))) < 1e-12
    # a rod it cannot re-place (curved rest shape) is refused with the way out
    curved = Rod.straight(L, 20, B, B)
    curved.rest_kappa[:, 1] = 0.1
    with pytest.raises(DerodError, match="boundary="):
        fit_to(curved, bc)
    # a rod without the record (its author placed the nodes) is taken as it is
    own = Rod.from_nodes(rod.nodes, B, B)
    assert fit_to(own, bc) is own


# ------------------------------------------------------------------ dead couples (issue 25)
COUPLE_KINDS = {
    "axial": {"end_couple": [0.0, 0.0, 1.0]},
    "bending": {"end_couple": [0.0, 1.5, 0.0]},
    # the axial part is −(M·t₀)ψ, a potential of the end frame (its holonomy term): with
    # −(M·t₀)θ alone descent failed here and Newton reached one rod at three energies
    "oblique": {"end_couple": [0.6, -0.4, 1.2]},
    "oblique at the start": {"start": "free", "end": "clamp", "start_couple": [0.5, 0.3, -1.0]},
    "wrench": {"end_couple": [0.3, 0.0, 1.0], "end_force": [0.0, 0.8, -0.5]},
}


@pytest.mark.parametrize("couple", list(COUPLE_KINDS.values()), ids=list(COUPLE_KINDS))
def test_the_same_equilibrium_from_five_perturbed_starts_under_every_end_couple(couple):
    """The couple's axis t₀ is recorded on the scene's unperturbed rod, so the load, and the
    equilibrium, are the scene's alone: five seeds of a 2 % perturbation at N = 25 give the
    same rod (before: t₀ from the perturbed start, the equilibrium moved by ~1e-3)."""
    from derod.scene.load import scene_from_dict
    from derod.scene.setup import setup

    bnd = {"start": "clamp", "end": "free", **couple}
    finals = []
    for seed in range(1, 6):
        data = {"rod": {"length": 1.0, "edges": 25, "bending": 1.0, "twisting": 1.0,
                        "shape": "straight", "rest": "straight"},
                "boundary": bnd, "start": {"perturbation": 0.02, "seed": seed}}
        su = setup(scene_from_dict(data))
        assert np.max(np.abs(su.start.nodes - su.rod.nodes)) > 1e-3  # really perturbed
        # energy descent: the stable equilibrium (Newton may find another one, a saddle:
        # seed 2 under the bending couple reaches an out-of-plane one of energy −1.12161)
        res = relax(su.start, su.boundary, "minimize", tol=1e-11, max_iter=1000)
        assert res.success and res.positive_definite, res.message
        finals.append(res.rod.nodes)
        d1, _ = res.rod.material_frame()
        finals.append(d1)
    nodes, frames = finals[0::2], finals[1::2]
    spread = max(np.max(np.abs(x - nodes[0])) for x in nodes[1:])
    spread_d1 = max(np.max(np.abs(d - frames[0])) for d in frames[1:])
    assert spread < 1e-9 and spread_d1 < 1e-9, (spread, spread_d1)


@pytest.mark.slow
def test_axial_couple_critical_length_is_second_order():
    """A cantilever under the axial end couple M = 1 (B = 1, EA = 1e5): `derod stability
    --sweep rod.length=2.9:3.4:3 --extrapolate` locates the critical M L/B at h, h/2, h/4
    with observed order ≥ 1.9 and the Richardson value at π, the semi-tangential couple's
    (derived in tests/classical_checks.py). The loaded end edge is centred on s = L, so its
    frame is the end frame. (Before: 3.173396, 3.157088, 3.149241, order 1.06: the couple
    acted at the midpoint of the last edge, π(1 + h/2L).)"""
    import classical_checks as cc

    ext = cc.axial_couple_critical(52)
    exact = cc.semi_tangential_critical()
    assert abs(exact - np.pi) < 1e-12
    assert ext["order"] >= 1.9, ext
    assert abs(ext["values"][-1] - exact) < 1e-4, ext
    assert abs(ext["value"] - exact) < 1e-5, ext
    errs = [v - exact for v in ext["values"]]
    assert cc.order(errs[:2]) >= 1.8 and cc.order(errs) >= 1.8, errs
