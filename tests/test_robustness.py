"""Relaxation wherever a user goes (issue 12): every scene from perturbed starts, the
round-off criterion, stagnation, dynamics defaults, the self-contact check."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from derod.model.rod import Rod
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.contact import segment_distances, self_contact
from derod.solvers.newton import stalled
from derod.solvers.problem import ROUNDOFF_FACTOR, roundoff_floor
from derod.solvers.relax import relax
from derod.solvers.result import Status

SCENES = ("fig1a", "fig1b", "fig1c", "cantilever", "intrinsic", "twisted_straight",
          "self_weight")


def scene_setup(name: str, edges: int, seed: int = 1, perturbation: float | None = None):
    over = {"rod.edges": edges, "start.seed": seed}
    if perturbation is not None:
        over["start.perturbation"] = perturbation
    sc = load_scene(name, overrides=over)
    return sc, setup(sc)


# ----------------------------------------------------------------------------- reduced matrix
@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("edges", [50, 100])
def test_perturbed_starts_reach_the_start_equilibrium(name, edges):
    """5 % starts, seeds 1 and 2: converged, onto the equilibrium relaxed from the unperturbed
    start (the same discrete state: nodes within 1e-6 of the length scale, far inside the
    O(h²) discretization band)."""
    _, base = scene_setup(name, edges, perturbation=0.0)
    ref = relax(base.rod, base.boundary)
    assert ref.success, ref.message
    for seed in (1, 2):
        _, su = scene_setup(name, edges, seed, 0.05)
        res = relax(su.start, su.boundary)
        assert res.success, (seed, res.message)
        assert res.residual <= res.tol
        err = np.max(np.linalg.norm(res.rod.nodes - ref.rod.nodes, axis=1)) / su.length_scale
        assert err <= 1e-6, (seed, err)
        assert res.self_intersecting is False


def test_newton_last_steps_are_quadratic():
    """fig1a at 400 edges from a 5 % start (a saddle): in the asymptotic regime the residuals
    fall as r_{k+1} ≤ C r_k² (log r_{k+1} / log r_k ≥ 1.8 once r_k < 1e-4, above round-off).
    The helix's soft modes (eigenvalues ~3e-5) make C large: plain Newton steps from 1e-2 to
    1e-4 gain only a factor of 10-20 each, so the quadratic regime starts near 1e-4."""
    _, su = scene_setup("fig1a", 400, 1, 0.05)
    res = relax(su.start, su.boundary)
    assert res.success
    r = res.residual_history
    floor = 10 * res.residual_floor
    pairs = [(a, b) for a, b in zip(r[:-1], r[1:], strict=True) if floor < a < 1e-4]
    assert pairs, r
    for a, b in pairs:  # quadratic, or straight down to the round-off floor
        assert b <= max(a**1.8, floor), r
    assert r[-1] <= floor
    assert res.iterations <= 10


@pytest.mark.parametrize("name", ["cantilever", "fig1b", "twisted_straight"])
def test_the_perturbed_start_is_a_shape_perturbation(name):
    """Nodes move normal to the rod by at most A·scale and the edge lengths of the start are
    kept (to 1e-10), whether one end or both are held; a straight rod held at both ends
    cannot keep them (a curve between fixed points at distance L longer than L), so it keeps
    the normal move, which only lengthens edges. Held nodes do not move."""
    amp = 0.05
    _, su = scene_setup(name, 200, seed=3, perturbation=amp)
    base, start = su.rod, su.start
    moved = np.linalg.norm(start.nodes - base.nodes, axis=1)
    assert moved.max() <= amp * su.length_scale * (1 + 1e-9)
    assert moved.max() >= 0.1 * amp * su.length_scale  # it did perturb
    lengths = np.linalg.norm(np.diff(start.nodes, axis=0), axis=1)
    lengths0 = np.linalg.norm(np.diff(base.nodes, axis=0), axis=1)
    held = 2 if su.boundary.start.kind == "clamp" else 0
    assert np.all(moved[:held] == 0.0)
    if name == "twisted_straight":
        assert np.all(lengths >= lengths0 * (1 - 1e-12))
        assert np.all(moved[-2:] == 0.0)
    else:
        np.testing.assert_allclose(lengths, lengths0, rtol=1e-10)


@pytest.mark.slow
def test_descent_from_a_bent_fine_cantilever_does_not_crawl():
    """minimize from a 5 % start at 4000 edges, where the Hessian has a tiny negative
    eigenvalue (~-3e-4 against diag H ~1e11): a shift of 2|λ_min| keeps the soft modes;
    the former shift of 1e-8 · mean diag H made it gain 5 % per iteration (residual 0.08
    after 100 iterations). Measured: 20 iterations."""
    _, su = scene_setup("cantilever", 4000, seed=1, perturbation=0.05)
    res = relax(su.start, su.boundary, "minimize", max_iter=60)
    assert res.success, res.message
    assert res.iterations <= 40


# ----------------------------------------------------------------------------- round-off
@pytest.mark.slow
def test_roundoff_criterion_cantilever_4000_edges():
    """At 4000 edges the round-off floor is far above the relative default rtol · force
    scale: the default run converges at the floor (limited_by round-off, exit status 0 in the
    CLI); an explicit absolute tol below the floor is not met and says so, early."""
    _, su = scene_setup("cantilever", 4000, perturbation=0.0)
    res = relax(su.rod, su.boundary)
    assert res.status == Status.SUCCESS and res.success
    assert res.limited_by == "round-off"
    assert res.tol == pytest.approx(ROUNDOFF_FACTOR * roundoff_floor(su.rod))  # at the start
    assert res.residual <= res.tol
    assert "round-off" in res.message
    low = relax(su.rod, su.boundary, tol=1e-3 * res.residual_floor, max_iter=1000)
    assert low.status == Status.STAGNATED and not low.success
    assert low.limited_by is None
    assert "round-off floor" in low.message and "raise it" in low.message
    assert low.iterations <= 20  # stopped by the stagnation test, not by max_iter


def test_a_rod_too_fine_for_double_precision_says_so_and_asks_for_fewer_edges():
    """The round-off floor grows as B/h³: the unit cantilever at 10⁵ edges has a floor of about
    0.2 against a force scale of 1.5, Newton steps there follow the round-off of the node
    coordinates, and the failure says to use fewer edges (not more, as for a bad start)."""
    _, su = scene_setup("cantilever", 100_000, perturbation=0.0)
    res = relax(su.rod, su.boundary, "newton", homotopy=False, descent=False, max_iter=4)
    assert not res.accepted
    assert ROUNDOFF_FACTOR * res.residual_floor > 0.5  # B/h³ · ulp: 2.2e-16 · 1e15
    assert "fewer edges" in res.message and "more edges" not in res.message, res.message
    _, su = scene_setup("cantilever", 50, perturbation=0.0)
    coarse = relax(su.rod, su.boundary, "newton", homotopy=False, descent=False, max_iter=1)
    assert not coarse.accepted and "fewer edges" not in coarse.message, coarse.message


def test_fine_tolerance_where_roundoff_allows():
    """On a coarse rod the relative default asks for more than the floor: no limited_by."""
    _, su = scene_setup("cantilever", 20, perturbation=0.0)
    res = relax(su.rod, su.boundary)
    assert res.success and res.limited_by is None
    assert res.tol > ROUNDOFF_FACTOR * res.residual_floor
    assert res.residual <= res.tol


# ----------------------------------------------------------------------------- stagnation
def test_stagnation_rule():
    flat = [1.0] * 12
    assert stalled(flat, flat, 8)
    assert not stalled(flat, flat, 0)
    assert not stalled([2.0 ** -k for k in range(12)], flat, 8)  # the residual halves
    assert not stalled(flat, [2.0 ** -k for k in range(12)], 8)  # the step halves
    assert not stalled(flat[:5], flat[:5], 8)  # too early to tell


def test_stagnated_run_stops_early_with_its_history():
    """An explicit tol no run can meet: STAGNATED within a few iterations, with the residual
    history and a hint, never max_iter."""
    _, su = scene_setup("fig1b", 60, 1, 0.05)
    res = relax(su.start, su.boundary, tol=1e-30, max_iter=10**6)
    assert res.status == Status.STAGNATED and not res.success
    assert res.iterations < 40
    assert len(res.residual_history) >= res.iterations
    assert "raise it" in res.message


# ----------------------------------------------------------------------------- dynamics
@pytest.mark.parametrize("name", ["cantilever", "twisted_straight"])
def test_dynamics_defaults_converge(name):
    """The scene's solver defaults (dt, damping, max_iter) reach the stable equilibrium
    that Newton finds, and the run says it did not leave it."""
    sc, su = scene_setup(name, 100)
    sv = sc.solver
    res = relax(su.start, su.boundary, "dynamics", dt=sv.dt, damping=sv.damping,
                density=sv.density, max_iter=sv.max_iter)  # None: the method's default
    assert res.success, res.message
    ref = relax(su.start, su.boundary, "newton")
    dist = np.max(np.abs(res.rod.nodes - ref.rod.nodes)) / su.length_scale
    assert dist <= 1e-6
    assert res.left_start_equilibrium is False
    assert res.start_equilibrium["morse_index"] == 0
    assert "run `dynamics` first" not in res.message


def test_dynamics_from_an_unstable_equilibrium_says_it_left_it():
    """fig1b at 60 edges: the clamped helix is a saddle; damped dynamics comes to rest
    elsewhere, at lower energy, and the result names the start's Morse index."""
    sc, su = scene_setup("fig1b", 60)
    res = relax(su.start, su.boundary, "dynamics", max_iter=2000)
    assert res.success, res.message
    eq = res.start_equilibrium
    assert eq["morse_index"] > 0
    assert res.left_start_equilibrium is True
    assert res.energy < eq["energy"]
    assert "left the equilibrium" in res.message and "Morse index" in res.message


# ----------------------------------------------------------------------------- self-contact
def helix_rod(radius: float, pitch: float, turns: float, per_turn: int) -> Rod:
    n = int(turns * per_turn)
    phi = np.linspace(0.0, 2 * np.pi * turns, n + 1)
    nodes = np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                             pitch * phi / (2 * np.pi)])
    return Rod.from_nodes(nodes, 1.0, 1.0)


def helix_turn_distance(radius: float, pitch: float) -> float:
    """Smallest distance between a point of a circular helix and the next turn (exact, by a
    1-D minimization over the angle offset δ of the second point)."""
    c = pitch / (2 * np.pi)

    def d2(delta):
        return 4 * radius**2 * np.sin(delta / 2) ** 2 + (c * (2 * np.pi + delta)) ** 2

    out = minimize_scalar(d2, bounds=(-np.pi, np.pi), method="bounded",
                          options={"xatol": 1e-12})
    return float(np.sqrt(out.fun))


def test_segment_distances_known_cases():
    p = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 0]])
    q = np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0]])
    p2 = np.array([[0.5, -1, 2], [2, 0, 0], [0.0, 1, 0]])
    q2 = np.array([[0.5, 1, 2], [3, 0, 0], [1.0, 1, 0]])
    np.testing.assert_allclose(segment_distances(p, q, p2, q2), [2.0, 1.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("per_turn", [60, 600])
def test_helix_contact_distance(per_turn):
    """Circular helix, radius 1, pitch 0.3: the smallest distance between turns matches the
    exact value to the chord sagitta; with the default section radius (0.05) the turns are
    clear, with r = 1 (chords grouped, 600 edges per turn) they interpenetrate."""
    rod = helix_rod(1.0, 0.3, 3.0, per_turn)
    exact = helix_turn_distance(1.0, 0.3)
    sagitta = 1.0 - np.cos(np.pi / per_turn)
    c = self_contact(rod)
    assert c.contact_radius == pytest.approx(0.1)
    assert abs(c.min_distance - exact) <= 2 * sagitta + 1e-12, (c.min_distance, exact)
    assert not c.self_intersecting
    big = self_contact(rod, radius=1.0)
    assert big.self_intersecting
    assert abs(big.min_distance - exact) <= 2 * sagitta + 1e-12


def test_a_rod_made_to_cross_itself_is_reported():
    """A figure-eight (lemniscate of Gerono) crosses itself at the origin; relaxing it
    (free ends, no load: it stays put) reports self_intersecting and a distance ≈ 0."""
    u = np.linspace(0.1 * np.pi, 1.9 * np.pi, 241)  # through (0, 0) at u = π/2 and 3π/2
    nodes = np.column_stack([np.cos(u), np.sin(u) * np.cos(u), np.zeros_like(u)])
    rod = Rod.from_nodes(nodes, 1.0, 1.0)
    c = self_contact(rod)
    assert c.self_intersecting and c.min_distance < 1e-2
    i, j = c.pair
    assert abs(i - j) > 50  # the two branches, not neighbours
    from derod.model.boundary import Boundary, End

    res = relax(rod, Boundary(End("free"), End("free")), max_iter=5)
    assert res.self_intersecting is True and res.min_distance < 1e-2
    assert "passes through itself" in res.message


# ----------------------------------------------------------------------------- loaded saddles
def _bench():
    """benchmarks/bench_robustness.py as a module (its loaded saddles)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_robustness.py"
    spec = importlib.util.spec_from_file_location("bench_robustness", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def _kirchhoff_helix(s: np.ndarray, kappa: float, tau: float):
    """The circular helix of curvature κ and torsion τ through (r, 0, 0) at s = 0, axis +z:
    centerline, unit tangent and binormal at arclengths s."""
    om = np.sqrt(kappa**2 + tau**2)
    r, pitch = kappa / om**2, tau / om**2
    x = np.column_stack([r * np.cos(om * s), r * np.sin(om * s), pitch * om * s])
    t = np.column_stack([-r * om * np.sin(om * s), r * om * np.cos(om * s),
                         np.full_like(s, pitch * om)])
    n = np.column_stack([-np.cos(om * s), -np.sin(om * s), np.zeros_like(s)])
    return x, t, np.cross(t, n)


def test_the_helix_under_its_end_wrench_is_found_as_the_saddle():
    """The clamped helix κ = 1, τ = 0.5 (B = 1, C = 1.25, L = 2, twist density τ) under the
    Kirchhoff wrench of its closed form at s = L: the Kirchhoff equations n' = 0,
    m' + t × n = 0 with m = Bκ b + Cτ t (m' = κ(Cτ − Bτ) n̂) need n = ω(Cτ − Bτ) â, â the
    axis (τ t + κ b)/ω. From 5 % starts (of the radius κ/ω²), seeds 1 and 2, Newton converges
    in ≤ 12 iterations to that helix, second order in h at N = 25, 50, 100, with Morse index 1
    (the equilibrium the start perturbs, not a stable neighbour)."""
    from derod.analysis.spectrum import spectrum

    bench = _bench()
    kappa, tau, B, C, L = 1.0, 0.5, 1.0, 1.25, 2.0
    om = np.hypot(kappa, tau)
    _, tL, bL = _kirchhoff_helix(np.array([L]), kappa, tau)
    force = om * (C * tau - B * tau) * (tau * tL[0] + kappa * bL[0]) / om
    couple = B * kappa * bL[0] + C * tau * tL[0]
    errors = []
    for edges in (25, 50, 100):
        rod, bnd, _ = bench.helix_wrench(edges)
        assert np.allclose(bnd.end.force, force, atol=1e-14)
        assert np.allclose(bnd.end.couple, couple, atol=1e-14)
        exact = _kirchhoff_helix(bnd.node_arclengths(L, edges), kappa, tau)[0]
        worst = 0.0
        for seed in (1, 2):
            su = bench._setup("helix_wrench", edges, seed, 0.05)
            assert np.abs(su.start.nodes - rod.nodes).max() > 0.01  # really perturbed
            res = relax(su.start, su.boundary)
            assert res.success and res.strategy == "newton", res.message
            assert res.iterations <= 12, res.iterations
            worst = max(worst, float(np.abs(res.rod.nodes - exact).max()))
            sp = spectrum(res.rod, su.boundary, k=4, vectors=False, warn=False)
            assert sp.morse_index == 1, sp.eigenvalues
        errors.append(worst)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-3 and orders.min() >= 1.8, (errors, orders)


def test_the_helix_at_4000_edges_converges_from_its_closed_form():
    """At 4000 edges the rotation of the clamped helix about its clamp edge with a counter-twist
    (no symmetry under the wrench: ‖H z‖ = 26) passed the zero-mode test ‖H z‖ ≤ 1e-9 max|H|
    (max|H| ∝ B/h³), was cut from every Newton step, and Newton stalled at half the residual
    of the sampled closed form (100 iterations). With the gradient bound of
    derod.solvers.zero_modes it is kept: plain Newton converges in a few iterations."""
    bench = _bench()
    rod, bnd, exact = bench.helix_wrench(4000)
    res = relax(rod, bnd, homotopy=False, descent=False)
    assert res.success and res.iterations <= 4, (res.message, res.iterations)
    assert np.abs(res.rod.nodes - exact).max() < 1e-4


def _straight_twisted(res, twist: float) -> None:
    """The rod of ``res`` is straight along +z with the uniform twist density ``twist``."""
    x = res.rod.nodes
    assert np.abs(x[:, :2]).max() < 1e-8 and np.all(np.diff(x[:, 2]) > 0)
    assert np.allclose(res.rod.twist_density(), twist, rtol=1e-6)


@pytest.mark.parametrize("edges", [50, 200])
def test_the_twisted_rod_past_its_threshold_is_found_as_the_saddle(edges):
    """The straight rod of twisted_straight (C = B = 1, L = 10) twisted to M3 L/B = 10, past
    the Greenhill threshold 8.9868 of a rod clamped at both ends under no axial force (its
    end a sliding clamp along z): from 5 % starts, seeds 1 and 2, Newton converges to the
    straight rod with its uniform twist M3/C (the exact equilibrium, written here), Morse index
    2 (the two bending planes), in ≤ 12
    iterations."""
    from derod.analysis.spectrum import spectrum

    bench = _bench()
    for seed in (1, 2):
        su = bench._setup("twisted_past_threshold", edges, seed, 0.05)
        assert su.boundary.end.kind == "slide"
        assert np.abs(su.start.nodes - su.rod.nodes).max() > 0.1  # really perturbed
        res = relax(su.start, su.boundary)
        assert res.success and res.iterations <= 12, (res.message, res.iterations)
        _straight_twisted(res, 1.0 / 1.0)  # M3 / C
        assert spectrum(res.rod, su.boundary, k=4, vectors=False, warn=False).morse_index == 2


def test_the_twisted_rod_held_at_both_ends_is_found_as_the_saddle_from_small_starts():
    """The same rod with both ends clamped at a fixed distance: from 0.1 % starts Newton
    converges to the straight rod, Morse index 2. Its buckled neighbours lie 0.3 % of L away
    (an inextensible rod held at distance L can only be straight: they exist by EA), so larger
    starts reach them (benchmarks/bench_robustness.py, ``fixed_end_twist``)."""
    from derod.analysis.spectrum import spectrum

    bench = _bench()
    for seed in (1, 2):
        su = setup(bench.loaded_scene("twisted_fixed_ends", 100, seed, 0.001))
        res = relax(su.start, su.boundary)
        assert res.success, res.message
        _straight_twisted(res, 1.0 / 1.0)
        assert spectrum(res.rod, su.boundary, k=4, vectors=False, warn=False).morse_index == 2


@pytest.mark.parametrize("edges", [50, 400])
def test_a_compressed_column_past_euler_is_found_as_the_saddle(edges):
    """The column of bench_robustness (clamped–free, end force 1.5 π²B/(4L²) along −t, where
    the only buckled equilibria are far: a large-deflection elastica): from 5 % starts, seeds
    1 and 2, Newton converges to the straight rod (the exact equilibrium, written here), Morse
    index 2 (the two bending planes, each with the Euler load π²B/(4L²) < P), in ≤ 12
    iterations."""
    import importlib.util
    from pathlib import Path

    from derod.analysis.spectrum import spectrum

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_robustness.py"
    spec = importlib.util.spec_from_file_location("bench_robustness", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    for seed in (1, 2):
        su = setup(bench.loaded_scene("column_past_euler", edges, seed, 0.05))
        res = relax(su.start, su.boundary)
        assert res.success and res.strategy == "newton", res.message
        assert res.iterations <= 12
        x = res.rod.nodes
        assert np.abs(x[:, :2]).max() < 1e-8  # straight, on the axis
        assert np.all(np.diff(x[:, 2]) > 0)
        assert spectrum(res.rod, su.boundary, k=4, vectors=False, warn=False).morse_index == 2
