"""Every script of the examples gallery runs, at a reduced size, writing only where told."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("0*.py"))


def test_the_gallery_has_at_least_six_notebook_scripts():
    assert len(SCRIPTS) >= 6
    for path in SCRIPTS:  # jupytext percent format: opens as a notebook
        assert "# %%" in path.read_text(encoding="utf-8"), path.name


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_example_runs(script, tmp_path):
    env = {**os.environ, "DEROD_EXAMPLES_SMALL": "1", "DEROD_EXAMPLES_OUT": str(tmp_path),
           "MPLBACKEND": "Agg"}
    before = {p for p in EXAMPLES.rglob("*") if "__pycache__" not in p.parts}
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "wrote" in proc.stdout or "cases" in proc.stdout
    assert any(tmp_path.rglob("*.*")), "the example wrote nothing"
    after = {p for p in EXAMPLES.rglob("*") if "__pycache__" not in p.parts}
    assert after == before, "an example wrote into the repository"


def test_the_sweep_subpackage_does_not_shadow_the_stability_sweep():
    """A notebook kernel that imported the sweep subpackage (example 06) still has the
    stability sweep of example 03 (`derod.sweep` was both a function and a subpackage)."""
    import types

    import derod
    import derod.sweep

    assert isinstance(derod.sweep, types.ModuleType)
    assert callable(derod.stability_sweep)
    assert derod.stability_sweep.__module__ != "derod.sweep"


@pytest.mark.slow  # two examples at their reduced size
def test_examples_06_then_03_in_one_interpreter(tmp_path):
    """Issue 30 item 7: as one notebook kernel would, run 06 (the sweep subpackage) and then 03
    (the stability sweep) in a single interpreter; both run and save their figure, and no
    figure window is needed (Agg)."""
    code = ("import runpy, sys; sys.path.insert(0, sys.argv[1]); "
            "runpy.run_path(sys.argv[2], run_name='__main__'); "
            "runpy.run_path(sys.argv[3], run_name='__main__')")
    env = {**os.environ, "DEROD_EXAMPLES_SMALL": "1", "DEROD_EXAMPLES_OUT": str(tmp_path),
           "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", code, str(EXAMPLES),
                           str(EXAMPLES / "06_parameter_sweep.py"),
                           str(EXAMPLES / "03_stability_sweep.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "cases" in proc.stdout and (tmp_path / "stability" / "lowest_eigenvalue.png").is_file()
