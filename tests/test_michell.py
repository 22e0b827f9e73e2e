"""Michell's criterion for a twisted ring, through ``derod stability --sweep rod.twist=…``, and
closed rods at the scene, CLI, state-file and VTK level.

Michell (1889; Zajac 1962, Goriely 2006, docs/physics.md §9): a naturally straight isotropic
ring of bending stiffness B, twisting stiffness C and twist density τ (torsional moment
M3 = C τ, radius R = L/2π) is stable iff M3 R / B < √3, i.e. iff its total twist
Tw = τL/2π is below

    Tw_c = √3 · B / C   turns.

The threshold is written here from that formula, not from derod's output.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from derod.cli.main import main

RING = """title = "twisted ring"
[rod]
length = {length}
edges = {edges}
bending = {B}
twisting = {C}
closed = true
twist = {twist}
"""


def michell_twist(B: float, C: float) -> float:
    """Critical total twist (turns) of an isotropic ring: Tw_c = √3 B/C."""
    return math.sqrt(3.0) * B / C


@pytest.mark.parametrize("B, C", [(1.0, 1.0), (1.0, 0.6)])
@pytest.mark.slow
def test_michell_threshold_by_the_stability_sweep(tmp_path, capsys, B, C):
    """Stable (Morse index 0 on the complement of the 7 zero modes) below Tw_c, unstable
    (index 2: the critical mode is double, the ring's rotational symmetry) above; the located
    crossing within 0.5 % of √3 B/C at N = 200."""
    tc = michell_twist(B, C)
    scene = tmp_path / "ring.toml"
    scene.write_text(RING.format(length=2 * math.pi * 1.3, edges=200, B=B, C=C, twist=1.0))
    out = tmp_path / "out"
    lo, hi = 0.8 * tc, 1.2 * tc
    rc = main(["stability", str(scene), "--sweep", f"rod.twist={lo}:{hi}:5", "--out", str(out),
               "--quiet", "--modes", "3"])
    assert rc == 0, capsys.readouterr()
    report = json.loads((out / "stability.json").read_text())
    sw = report["sweep"]
    values = np.array(sw["values"])
    index = np.array(sw["morse_index"])
    assert all(sw["converged"])
    assert np.all(index[values < tc] == 0) and np.all(index[values > tc] == 2)
    crit = report["critical"]
    assert len(crit) == 1 and crit[0]["direction"] == "loss" and crit[0]["resolved"]
    assert abs(crit[0]["value"] - tc) <= 5e-3 * tc
    # one point: the zero modes the index is counted without (3 translations, 3 rotations,
    # the uniform twist of an isotropic naturally straight ring)
    rc = main(["stability", str(scene), "--set", f"rod.twist={0.9 * tc}", "--out",
               str(tmp_path / "one"), "--quiet", "--modes", "3"])
    assert rc == 0
    one = json.loads((tmp_path / "one" / "stability.json").read_text())
    assert one["nullity"] == 7 and "twist" in one["symmetries"] and one["morse_index"] == 0


@pytest.mark.slow
def test_discrete_michell_threshold_converges_at_second_order():
    """The discrete threshold approaches the continuum one as N grows: the error ratio of
    N = 50, 100, 200 (differences, which cancel the O(B/EA) extensibility offset) is ≈ 4."""
    from scipy.optimize import brentq

    from derod.analysis.spectrum import spectrum
    from derod.model.boundary import Boundary
    from derod.model.rod import Rod

    tc = michell_twist(1.0, 1.0)

    def lowest(tw: float, n: int) -> float:
        sp = spectrum(Rod.ring(2 * math.pi, n, 1.0, 1.0, twist=tw), Boundary(), k=1,
                      vectors=False, warn=False)
        return float(sp.eigenvalues[0])

    roots = [brentq(lowest, 0.9 * tc, 1.1 * tc, args=(n,), xtol=1e-9) for n in (50, 100, 200)]
    d1, d2 = roots[0] - roots[1], roots[1] - roots[2]
    assert 3.5 < d1 / d2 < 4.5
    assert abs(roots[2] - tc) < 1e-3 * tc


# ----------------------------------------------------------------------------- scene keys
@pytest.mark.parametrize("extra, needle", [
    ("closed = 1", "rod.closed: expected true or false, got 1"),
    ('closed = "yes"', "rod.closed: expected true or false"),
    ('twist = "a lot"', "rod.twist: expected a number"),
    ("twist = inf", "rod.twist: expected a finite number"),
    ("twist = 1e9", "rod.twist: at most 1e6 turns"),
])
def test_bad_closed_keys_are_one_line_errors(tmp_path, capsys, extra, needle):
    text = RING.format(length=1.0, edges=20, B=1.0, C=1.0, twist=0.5)
    text = "\n".join(line for line in text.splitlines()
                     if not line.startswith(extra.split(" ")[0] + " ")) + "\n" + extra + "\n"
    (tmp_path / "s.toml").write_text(text)
    assert main(["validate", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


@pytest.mark.parametrize("extra, needle", [
    ("[lancret]\nM3 = 0.1\nkappa0 = 0.2\n", "[lancret] conflicts with rod.closed = true"),
    ('[boundary]\nstart = "clamp"\n', "boundary.start = 'clamp': a closed rod"),
    ("[boundary]\nend_force = [1.0, 0.0, 0.0]\n", "boundary.end_force = [1.0, 0.0, 0.0]: a closed"),
    ("[load]\nper_length = [0.0, 0.0, -1.0]\n", "[load] conflicts with rod.closed = true"),
    ("director = [0.0, 1.0, 0.0]\n", "rod.director = [0.0, 1.0, 0.0] conflicts with rod.closed"),
])
def test_closed_rods_refuse_lancret_and_ends(tmp_path, capsys, extra, needle):
    (tmp_path / "s.toml").write_text(RING.format(length=1.0, edges=20, B=1.0, C=1.0, twist=0.5)
                                     + extra)
    assert main(["validate", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_twist_needs_a_closed_rod(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[rod]\nlength = 1.0\nedges = 10\nbending = 1.0\n'
                                     'twisting = 1.0\ntwist = 0.5\n')
    assert main(["validate", str(tmp_path / "s.toml")]) == 2
    assert "rod.twist = 0.5 needs rod.closed = true" in capsys.readouterr().err


def test_closed_shape_from_a_file(tmp_path, capsys):
    """A closed polygon from rod.shape: (edges, 3) nodes; edges + 1 rows refused."""
    n = 30
    phi = 2 * np.pi * np.arange(n) / n
    ellipse = np.column_stack([1.5 * np.cos(phi), np.sin(phi), 0.1 * np.sin(2 * phi)])
    np.save(tmp_path / "ring.npy", ellipse)
    np.save(tmp_path / "bad.npy", np.vstack([ellipse, ellipse[:1]]))
    base = RING.format(length=8.0, edges=n, B=1.0, C=1.0, twist=0.25)
    (tmp_path / "s.toml").write_text(base + 'shape = "ring.npy"\n')
    (tmp_path / "b.toml").write_text(base + 'shape = "bad.npy"\n')
    assert main(["validate", str(tmp_path / "b.toml")]) == 2
    assert "expected edges = 30 (a closed rod)" in capsys.readouterr().err
    out = tmp_path / "out"
    assert main(["relax", str(tmp_path / "s.toml"), "--out", str(out), "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"]
    # the start has Tw = rod.twist and the writhe of its shape; Călugăreanu's Lk = Tw + Wr is
    # what the closure conserves (the ellipse relaxes to a circle, Wr → 0, Tw → Lk)
    from derod.analysis.writhe import writhe_of_polygon

    lk = 0.25 + writhe_of_polygon(ellipse)
    c = rep["closed"]
    assert c["link_turns"] == pytest.approx(lk, abs=1e-10)
    assert c["twist_turns"] + c["writhe"] == pytest.approx(lk, abs=1e-10)
    assert abs(c["writhe"]) < 1e-6 and c["twist_turns"] == pytest.approx(lk, abs=1e-6)


# ----------------------------------------------------------------------------- state and VTK
def test_state_of_a_closed_rod_resumes_and_open_closed_mismatch_is_refused(tmp_path, capsys):
    ring = tmp_path / "ring.toml"
    ring.write_text(RING.format(length=2 * math.pi, edges=40, B=1.0, C=1.0, twist=1.2)
                    + "[start]\nperturbation = 0.01\n")
    out = tmp_path / "a"
    assert main(["relax", str(ring), "--out", str(out), "--quiet"]) == 0
    from derod.output.state import load_state

    rod, _, _ = load_state(out / "state.npz")
    assert rod.closed and rod.n_edges == 40 and rod.nodes.shape == (40, 3)
    assert rod.closure == pytest.approx(2 * math.pi * 1.2)
    assert main(["relax", str(ring), "--out", str(tmp_path / "b"), "--quiet",
                 "--set", f"start.state={out / 'state.npz'}"]) == 0
    opened = tmp_path / "open.toml"
    opened.write_text("[rod]\nlength = 6.0\nedges = 40\nbending = 1.0\ntwisting = 1.0\n"
                      f'[start]\nstate = "{out / "state.npz"}"\n')
    assert main(["relax", str(opened), "--out", str(tmp_path / "c"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is of a closed rod, the scene's rod is open (rod.closed = false)" in err


def test_vtk_of_a_closed_rod_closes(tmp_path):
    """Read back with vtk: the polyline has N points and N cells, the last one (N−1, 0); the
    tube has one ring of 16 points per node and no boundary edge (a closed surface)."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    ring = tmp_path / "ring.toml"
    n = 48
    ring.write_text(RING.format(length=2 * math.pi, edges=n, B=1.0, C=1.0, twist=0.3))
    out = tmp_path / "o"
    assert main(["relax", str(ring), "--out", str(out), "--quiet"]) == 0
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(out / "rod.vtu"))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == n and grid.GetNumberOfCells() == n
    last = grid.GetCell(n - 1)
    assert (last.GetPointId(0), last.GetPointId(1)) == (n - 1, 0)
    pts = vtk_to_numpy(grid.GetPoints().GetData())
    radius = np.linalg.norm(pts - pts.mean(axis=0), axis=1)
    assert np.allclose(radius, (2 * math.pi / n) / (2 * math.sin(math.pi / n)), rtol=1e-9)
    curv = vtk_to_numpy(grid.GetPointData().GetArray("curvature"))
    assert np.isfinite(curv).all()

    reader.SetFileName(str(out / "tube.vtu"))
    reader.Update()
    assert reader.GetOutput().GetNumberOfPoints() == 16 * n
    surface = vtk.vtkGeometryFilter()
    surface.SetInputData(reader.GetOutput())
    clean = vtk.vtkCleanPolyData()
    clean.SetInputConnection(surface.GetOutputPort())
    clean.SetTolerance(1e-9)
    edges = vtk.vtkFeatureEdges()
    edges.SetInputConnection(clean.GetOutputPort())
    edges.BoundaryEdgesOn()
    edges.FeatureEdgesOff()
    edges.NonManifoldEdgesOn()
    edges.ManifoldEdgesOff()
    edges.Update()
    assert clean.GetOutput().GetNumberOfCells() == 2 * n * 16
    assert edges.GetOutput().GetNumberOfCells() == 0


@pytest.mark.slow
def test_buckled_ring_by_branch_switching():
    """The branch that leaves the circle at Michell's point, found by amplitude control
    (derod/analysis/bifurcation.py): equilibria distinct from the circle, a pitchfork
    (Lk_c − Lk ∝ ε²) bending to links below the threshold (subcritical, as Michell's
    instability is: no stable buckled ring near the circle, Morse index 1 on the branch), the
    writhe growing with the amplitude with the sign of the twist, Tw + Wr = Lk (Călugăreanu), and
    an energy above the circle's of the same link, C(2πLk)²/(2L) + N B (2 tan(π/N))²/(2h)
    (the branch is the barrier between the circle and the collapse)."""
    from scipy.optimize import brentq

    from derod.analysis.bifurcation import buckled_ring_branch
    from derod.analysis.spectrum import spectrum
    from derod.model.boundary import Boundary
    from derod.model.rod import Rod

    n, L, B, C = 100, 2 * math.pi, 1.0, 1.0

    def lowest(tw: float) -> float:
        return float(spectrum(Rod.ring(L, n, B, C, twist=tw), Boundary(), k=1, vectors=False,
                              warn=False).eigenvalues[0])

    tc = michell_twist(B, C)
    lc = brentq(lowest, 0.95 * tc, 1.05 * tc, xtol=1e-12)
    assert abs(lc - tc) < 5e-3 * tc
    eps = np.array([0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 2.4])
    pts = buckled_ring_branch(Rod.ring(L, n, B, C, twist=lc), lc, eps)
    assert len(pts) == eps.size
    link = np.array([p.link for p in pts])
    wr = np.array([p.writhe for p in pts])
    assert all(p.residual <= 1e-9 for p in pts)
    assert all(not p.self_intersecting for p in pts)
    # unstable: exactly one clearly negative direction (eigenvalues in units B/(ρR⁴) = 1).
    # Besides the 7 exact zero modes the buckled ring has an 8th near-zero eigenvalue
    # (|λ| ≲ 3e-9, sliding the material along the curve: a symmetry of the continuum, not
    # of the discrete rod), which the zero-mode detection does not always separate, so the
    # count uses a threshold of 1e-6 instead of the spectrum's own index
    for p in pts:
        ev = spectrum(p.rod, Boundary(), k=3, vectors=False, warn=False).eigenvalues
        assert np.sum(ev < -1e-6) == 1
    drop = lc - link
    assert np.all(drop > 0) and np.all(np.diff(link) < 0)  # subcritical: Lk < Lk_c
    assert drop[1] / drop[0] == pytest.approx(4.0, rel=0.05)  # pitchfork: ∝ ε²
    assert np.all(wr > 0) and np.all(np.diff(wr) > 0)
    for p in pts:
        assert p.twist + p.writhe == pytest.approx(p.link, abs=1e-10)
        h = L / n
        e_circle = C * (2 * math.pi * p.link) ** 2 / (2 * L) + n * B * (2 * math.tan(
            math.pi / n)) ** 2 / (2 * h)
        assert p.energy > e_circle
        assert np.max(np.abs(p.rod.nodes[:, 2] - p.rod.nodes[:, 2].mean())) > 1e-3  # not planar


@pytest.mark.slow
def test_closed_scene_through_sweep_show_export_and_every_solver(tmp_path, capsys):
    """derod sweep over rod.twist (stable below Tw_c, index 2 above), derod show and export of a
    closed state, and relax by dynamics (newton is used above) reach the twisted circle."""
    (tmp_path / "sweep.toml").write_text(
        'base = "michell"\nrun = ["relax", "stability"]\n[set]\n"rod.edges" = 60\n'
        '[vary]\n"rod.twist" = [1.0, 2.0]\n', encoding="utf-8")
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--workers", "0", "--quiet",
                 "--out", str(tmp_path / "sweep.jsonl")]) == 0
    rows = [json.loads(x) for x in (tmp_path / "sweep.jsonl").read_text().splitlines()]
    got = {r["params"]["rod.twist"]: r["stability"]["morse_index"] for r in rows}
    assert got == {1.0: 0, 2.0: 2}  # Tw_c = √3 B/C = 1.732
    out = tmp_path / "dyn"
    assert main(["relax", "michell", "--out", str(out), "--quiet", "--set", "rod.edges=60",
                 "--set", "solver.method=dynamics", "--set", "solver.max_iter=2000"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"] and rep["method"] == "dynamics"
    L = 2 * math.pi
    assert rep["energy"]["twist"] == pytest.approx((2 * math.pi * 1.5) ** 2 / (2 * L), rel=1e-9)
    assert main(["show", str(out / "state.npz"), "--png", str(tmp_path / "ring.png"),
                 "--field", "twist"]) == 0
    assert (tmp_path / "ring.png").stat().st_size > 0
    assert main(["export", str(out / "state.npz"), "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "tube.vtu").exists()
