"""The package as users get it: a wheel built from the repository holds every module of
derod/ and kernels/ and every packaged scene; the version comes from the package metadata."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from importlib.metadata import version
from pathlib import Path

import pytest

import derod

ROOT = Path(__file__).resolve().parents[1]


def expected_members() -> set[str]:
    """Paths inside the wheel of every module and scene of the source tree."""
    out = {p.relative_to(ROOT).as_posix() for p in (ROOT / "derod").rglob("*.py")
           if "__pycache__" not in p.parts}
    out |= {f"derod/kernels/{p.name}" for p in (ROOT / "kernels").glob("*.py")}
    out |= {f"derod/scenes/{p.name}" for p in (ROOT / "scenes").iterdir()
            if p.suffix in (".toml", ".py", ".csv", ".npy")}
    return out


@pytest.mark.slow
def test_wheel_holds_every_module_and_scene(tmp_path):
    # build from a copy: a build writes build/ and *.egg-info/ next to the sources
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", "build", "*.egg-info", ".*venv*", "__pycache__", "results", ".hypothesis",
        ".pytest_cache", ".ruff_cache"))
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path),
         str(src)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("derod-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = sorted(expected_members() - names)
    assert not missing, f"not in the wheel: {missing}"


def test_version_is_the_package_metadata():
    assert derod.__version__ == version("derod")


def test_layers_import_one_way():
    """No module imports a layer above its own (cli → studies/sweep → scene/output → analysis
    → solvers → energy → model → kernels)."""
    import ast

    rank = {"model": 0, "energy": 1, "solvers": 2, "analysis": 3, "scene": 4, "output": 4,
            "studies": 5, "sweep": 5, "cli": 6}
    bad = []
    for path in (ROOT / "derod").rglob("*.py"):
        rel = path.relative_to(ROOT / "derod").parts
        if len(rel) < 2 or rel[0] not in rank:
            continue
        own = rank[rel[0]]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            for m in mods:
                parts = m.split(".")
                if parts[0] == "derod" and len(parts) > 1 and parts[1] in rank:
                    if rank[parts[1]] > own:
                        bad.append(f"{'/'.join(rel)} imports {m}")
    assert not bad, bad


def test_import_derod_and_its_cli_load_no_numba():
    """The public names are imported on first use: ``import derod`` and the CLI's entry module
    (which every sweep worker imports again when it starts) load neither Numba, SciPy nor
    Matplotlib."""
    code = ("import sys, derod, derod.cli.main; "
            "print([m for m in ('numba', 'scipy', 'matplotlib') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_every_public_name_resolves_to_what_it_names():
    """The lazily imported names are the objects of their modules (functions, not the
    submodules of the same name), and the layers are reachable from ``import derod``."""
    code = """
import types, derod
from derod.solvers import minimize, newton, dynamics, METHODS
assert all(isinstance(f, types.FunctionType) for f in (minimize, newton, dynamics))
assert METHODS["newton"] is newton
for name in derod.__all__:
    assert getattr(derod, name) is not None, name
assert set(derod.__all__) <= set(dir(derod))
assert derod.model.rod.Rod is derod.Rod and isinstance(derod.relax, types.FunctionType)
assert isinstance(derod.analysis.spectrum.spectrum, types.FunctionType)
try:
    derod.no_such_name
except AttributeError:
    print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
