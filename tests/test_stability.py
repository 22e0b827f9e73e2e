"""Stability: inertia, spectra, and the twisted-rod buckling threshold (PHYSICS.md §6)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from derod.analysis.spectrum import inertia, reduced_hessian, spectrum
from derod.energy.rod_energy import dense_from_band
from derod.model.boundary import Boundary
from derod.model.discretize import rod_on_helix
from derod.model.lancret import LancretHelix
from derod.solvers.dynamics import lumped_mass

MU_CRIT = 8.9868  # tan(μ/2) = μ/2, PHYSICS.md §6


def _tan_root() -> float:
    return brentq(lambda m: np.tan(m / 2) - m / 2, 8.5, 9.2, xtol=1e-14)


def twisted_rod(n: int, M3: float, B=1.0, C=1.0, L: float = 1.0):
    Bf = B if callable(B) else (lambda s: 0 * s + B)
    Cf = C if callable(C) else (lambda s: 0 * s + C)
    h = LancretHelix(Bf, Cf, M3, 0.0, L)
    return rod_on_helix(h, n, Bf, Cf)  # B, C sampled at the (centred-clamp) edge midpoints


def lowest(n, M3, **kw):
    rod = twisted_rod(n, M3, **kw)
    return spectrum(rod, Boundary.clamped(), k=2, vectors=False, warn=False)


def critical_M3(n, lo, hi, **kw):
    return brentq(lambda m: lowest(n, m, **kw).eigenvalues[0], lo, hi, xtol=1e-10)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(5, 60), st.integers(1, 10))
def test_ldlt_inertia_counts_negative_eigenvalues(seed, n, ku):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A = A + A.T
    A[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > ku] = 0.0
    ab = np.zeros((ku + 1, n))
    for d in range(ku + 1):
        ab[ku - d, d:] = np.diag(A, d)
    shift = float(rng.normal())
    neg, zero = inertia(ab, shift)
    w = np.linalg.eigvalsh(A)
    assert zero == 0
    assert neg == int(np.sum(w < shift))


def test_tan_root_value():
    assert abs(_tan_root() - MU_CRIT) < 5e-5


def test_spectrum_matches_dense_generalized_problem():
    rod = twisted_rod(30, 5.0)
    b = Boundary.clamped()
    sp = spectrum(rod, b, k=5)
    hb, res, lo, hi = reduced_hessian(rod, b)
    H = dense_from_band(hb)
    M = lumped_mass(rod, 1.0, 0.5 * 0.05**2)[lo:hi]
    w = sla.eigh(H, np.diag(M), eigvals_only=True)
    np.testing.assert_allclose(sp.eigenvalues, w[:5], rtol=1e-8)
    # H v = λ M v for the modes
    for j in range(5):
        v = sp.modes[:, j]
        Hv = H @ v
        np.testing.assert_allclose(Hv, sp.eigenvalues[j] * M * v, atol=1e-8 * np.abs(Hv).max())
    assert sp.morse_index == int(np.sum(w < 0)) and sp.inertia_consistent
    assert res < 1e-9 and sp.equilibrium and sp.stable


def test_morse_index_jumps_from_0_to_2_at_the_twist_threshold():
    below = lowest(200, 0.98 * MU_CRIT)
    above = lowest(200, 1.03 * MU_CRIT)
    assert below.morse_index == 0 and below.stable
    assert above.morse_index == 2 and not above.stable
    # the critical eigenvalue is double (axial symmetry)
    assert abs(above.eigenvalues[0] - above.eigenvalues[1]) < 1e-6 * abs(above.eigenvalues[0])


@pytest.mark.slow
def test_twist_buckling_threshold_within_1_percent_at_200_edges_and_its_order():
    mus = {n: critical_M3(n, 8.0, 10.0) for n in (50, 100, 200, 400)}
    exact = _tan_root()
    err = {n: abs(m / exact - 1) for n, m in mus.items()}
    assert err[200] < 0.01
    orders = [np.log2(err[n] / err[2 * n]) for n in (50, 100, 200)]
    # the clamp edges are centred on the ends: second order, no L − h correction
    assert all(o > np.log2(3.5) for o in orders), orders


def _shooting_sigma(M3, Bf, dBf, L):
    """Smallest singular value of the clamped-clamped shooting matrix of
    (B w'')'' − i M3 w''' = 0 (y = w, w', w'', (B w'')')."""

    def rhs(s, y):
        B, dB = Bf(s), dBf(s)
        y2p = (y[3] - dB * y[2]) / B
        return np.array([y[1], y[2], y2p, 1j * M3 * y2p])

    cols = []
    for y0 in ([0, 0, 1, 0], [0, 0, 0, 1]):
        sol = solve_ivp(rhs, (0, L), np.array(y0, dtype=complex), rtol=1e-11, atol=1e-13,
                        method="DOP853")
        cols.append(sol.y[:2, -1])
    return np.linalg.svd(np.array(cols).T, compute_uv=False)[-1]


def _shooting_critical(Bf, dBf, L, lo, hi):
    r = minimize_scalar(lambda m: _shooting_sigma(m, Bf, dBf, L), bounds=(lo, hi),
                        method="bounded", options={"xatol": 1e-9})
    assert r.fun < 1e-6  # a real zero, not just a minimum
    return r.x


def test_shooting_reproduces_the_homogeneous_threshold():
    m = _shooting_critical(lambda s: 1.0, lambda s: 0.0, 1.0, 8.0, 10.0)
    assert abs(m - _tan_root()) < 1e-6


@pytest.mark.slow
def test_inhomogeneous_bending_threshold_against_independent_ode_solution():
    Bf = lambda s: 1.0 + 0.6 * s  # noqa: E731 - B(s) on L = 1
    exact = _shooting_critical(Bf, lambda s: 0.6, 1.0, 8.0, 16.0)
    # the homogeneous value would be wrong by far more than the tolerance below
    assert abs(exact / _tan_root() - 1) > 0.1
    m200 = critical_M3(200, 0.9 * exact, 1.1 * exact, B=Bf)
    m400 = critical_M3(400, 0.9 * exact, 1.1 * exact, B=Bf)
    e200, e400 = abs(m200 / exact - 1), abs(m400 / exact - 1)
    assert e200 < 0.005
    assert e200 / e400 > 3.5  # second order, converging to the ODE's value


@pytest.mark.slow
def test_dynamics_confirms_the_spectrum_of_clamped_helices():
    from derod.analysis.critical import equilibrium_at
    from derod.analysis.spectrum import dynamic_confirmation
    from derod.scene import load_scene
    from derod.scene.family import scene_family

    family = scene_family(load_scene("fig1a"), "rod.length")
    for length, stable in ((20.0, True), (35.0, False)):
        boundary, res = equilibrium_at(family, length)
        assert res.success
        sp = spectrum(res.rod, boundary, k=2)
        assert sp.stable == stable
        dc = dynamic_confirmation(res.rod, boundary, sp, steps=200)
        assert dc.returned == stable and dc.departed == (not stable)


def test_stability_cli_writes_report_and_modes(tmp_path):
    import json

    from derod.cli.main import main

    out = tmp_path / "st"
    code = main(["stability", "twisted_straight", "--modes", "4", "--quiet", "--out", str(out),
                 "--set", "rod.edges=60"])
    assert code == 0
    rep = json.loads((out / "stability.json").read_text())
    assert rep["stable"] is True and rep["morse_index"] == 0
    assert rep["eigenvalues"] == sorted(rep["eigenvalues"]) and len(rep["eigenvalues"]) == 4
    # --modes K writes K modes, mode_1 the lowest, each with its eigenvalue as field data
    import meshio

    for j in range(1, 5):
        assert (out / f"mode_{j}.vtu").exists() and (out / f"mode_{j}_animation.pvd").exists()
        lam = float(meshio.read(out / f"mode_{j}.vtu").field_data["eigenvalue"][0])
        assert lam == pytest.approx(rep["eigenvalues"][j - 1], rel=1e-12)
    assert not (out / "mode_0.vtu").exists() and not (out / "mode_5.vtu").exists()
    # every animation frame carries the equilibrium's fields and its eigenvalue
    from derod.output.vtk import read_series

    series = read_series(out / "mode_2_animation.pvd")
    assert len(series) == 24
    for t, frame in series[:3]:
        m = meshio.read(frame)
        assert {"moment", "curvature", "twist", "mode", "displacement"} <= set(m.point_data)
        assert {"force", "strain"} <= set(m.cell_data)
        assert float(m.field_data["eigenvalue"][0]) == pytest.approx(rep["eigenvalues"][1],
                                                                    rel=1e-12)
        assert float(m.field_data["TimeValue"][0]) == t
    out2 = tmp_path / "sw"
    code = main(["stability", "twisted_straight", "--quiet", "--out", str(out2),
                 "--set", "rod.edges=60", "--set", "rod.twisting=1.0",
                 "--sweep", "lancret.M3=0.7:1.0:4"])
    assert code == 0
    rep = json.loads((out2 / "stability.json").read_text())
    assert rep["sweep"]["morse_index"][0] == 0 and rep["sweep"]["morse_index"][-1] == 2
    (c,) = rep["critical"]
    # M3 L / B at 60 edges (centred clamps: second order, no L − h correction)
    assert abs(c["value"] * 10 - MU_CRIT) < 0.01 * MU_CRIT
    assert (out2 / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_continuation_in_end_rotation_finds_the_threshold_and_switches_branch():
    from derod.analysis.continuation import continue_branch
    from derod.model.rod import Rod

    n = 80
    rod = Rod.straight(1.0, n, 1.0, 1.0)
    c = continue_branch(rod, Boundary.clamped(), "end_rotation", 0.0, 11.0, ds=0.5)
    assert c.status == "done"
    first = c.critical[0]
    assert first["morse_before"] == 0 and first["morse_after"] == 2
    lo, hi = first["bracket"]
    exact_discrete = critical_M3(n, 8.0, 10.5)  # M3 L / B = Φ for B = C = L = 1
    assert lo <= exact_discrete <= hi
    after = [p for p in c.points if p.branch == 1]
    assert after, "no branch switching"
    # the post-buckled branch is an equilibrium off the axis and stable (a neutral mode aside)
    assert all(p.morse_index == 0 for p in after)
    assert np.max(np.abs(after[-1].rod.nodes[:, :2])) > 1e-2
    assert max(p.param for p in c.points) >= 11.0


def test_continuation_in_a_clamp_displacement_buckles_a_column(tmp_path):
    """derod stability --continue boundary.end_displacement on a clamped-clamped column:
    Euler's load 4π²B/L² reached by moving the end clamp, Δ = P L / EA (the critical value is
    interpolated inside the continuation step, hence the 3 % band)."""
    import json

    from derod.cli.main import main

    scene = tmp_path / "column.toml"
    scene.write_text('[rod]\nlength = 1.0\nedges = 60\nbending = 1.0\ntwisting = 1.0\n'
                     '[boundary]\nstart = "clamp"\nend = "clamp"\n')
    out = tmp_path / "c"
    assert main(["stability", str(scene), "--continue", "boundary.end_displacement=0:-0.04",
                 "--direction", "0,0,1", "--quiet", "--out", str(out)]) == 0
    rep = json.loads((out / "stability.json").read_text())
    EA = 4.0 / 0.05**2  # the default section
    expected = -4 * np.pi**2 / EA
    (first, *_) = rep["critical"]
    assert first["value"] == pytest.approx(expected, rel=0.03)
    assert (first["morse_before"], first["morse_after"]) == (0, 2)  # double: axisymmetric


def test_a_displacement_on_a_free_end_is_refused(capsys):
    from derod.cli.main import main

    assert main(["validate", "cantilever", "--set", "boundary.end_displacement=[0, 0, 0.1]"]) == 2
    assert "boundary.end_displacement: a prescribed displacement needs a clamped end" in \
        capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# The helix's own critical points (issue 24, docs/physics.md §6 "The helix's own critical
# points"): against the continuum conjugate points of the clamped Lancret helix.

PAPER_B = {"a": (lambda s: 1.0 + 0.0 * s, 0.24), "b": (lambda s: 1.0 + 0.007 * s, 0.24),
           "c": (lambda s: 1.0 + 0.1 * np.sin(0.04 * s + 2.0), 0.22)}


def continuum_critical(case: str, k: int) -> tuple[float, float]:
    """(k-th continuum critical length of the paper's case, its accuracy): the conjugate
    point of the clamped helix from the independent Jacobi-field shooting of tests/continuum
    (numpy/scipy only), with derod's finite EA = 4B/r², r = 0.05."""
    from continuum.jacobi import conjugate_points

    B, k0 = PAPER_B[case]
    pts = conjugate_points(B, lambda s: 0.9 * B(s), 0.05, k0, n=k, L_max=130.0,
                           EA=lambda s: 4.0 * B(s) / 0.05**2)
    return pts[k - 1][0], 1e-7


def _paper_family(case: str, length: float):
    """The paper's helix (fig1a/b/c) along rod.length at its h = 0.13."""
    from derod.scene import load_scene
    from derod.scene.family import scene_family

    sc = load_scene(f"fig1{case}", {"start.perturbation": 0.0, "rod.length": length,
                                    "rod.edges": int(round(length / 0.13))})
    return scene_family(sc, "rod.length", max_value=length)


def test_a_rod_on_the_closed_form_is_not_compressed_by_its_discretization():
    """Rest lengths are the sampled chords: the sampled closed form is stretch-free and its
    residual is the bending/twisting truncation alone (issue 24: 2.0e-3 → 4.3e-8 at
    h = 0.13; O(h²) per unit length); with rest lengths h the rod is compressed by
    EA (κh)²/24."""
    from derod.energy.rod_energy import RodEnergy

    bend = PAPER_B["b"][0]
    hx = LancretHelix(bend, lambda s: 0.9 * bend(s), 0.05, 0.24, 20.0)
    res = []
    for n in (150, 300):
        rod = rod_on_helix(hx, n)
        b = Boundary.clamped()
        lo, hi = b.free_range(n)
        assert np.max(np.abs(rod.strain())) < 1e-13
        g = RodEnergy(rod, b).evaluate(rod.q, 1).grad[lo:hi]
        res.append(float(np.max(np.abs(g))))
        compressed = rod.copy()
        compressed.rest_lengths[:] = b.edge_length(20.0, n)  # h: the old rest lengths
        gc = RodEnergy(compressed, b).evaluate(compressed.q, 1).grad[lo:hi]
        assert np.max(np.abs(gc)) > 100 * res[-1]
    assert res[0] < 1e-6
    # a node's generalized force is the O(h²) error of the force density times its Voronoi
    # length h: O(h³)
    assert 7.0 < res[0] / res[1] < 9.0


def test_the_compensating_load_makes_the_closed_form_exact_and_keeps_the_hessian():
    from derod.analysis.helix_critical import compensate
    from derod.energy.rod_energy import RodEnergy, end_reactions

    bend = PAPER_B["b"][0]
    hx = LancretHelix(bend, lambda s: 0.9 * bend(s), 0.05, 0.24, 20.0)
    rod, b = rod_on_helix(hx, 150), Boundary.clamped()
    lo, hi = b.free_range(150)
    c = compensate(rod, b)
    e0 = RodEnergy(rod, b).evaluate(rod.q, 2)
    h0, g0 = np.array(e0.hband), np.array(e0.grad)
    e1 = RodEnergy(c, b).evaluate(c.q, 2)
    assert np.max(np.abs(g0[lo:hi])) > 1e-9
    assert np.max(np.abs(e1.grad[lo:hi])) <= 1e-15 * np.max(np.abs(h0))
    assert np.array_equal(h0, e1.hband)  # a dead load: zero Hessian
    r0, r1 = end_reactions(rod, b), end_reactions(c, b)  # nothing on the held unknowns
    for key in ("start_force", "end_force", "start_moment", "end_moment"):
        assert np.array_equal(r0[key], r1[key])


@pytest.mark.slow
def test_first_critical_length_of_helix_b_is_the_continuum_conjugate_point_at_second_order():
    """(b) B = 1 + 0.007 s at h = 0.13: the helix loses stability at the root of its lowest
    eigenvalue at the sampled closed form (index 0 → 1), within 5e-4 of the continuum's first
    conjugate point; at h, h/2, h/4 (exact halving) the order is 2 and Richardson's value
    within 1e-5 of it. Transcritical (no symmetry: the cubic coefficient is nonzero). The
    value does not depend on the samples that bracket it."""
    from derod.analysis.helix_critical import helix_critical_points, refined

    fam = _paper_family("b", 32.0)
    _, (c,) = helix_critical_points(fam, [30.0, 31.5], name="rod.length", fold=False)
    ref, acc = continuum_critical("b", 1)
    assert (c.morse_before, c.morse_after, c.multiplicity) == (0, 1, 1)
    assert c.direction == "loss" and c.stable_side == "below"
    assert abs(c.value / ref - 1) < 5e-4
    assert c.kind == "transcritical" and abs(c.cubic) > 100 * c.cubic_noise
    ex = refined(fam, c)
    assert 1.8 < ex["order"] < 2.2, ex
    assert abs(ex["value"] - ref) < 1e-5 * ref + acc, (ex, ref)
    # another bracket, a dense one: the same root at the same edges, to the round-off of the
    # eigenvalue (~1e-12 against its slope 4e-5 per unit L: 2e-8 in L, measured 6.6e-10
    # relative between [30, 31.5] and [25, 35])
    for values in ([25.0, 35.0], [30.88, 30.89, 30.9, 30.91]):
        _, got = helix_critical_points(fam, values, name="rod.length", fold=False,
                                       classify=False)
        (same,) = got
        assert same.edges == c.edges and abs(same.value - c.value) < 1e-8 * c.value


@pytest.mark.slow
def test_first_critical_length_of_the_uniform_helix_is_a_pitchfork():
    """(a) B = 1: the clamped circular helix is symmetric under the half turn about its
    middle normal, its first critical mode antisymmetric: a = D³E[φ, φ, φ] vanishes (to its
    noise), a pitchfork, at the continuum's first conjugate point (5e-4)."""
    from derod.analysis.helix_critical import helix_critical_points

    fam = _paper_family("a", 30.0)
    _, (c,) = helix_critical_points(fam, [27.0, 29.0], name="rod.length", fold=False)
    ref, _ = continuum_critical("a", 1)
    assert abs(c.value / ref - 1) < 5e-4
    assert c.kind == "pitchfork" and abs(c.cubic) <= 10 * c.cubic_noise


def test_stability_json_names_the_helix_critical_point_and_the_fold_apart(tmp_path):
    """(b)'s first point at a coarse h (32/60): stability.json reports where the helix loses
    stability (``critical[0].value``, within the O(h²) discretization error of the continuum
    conjugate point, ≈ 1.2e-3 relative at this h) and, as ``critical[0].fold``, where the
    branch bifurcating there folds: a distinct number, more than 0.05 past it, with the rod
    more than 0.3 r0 from the helix (issue 24: the fold was once reported as the critical
    length)."""
    import json

    from derod.cli.main import main

    out = tmp_path / "st"
    assert main(["stability", "fig1b", "--quiet", "--out", str(out), "--edges", "60",
                 "--set", "rod.length=32", "--sweep", "rod.length=30:31.5:2"]) == 0
    rep = json.loads((out / "stability.json").read_text())
    (c,) = rep["critical"]
    ref, _ = continuum_critical("b", 1)
    assert c["resolved"] and c["of"] == "helix" and c["kind"] == "transcritical"
    assert abs(c["value"] / ref - 1) < 2e-3
    f = c["fold"]
    assert f["value"] - c["value"] > 0.05 and f["distance_r0"] > 0.3
    assert (c["morse_before"], c["morse_after"]) == (0, 1)


@pytest.mark.slow
def test_the_branch_bifurcating_from_helix_b_folds_where_the_rod_jumps(tmp_path):
    """(b)'s first point: the bifurcating branch, followed off the helix, folds at L ≈ 30.99
    (issue 24: 30.989, the value derod used to report as the critical length) with the rod
    about 0.6 r0 from the helix; it is reported with the point, not instead of it. The CLI
    sweep, the Python API and a sweep case give the same numbers."""
    import json

    from derod.cli.main import main
    from derod.scene import load_scene
    from derod.studies.helix_stability import helix_study
    from derod.studies.stability import first_critical, stability_sweep

    over = {"start.perturbation": 0.0, "rod.length": 32.0, "rod.edges": 246}
    sc = load_scene("fig1b", over)
    st = helix_study(sc, "rod.length", [30.0, 31.5])
    (c,) = st["critical"]
    f = c["fold"]
    ref, _ = continuum_critical("b", 1)
    assert abs(c["value"] / ref - 1) < 5e-4  # the helix's own point, not the fold
    assert f["value"] - c["value"] > 0.05 and 30.95 < f["value"] < 31.05
    assert 0.3 < f["distance_r0"] < 1.0 and (f["morse_before"], f["morse_after"]) == (0, 1)
    out = tmp_path / "st"
    args = ["stability", "fig1b", "--quiet", "--out", str(out), "--sweep",
            "rod.length=30:31.5:2"] + [x for k, v in over.items() for x in ("--set", f"{k}={v}")]
    assert main(args) == 0
    (cli,) = json.loads((out / "stability.json").read_text())["critical"]
    assert cli["value"] == c["value"] and cli["fold"]["value"] == f["value"]
    rec, _ = first_critical(stability_sweep(sc, "rod.length", [30.0, 31.5], k=4,
                                            first_only=True), [30.0, 31.5])  # a sweep's
    assert rec["critical"] == c["value"] and rec["critical_fold"]["value"] == f["value"]
    # the single-point report at the critical edges gives the helix's own eigenvalue there
    from derod.analysis.helix_critical import helix_point
    from derod.scene.family import scene_family

    one = tmp_path / "one"
    assert main(["stability", "fig1b", "--quiet", "--out", str(one), "--modes", "2",
                 "--set", "rod.length=31.0", "--set", "rod.edges=239",
                 "--set", "start.perturbation=0"]) in (0, 1)
    helix = json.loads((one / "stability.json").read_text())["helix"]
    fam = scene_family(load_scene("fig1b", {"start.perturbation": 0.0, "rod.length": 31.0,
                                            "rod.edges": 239}), "rod.length")
    hp = helix_point(fam, 31.0, 239, k=2)
    assert helix["morse_index"] == hp.morse_index == 1
    assert helix["eigenvalues"][0] == pytest.approx(hp.eigenvalues[0], rel=1e-9)
