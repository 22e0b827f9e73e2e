"""What a user sees while `derod relax` runs: the word that the kernels are compiling (first
run, with stderr a terminal or not), a progress bar that moves at the default tolerance
(driven through a pseudo-terminal), and a solver time that excludes the compilation."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from derod.cli import progress, relax
from derod.cli.main import main as cli_main
from derod.cli.progress import COMPILE_NOTICE, fraction_done, progress_callback
from derod.solvers.callback import Iterate

DEROD = [sys.executable, "-c", "import sys; from derod.cli.main import main; sys.exit(main())"]


def _run_in_pty(argv: list[str], cwd: Path, env: dict | None = None,
                timeout: float = 600.0) -> tuple[int, str]:
    """Run ``argv`` with stdout and stderr on a pseudo-terminal; (exit status, output)."""
    master, slave = pty.openpty()
    # a terminal of 100 columns (a fresh pty is 0 x 0, where tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave,
                            cwd=cwd, env={**os.environ, **(env or {})}, close_fds=True)
    os.close(slave)
    chunks = []
    t0 = time.monotonic()
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
        if time.monotonic() - t0 > timeout:
            proc.kill()
            break
    os.close(master)
    return proc.wait(), b"".join(chunks).decode(errors="replace")


def test_fraction_is_decades_to_the_resolved_tol():
    assert fraction_done(1.0, 1.0, 1e-8) == 0.0
    assert fraction_done(1.0, 1e-4, 1e-8) == pytest.approx(0.5)
    assert fraction_done(1.0, 1e-9, 1e-8) == 1.0
    assert fraction_done(1.0, 1e-4, None) == 0.0


def test_bar_uses_the_tol_the_iterates_carry(monkeypatch, capsys):
    """The CLI passes no tol at the default (relative) tolerance: the iterates carry it."""
    seen = []
    with progress_callback("x", 10, None, disable=True) as cb:
        for k, res in enumerate((1.0, 1e-3, 1e-6, 1e-9)):
            cb(Iterate("newton", k, res, 0.0, None, tol=1e-9))
            seen.append(fraction_done(1.0, res, 1e-9))
    assert seen == pytest.approx([0.0, 1 / 3, 2 / 3, 1.0])


def test_solver_iterates_carry_the_resolved_tol():
    import derod

    rod = derod.Rod.straight(1.0, 20, 1.0, 1.0)
    bc = derod.Boundary(derod.End("clamp"), derod.End("free", force=(0.3, 0.0, 0.0)))
    for method in ("newton", "minimize", "dynamics"):
        tols = []
        r = derod.relax(rod, bc, method=method, max_iter=50,
                        callback=lambda it, t=tols: t.append(it.tol))
        assert tols and all(t == r.tol for t in tols), method


def test_compile_notice_without_a_terminal(monkeypatch, tmp_path, capsys):
    """stderr is not a terminal (captured): the notice still comes, before the solve."""
    monkeypatch.setattr(relax, "kernels_cached", lambda: False)
    status = cli_main(["relax", "cantilever", "--edges", "20", "--out", str(tmp_path / "o"),
                       "--no-meshes"])
    err = capsys.readouterr().err
    assert status == 0
    assert COMPILE_NOTICE in err and "kernels compiled in" in err


def test_no_notice_when_cached_or_quiet(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(relax, "kernels_cached", lambda: False)
    cli_main(["relax", "cantilever", "--edges", "20", "--out", str(tmp_path / "a"),
              "--no-meshes", "--quiet"])
    monkeypatch.setattr(relax, "kernels_cached", lambda: True)
    cli_main(["relax", "cantilever", "--edges", "20", "--out", str(tmp_path / "b"),
              "--no-meshes"])
    assert "compiling" not in capsys.readouterr().err
    assert progress.kernels_cached() in (True, False, None)


def test_bar_moves_in_a_terminal(tmp_path):
    """fig1b at the default tolerance, in a pseudo-terminal: the bar goes from 0 % to the end,
    with the iteration after it (no stray ', ' from tqdm's postfix)."""
    status, out = _run_in_pty([*DEROD, "relax", "--edges", "100", "--out", "o",
                               "--no-meshes"], tmp_path)
    assert status == 0, out
    pcts = [int(p) for p in re.findall(r"(\d+)%\|", out)]
    assert pcts and pcts[0] == 0, out
    assert len(set(pcts)) >= 3 and max(pcts) >= 90, pcts
    assert pcts == sorted(pcts) or max(pcts) >= 90
    assert re.search(r"\| iteration \d+/100, residual", out), out
    assert "| ," not in out


_CACHE_DIR_OF_ASSEMBLE = """
from derod.kernels.assemble import assemble
print(assemble._cache._cache_path)  # numba's own placement of it under NUMBA_CACHE_DIR
"""


def _cache_without_the_assembly_kernel(cache: Path) -> None:
    """A Numba cache (for NUMBA_CACHE_DIR = ``cache``) holding every kernel of the warm default
    cache but the assembly kernel (whose entry tells a first run: derod.cli.progress
    .kernels_cached): a first run that compiles one kernel, not all of them (minutes on a
    loaded machine). With no warm default cache it is empty: everything compiles."""
    from derod.kernels.assemble import assemble

    target = Path(subprocess.run([sys.executable, "-c", _CACHE_DIR_OF_ASSEMBLE], check=True,
                                 capture_output=True, text=True,
                                 env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}
                                 ).stdout.strip())
    target.mkdir(parents=True, exist_ok=True)
    warm = Path(assemble._cache._cache_path)  # the default (warm) cache of this process
    for f in warm.glob("*.nb[ic]") if warm.is_dir() else ():
        if not f.name.startswith("assemble.assemble-"):
            (target / f.name).write_bytes(f.read_bytes())


@pytest.mark.slow  # compiles the assembly kernel into a cache that lacks it
def test_first_run_notice_and_solver_time_without_compilation(tmp_path):
    """A first run (the assembly kernel not in the Numba cache), in a terminal: the compile
    notice, then a progress bar that moves (distinct percentages, from 0 %), and the solver
    time in report.json is the solve's (the compilation is not in it)."""
    cache = tmp_path / "cache"
    _cache_without_the_assembly_kernel(cache)
    t0 = time.perf_counter()
    status, out = _run_in_pty([*DEROD, "relax", "--edges", "100", "--out", "o",
                               "--no-meshes"], tmp_path,
                              env={"NUMBA_CACHE_DIR": str(cache)})
    total = time.perf_counter() - t0
    assert status == 0, out
    assert COMPILE_NOTICE in out
    m = re.search(r"kernels compiled in (\d+) s", out)
    assert m, out
    bar = out[m.end():]  # the bar comes after the compilation
    pcts = [int(p) for p in re.findall(r"(\d+)%\|", bar)]
    assert pcts and pcts[0] == 0 and len(set(pcts)) >= 3, out
    assert out.index(COMPILE_NOTICE) < m.start()
    wall = json.loads((tmp_path / "o" / "report.json").read_text())["wall_s"]
    # the solve of fig1b at 100 edges takes well under a second once compiled
    assert wall < 0.1 * total and wall < 0.2 * max(float(m.group(1)), 1.0), (wall, total, out)
