"""Distributed dead loads and anisotropic bending against classical solutions written here
(docs/physics.md §3, §4): the self-weight cantilever (small deflection qL⁴/(8B), triangular
load q0L⁴/(30B), large deflection by solve_bvp on the extensible elastica with a distributed
load), the cantilever with B1 ≠ B2 under tip forces along d1 and d2 (PL³/(3B2), PL³/(3B1)),
and the new scene keys, reports, state files and VTK fields.
"""

from __future__ import annotations

import json
from pathlib import Path

import meshio
import numpy as np
import pytest
from scipy.integrate import quad, solve_bvp

from derod.cli.main import main
from derod.energy.rod_energy import end_reactions
from derod.model.boundary import Boundary, End, LineLoad
from derod.model.rod import Rod
from derod.output.state import FORMAT_VERSION, read_state, save_state
from derod.scene.load import scene_from_dict
from derod.scene.setup import setup
from derod.solvers.relax import relax

L = 1.0
B = 1.0
BAD = Path(__file__).parent / "data" / "bad"
NEW_BAD = sorted(p for p in BAD.glob("*.toml")
                 if p.name.startswith(("aniso_", "director_", "load_")))


def _ratios(errs):
    return [abs(a) / abs(b) for a, b in zip(errs[:-1], errs[1:], strict=True)]


def _cantilever(q, n, r=0.005, steps=1, **rod_kw):
    """The rod clamped at s = 0 (along +z), free at L, under the load q = (qx, qy, qz) per
    unit length, reached in ``steps`` equal load steps."""
    rod = Rod.straight(L, n, B, B, radius=r, boundary=Boundary(End("clamp"), End("free")),
                       **rod_kw)
    for k in range(1, steps + 1):
        f = k / steps
        bnd = Boundary(End("clamp"), End("free"), load=tuple(f * c for c in q))
        res = relax(rod, bnd, "newton", tol=None, rtol=1e-12, max_iter=100)
        assert res.accepted, res.message
        rod = res.rod
    return rod, bnd, res.residual


# ------------------------------------------------------------------ small deflection
def test_self_weight_cantilever_small_deflection_is_second_order():
    """Euler–Bernoulli: a uniform load q on a cantilever gives the tip deflection qL⁴/(8B);
    the clamp holds the whole load, qL, and the root moment qL²/2 (at qL³/B = 1e-4 the
    geometric nonlinearity is ~1e-8 relative, far below the discretization error)."""
    q = 1e-4
    exact = q * L**4 / (8 * B)
    errs = []
    for n in (25, 50, 100, 200):
        rod, bnd, residual = _cantilever((q, 0.0, 0.0), n)
        errs.append(rod.nodes[-1, 0] / exact - 1.0)
        reac = end_reactions(rod, bnd)
        # the free nodes balance to the residual each: the sum over them bounds the rest
        np.testing.assert_allclose(reac["start_force"], [-q * L, 0, 0], rtol=0,
                                   atol=(n + 1) * residual)
        assert abs(abs(reac["start_moment"][1]) - q * L**2 / 2) <= 1e-3 * q * L**2 / 2
    assert abs(errs[-1]) < 2e-5, errs
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs


def test_triangular_load_from_a_scene_expression():
    """The load given in a scene as an expression in s and L: q(s) = q0 (1 − s/L), largest
    at the clamp, gives the tip deflection q0 L⁴/(30 B); second order in h."""
    q0 = 1e-4
    exact = q0 * L**4 / (30 * B)
    errs = []
    for n in (25, 50, 100, 200):
        sc = scene_from_dict({
            "rod": {"length": L, "edges": n, "bending": B, "twisting": B, "radius": 0.005},
            "boundary": {"start": "clamp", "end": "free"},
            "load": {"per_length": [0.0, f"{q0!r}*(1 - s/L)", 0.0]},
            "solver": {"rtol": 1e-12},
        })
        assert sc.raw["load"]["per_length"][1] == f"{q0!r}*(1 - s/L)"
        su = setup(sc)
        res = relax(su.start, su.boundary, "newton", **sc.solver.options())
        assert res.accepted, res.message
        errs.append(res.rod.nodes[-1, 1] / exact - 1.0)
        assert abs(res.rod.nodes[-1, 0]) <= 1e-12
    assert abs(errs[-1]) < 1e-4, errs  # −6.3e-5 at N = 200 (ratio 4.0)
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs


# ------------------------------------------------------------------ large deflection
def self_weight_elastica_tip(alpha: float, EA: float) -> tuple[float, float]:
    """Tip (x, z) of the cantilever along +z, clamped at 0, under the dead load q x̂ per unit
    (reference) length, α = qL³/B. The force that the part beyond s exerts is n = q (L − s) x̂,
    the axial strain ε = n·t/EA with t = (sin ψ, 0, cos ψ), and m' + x' × n = 0 with m = Bψ' ŷ:
    B ψ'' + (1 + ε) q (L − s) cos ψ = 0, ψ(0) = 0, ψ'(L) = 0."""
    q = alpha * B / L**3

    def f(s, y):
        eps = q * (L - s) * np.sin(y[0]) / EA
        return np.vstack([y[1], -(1 + eps) * q * (L - s) / B * np.cos(y[0])])

    s = np.linspace(0, L, 201)
    sol = solve_bvp(f, lambda a, b: np.array([a[0], b[1]]), s, np.zeros((2, s.size)),
                    tol=1e-11, max_nodes=200000)
    assert sol.success

    def stretch(t):
        return 1 + q * (L - t) * np.sin(sol.sol(t)[0]) / EA

    x = quad(lambda t: stretch(t) * np.sin(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    z = quad(lambda t: stretch(t) * np.cos(sol.sol(t)[0]), 0, L, epsabs=1e-14, limit=200)[0]
    return x, z


def test_self_weight_large_deflection_against_solve_bvp_second_order():
    """qL³/B = 3 (the tip turns by 27° and moves 0.34 L across): derod's tip against the
    elastica with the distributed load solved here, errors falling by 4 per halving of h."""
    alpha, r = 3.0, 0.005
    xe, ze = self_weight_elastica_tip(alpha, 4 * B / r**2)
    assert 0.3 < xe < 0.4 and 0.9 < ze < 0.97  # a large deflection indeed
    errs = []
    for n in (25, 50, 100, 200):
        rod, _, _ = _cantilever((alpha * B / L**3, 0.0, 0.0), n, r=r, steps=4)
        errs.append(np.hypot(rod.nodes[-1, 0] - xe, rod.nodes[-1, 2] - ze))
    assert errs[-1] < 3e-5, errs
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs


# ------------------------------------------------------------------ anisotropic bending
@pytest.mark.parametrize("along", ["d1", "d2"])
def test_anisotropic_cantilever_tip_force_along_d1_and_d2(along):
    """B1 = 1, B2 = 3, d1 at 30° from x: a tip force P along d1 bends the rod about d2 (the
    curvature k2), deflecting it by PL³/(3 B2) along d1; along d2, by PL³/(3 B1). Nothing
    moves in the other direction (principal axes)."""
    B1, B2 = 1.0, 3.0
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    d1, d2 = np.array([c, s, 0.0]), np.array([-s, c, 0.0])  # d2 = t × d1, t = +z
    P = 1e-4
    u, Bk, w = (d1, B2, d2) if along == "d1" else (d2, B1, d1)
    exact = P * L**3 / (3 * Bk)
    errs = []
    for n in (25, 50, 100, 200):
        rod = Rod.straight(L, n, B1, 1.0, radius=0.005, B2=B2, director=d1,
                           boundary=Boundary(End("clamp"), End("free")))
        dd1, _ = rod.material_frame()
        np.testing.assert_allclose(dd1, np.tile(d1, (n, 1)), atol=1e-15)
        bnd = Boundary(End("clamp"), End("free", force=tuple(P * u)))
        res = relax(rod, bnd, "newton", tol=None, rtol=1e-12)
        assert res.accepted, res.message
        tip = res.rod.nodes[-1]
        errs.append(tip @ u / exact - 1.0)
        assert abs(tip @ w) <= 1e-6 * exact  # round-off (a coupling would be O(1))
    assert abs(errs[-1]) < 1e-4, errs
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs


def test_anisotropic_scene_keys_build_the_rod():
    """rod.bending1/bending2/director in a scene: the rod's B is B1, its B2 the second
    profile, d1 the director on every edge, EA = 4 √(B1 B2)/r²; an oblique tip force splits
    into the two principal deflections."""
    B1, B2, P = 2.0, 0.5, 1e-4
    sc = scene_from_dict({
        "rod": {"length": L, "edges": 100, "bending1": B1, "bending2": "0.5 + 0*s",
                "twisting": 1.0, "radius": 0.01, "director": [0.0, 3.0, 0.0]},
        "boundary": {"start": "clamp", "end": "free", "end_force": [P, P, 0.0]},
        "solver": {"rtol": 1e-12},
    })
    assert sc.raw["rod"]["bending1"] == B1 and "bending" not in sc.raw["rod"]
    su = setup(sc)
    assert su.rod.anisotropic
    np.testing.assert_array_equal(su.rod.B, B1)
    np.testing.assert_array_equal(su.rod.B2, B2)
    np.testing.assert_allclose(su.rod.EA, 4 * np.sqrt(B1 * B2) / 0.01**2)
    d1, d2 = su.rod.material_frame()
    np.testing.assert_allclose(d1, np.tile([0, 1, 0], (100, 1)), atol=1e-15)
    np.testing.assert_allclose(d2, np.tile([-1, 0, 0], (100, 1)), atol=1e-15)
    res = relax(su.start, su.boundary, "newton", **sc.solver.options())
    assert res.accepted
    tip = res.rod.nodes[-1]
    # force along y = d1: deflection P/(3 B2); along x = −d2: P/(3 B1)
    assert abs(tip[1] / (P / (3 * B2)) - 1) < 1e-3
    assert abs(tip[0] / (P / (3 * B1)) - 1) < 1e-3
    # the same rod from a dict round trip of the resolved scene
    assert np.array_equal(setup(scene_from_dict(sc.raw)).rod.B2, su.rod.B2)


# ------------------------------------------------------------------ keys, files, reports
@pytest.mark.parametrize("path", NEW_BAD, ids=[p.stem for p in NEW_BAD])
def test_new_keys_bad_values_are_one_line_errors(capsys, path):
    """Every bad value of the new keys: exit 2 and one line naming the key and the value
    (the expected text is the corpus file's first line)."""
    expected = path.read_text().splitlines()[0].removeprefix("# expect: ")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err


def test_new_keys_are_documented_and_listed(capsys):
    assert main(["validate", "--keys"]) == 0
    out = capsys.readouterr().out
    for key in ("rod.bending1", "rod.bending2", "rod.director", "load.per_length"):
        assert f"`{key}`" in out


def test_relax_report_state_and_vtk_of_a_loaded_anisotropic_rod(tmp_path, monkeypatch):
    """derod relax: report.json's energy.load is −Σ w_i q(s_i)·x_i (the lumped node lengths
    written out here: zero on the outer clamp node, half an edge at the free end), the state
    carries B2, the frame and the load, and rod.vtu has B1 and B2."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(
        "[rod]\nlength = 1.0\nedges = 40\nbending1 = 1.0\nbending2 = 2.0\ntwisting = 1.0\n"
        "director = [1.0, 1.0, 0.0]\n"
        "[boundary]\nstart = \"clamp\"\nend = \"free\"\n"
        "[load]\nper_length = [0.5, \"-0.2*s/L\", 0.0]\n")
    assert main(["relax", "s.toml", "--out", "o", "--quiet"]) == 0
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    st = read_state(tmp_path / "o" / "state.npz")
    rod = st.rod
    assert st.version == FORMAT_VERSION and rod.anisotropic
    np.testing.assert_array_equal(rod.B2, 2.0)
    h = L / (40 - 0.5)
    s = -h / 2 + h * np.arange(41)
    w = np.full(41, h)
    w[0], w[-1] = 0.0, h / 2
    qs = np.column_stack([np.full(41, 0.5), -0.2 * s, np.zeros(41)])
    work = -float(np.sum(w[:, None] * qs * rod.nodes))
    assert abs(report["energy"]["load"] - work) <= 1e-12 * abs(work)
    parts = report["energy"]
    assert abs(parts["bend"] + parts["twist"] + parts["stretch"] + parts["load"]
               - parts["total"]) <= 1e-12 * abs(work)
    # the state's boundary keeps the load (an expression with its L)
    load = st.boundary.load
    np.testing.assert_allclose(load.values(s), qs, rtol=1e-15, atol=1e-17)
    d1, _ = rod.material_frame()
    assert abs(d1[0] @ np.array([1, 1, 0]) / np.sqrt(2) - 1) < 1e-6  # the clamped edge
    mesh = meshio.read(tmp_path / "o" / "rod.vtu")
    np.testing.assert_array_equal(mesh.cell_data["B1"][0], 1.0)
    np.testing.assert_array_equal(mesh.cell_data["B2"][0], 2.0)
    assert "B" not in mesh.cell_data


def test_state_round_trip_of_callable_loads_and_isotropic_rods(tmp_path):
    """A Python-callable load component is saved as node samples (linear interpolation on
    reading); an isotropic rod reads back with B2 None."""
    rod = Rod.straight(L, 10, 1.0, 1.0, boundary=Boundary(End("pin"), End("free")))
    load = LineLoad((1.0, lambda s: s**2, 0.0))
    save_state(tmp_path / "a.npz", rod, Boundary(End("pin"), End("free"), load=load))
    st = read_state(tmp_path / "a.npz")
    assert st.rod.B2 is None and not st.rod.anisotropic
    s = rod.arclength_nodes()
    np.testing.assert_allclose(st.boundary.load.values(s)[:, 1], s**2, rtol=1e-15)
    mid = 0.5 * (s[:-1] + s[1:])
    np.testing.assert_allclose(st.boundary.load.values(mid)[:, 1],
                               0.5 * (s[:-1] ** 2 + s[1:] ** 2), rtol=1e-15)


def test_an_override_of_one_bending_form_replaces_the_other():
    """--set rod.bending1=…/rod.bending2=… on a scene with rod.bending makes it anisotropic
    (overrides win over the base scene), and --set rod.bending=… makes it isotropic again;
    in the scene file itself both forms together stay an error."""
    from derod.scene import load_scene

    sc = load_scene("self_weight", overrides={"rod.bending1": 4.0, "rod.bending2": 1.0})
    assert sc.rod.bending2 is not None and "bending" not in sc.raw["rod"]
    back = scene_from_dict(sc.raw, overrides={"rod.bending": 2.0})
    assert back.rod.bending2 is None and "bending1" not in back.raw["rod"]
    np.testing.assert_array_equal(back.rod.bending, 2.0)


def test_state_versions_2_and_3(tmp_path):
    """Format 3 carries B2 (an anisotropic rod reads back with its B2 and frame); a format 2
    file (no B2) still reads, as an isotropic rod; a bad B2 is a one-line error naming it."""
    from derod.errors import DerodError

    rod = Rod.straight(L, 8, 1.0, 1.0, B2=np.linspace(2.0, 3.0, 8), director=(1.0, 1.0, 0.0))
    save_state(tmp_path / "v3.npz", rod, Boundary())
    st = read_state(tmp_path / "v3.npz")
    assert st.version == FORMAT_VERSION >= 3  # the current format (4: + closed rods) has B2
    np.testing.assert_array_equal(st.rod.B2, rod.B2)
    np.testing.assert_allclose(st.rod.material_frame()[0], rod.material_frame()[0], atol=1e-15)
    with np.load(tmp_path / "v3.npz") as z:
        arrays = {k: z[k] for k in z.files}
    old = dict(arrays, format_version=np.array(2))
    del old["B2"]
    np.savez(tmp_path / "v2.npz", **old)
    st2 = read_state(tmp_path / "v2.npz")
    assert st2.version == 2 and st2.rod.B2 is None
    bad = dict(arrays, B2=-arrays["B2"])
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(DerodError, match=r"array 'B2': must be positive on every edge") as e:
        read_state(tmp_path / "bad.npz")
    assert "\n" not in str(e.value)
    del bad["B2"]
    np.savez(tmp_path / "missing.npz", **bad)
    with pytest.raises(DerodError, match=r"array 'B2': is missing"):
        read_state(tmp_path / "missing.npz")


# ------------------------------------------------------------------ stability under loads
def greenhill_load(EA: float) -> float:
    """Greenhill's q L³/B (tests/classical_checks.py, shared with docs/validation.md)."""
    import classical_checks as cc

    return cc.greenhill_load(EA)


def _lowest_eigenvalue(rod, bnd):
    from derod.analysis.spectrum import spectrum

    res = relax(rod, bnd, "newton", tol=1e-11, max_iter=50)
    assert res.accepted, res.message
    return spectrum(res.rod, bnd, k=1, vectors=False, warn=False).eigenvalues[0]


def test_greenhill_self_weight_buckling_is_second_order():
    """A vertical column clamped at its foot, free at the top, under its own weight q along
    −z: the lowest eigenvalue of the Hessian (the load enters through the prestressed
    equilibrium; its own Hessian is zero) crosses zero at Greenhill's qL³/B = 7.837."""

    import classical_checks as cc

    exact = greenhill_load(4 * B / cc.GREENHILL_RADIUS**2)
    assert abs(greenhill_load(np.inf) - 7.8373) < 1e-4  # the classical value
    errs = [cc.greenhill_critical(n) / exact - 1 for n in (25, 50, 100)]
    assert abs(errs[-1]) < 1e-3, errs
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs


def test_anisotropic_column_buckles_about_its_soft_axis():
    """A compressed cantilever with B1 = 1, B2 = 3: the Euler load is π² min(B1, B2)/(4L²)
    (extensible: P (1 − P/EA)), and the buckling mode moves the tip along d2 (bending about
    d1, against B1)."""
    from scipy.optimize import brentq

    from derod.analysis.spectrum import spectrum

    r, B1, B2 = 0.005, 1.0, 3.0
    EA = 4 * np.sqrt(B1 * B2) / r**2
    c = np.pi**2 * B1 / (4 * L**2)
    exact = 0.5 * EA * (1 - np.sqrt(1 - 4 * c / EA))
    d1 = np.array([np.cos(0.4), np.sin(0.4), 0.0])
    errs = []
    for n in (25, 50, 100):
        rod = Rod.straight(L, n, B1, 1.0, radius=r, B2=B2, director=d1,
                           boundary=Boundary(End("clamp"), End("free")))
        crit = brentq(lambda P, rod=rod: _lowest_eigenvalue(
            rod, Boundary(End("clamp"), End("free", force=(0.0, 0.0, -P)))), 2.0, 3.0,
            xtol=1e-12)
        errs.append(crit / exact - 1)
    assert abs(errs[-1]) < 1e-3, errs
    assert all(3.5 <= r <= 4.5 for r in _ratios(errs)), errs
    bnd = Boundary(End("clamp"), End("free", force=(0.0, 0.0, -0.9 * exact)))
    res = relax(rod, bnd, "newton", tol=1e-11)
    tip = spectrum(res.rod, bnd, k=1).mode_displacement(res.rod, 0)[-1]
    d2 = np.cross([0.0, 0.0, 1.0], d1)
    assert abs(tip @ d2) >= 0.999 * np.linalg.norm(tip), (tip, d2)


@pytest.mark.slow
def test_a_load_below_the_round_off_tolerance_is_flagged():
    """2000 edges, qL³/B = 1e-3: the round-off floor sets the tolerance (3.6e-5) above the
    load lumped on one node (5e-7), so the residual cannot see the load: the result says so
    (here it is still right: the tip is qL⁴/(8B) to 1e-5)."""
    n, q = 2000, 1e-3
    rod = Rod.straight(L, n, B, B, boundary=Boundary(End("clamp"), End("free")))
    res = relax(rod, Boundary(End("clamp"), End("free"), load=(q, 0.0, 0.0)))
    assert res.accepted and res.limited_by == "round-off"
    assert "distributed load on one node (at most 5.0e-07) is below this tolerance" in res.message
    assert abs(res.rod.nodes[-1, 0] / (q * L**4 / (8 * B)) - 1) < 1e-5
    big = relax(Rod.straight(L, 50, B, B, boundary=Boundary(End("clamp"), End("free"))),
                Boundary(End("clamp"), End("free"), load=(q, 0.0, 0.0)))
    assert "distributed load" not in big.message


def test_the_outer_clamp_node_carries_no_load_and_is_not_evaluated():
    """q(s) = sqrt(s) is not finite at the outer node of a centred clamp (s = −h/2), which
    lies outside the rod and has weight 0: the scene is valid and the load acts on [0, L]
    only (its total is ∫0^L sqrt(s) ds = 2/3 to the quadrature's O(h^1.5) accuracy)."""
    sc = scene_from_dict({"rod": {"length": L, "edges": 400, "bending": B, "twisting": B},
                          "boundary": {"start": "clamp", "end": "free"},
                          "load": {"per_length": ["sqrt(s)", 0.0, 0.0]}})
    su = setup(sc)
    from derod.energy.rod_energy import lumped_load

    f = lumped_load(su.rod, su.boundary)
    assert f[0, 0] == 0.0
    assert abs(f[:, 0].sum() - 2.0 / 3.0) < 1e-3
