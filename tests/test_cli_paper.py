"""CLI tests of ``derod paper``, ``derod export`` and ``derod show``, through ``main(argv)``."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from derod.cli.main import main
from derod.model.lancret import LancretHelix
from derod.output.state import load_state

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: 500, not 200: all three paper helices are unstable (saddles) with both ends clamped, and
#: Newton from the scenes' 5 % perturbed start misses them at some coarse N (fig1c at 200 edges
#: stops at max_iter); at 500 edges each case converges in 5-7 iterations.
PAPER_EDGES = 500
M3, LENGTH = 0.05, 130.0
#: the paper's cases: B(s), C(s), kF(0) (docs/physics.md §2)
CASES = {
    "a": (1.0, 0.9, 0.24),
    "b": (lambda s: 1.0 + 0.007 * s, lambda s: 0.9 * (1.0 + 0.007 * s), 0.24),
    "c": (lambda s: 1.0 + 0.1 * np.sin(0.04 * s + 2.0),
          lambda s: 0.9 * (1.0 + 0.1 * np.sin(0.04 * s + 2.0)), 0.22),
}


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``derod ARGV``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_SIGNATURE


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "out"
    rc, stdout, stderr = run_cli(["paper", "--out", out, "--edges", PAPER_EDGES])
    return rc, stdout, stderr, out


@pytest.fixture(scope="module")
def relaxed_state(tmp_path_factory):
    out = tmp_path_factory.mktemp("relax") / "fig1a"
    rc, _, stderr = run_cli(["relax", "fig1a", "--edges", 100, "--out", out, "--quiet"])
    assert rc == 0, stderr
    return out / "state.npz"


# ------------------------------------------------------------------------------------------
# derod paper


def test_paper_exit_status_and_files(paper_run):
    rc, stdout, stderr, out = paper_run
    assert rc == 0, stderr
    assert "NOT CONVERGED" not in stdout + stderr
    for name in ("fig1_centerlines.png", "fig2_projections.png", "fig3_glambda.png"):
        assert is_png(out / name), name
        assert (out / name).stat().st_size < 300_000
    for case in "abc":
        assert f"({case}) fig1{case}" in stdout
    assert "paper ≈ 4.36" in stdout and "paper < 0.006" in stdout and "paper < 0.008" in stdout


def test_paper_csv_columns(paper_run):
    _, _, _, out = paper_run
    for case in "abc":
        text = (out / f"closed_form_{case}.csv").read_text(encoding="utf-8")
        comments = [ln for ln in text.splitlines() if ln.startswith("#")]
        assert any("continuation" in ln and "past L" in ln for ln in comments)
        rows = list(csv.reader(ln for ln in text.splitlines() if not ln.startswith("#")))
        assert rows[0] == ["s", "kF", "tauF", "R", "P", "g_lambda"]
        data = np.array([[float(v) if v else np.nan for v in row] for row in rows[1:]])
        assert data.shape[1] == 6 and data.shape[0] > 100
        s = data[:, 0]
        assert s[0] == 0.0 and s[-1] == pytest.approx(LENGTH)
        assert np.all(np.diff(s) > 0)
        assert np.all(np.isfinite(data[:, :4]))
        B, _, kappa0 = CASES[case]
        B0 = B(0.0) if callable(B) else B
        assert data[0, 1] == pytest.approx(kappa0, rel=1e-10)
        np.testing.assert_allclose(data[:, 2], M3 / (B(s) if callable(B) else B), rtol=1e-10)
        np.testing.assert_allclose(data[:, 1], kappa0 * B0 / (B(s) if callable(B) else B),
                                   rtol=1e-10)
        finite = np.isfinite(data[:, 5])
        assert finite.any()
        # g_lambda column is Eq. (Glamb) of the other columns
        R, P, kF, tauF = data[finite, 3], data[finite, 4], data[finite, 1], data[finite, 2]
        g = 1.0 / np.sqrt(R**2 + P**2 / (4 * np.pi**2)) - np.hypot(kF, tauF)
        np.testing.assert_allclose(data[finite, 5], g, atol=1e-9)


def test_paper_summary(paper_run):
    _, _, _, out = paper_run
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["all_converged"] is True
    cases = summary["cases"]
    assert sorted(cases) == ["a", "b", "c"]
    for key, (B, C, kappa0) in CASES.items():
        c = cases[key]
        helix = LancretHelix(B, C, M3, kappa0, LENGTH, extend=0.0)
        assert c["r0"] == pytest.approx(helix.r0, rel=1e-12)
        assert c["converged"] is True
        assert c["edges"] == PAPER_EDGES
        assert c["turns"] > 3
        for k in ("curvature", "torsion", "twist", "centerline", "clamp_force"):
            assert 0 <= c["errors"][k] < 0.05, (key, k)
    assert cases["a"]["r0"] == pytest.approx(3.99334, abs=1e-5)
    assert cases["c"]["r0"] == pytest.approx(4.35638, abs=1e-5)
    assert cases["a"]["turns"] == pytest.approx(5.07, abs=0.005)
    assert cases["a"]["max_glambda"] < 1e-10
    assert 0 < cases["b"]["max_glambda"] < 0.006
    assert 0 < cases["c"]["max_glambda"] < 0.008


def test_paper_reports_unconverged_relax(tmp_path, monkeypatch):
    """A relaxation stopped early must fail loudly: exit 1, stderr, summary flags, no errors."""
    import derod.studies.paper

    real_relax = derod.studies.paper.relax

    def two_iterations(rod, boundary, method, **options):
        return real_relax(rod, boundary, method, **{**options, "max_iter": 2})

    monkeypatch.setattr(derod.studies.paper, "relax", two_iterations)
    out = tmp_path / "out"
    rc, stdout, stderr = run_cli(["paper", "--out", out, "--edges", 100])
    assert rc == 1
    assert "NOT CONVERGED" in stdout and "NOT CONVERGED" in stderr
    assert "did NOT converge" in stderr
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["all_converged"] is False
    for c in summary["cases"].values():
        assert c["converged"] is False and c["status"] == "max_iter"
        assert c["errors"] is None and c["errors_unconverged_last_iterate"] is not None
    for name in ("fig1_centerlines.png", "fig2_projections.png", "fig3_glambda.png"):
        assert is_png(out / name)


def test_paper_refuses_non_empty_out(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    rc, _, stderr = run_cli(["paper", "--out", tmp_path, "--edges", PAPER_EDGES])
    assert rc == 2
    assert "not empty" in stderr and "--force" in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


# ------------------------------------------------------------------------------------------
# derod export


def test_export_round_trip(relaxed_state, tmp_path):
    out = tmp_path / "vtk"
    rc, stdout, stderr = run_cli(["export", relaxed_state, "--out", out])
    assert rc == 0, stderr
    rod, _, _ = load_state(relaxed_state)
    mesh = meshio.read(out / "rod.vtu")
    np.testing.assert_array_equal(mesh.points, rod.nodes)
    np.testing.assert_array_equal(mesh.point_data["s"], rod.arclength_nodes())
    assert "curvature_error" in mesh.point_data
    tube = meshio.read(out / "tube.vtu")
    assert tube.points.shape[0] > rod.n_nodes
    cf = meshio.read(out / "closed_form.vtu")
    assert cf.points.shape[0] > rod.n_nodes
    assert "closed_form.vtu" in stdout


def test_export_refuses_non_empty_out(relaxed_state, tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    rc, _, stderr = run_cli(["export", relaxed_state, "--out", tmp_path])
    assert rc == 2 and "not empty" in stderr
    rc, _, stderr = run_cli(["export", relaxed_state, "--out", tmp_path, "--force"])
    assert rc == 0, stderr
    assert (tmp_path / "rod.vtu").is_file() and (tmp_path / "keep.txt").is_file()


@pytest.mark.parametrize("command", ["export", "show"])
def test_missing_state_file(command, tmp_path):
    missing = tmp_path / "no_such_state.npz"
    extra = ["--out", tmp_path / "o"] if command == "export" else ["--png", tmp_path / "x.png"]
    rc, _, stderr = run_cli([command, missing, *extra])
    assert rc == 2
    assert "no_such_state.npz" in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() and not (tmp_path / "x.png").exists()


def test_not_a_state_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip archive")
    rc, _, stderr = run_cli(["export", bad, "--out", tmp_path / "o"])
    assert rc == 2 and "bad.npz" in stderr


# ------------------------------------------------------------------------------------------
# derod show


def test_show_writes_png(relaxed_state, tmp_path):
    png = tmp_path / "tube.png"
    rc, _, stderr = run_cli(["show", relaxed_state, "--png", png])
    assert rc == 0, stderr
    assert is_png(png)
    png2 = tmp_path / "kappa.png"
    rc, _, stderr = run_cli(["show", relaxed_state, "--png", png2, "--field", "curvature_error",
                             "--cmap", "coolwarm"])
    assert rc == 0, stderr
    assert is_png(png2)


def test_show_bad_field(relaxed_state, tmp_path):
    png = tmp_path / "x.png"
    rc, _, stderr = run_cli(["show", relaxed_state, "--png", png, "--field", "d1"])
    assert rc == 2
    assert "'d1'" in stderr and "curvature" in stderr and "twist" in stderr
    assert not png.exists()


def test_show_bad_cmap(relaxed_state, tmp_path):
    rc, _, stderr = run_cli(["show", relaxed_state, "--png", tmp_path / "x.png",
                             "--cmap", "virdis"])
    assert rc == 2 and "viridis" in stderr
