"""Sweep throughput: the same relax + stability sweep of fig1b serially and on a LocalCluster.

112 cases (lancret.M3 × lancret.kappa0, 8 × 14 values, 1000 edges as in fig1b, relax from the
5 % perturbed start then the 4 lowest mass-weighted eigenvalues), about a minute of serial work.
The serial run (``workers=0``: in this process, after a JIT warm-up) and the run on a new
2-worker ``LocalCluster`` (one single-threaded process per core, BLAS pinned to one thread; its
wall time includes starting the cluster and warming up the workers) write separate results
files in a temporary directory; the two must agree case by case. Last line:
``sweep cases=<n> workers=<w> wall_s=<float> serial_s=<float>``.

    python benchmarks/bench_sweep.py [--workers 2] [--edges 2000] [--quick]
"""

from __future__ import annotations

import argparse
import math
import platform
import tempfile
import time
from pathlib import Path

from derod.sweep.case import warmup
from derod.sweep.parse import sweep_from_dict
from derod.sweep.run import default_workers, run_sweep


def spec_for(results: Path, edges: int, n: int, m: int):
    return sweep_from_dict({
        "title": "bench", "base": "fig1b", "run": ["relax", "stability"],
        "set": {"rod.edges": edges},
        "vary": {"lancret.M3": {"range": [0.045, 0.055, n]},
                 "lancret.kappa0": {"range": [0.22, 0.26, m]}},
        "stability": {"modes": 4},
    }, results=results)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--edges", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="4 cases of 200 edges (smoke test)")
    args = ap.parse_args()
    n, m, edges = (2, 2, 200) if args.quick else (8, 14, args.edges)
    print(f"python {platform.python_version()}, {platform.machine()}, "
          f"{default_workers()} cores available")
    with tempfile.TemporaryDirectory(prefix="derod-bench-sweep-") as tmp:
        tmp = Path(tmp)
        serial_spec = spec_for(tmp / "serial.jsonl", edges, n, m)
        cases = len(serial_spec.cases)
        print(f"{cases} cases of fig1b, {edges} edges, relax + stability")
        warmup()  # load the kernels in this process before timing
        t0 = time.perf_counter()
        serial = run_sweep(serial_spec, workers=0, progress=False)
        serial_s = time.perf_counter() - t0
        print(f"  serial (in process):        {serial_s:8.2f} s  {serial.counts}")
        t0 = time.perf_counter()
        par = run_sweep(spec_for(tmp / "parallel.jsonl", edges, n, m), workers=args.workers,
                        progress=False)
        wall_s = time.perf_counter() - t0
        print(f"  LocalCluster, {par.workers} workers:    {wall_s:8.2f} s  {par.counts}  "
              f"(speed-up {serial_s / wall_s:.2f}x)")
        busy_serial = sum(r["case_wall_s"] for r in serial.records)
        busy_par = sum(r["case_wall_s"] for r in par.records)
        print(f"  time inside the cases: serial {busy_serial:.1f} s, workers {busy_par:.1f} s "
              f"(mean case {busy_serial / cases:.2f} s serial, {busy_par / cases:.2f} s on the "
              "cluster: slower cases mean the cores are shared with other work)")
        worst = 0.0
        for a, b in zip(serial.records, par.records, strict=True):
            assert a["case_id"] == b["case_id"] and a["status"] == b["status"], (a, b)
            ea, eb = a["energy"]["total"], b["energy"]["total"]
            worst = max(worst, abs(ea - eb) / abs(ea))
            assert a["stability"]["morse_index"] == b["stability"]["morse_index"]
        assert math.isfinite(worst) and worst < 1e-8, worst
        print(f"  serial and parallel agree (max relative energy difference {worst:.1e})")
    print(f"sweep cases={cases} workers={par.workers} wall_s={wall_s:.3f} "
          f"serial_s={serial_s:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
