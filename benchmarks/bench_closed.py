"""Closed rods: the cyclic Hessian solved in O(N).

For N = 1e3 … 1e5 (``--max`` to go further): a twisted ring (link 1 turn, below Michell's
threshold) with a seeded 0.1 % periodic perturbation; timed (median of 3): one assembly of
energy, gradient and the folded band (half-bandwidth 19, docs/physics.md §9), one Newton
direction (``Problem.newton_direction``: banded Cholesky of the folded band, which the ring's
seven zero modes make fail, then banded LU with a tiny shift), and one LDLᵀ inertia count
(the Morse index). The exponent p of a least-squares fit ``log t = p log N + c`` of the sum;
the open rod of the same N is timed alongside for reference.

    python benchmarks/bench_closed.py [--max N]

Last line: ``closed scaling exponent=<float> us_per_edge=<float> N_max=<int>``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from derod.analysis.spectrum import inertia
from derod.model.boundary import Boundary
from derod.model.discretize import perturb
from derod.model.rod import Rod
from derod.solvers.problem import Problem


def _median(fn, repeat: int = 3) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def measure(rod: Rod) -> tuple[float, float, float]:
    """(assembly, Newton direction, inertia) seconds for ``rod`` (free ends if open)."""
    p = Problem(rod, Boundary())
    q = p.rod.q
    ev = p.energy.evaluate(q, 2)
    t_asm = _median(lambda: p.energy.evaluate(q, 2))
    t_dir = _median(lambda: p.newton_direction(ev))
    hb = p.reduced_hessian(ev)
    t_in = _median(lambda: inertia(hb, 0.0))
    return t_asm, t_dir, t_in


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max", type=int, default=100_000, help="largest N (default 1e5)")
    args = ap.parse_args()
    ns = [n for n in (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
          if n <= args.max]
    L = 2 * np.pi
    measure(Rod.ring(L, 50, 1.0, 1.0, twist=1.0))  # JIT warm-up
    measure(Rod.straight(L, 50, 1.0, 1.0))
    totals = []
    print(f"{'N':>8} {'assembly ms':>12} {'direction ms':>13} {'inertia ms':>11} "
          f"{'open: asm+dir ms':>17}")
    for n in ns:
        ring = perturb(Rod.ring(L, n, 1.0, 1.0, twist=1.0), 1e-3, 0, L)
        a, d, i = measure(ring)
        oa, od, _ = measure(Rod.straight(L, n, 1.0, 1.0))
        totals.append(a + d + i)
        print(f"{n:8d} {1e3 * a:12.2f} {1e3 * d:13.2f} {1e3 * i:11.2f} {1e3 * (oa + od):17.2f}")
    p = float(np.polyfit(np.log(ns), np.log(totals), 1)[0])
    print(f"closed scaling exponent={p:.3f} us_per_edge={1e6 * totals[-1] / ns[-1]:.3f} "
          f"N_max={ns[-1]}")


if __name__ == "__main__":
    main()
