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
