"""What users open: VTK files with active normals, internal force and moment fields and field
data; reports with the tip, the reactions and an energy that adds up; `derod show` on any
field. Physical fields are checked against solutions written here (the Lancret helix's constant
moment, an elastica cantilever solved by scipy), not against derod's own output."""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from scipy.integrate import solve_bvp

import derod
from derod.cli.main import main
from derod.energy.resultants import internal_resultants
from derod.scene import load_scene
from derod.scene.setup import setup


def relaxed(name: str, **overrides):
    su = setup(load_scene(name, overrides))
    res = derod.relax(su.rod if su.helix is not None else su.start, su.boundary)
    assert res.accepted, res.message
    return su, res.rod


def test_lancret_helix_carries_no_force_and_a_constant_moment():
    """Free-standing helix: n ≡ 0, |m| = √((kF(0) B(0))² + M3²) (docs/physics.md §2)."""
    M3, k0 = 0.05, 0.24
    exact = np.hypot(k0 * 1.0, M3)
    errs = []
    for n in (200, 400):
        su, rod = relaxed("fig1a", **{"rod.edges": n, "rod.length": 20.0})
        force, moment = internal_resultants(rod, su.boundary)
        assert np.max(np.linalg.norm(force, axis=1)) < 5e-3 * M3 * k0 * 100 / n
        err = np.max(np.abs(np.linalg.norm(moment, axis=1) - exact)) / exact
        errs.append(err)
        # the moment is constant in the lab frame: along the helix axis e_z
        np.testing.assert_allclose(moment[n // 2], exact * np.array([0, 0, 1]), atol=5e-4)
    assert errs[1] < 2e-4
    assert errs[0] / errs[1] > 3.0  # second order in h


def elastica_root_moment(PL2_B: float) -> float:
    """Root moment / (P L) of a cantilever (clamped along z at s = 0) under a dead tip force P
    along x: B φ'' = −P cos φ, φ(0) = 0, φ'(L) = 0 (φ: tangent angle from z toward x);
    the root moment is B φ'(0)."""
    a = PL2_B  # with L = B = 1

    def rhs(s, y):
        return np.vstack([y[1], -a * np.cos(y[0])])

    def bc(ya, yb):
        return np.array([ya[0], yb[1]])

    s = np.linspace(0.0, 1.0, 201)
    sol = solve_bvp(rhs, bc, s, np.vstack([0.3 * s, 0.3 * (1 - s)]), tol=1e-10)
    assert sol.success
    return float(sol.sol(0.0)[1] / a)


def test_cantilever_force_is_the_tip_load_and_the_root_moment_the_elastica():
    P = 0.5  # the packaged cantilever: L = B = 1, tip load 0.5 along x
    exact = elastica_root_moment(P) * P
    for n in (100, 400):
        su, rod = relaxed("cantilever", **{"rod.edges": n})
        force, moment = internal_resultants(rod, su.boundary)
        np.testing.assert_allclose(force, np.tile([P, 0, 0], (n, 1)), atol=1e-8)
        # the moment about y at the root: the support's reaction moment, sign included
        assert abs(moment[0, 1] - exact) < 3.0 / n * exact  # the clamp's O(h) offset at most
        assert moment[-1] == pytest.approx(np.zeros(3), abs=2.0 / n**2)  # free, unloaded end


def test_vtk_tube_has_active_outward_normals_and_field_data(tmp_path):
    vtk = pytest.importorskip("vtk")
    su, rod = relaxed("fig1a", **{"rod.edges": 60, "rod.length": 20.0})
    paths = derod.write_vtk(rod, tmp_path, su.helix, su.boundary, tube_radius=0.1,
                            field_data={"energy": 1.5})
    assert {p.name for p in paths} == {"rod.vtu", "rod.vtp", "tube.vtu", "closed_form.vtu"}
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(tmp_path / "tube.vtu"))
    reader.Update()
    grid = reader.GetOutput()
    normals = grid.GetPointData().GetNormals()
    assert normals is not None and normals.GetName() == "Normals"
    nv = np.array([normals.GetTuple3(i) for i in range(normals.GetNumberOfTuples())])
    pts = np.array([grid.GetPoint(i) for i in range(grid.GetNumberOfPoints())])
    np.testing.assert_allclose(np.linalg.norm(nv, axis=1), 1.0, atol=1e-12)
    ring = pts[: 61 * 16].reshape(61, 16, 3) - rod.nodes[:, None, :]
    assert np.all(np.einsum("ijk,ijk->ij", ring, nv[: 61 * 16].reshape(61, 16, 3)) > 0)
    # radius: 0.1 at s = 0 (B uniform here)
    np.testing.assert_allclose(np.linalg.norm(ring, axis=2), 0.1, rtol=1e-12)
    fd = grid.GetFieldData()
    assert fd.GetArray("energy").GetValue(0) == 1.5
    m = meshio.read(tmp_path / "rod.vtu")
    assert float(m.field_data["energy"][0]) == 1.5
    assert set(m.cell_data) >= {"force", "force_magnitude", "B", "C", "strain"}
    assert {"moment", "moment_magnitude"} <= set(m.point_data)
    assert "B" not in m.point_data  # per-edge values live in the cells only
    assert b"written by derod " + derod.__version__.encode() in (tmp_path / "rod.vtu").read_bytes()


def test_dynamics_series_frames_carry_their_time(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--method", "dynamics", "--max-iter", "20", "--quiet",
                 "--set", "solver.frame_every=5", "--out", "dyn"]) in (0, 1)
    from derod.output.vtk import read_series

    series = read_series(tmp_path / "dyn" / "dynamics.pvd")
    assert len(series) >= 2
    for t, frame in series:
        assert float(meshio.read(frame).field_data["TimeValue"][0]) == t


def test_dynamics_frames_carry_the_internal_force_and_moment(tmp_path, monkeypatch):
    """Every frame has the fields of rod.vtu, and the last one is the state the run ends on;
    there, at rest, the internal force on every edge is the dead tip load (0.5, 0, 0)
    (statics of a rod with no distributed load: n' = 0, n(L) = F) and the moment at the last
    vertex is small (m(L) = 0, m' = −t × n: |m| ≤ |F| h there)."""
    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--method", "dynamics", "--quiet",
                 "--set", "solver.frame_every=50", "--out", "dyn"]) == 0
    from derod.output.vtk import read_series

    series = read_series(tmp_path / "dyn" / "dynamics.pvd")
    first = meshio.read(series[0][1])
    assert {"force", "force_magnitude", "strain", "B"} <= set(first.cell_data)
    assert {"moment", "curvature", "d1", "s"} <= set(first.point_data)
    last = meshio.read(series[-1][1])
    final = meshio.read(tmp_path / "dyn" / "rod.vtu")
    force = last.cell_data["force"][0]
    moment = last.point_data["moment"]
    h = 1.0 / len(force)
    np.testing.assert_array_equal(last.points, final.points)  # the run ends on a frame
    np.testing.assert_allclose(force, np.tile([0.5, 0.0, 0.0], (len(force), 1)), atol=1e-4)
    assert np.linalg.norm(moment[-1]) <= 0.5 * h + 1e-6
    assert np.linalg.norm(first.cell_data["force"][0] - [0.5, 0, 0], axis=1).max() > 1e-3


def test_report_has_tip_reactions_and_an_energy_that_adds_up(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--quiet", "--out", "c"]) == 0
    r = json.loads((tmp_path / "c" / "report.json").read_text())
    en = r["energy"]
    assert en["total"] == pytest.approx(en["bend"] + en["twist"] + en["stretch"] + en["load"],
                                        rel=1e-12, abs=1e-15)
    assert en["load"] < 0  # the dead load did work
    assert set(r["reactions"]) == {"start"}  # the free end has none
    np.testing.assert_allclose(r["reactions"]["start"]["force"], [-0.5, 0, 0], atol=1e-9)
    assert len(r["tip"]) == 3
    # pinned ends: a force and no moment
    assert main(["relax", "cantilever", "--quiet", "--out", "p", "--set", "boundary.start=pin",
                 "--set", "boundary.end=pin", "--set", "boundary.end_force=[0, 0, 0]"]) == 0
    r = json.loads((tmp_path / "p" / "report.json").read_text())
    assert set(r["reactions"]) == {"start", "end"}
    assert r["reactions"]["end"]["moment"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("field", ["strain", "force", "moment", "d1_x", "B"])
def test_show_draws_cell_fields_and_vector_magnitudes(tmp_path, monkeypatch, field):
    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--quiet", "--out", "c", "--no-meshes"]) == 0
    png = tmp_path / f"{field}.png"
    assert main(["show", "c/state.npz", "--png", str(png), "--field", field, "--dpi", "40",
                 "--size", "4", "3", "--view", "10", "30"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_show_refuses_an_unknown_field_and_bad_sizes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--quiet", "--out", "c", "--no-meshes"]) == 0
    capsys.readouterr()
    assert main(["show", "c/state.npz", "--png", "x.png", "--field", "forse"]) == 2
    assert "did you mean 'force'" in capsys.readouterr().err
    assert main(["show", "c/state.npz", "--png", "x.png", "--dpi", "0"]) == 2
    assert not (tmp_path / "x.png").exists()


def test_plot_rod_returns_a_figure():
    from matplotlib.figure import Figure

    su, rod = relaxed("cantilever")
    fig = derod.plot_rod(rod, "moment", boundary=su.boundary)
    assert isinstance(fig, Figure)
