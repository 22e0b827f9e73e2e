"""Small sweeps: serially in this process against a new LocalCluster, to set the size below
which ``derod sweep`` (no --workers) runs serially (:data:`derod.sweep.run.CLUSTER_OVERHEAD_S`).

fig1b relaxed at ``--edges`` (default 200) edges, ``n`` lengths for n in ``--cases``. The serial
run (``workers=0``) is timed after an in-process JIT warm-up; the cluster run (``workers=W``)
includes starting the cluster and warming its workers, as a user's run does. From the serial
time per case t and the cluster's overhead T0 = cluster − serial·(1/W) (the median over the
sizes), serial wins while the serial work n·t is below T0·W/(W−1). Last line:
``sweep_small workers=W case_s=<t> overhead_s=<T0> break_even_s=<T0·W/(W−1)>``.

    python benchmarks/bench_sweep_small.py [--workers 2] [--edges 200] [--cases 2 4 8 16]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from derod.sweep.case import warmup
from derod.sweep.parse import sweep_from_dict
from derod.sweep.run import run_sweep


def spec_for(results: Path, edges: int, n: int):
    lengths = [10.0 + 10.0 * i / max(n - 1, 1) for i in range(n)]
    return sweep_from_dict({"title": "small", "base": "fig1b", "run": ["relax"],
                            "set": {"rod.edges": edges}, "vary": {"rod.length": lengths}},
                           results=results)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--edges", type=int, default=200)
    ap.add_argument("--cases", type=int, nargs="+", default=[2, 4, 8, 16])
    args = ap.parse_args()
    warmup()
    per_case, overheads = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.cases:
            t0 = time.perf_counter()
            run_sweep(spec_for(Path(tmp) / f"s{n}.jsonl", args.edges, n), workers=0,
                      progress=False)
            serial = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_sweep(spec_for(Path(tmp) / f"c{n}.jsonl", args.edges, n), workers=args.workers,
                      progress=False)
            cluster = time.perf_counter() - t0
            per_case.append(serial / n)
            overheads.append(cluster - serial / args.workers)
            print(f"cases={n:3d} serial_s={serial:7.2f} cluster_s={cluster:7.2f} "
                  f"ratio={cluster / serial:5.2f}", flush=True)
    t = statistics.median(per_case)
    t0 = statistics.median(overheads)
    w = args.workers
    print(f"sweep_small workers={w} case_s={t:.3f} overhead_s={t0:.2f} "
          f"break_even_s={t0 * w / max(w - 1, 1):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
