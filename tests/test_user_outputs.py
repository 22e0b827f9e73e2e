"""What a new user meets (issue 30, items 6, 7, 9, 10): outputs under ./results, never in the
source tree; figures not clipped and shown in notebooks; ParaView files that work as opened
(one polyline for the Tube filter, tubes for dynamics frames, branch ends with every field);
sweeps named by their parameters and serial when small; and the conveniences (state I/O,
scene templates, logging, a rod given by its material)."""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import meshio
import numpy as np
import pytest
from matplotlib.figure import Figure

import derod
from derod.cli.main import main
from derod.scene import load_scene
from derod.scene.setup import setup

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


# --------------------------------------------------------------------------------------------
# 6. default outputs under ./results, never into the source tree


def test_a_sweep_without_output_results_writes_under_the_current_directory(tmp_path,
                                                                             monkeypatch):
    from derod.sweep import load_sweep

    src = tmp_path / "src"
    src.mkdir()
    (src / "study.toml").write_text('base = "fig1a"\n[vary]\n"rod.length" = [10.0]\n')
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    spec = load_sweep(src / "study.toml")
    assert spec.results == work / "results" / "study.jsonl"


@pytest.mark.parametrize("path", sorted((EXAMPLES / "sweeps").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_the_shipped_sweeps_write_nothing_next_to_themselves(path, tmp_path, monkeypatch):
    from derod.sweep import load_sweep

    monkeypatch.chdir(tmp_path)
    spec = load_sweep(path)
    assert spec.results.is_relative_to(tmp_path), spec.results
    assert spec.mesh_dir is None or spec.mesh_dir.is_relative_to(tmp_path)


def _fake_stability(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "stability_a.json").write_text(json.dumps({
        "scene": "fig1a", "lengths": [5.0, 10.0, 15.0],
        "eigenvalues": [[1.0, 2.0], [0.1, 1.0], [-0.1, 0.5]],
        "critical": [{"value": 12.5}],
        "intrinsic": [{"fraction": 0.0, "first_critical": 12.5},
                      {"fraction": 1.0, "first_critical": None}]}))


@pytest.mark.slow  # subprocesses / a continuation: tens of seconds on a loaded machine
def test_helix_stability_plot_writes_into_its_results_folder_not_docs(tmp_path):
    """`plot --out DIR` draws into DIR, never into docs/ (its figures are copied there by
    hand)."""
    _fake_stability(tmp_path / "mine")
    _fake_stability(tmp_path / "results" / "helix_stability")
    script = str(EXAMPLES / "helix_stability.py")
    env = {"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}
    for argv, where in ((["plot", "--out", "mine"], tmp_path / "mine"),
                        (["plot"], tmp_path / "results" / "helix_stability")):
        proc = subprocess.run([sys.executable, script, *argv], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert {p.name for p in where.glob("*.png")} == {"stability_length.png",
                                                         "stability_intrinsic.png"}
    assert not (tmp_path / "docs").exists()


# --------------------------------------------------------------------------------------------
# 7. notebooks: figures shown inline, never clipped; derod.sweep vs derod.stability_sweep


def test_saved_figures_are_cropped_to_everything_drawn(tmp_path):
    """Axes filling the figure put the tick labels and axis labels outside it: the PNG must
    still hold them (bbox_inches="tight"), so it is larger than the figure."""
    from matplotlib.image import imread

    from derod.output.figures import save_figure

    fig = Figure(figsize=(3.0, 2.0))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("a long x label")
    ax.set_ylabel("a long y label")
    img = imread(save_figure(fig, tmp_path / "f.png", dpi=50))
    assert img.shape[1] > 3.0 * 50 and img.shape[0] > 2.0 * 50, img.shape


def _examples_common():
    spec = importlib.util.spec_from_file_location("derod_examples_common",
                                                  EXAMPLES / "_common.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_examples_show_their_figures_in_a_notebook(tmp_path, monkeypatch):
    shown: list = []

    class Image:
        def __init__(self, data: bytes, format: str):
            self.data, self.format = data, format

    ipython = types.ModuleType("IPython")
    display = types.ModuleType("IPython.display")
    display.Image, display.display = Image, shown.append
    ipython.display = display
    common = _examples_common()
    fig = Figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1])
    common.save_and_show(fig, tmp_path / "script.png")  # a script: nothing shown
    assert shown == [] and (tmp_path / "script.png").is_file()
    ipython.get_ipython = lambda: object()  # a kernel
    monkeypatch.setitem(sys.modules, "IPython", ipython)
    monkeypatch.setitem(sys.modules, "IPython.display", display)
    common.save_and_show(fig, tmp_path / "kernel.png")
    assert len(shown) == 1 and shown[0].data[:8] == b"\x89PNG\r\n\x1a\n"
    assert shown[0].data == (tmp_path / "kernel.png").read_bytes()


def test_every_example_figure_is_saved_and_shown():
    for path in sorted(EXAMPLES.glob("0*.py")):
        text = path.read_text(encoding="utf-8")
        if "Figure(" in text or "plot_rod(" in text:
            assert "save_and_show(" in text and "save_figure(" not in text, path.name


def test_helix_stability_is_a_percent_format_notebook():
    text = (EXAMPLES / "helix_stability.py").read_text(encoding="utf-8")
    assert text.startswith("# %% [markdown]") and text.count("\n# %%") >= 2


@pytest.mark.slow  # subprocesses / a continuation: tens of seconds on a loaded machine
def test_the_sweep_subpackage_and_the_stability_sweep_do_not_clash():
    """Example 06 (derod.sweep, the subpackage) then 03 (the stability sweep) in one kernel."""
    code = (
        "import types, derod\n"
        "from derod.sweep import run_sweep\n"
        "from derod.scene.family import scene_family\n"
        "assert isinstance(derod.sweep, types.ModuleType) and derod.sweep.run_sweep is run_sweep\n"
        "fam = scene_family(derod.load_scene('fig1a', {'rod.edges': 30, 'rod.length': 10.0}),"
        " 'rod.length')\n"
        "pts = derod.stability_sweep(fam, [10.0, 11.0], k=2)\n"
        "assert [p.value for p in pts] == [10.0, 11.0]\n"
        "from derod.analysis.critical import sweep\n"
        "assert derod.stability_sweep is sweep and isinstance(derod.sweep, types.ModuleType)\n"
        "assert 'stability_sweep' in derod.__all__ and 'sweep' not in derod.__all__\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


# --------------------------------------------------------------------------------------------
# 9. ParaView: one polyline, end values, dynamics frames, branch ends; sweeps


def _vtk_array(data, name: str) -> np.ndarray:
    from vtk.util.numpy_support import vtk_to_numpy

    arr = data.GetArray(name)
    assert arr is not None, name
    return vtk_to_numpy(arr)


@pytest.mark.parametrize("name", ["fig1b", "michell"])
def test_rod_vtp_is_one_polyline_that_the_tube_filter_takes(tmp_path, name):
    vtk = pytest.importorskip("vtk")
    from derod.output.rod_vtk import node_fields

    su = setup(load_scene(name, {"rod.edges": 40}))
    rod = su.rod
    paths = derod.write_vtk(rod, tmp_path, su.helix, su.boundary)
    assert tmp_path / "rod.vtp" in paths
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(tmp_path / "rod.vtp"))
    reader.Update()
    poly = reader.GetOutput()
    n_pts = rod.nodes.shape[0]
    assert poly.GetNumberOfCells() == 1 and poly.GetCellType(0) == vtk.VTK_POLY_LINE
    ids = poly.GetCell(0).GetPointIds()
    ring = [ids.GetId(i) for i in range(ids.GetNumberOfIds())]
    assert ring == list(range(n_pts)) + ([0] if rod.closed else [])
    pts = np.array([poly.GetPoint(i) for i in range(n_pts)])
    np.testing.assert_array_equal(pts, rod.nodes)
    expected = node_fields(rod, su.helix, su.boundary)
    for key in ("s", "curvature", "torsion", "twist", "force", "moment", "B", "strain", "d1"):
        np.testing.assert_array_equal(_vtk_array(poly.GetPointData(), key), expected[key])
    tube = vtk.vtkTubeFilter()  # directly on the file, no Extract Surface
    tube.SetInputConnection(reader.GetOutputPort())
    tube.SetRadius(0.05)
    tube.SetNumberOfSides(8)
    tube.Update()
    out = tube.GetOutput()
    assert out.GetNumberOfPoints() >= 8 * n_pts and out.GetNumberOfCells() >= 1
    s = _vtk_array(out.GetPointData(), "s")  # the point data survives the tube
    assert s.min() == expected["s"].min() and s.max() == expected["s"].max()


def test_only_the_end_nodes_lack_a_torsion_and_it_matches_the_closed_form():
    """The torsion lives on interior edges; at nodes 1 and N−1 it is that of the single defined
    neighbour edge (not NaN as before), within the discretization error of tauF."""
    from derod.output.rod_vtk import rod_fields

    su = setup(load_scene("fig1b", {"rod.edges": 200, "rod.length": 20.0}))
    pd, _ = rod_fields(su.rod, su.helix, su.boundary)
    tors = pd["torsion"]
    assert np.isnan(tors[0]) and np.isnan(tors[-1])
    assert np.all(np.isfinite(tors[1:-1]))
    s = su.rod.arclength_nodes()
    tau = su.helix.tauF(s[1:-1])
    assert np.max(np.abs(tors[1:-1] - tau)) < 1e-2 * np.max(np.abs(tau))


def test_dynamics_frames_step_by_index_carry_their_time_and_have_tubes(tmp_path, monkeypatch):
    from derod.output.vtk import read_series

    monkeypatch.chdir(tmp_path)
    assert main(["relax", "cantilever", "--method", "dynamics", "--max-iter", "30", "--quiet",
                 "--set", "solver.frame_every=5", "--out", "dyn"]) in (0, 1)
    lines = read_series(tmp_path / "dyn" / "dynamics.pvd")
    tubes = read_series(tmp_path / "dyn" / "dynamics_tube.pvd")
    assert len(lines) == len(tubes) >= 3
    assert [t for t, _ in lines] == [float(k) for k in range(len(lines))]
    assert [t for t, _ in tubes] == [float(k) for k in range(len(tubes))]
    times = []
    for (k, line), (_, tube) in zip(lines, tubes, strict=True):
        m, tm = meshio.read(line), meshio.read(tube)
        assert float(m.field_data["frame"][0]) == k == float(tm.field_data["frame"][0])
        times.append(float(m.field_data["time"][0]))
        assert float(tm.field_data["time"][0]) == times[-1]
        assert tm.cells[0].type == "triangle" and "curvature" in tm.point_data
        # the tube's first ring is around the frame's first node
        ring = tm.points[:16] - m.points[0]
        assert np.allclose(np.linalg.norm(ring, axis=1), np.linalg.norm(ring, axis=1)[0])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)


@pytest.mark.slow  # subprocesses / a continuation: tens of seconds on a loaded machine
def test_continuation_branch_ends_carry_the_fields_of_rod_vtu(tmp_path):
    """Below the Euler load (π²/4) the cantilever stays straight: the internal force on every
    edge is the end load, −λ e_z (n' = 0, n(L) = F), at the branch end's λ."""
    scene = tmp_path / "cant.toml"
    scene.write_text('[rod]\nlength = 1.0\nedges = 20\nbending = 1.0\ntwisting = 1.0\n'
                     '[boundary]\nstart = "clamp"\nend = "free"\n')
    out = tmp_path / "c"
    assert main(["stability", str(scene), "--continue", "boundary.end_force=0:1",
                 "--quiet", "--out", str(out)]) == 0
    m = meshio.read(out / "branch_0_end.vtu")
    assert {"s", "curvature", "torsion", "twist", "moment", "d1"} <= set(m.point_data)
    assert {"force", "strain", "B", "C", "edge_length"} <= set(m.cell_data)
    lam = float(m.field_data["boundary.end_force"][0])  # the last point: at or past 1
    assert 1.0 <= lam < 1.1
    force = m.cell_data["force"][0]
    np.testing.assert_allclose(force, np.tile([0.0, 0.0, -lam], (20, 1)), atol=1e-8)


def test_mesh_folders_are_named_by_the_parameters_safely():
    from derod.sweep.store import mesh_folder

    assert mesh_folder({"rod.length": 10.0, "lancret.M3": 0.05}, "ab" * 20) == \
        "rod.length=10.0_lancret.M3=0.05"
    assert mesh_folder({"rod.edges": 40}, "c" * 40) == "rod.edges=40"
    weird = mesh_folder({"rod.shape": "../x/y.npy"}, "d" * 40)
    assert "/" not in weird and not weird.startswith(".") and weird.endswith("_" + "d" * 12)
    other = mesh_folder({"rod.shape": "../x/y!npy"}, "e" * 40)
    assert other != weird  # the same sanitized text: told apart by the case id
    assert mesh_folder({}, "f" * 40) == "case_" + "f" * 12
    long = mesh_folder({"rod.bending": "1 + " * 60 + "s"}, "9" * 40)
    assert len(long) <= 100 + 13


def test_a_small_default_sweep_runs_serially(tmp_path, monkeypatch, capsys):
    import derod.sweep.run as run_mod
    from derod.sweep import run_sweep, sweep_from_dict

    def no_cluster(*args, **kwargs):
        raise AssertionError("a small sweep started a cluster")

    monkeypatch.setattr(run_mod, "_run_distributed", no_cluster)
    spec = sweep_from_dict({"base": "fig1a", "set": {"rod.edges": 30},
                            "vary": {"rod.length": [10.0, 11.0, 12.0]}},
                           results=tmp_path / "r.jsonl")
    summary = run_sweep(spec, progress=False)  # no workers given
    assert summary.ok and summary.workers == 0 and "cluster" in summary.why_serial
    assert len(summary.records) == 3
    assert run_mod.cluster_pays(100, 5.0, 2)  # 250 s saved
    assert not run_mod.cluster_pays(3, 0.5, 2)  # 0.75 s saved < the start-up
    assert not run_mod.cluster_pays(100, 5.0, 1)  # one core
    assert main(["sweep", "--help"]) == 0
    assert "serially when" in " ".join(capsys.readouterr().out.split())


# --------------------------------------------------------------------------------------------
# 10. conveniences


def test_load_state_and_save_state_are_exported_and_round_trip(tmp_path):
    assert {"load_state", "save_state"} <= set(derod.__all__)
    su = setup(load_scene("cantilever"))
    path = derod.save_state(tmp_path / "s.npz", su.rod, su.boundary, {"title": "x"})
    rod, boundary, scene = derod.load_state(path)
    np.testing.assert_array_equal(rod.nodes, su.rod.nodes)
    assert boundary == su.boundary and scene == {"title": "x"}
    assert derod.load_state.__doc__ and derod.save_state.__doc__


def test_scenes_name_prints_a_template_that_loads(tmp_path, capsys, monkeypatch):
    assert main(["scenes", "cantilever"]) == 0
    text = capsys.readouterr().out
    shipped = (ROOT / "scenes" / "cantilever.toml").read_text(encoding="utf-8")
    assert text.rstrip("\n") == shipped.rstrip("\n")
    (tmp_path / "mine.toml").write_text(text)
    mine, packaged = load_scene(tmp_path / "mine.toml"), load_scene("cantilever")
    assert mine.raw["rod"] == packaged.raw["rod"]
    assert main(["scenes", "cantilevr"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cantilever" in err and "cantilevr" in err


def test_verbose_logs_through_the_standard_logger_and_leaves_no_handler(tmp_path, capsys):
    before = list(logging.getLogger("derod").handlers)
    assert main(["relax", "cantilever", "--quiet", "-v", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "derod: INFO: derod.solvers.relax: relax: newton, 50 edges" in err
    assert "converged after" in err
    assert logging.getLogger("derod").handlers == before
    assert main(["relax", "cantilever", "--quiet", "--out", str(tmp_path / "p")]) == 0
    assert "INFO" not in capsys.readouterr().err


E, NU, R = 2.0e5, 0.3, 0.02


def _section():
    """B = E I, C = G J, EA = E A of a solid circular section, written out here."""
    G = E / (2.0 * (1.0 + NU))
    inertia = math.pi * R**4 / 4.0
    return E * inertia, G * 2.0 * inertia, E * math.pi * R**2


def test_a_rod_given_by_its_material_is_the_rod_of_its_stiffnesses(tmp_path):
    B, C, EA = _section()
    by_material = load_scene("cantilever", {"rod.E": E, "rod.poisson": NU, "rod.radius": R})
    by_stiffness = load_scene("cantilever", {"rod.bending": B, "rod.twisting": C,
                                             "rod.stretching": EA, "rod.radius": R})
    G = E / (2.0 * (1.0 + NU))
    by_shear = load_scene("cantilever", {"rod.E": E, "rod.G": G, "rod.radius": R})
    for sc in (by_material, by_shear):
        np.testing.assert_allclose(sc.rod.bending, by_stiffness.rod.bending, rtol=1e-15)
        np.testing.assert_allclose(sc.rod.twisting, by_stiffness.rod.twisting, rtol=1e-15)
        np.testing.assert_allclose(sc.rod.stretching, by_stiffness.rod.stretching, rtol=1e-15)
    # a scene file, relaxed: the same equilibrium
    text = (ROOT / "scenes" / "cantilever.toml").read_text(encoding="utf-8")
    text = text.replace("bending = 1.0\ntwisting = 1.0\n",
                        f"E = {E!r}\npoisson = {NU!r}\nradius = {R!r}\n")
    (tmp_path / "steel.toml").write_text(text)
    from_file = load_scene(tmp_path / "steel.toml", {"boundary.end_force": [1e-3, 0.0, 0.0]})
    ref = load_scene("cantilever", {"rod.bending": B, "rod.twisting": C, "rod.stretching": EA,
                                    "boundary.end_force": [1e-3, 0.0, 0.0]})
    a, b = setup(from_file), setup(ref)
    ra, rb = derod.relax(a.start, a.boundary), derod.relax(b.start, b.boundary)
    assert ra.accepted and rb.accepted
    np.testing.assert_allclose(ra.rod.nodes, rb.rod.nodes, rtol=0, atol=1e-12)
    # the resolved scene keeps the stiffnesses: rebuilt (a sweep case, a state) it is the same
    assert from_file.raw["rod"]["bending"] == pytest.approx(B, rel=1e-15)
    assert "E" not in from_file.raw["rod"]


@pytest.mark.parametrize("overrides, fragment", [
    ({"rod.E": E, "rod.poisson": NU, "rod.radius": R, "rod.twisting": 1.0},
     "rod.E conflicts with rod.twisting"),
    ({"rod.E": E, "rod.radius": R}, "exactly one of rod.G"),
    ({"rod.E": E, "rod.G": 1.0, "rod.poisson": NU, "rod.radius": R}, "not both"),
    ({"rod.E": E, "rod.poisson": 0.7, "rod.radius": R}, "Poisson ratio of an isotropic"),
    ({"rod.E": E, "rod.poisson": -1.0, "rod.radius": R}, "(-1, 0.5]"),
    ({"rod.E": -1.0, "rod.poisson": NU, "rod.radius": R}, "rod.E: must be > 0"),
    ({"rod.E": E, "rod.poisson": NU}, "rod.E needs rod.radius"),
    ({"rod.E": E, "rod.G": "x", "rod.radius": R}, "rod.G: expected a number"),
])
def test_a_bad_material_is_refused_naming_the_key(overrides, fragment):
    from derod.errors import SceneError

    with pytest.raises(SceneError) as exc:
        load_scene("cantilever", overrides)
    assert fragment in str(exc.value)
    assert "missing required key" not in str(exc.value)


def test_the_material_keys_are_in_the_generated_reference(capsys):
    assert main(["validate", "--keys"]) == 0
    out = capsys.readouterr().out
    for key in ("`rod.E`", "`rod.G`", "`rod.poisson`"):
        assert key in out
    page = ROOT / "docs" / "guide" / "scenes.md"
    block = page.read_text(encoding="utf-8").split("## Scene format", 1)[1]
    block = block.split("```toml\n", 1)[1].split("```", 1)[0]
    # the material keys are alternatives to bending/twisting/stretching: shown commented out
    rod = tomllib.loads(block.replace("\n# E = ", "\nE = ").replace("\n# G = ", "\nG = ")
                        .replace("\n# poisson = ", "\npoisson = "))["rod"]
    assert {"E", "G", "poisson"} <= set(rod)
