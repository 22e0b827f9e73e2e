"""Branch following: critical points located on the branch and classified, tolerances as in
relax, the default load direction, the phase condition (docs/physics.md §6)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq

import derod
from derod.analysis.continuation import continue_branch
from derod.analysis.spectrum import spectrum
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod
from derod.solvers.relax import relax

P_EULER = np.pi**2 / 4  # π² B / (4 L²), B = L = 1: the clamped–free column


def _cantilever(n, EA=None, L=1.0):
    b = Boundary(End("clamp"), End("free"))
    return Rod.straight(L, n, 1.0, 1.0, EA=EA, boundary=b), b


def _eigenvalue_root(rod, lo, hi):
    """The load at which the lowest eigenvalue of the compressed straight column (an exact
    equilibrium for every load) vanishes: Brent on λ_1(P), independent of the continuation."""

    def lowest(P):
        b = Boundary(End("clamp"), End("free", force=(0.0, 0.0, -P)))
        r = relax(rod, b, "newton", rtol=1e-12)
        return spectrum(r.rod, b, k=2, warn=False).eigenvalues[0]

    return brentq(lowest, lo, hi, xtol=1e-14, rtol=1e-15)


def _elastica_tip(P, L=1.0, B=1.0):
    from scipy.integrate import solve_ivp

    def shoot(k0):
        s = solve_ivp(lambda s, y: [y[1], -P / B * np.sin(y[0]), np.sin(y[0]), np.cos(y[0])],
                      (0.0, L), [0.0, k0, 0.0, 0.0], rtol=1e-12, atol=1e-13)
        return s.y[:, -1]

    ks = np.linspace(0.01, 4.5, 300)
    m = [shoot(k)[1] for k in ks]
    i = int(np.flatnonzero(np.sign(m[:-1]) != np.sign(m[1:]))[0])
    k0 = brentq(lambda k: shoot(k)[1], ks[i], ks[i + 1], xtol=1e-13)
    y = shoot(k0)
    return float(y[2]), float(y[3])


def test_continue_branch_is_exported():
    assert derod.continue_branch is continue_branch


@pytest.mark.parametrize(("n", "L"), [(40, 1.0), (60, 1.0), (100, 5.0)])
def test_cantilever_critical_load_by_continuation_is_the_eigenvalue_root_to_1e_8(n, L):
    rod, b = _cantilever(n, L=L)
    P_e = P_EULER / L**2
    # default direction: along the end tangent (+z), compressive for a positive value
    c = continue_branch(rod, b, "end_force", 0.0, 2.0 * P_e, ds=0.1 * P_e, switch=False)
    assert c.status == "done", c.message
    first = c.critical[0]
    assert first["resolved"] and first["reason"] is None
    assert first["kind"] == "bifurcation"
    assert (first["morse_before"], first["morse_after"]) == (0, 2)
    assert first["multiplicity"] == 2  # the double Euler mode of an isotropic column
    root = _eigenvalue_root(rod, 0.9 * P_e, 1.1 * P_e)
    assert abs(first["value"] / root - 1.0) < 1e-8
    # and the discrete root is Euler's load up to O(h²) and the axial compliance P/EA
    EA = float(rod.EA[0])
    assert abs(root / P_e - 1.0) < 2.0 / n**2 + 2.0 * P_e / EA


def test_post_buckled_branch_is_followed_to_the_end_of_the_range_with_its_zero_mode():
    rod, b = _cantilever(60)
    stop = 2.0 * P_EULER
    c = continue_branch(rod, b, "end_force", 0.0, stop, ds=0.1)
    assert c.status == "done", c.message
    after = [p for p in c.points if p.branch == 1]
    assert after and after[-1].param >= stop
    # stable, and the one zero mode (rotation about the load axis) is the nullity
    assert all(p.morse_index == 0 for p in after)
    assert all(p.neutral == 1 for p in after)
    # Euler's elastica at the last load: B θ'' = −P sin θ, θ(0) = 0, θ'(L) = 0 (shooting on
    # θ'(0), first mode); tip deflection δ = ∫ sin θ, height ∫ cos θ (inextensible)
    P = after[-1].param
    delta, height = _elastica_tip(P)
    tip = after[-1].rod.nodes[-1]
    assert np.hypot(tip[0], tip[1]) == pytest.approx(delta, rel=3e-3)
    assert tip[2] == pytest.approx(height, abs=3e-3)


@pytest.mark.slow
def test_a_stiff_rod_at_large_n_follows_with_the_relative_tolerance():
    """EA = 1e5 and N = 200: an absolute 1e-9 is below the round-off floor there; the relative
    default (as in relax) is not."""
    rod, b = _cantilever(200, EA=1e5)
    c = continue_branch(rod, b, "end_force", 0.0, 1.5 * P_EULER, ds=0.1)
    assert c.status == "done", c.message
    assert c.critical and c.critical[0]["resolved"]
    assert abs(c.critical[0]["value"] / P_EULER - 1) < 1e-3


def test_a_too_small_absolute_tol_is_reported_with_what_to_do():
    rod, b = _cantilever(200, EA=1e5)
    c = continue_branch(rod, b, "end_force", 0.0, 1.5 * P_EULER, ds=0.1, tol=1e-15)
    assert c.status == "failed"
    assert "tol" in c.message


def _buckled_strip(n=60, d=0.1):
    """A clamped–clamped column shortened by d and buckled in the x–z plane (clamp edges
    exactly on the axis, so the rotation about it is a symmetry)."""
    b = Boundary(End("clamp"), End("clamp", position=(0.0, 0.0, 1.0 - d)))
    rod = Rod.straight(1.0, n, 1.0, 1.0, boundary=Boundary.clamped())
    z = rod.nodes[:, 2].copy()
    rod.nodes[:, 2] *= 1 - d
    w = 0.2 * np.sin(np.pi * np.clip(z, 0, 1)) ** 2
    w[:2] = 0.0
    w[-2:] = 0.0
    rod.nodes[:, 0] += w
    rod.refresh_frames()
    res = relax(rod, b, "minimize", max_iter=5000)
    return relax(res.rod, b, "newton").rod, b


def test_snap_through_of_a_buckled_strip_is_a_fold_located_on_the_branch():
    """Turning one clamp of a buckled strip about the normal of its plane: the arch snaps at a
    limit point. At a fold the branch turns back (λ is a maximum along it) and the null
    vector φ of H is not orthogonal to ∂g/∂λ (unlike a bifurcation)."""
    rod, b = _buckled_strip()
    sp0 = spectrum(rod, b, k=2, warn=False)
    assert sp0.nullity == 1 and sp0.morse_index == 0
    c = continue_branch(rod, b, "end_turn", 0.0, 2.0, ds=0.05, direction=(0.0, 1.0, 0.0),
                        switch=False)
    folds = [cr for cr in c.critical if cr["kind"] == "fold"]
    assert folds, c.critical
    f = folds[0]
    assert f["resolved"] and f["index_change"] == 1
    # the pass through the fold: the branch goes on round (more folds, higher indices) and
    # may come back near this λ on another part of the loop
    stop = next((i for i, p in enumerate(c.points) if p.morse_index > f["morse_after"]),
                len(c.points))
    first_pass = c.points[:stop]
    before = [p.param for p in first_pass if p.param <= f["value"] + 1e-12]
    # the largest turn reached on the branch is the fold's, up to the located accuracy
    near = [p for p in first_pass if abs(p.param - f["value"]) < 0.05]
    assert near and max(p.param for p in near) <= f["value"] * (1 + 1e-8)
    assert max(before) <= f["value"] * (1 + 1e-8)
    # the same fold turned the other way round by symmetry: −λ* on the way back
    others = [cr for cr in folds[1:] if cr["resolved"]]
    if others:
        assert min(abs(o["value"] + f["value"]) for o in others) < 1e-8 * abs(f["value"])


def test_cli_continue_honours_tol_and_exits_0_when_the_range_is_covered(tmp_path):
    from derod.cli.main import main

    scene = tmp_path / "cant.toml"
    scene.write_text('[rod]\nlength = 1.0\nedges = 50\nbending = 1.0\ntwisting = 1.0\n'
                     '[boundary]\nstart = "clamp"\nend = "free"\n')
    out = tmp_path / "c"
    assert main(["stability", str(scene), "--continue", "boundary.end_force=0:4",
                 "--quiet", "--out", str(out)]) == 0
    rep = json.loads((out / "stability.json").read_text())
    assert rep["status"] == "done"
    (first, *_) = rep["critical"]
    assert first["kind"] == "bifurcation" and first["resolved"]
    assert first["value"] == pytest.approx(P_EULER, rel=2e-3)
    assert max(rep["continuation"]["values"]) >= 4.0
    # an impossible tol: a failed status, exit 1, and a message naming tol
    out2 = tmp_path / "c2"
    assert main(["stability", str(scene), "--continue", "boundary.end_force=0:4",
                 "--tol", "1e-18", "--quiet", "--out", str(out2)]) == 1
    rep2 = json.loads((out2 / "stability.json").read_text())
    assert rep2["status"] == "failed" and "tol" in rep2["message"]


#: the crossing tests at h = 0.26, twice the paper's h (the scenes' 1000 edges over L = 130):
#: which crossings there are and their kinds do not depend on h (the values move by O(h²),
#: ~0.1 % at L* ≈ 31, where the samples are 5 apart); half the cost of the paper's h
CROSSING_EDGES = 500


def _length_family(name: str, edges: int | None = None):
    """The scene's family along rod.length up to 130, at its own 1000 edges or ``edges``."""
    from derod.scene import load_scene
    from derod.scene.family import scene_family

    over = {"start.perturbation": 0.0} | ({} if edges is None else {"rod.edges": edges})
    return scene_family(load_scene(name, over), "rod.length", max_value=130.0)


def _helix_crossings(name: str):
    """The 26 samples of L in [5, 130] of a paper helix at h = 0.26, every change of their
    Morse index located on the followed branch, and the number of changes."""
    from derod.analysis.critical import locate_crossings, sweep

    fam = _length_family(name, CROSSING_EDGES)
    pts = sweep(fam, np.linspace(5.0, 130.0, 26), k=4)
    assert all(p.converged for p in pts)
    crossings = locate_crossings(fam, pts, name="rod.length")
    changes = sum(a.morse_index != b.morse_index for a, b in zip(pts[:-1], pts[1:], strict=True))
    for c in crossings:
        assert c.resolved, c.reason
        assert c.bracket[0] <= c.value <= c.bracket[1]
        assert c.index_change == c.morse_after - c.morse_before == 1
    values = [c.value for c in crossings]
    assert values == sorted(values)
    return pts, crossings, changes


@pytest.mark.slow
def test_every_crossing_of_helix_b_up_to_130_is_located_and_classified():
    """fig1b (B = 1 + 0.007 s) at h = 0.26: every change of the Morse index between the 26
    samples of L in [5, 130] is located on the followed branch, and the index grows by one at
    each. Each is a continuum bifurcation made imperfect by the discretization; with the rest
    lengths the sampled chords, the sampled helix is an equilibrium to about 4e-8, so close to
    perfect that the branch search may find the fold or the bifurcation (both are reported as
    such; the helix's own critical points are tested against the continuum in
    tests/test_stability.py)."""
    pts, crossings, changes = _helix_crossings("fig1b")
    assert len(crossings) == changes == pts[-1].morse_index == 5
    assert all(c.kind in ("fold", "bifurcation") and c.multiplicity == 1 for c in crossings)
    # the first: within the sample bracket, and near the continuum bifurcation (h² away)
    assert 30.0 < crossings[0].value < 35.0


@pytest.mark.slow
def test_every_crossing_of_helix_a_up_to_130_is_located_and_classified():
    """fig1a (uniform B: the circular helix) at h = 0.26: all eight changes of the Morse index
    below L = 130 located; the first a bifurcation (the helix's symmetry keeps it), the others
    bifurcations or the folds of nearly perfect ones (see the fig1b test; docs/physics.md §6)."""
    pts, crossings, changes = _helix_crossings("fig1a")
    assert len(crossings) == changes == pts[-1].morse_index == 8
    assert all(c.multiplicity == 1 for c in crossings)
    assert {c.kind for c in crossings} <= {"fold", "bifurcation"}
    assert crossings[0].kind == "bifurcation"


@pytest.mark.slow
def test_every_crossing_of_helix_c_up_to_130_is_located_and_classified():
    """fig1c (oscillating B) at h = 0.26: every change of the Morse index between the 26
    samples of L in [5, 130] is located and classified, the index growing by one each time."""
    _, crossings, changes = _helix_crossings("fig1c")
    assert len(crossings) == changes >= 5
    assert all(c.kind in ("fold", "bifurcation") and c.multiplicity >= 1 for c in crossings)


def _fold_helix(eps: float):
    """fig1b's helix with B = 1 + eps s, C = 0.9 B, M3 = 0.05, κ0 = 0.24 (the ε-map example)."""
    from derod.scene import load_scene
    from derod.scene.family import scene_family

    sc = load_scene("fig1b", {"start.perturbation": 0.0, "rod.bending": f"1 + {eps}*s",
                              "rod.twisting": f"0.9*(1 + {eps}*s)", "lancret.M3": 0.05,
                              "lancret.kappa0": 0.24})
    return scene_family(sc, "rod.length", max_value=45.0)


@pytest.mark.slow
def test_fold_of_an_imperfect_bifurcation_past_the_sample_is_located_and_classified():
    """At ε = 0.015 the discrete branches near the continuum bifurcation fold on either side
    of the samples: the stable branch from L = 30 folds at L ≈ 35.3, past the sample at 35,
    where Newton from the closed form lands on the other branch (index 1, which folds just
    below 30). The crossing is the fold of the branch followed from 30: there λ is a maximum
    along the branch and the lowest eigenvalue vanishes."""
    from derod.analysis.critical import equilibrium_at, locate_crossings, point

    fam = _fold_helix(0.015)
    pts = [point(fam, v, k=4) for v in (25.0, 30.0, 35.0, 40.0)]
    assert [p.morse_index for p in pts] == [0, 0, 1, 1]
    (c,) = locate_crossings(fam, pts, name="rod.length")
    assert c.resolved, c.reason
    assert c.kind == "fold" and (c.morse_before, c.morse_after) == (0, 1)
    assert c.followed_from == 30.0 and c.edges == pts[1].edges
    assert 35.0 < c.value < 36.0
    # independently: the branch from 30, followed with small steps, turns back at c.value
    b, res = equilibrium_at(fam, 30.0, pts[1].edges)
    br = continue_branch(res.rod, b, "rod.length", 30.0, 40.0, family=fam, switch=False,
                         locate=False, steps=40, max_points=40, k=2)
    first_pass = br.points[: next(i for i, p in enumerate(br.points) if p.tangent_param < 0)]
    top = max(p.param for p in br.points)
    assert top <= c.value * (1 + 1e-8)
    assert c.value - top < 5e-3  # the steps' own spacing near the turn
    assert all(p.morse_index == 0 for p in first_pass)


def test_richardson_recovers_the_limit_and_order_of_a_second_order_sequence():
    from derod.analysis.critical import richardson

    exact, A, B = 8.9868189, 0.37, 0.05
    c = [exact + A * h**2 + B * h**3 for h in (0.1, 0.05, 0.025)]
    r = richardson(c)
    assert r["order"] == pytest.approx(2.0, abs=0.1)
    assert abs(r["value"] - exact) < abs(c[2] - exact) / 10
    assert r["error"] >= abs(r["value"] - exact)  # the estimate bounds the actual error here
    bad = richardson([1.0, 1.1, 1.0])
    assert bad["value"] is None and "order" in bad["reason"]


def test_a_branch_followed_in_the_length_is_the_familys_own_equilibrium():
    """Along rod.length the rest lengths grow with λ: every point of the followed branch is the
    equilibrium that Newton finds from the family's own closed form at that length and N (the
    clamped edges included: they once kept their old length, a stretch that grew with the
    distance followed, 0.11 in energy 0.6 away)."""
    from derod.analysis.critical import equilibrium_at
    from derod.energy.rod_energy import RodEnergy

    fam, n = _length_family("fig1a"), 120
    b, res = equilibrium_at(fam, 20.0, n)
    br = continue_branch(res.rod, b, "rod.length", 20.0, 24.0, family=fam, switch=False,
                         locate=False, steps=6, k=2)
    assert br.status == "done" and br.points[-1].param >= 24.0
    for p in br.points[1:]:
        bp, ref = equilibrium_at(fam, p.param, n)
        assert ref.accepted
        assert np.abs(p.rod.nodes - ref.rod.nodes).max() < 1e-8 * p.param
        e_branch = RodEnergy(p.rod, bp).evaluate(p.rod.q, 0).energy
        e_ref = RodEnergy(ref.rod, bp).evaluate(ref.rod.q, 0).energy
        assert abs(e_branch - e_ref) < 1e-10 * e_ref


@pytest.mark.slow
def test_a_bifurcation_located_in_the_length_is_the_root_of_the_eigenvalue_at_fixed_length():
    """fig1a's first crossing, independently: Newton from the closed form at fixed L and N on
    either side (relative offsets 1e-4 … 1e-3, where the branch is well conditioned), the
    lowest eigenvalue fitted by a quadratic in L; its root is the located value to 1e-8."""
    from derod.analysis.critical import locate_crossings, point

    fam = _length_family("fig1a")
    (c,) = locate_crossings(fam, [point(fam, v, k=4) for v in (25.0, 30.0)], name="rod.length")
    assert c.resolved and c.kind == "bifurcation"
    rel = np.array([-1e-3, -3e-4, -1e-4, 1e-4, 3e-4, 1e-3])
    lam = []
    for r in rel:
        p = point(fam, c.value * (1 + r), k=3, edges=c.edges)
        assert p.converged and p.morse_index == (0 if r < 0 else 1)
        lam.append(p.eigenvalues[0])
    roots = np.roots(np.polyfit(rel, lam, 2))
    root = roots[np.argmin(abs(roots))].real
    assert abs(root) < 1e-8


@pytest.mark.slow
def test_a_fold_located_in_the_length_is_where_the_branch_at_fixed_length_ends():
    """fig1b's first crossing, independently of the pseudo-arclength code: Newton at fixed L,
    each started from the last (natural continuation in L), approaches the located fold; there
    the lowest eigenvalue goes as √(L* − L), so λ² is linear in L: its root from the three
    closest points (1e-6 … 5e-7 · L* below) is the located value to 1e-7 (the eigenvalues,
    about 1e-7 there, carry the round-off of the spectrum), and a step past L* leaves the
    branch."""
    from derod.analysis.branch_parameter import FamilyParameter
    from derod.analysis.critical import equilibrium_at, locate_crossings, point

    fam = _length_family("fig1b")
    (c,) = locate_crossings(fam, [point(fam, v, k=4) for v in (30.0, 35.0)], name="rod.length")
    assert c.resolved and c.kind == "fold" and c.followed_from == 30.0
    loaded = FamilyParameter(fam, c.edges, "rod.length")
    _, res = equilibrium_at(fam, 30.0, c.edges)
    rod = res.rod
    near = [2e-6, 1e-6, 5e-7]
    lengths = list(np.linspace(30.0, c.value * (1 - 1e-3), 25)) + [
        c.value * (1 - d) for d in [5e-4, 1e-4, 2e-5, 5e-6, *near]]
    lam2 = []
    for L in lengths:
        r = rod.copy()
        loaded.apply(r, L)
        out = relax(r, loaded.boundary(L), "newton")
        assert out.accepted, (L, out.message)
        rod = out.rod
        if L >= c.value * (1 - 3e-6):
            sp = spectrum(rod, loaded.boundary(L), k=2, warn=False)
            assert sp.morse_index == 0
            lam2.append(sp.eigenvalues[0] ** 2)
    slope, icpt = np.polyfit(-np.array(near), lam2, 1)
    assert abs(-icpt / slope) < 1e-7  # the root, as a relative offset from the located fold
    r = rod.copy()
    loaded.apply(r, c.value * (1 + 1e-5))
    past = relax(r, loaded.boundary(c.value * (1 + 1e-5)), "newton")
    assert not past.accepted or np.abs(past.rod.nodes - rod.nodes).max() > 1e-3


def test_a_step_between_the_two_branches_of_an_imperfect_bifurcation_is_no_critical_point():
    """fig1b at h/2: the branch from L = 25 folds at 30.98842, while the other half of the
    imperfect bifurcation lies close by. Six steps to 35 once jumped onto it and the search
    converged to the jump of the eigenvalue (a 'bifurcation' at 30.93783, the two last points
    9.2 apart at 3e-7 in s). The jump is now refused and the step redone shorter: the located
    crossing is the fold that the branch followed with 100 short steps reaches."""
    from derod.analysis.critical import equilibrium_at, locate_crossings, point
    from derod.scene import load_scene, scene_from_dict
    from derod.scene.family import scene_family

    base = load_scene("fig1b")
    sc = scene_from_dict(base.raw, base.source, overrides={"rod.edges": 2 * base.rod.edges,
                                                           "start.perturbation": 0.0})
    fam = scene_family(sc, "rod.length", max_value=36.0)
    pts = [point(fam, v, k=4) for v in (25.0, 35.0)]
    (c,) = locate_crossings(fam, pts, name="rod.length")
    assert c.resolved and c.kind == "fold" and c.followed_from == 25.0, c
    b, res = equilibrium_at(fam, 25.0, pts[0].edges)
    fine = continue_branch(res.rod, b, "rod.length", 25.0, 36.0, family=fam, switch=False,
                           first_only=True, steps=100, max_points=400, k=2)
    (cr,) = fine.critical
    assert cr["kind"] == "fold"
    assert abs(c.value - cr["value"]) < 1e-8 * c.value


@pytest.mark.slow
def test_extrapolation_refines_at_exactly_twice_and_four_times_the_crossings_edges():
    """Along rod.length the edges are frozen at the sample a branch is followed from; the
    refinements use 2N and 4N of the crossing's own N (they once took the scene's h at the
    sample one spacing below, 20 here: N ratios 1.6 and 2, an order of 1.08 instead of 2)."""
    from derod.analysis.critical import locate_crossings, point
    from derod.scene import load_scene
    from derod.scene.family import scene_family
    from derod.studies.extrapolation import extrapolate_crossing

    sc = load_scene("fig1a", {"start.perturbation": 0.0, "rod.edges": 60, "rod.length": 30.0})
    fam = scene_family(sc, "rod.length", max_value=35.0)
    pts = [point(fam, v, k=4) for v in (20.0, 25.0, 30.0, 35.0)]
    (c,) = locate_crossings(fam, pts, name="rod.length", first_only=True)
    assert c.followed_from == 25.0 and c.edges == pts[1].edges != pts[0].edges
    ex = extrapolate_crossing(sc, "rod.length", pts, c)
    assert ex["edges"] == [c.edges, 2 * c.edges, 4 * c.edges], ex
    assert 1.8 < ex["order"] < 2.2, ex


@pytest.mark.slow
def test_a_fold_whose_corner_sharpens_with_h_is_located_at_h_over_4_at_second_order():
    """fig1c's first crossing is a fold of an imperfect bifurcation: the followed branch turns
    within ~0.03 in L, more sharply at each h, and from L = 20 at 768 edges the continuation
    ran out of points in the corner (29.3229). The refinement starts from the samples next
    to the crossing (25, 30), and the three values converge at the discretization's order."""
    from derod.analysis.critical import locate_crossings, point
    from derod.scene import load_scene
    from derod.scene.family import scene_family
    from derod.studies.extrapolation import extrapolate_crossing

    sc = load_scene("fig1c")
    fam = scene_family(sc, "rod.length", max_value=35.0)
    pts = [point(fam, v, k=4) for v in (20.0, 25.0, 30.0, 35.0)]
    (c,) = locate_crossings(fam, pts, name="rod.length", first_only=True)
    assert c.kind == "fold" and c.edges == 192
    ex = extrapolate_crossing(sc, "rod.length", pts, c)
    assert ex["edges"] == [192, 384, 768], ex
    assert 1.8 < ex["order"] < 2.2, ex
    assert ex["error"] < 1e-3 * ex["value"], ex


def test_two_separate_crossings_in_one_bracket_the_first_is_located_the_rest_reported():
    """fig1a sampled at 25 and 45 only: the Morse index goes 0 → 2 through two separate
    crossings (27.975 and 39.82). The first is located (it is what a first-critical-length
    study wants); the rest of the bracket comes back unresolved, saying what to do."""
    from derod.analysis.critical import locate_crossings, point

    fam = _length_family("fig1a")
    pts = [point(fam, v, k=4) for v in (25.0, 45.0)]
    assert [p.morse_index for p in pts] == [0, 2]
    (first,) = locate_crossings(fam, pts, name="rod.length", first_only=True)
    assert first.resolved and (first.morse_before, first.morse_after) == (0, 1)
    assert 27.9 < first.value < 28.0
    both = locate_crossings(fam, pts, name="rod.length")
    assert [c.resolved for c in both] == [True, False]
    assert both[0].value == pytest.approx(first.value, rel=1e-8)  # the location's accuracy
    rest = both[1]
    assert rest.bracket == (both[0].value, 45.0)
    assert (rest.morse_before, rest.morse_after) == (1, 2)
    assert "sample more densely" in rest.reason
