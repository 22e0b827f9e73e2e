"""Time to first result of a new ``derod relax`` process, with a warm and a cold Numba cache.

Runs ``derod relax --quiet --no-meshes --out <new tmpdir>`` (default scene fig1b) as a new
process and measures its wall time from spawn to exit (it exits after writing report.json).
Numba's on-disk cache goes to ``NUMBA_CACHE_DIR``, which Numba honours for ``cache=True``
functions (checked here: the index files must appear in that directory):

* warm: one untimed run fills a private cache directory, then several timed runs reuse it;
* cold: every timed run gets a fresh, empty cache directory (all kernels are compiled).

The source tree's own ``kernels/__pycache__`` is neither used nor touched. For the breakdown it
also times ``python -c pass`` and ``derod --help`` (imports + argument parser), warm. Medians.
Last line: ``startup warm_s=<float> cold_s=<float>``.

    python benchmarks/bench_startup.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WARM_RUNS = 5
COLD_RUNS = 2
TARGET_WARM_S = 3.0


def derod_command() -> list[str]:
    """The ``derod`` console script of this interpreter (not a pyenv shim), else the module."""
    exe = Path(sys.executable).with_name("derod")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("derod")
    return [found] if found else [sys.executable, "-m", "derod.cli.main"]


def timed_run(args: list[str], cache_dir: Path, check_out: Path | None = None) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    t0 = time.perf_counter()
    proc = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} exited with {proc.returncode}:\n{proc.stderr}")
    if check_out is not None and not (check_out / "report.json").exists():
        raise SystemExit(f"no report.json in {check_out}")
    return dt


def relax_run(cmd: list[str], cache_dir: Path, work: Path) -> float:
    out = Path(tempfile.mkdtemp(dir=work)) / "out"
    return timed_run([*cmd, "relax", "--quiet", "--no-meshes", "--out", str(out)], cache_dir,
                     out)


def cache_files(cache_dir: Path) -> int:
    return sum(1 for _ in cache_dir.rglob("*.nbi"))


def main() -> None:
    cmd = derod_command()
    with tempfile.TemporaryDirectory(prefix="derod-startup-") as tmp:
        work = Path(tmp)
        warm_dir = work / "cache-warm"
        warm_dir.mkdir()
        t_fill = relax_run(cmd, warm_dir, work)  # fills the cache (a cold run, untimed)
        n_index = cache_files(warm_dir)
        if n_index == 0:
            raise SystemExit(f"NUMBA_CACHE_DIR={warm_dir} was not used: no *.nbi files")
        warm = [relax_run(cmd, warm_dir, work) for _ in range(WARM_RUNS)]
        if cache_files(warm_dir) != n_index:
            print("# note: the warm runs added cache entries (some kernel recompiled)")
        cold = []
        for k in range(COLD_RUNS):
            d = work / f"cache-cold-{k}"
            d.mkdir()
            cold.append(relax_run(cmd, d, work))
            if cache_files(d) == 0:
                raise SystemExit(f"NUMBA_CACHE_DIR={d} was not used: no *.nbi files")
        t_pass = np.median([timed_run([sys.executable, "-c", "pass"], warm_dir)
                            for _ in range(3)])
        t_help = np.median([timed_run([*cmd, "--help"], warm_dir) for _ in range(3)])
    warm_s = float(np.median(warm))
    cold_s = float(np.median(cold))
    print(f"# command: {' '.join(cmd)} relax --quiet --no-meshes --out <new dir> (scene fig1b)")
    print(f"# NUMBA_CACHE_DIR honoured: {n_index} index files written to the private cache "
          f"by the first (cold, untimed: {t_fill:.2f} s) run")
    print(f"# warm runs (s): {', '.join(f'{t:.2f}' for t in warm)}")
    print(f"# cold runs (s): {', '.join(f'{t:.2f}' for t in cold)}")
    print(f"# breakdown (warm, medians): python -c pass {t_pass:.2f} s; derod --help (imports "
          f"+ parser) {t_help:.2f} s; relax itself ~{warm_s - t_help:.2f} s")
    print(f"# warm target < {TARGET_WARM_S:g} s: {'met' if warm_s < TARGET_WARM_S else 'MISSED'}")
    print(f"startup warm_s={warm_s:.3f} cold_s={cold_s:.3f}")


if __name__ == "__main__":
    main()
