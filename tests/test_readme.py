"""Every code block of README.md and of the user's pages of the docs (getting started and the
guide), run as written.

The blocks are found by their fence: a page's ```python blocks run in order in one namespace
(as a user pastes them into one session); ```toml blocks are a scene (validated) or a sweep
file (``derod sweep --dry-run``); ```bash / ```console blocks run their ``derod`` commands,
one by one, in a fresh directory holding a copy of ``examples/``. What is not run, and why, is
the table SKIP: installing (``pip``; .ci/run installs from a fresh virtual environment), the
test suite itself (``python -m pytest``; .ci/run), building the docs (``sphinx-build``: the
docs extra) and a dask cluster (tests/test_cluster.py runs one). Placeholders a user replaces
are given values here (PLACEHOLDERS). A new block kind, or a command in none of these, fails
the test: the pages stay executable.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, ROOT / "docs" / "getting_started.md",
         *sorted((ROOT / "docs" / "guide").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)

SKIP = {  # the start of a command line -> why it is not run here
    "pip install": "installs derod: .ci/run does it in a fresh virtual environment",
    "python -m pytest": "the test suite itself: .ci/run runs it",
    "dask scheduler": "a dask cluster: tests/test_cluster.py starts one",
    "dask worker": "a dask cluster: tests/test_cluster.py starts one",
}
SCHEDULER = "--scheduler tcp://HEAD"  # a sweep on that cluster: the same
PLACEHOLDERS = {"SWEEP.toml": "readme_sweep.toml"}  # the guide's own sweep block


def blocks(kind: str | None = None, pages: list[Path] = PAGES) -> list[tuple[str, str]]:
    """(language, text) of every fenced block of ``pages`` (optionally of one language)."""
    found = [(m.group(1), m.group(2)) for p in pages for m in FENCE.finditer(p.read_text())]
    return [b for b in found if kind is None or b[0] == kind]


def test_every_block_has_a_runner():
    kinds = {k for k, _ in blocks()}
    # "" is the architecture diagram (a text figure, nothing to run)
    assert kinds <= {"python", "toml", "bash", "console", ""}, kinds
    assert blocks("python", [README]) and len(blocks("toml")) >= 3


def _sweep_text() -> str:
    return next(t for k, t in blocks("toml") if t.lstrip().startswith("title =")
                and "base =" in t)


def test_scene_block_is_a_valid_scene(tmp_path):
    from derod.scene import load_scene

    text = next(t for k, t in blocks("toml") if "[rod]" in t)
    path = tmp_path / "scene.toml"
    path.write_text(text)
    scene = load_scene(path)  # raises SceneError listing every problem
    assert scene.rod.edges == 1000 and scene.lancret is not None


@pytest.mark.parametrize("index", range(len([t for k, t in blocks("toml") if "[rod]" not in t])))
def test_sweep_blocks_are_valid_sweeps(tmp_path, index):
    from derod.cli.main import main

    text = [t for k, t in blocks("toml") if "[rod]" not in t][index]
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--dry-run"]) == 0


def _commands(pages: list[Path] = PAGES) -> list[str]:
    lines = []
    for kind, text in blocks(pages=pages):
        if kind not in ("bash", "console"):
            continue
        for line in text.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip().removeprefix("$ ")
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def _skip_reason(line: str) -> str | None:
    for start, why in SKIP.items():
        if line.startswith(start):
            return why
    if SCHEDULER in line:
        return "a dask cluster: tests/test_cluster.py"
    return None


def test_every_command_is_run_or_skipped_for_a_reason():
    for line in _commands():
        assert _skip_reason(line) or line.startswith("derod "), line


@pytest.mark.slow
@pytest.mark.parametrize("page", [p.relative_to(ROOT).as_posix() for p in PAGES
                                  if [c for c in _commands([p]) if not _skip_reason(c)]])
def test_bash_blocks(tmp_path, page):
    """Every derod command of a page, in order, in a fresh directory (exit status 0)."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples",
                    ignore=shutil.ignore_patterns("__pycache__", "*.jsonl", "*_meshes"))
    (tmp_path / PLACEHOLDERS["SWEEP.toml"]).write_text(_sweep_text())
    for line in _commands([ROOT / page]):
        if _skip_reason(line):
            continue
        for name, value in PLACEHOLDERS.items():
            line = line.replace(name, value)
        argv = shlex.split(line)
        proc = subprocess.run([sys.executable, "-c", "import sys; from derod.cli.main import "
                               "main; sys.exit(main())", *argv[1:]], cwd=tmp_path,
                              capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, f"{page}: {line}: {proc.returncode}\n{proc.stderr[-2000:]}"


@pytest.mark.slow
@pytest.mark.parametrize("page", [p.relative_to(ROOT).as_posix() for p in PAGES
                                  if blocks("python", [p])])
def test_python_blocks(tmp_path, monkeypatch, page):
    """A page's python blocks, in order, in one namespace, from a fresh directory."""
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    for _, text in blocks("python", [ROOT / page]):
        exec(compile(text, page, "exec"), namespace)  # noqa: S102 - our own pages
    result = namespace.get("result")
    if result is not None and hasattr(result, "accepted"):
        assert result.accepted
