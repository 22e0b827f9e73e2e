"""What the energy and solver layers cost above the kernels they call, in one process.

Ratios, timed round-robin in the same process (so the load of a shared machine cancels):
``evaluate``: ``RodEnergy(rod, Boundary.clamped()).evaluate(q, 2)`` over the bare assembly
kernel ``assemble_auto`` on the same buffers; ``direction``: ``Problem.newton_direction`` over
``reduce_band`` + ``banded.cholesky_solve`` on the same Hessian (the stress-free clamped helix).
Uses only names that exist in every version since the layers, so old and new trees can be
compared (``benchmarks/compare_trees.py OLD NEW bench_overhead.py``). Last line:
``overhead N=100000 evaluate=<ratio> direction=<ratio>``.

    python benchmarks/bench_overhead.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    Buffers,
    assemble_rod,
    interleaved_medians,
    jit_warmup,
    perturbed_helix,
)

from derod.energy.banded import cholesky_solve, reduce_band  # noqa: E402
from derod.energy.rod_energy import RodEnergy  # noqa: E402
from derod.model.boundary import Boundary  # noqa: E402
from derod.solvers.problem import Problem  # noqa: E402

SIZES = (10_000, 100_000)
ROUNDS = 9


def main() -> None:
    jit_warmup()
    b = Boundary.clamped()
    cases = {}
    for n in SIZES:
        rod = perturbed_helix(n)
        q = rod.q
        en = RodEnergy(rod, b)
        buf = Buffers.for_rod(rod)
        p = Problem(perturbed_helix(n, frac=0.0), b)
        ev = p.evaluate(p.rod.q, 2)
        g = -ev.grad[p.lo : p.hi]
        cases[(n, "evaluate")] = lambda en=en, q=q: en.evaluate(q, 2)
        cases[(n, "kernel")] = lambda rod=rod, q=q, buf=buf: assemble_rod(rod, q, 2, buf)
        cases[(n, "direction")] = lambda p=p, ev=ev: p.newton_direction(ev)
        cases[(n, "band")] = lambda ev=ev, p=p, g=g: cholesky_solve(
            reduce_band(ev.hband, p.lo, p.hi), g)
    t = interleaved_medians(cases, rounds=ROUNDS)
    print("# ratios of medians: layer / bare kernel or band solve, same process")
    for n in SIZES:
        print(f"{n:>8} evaluate/kernel {t[(n, 'evaluate')] / t[(n, 'kernel')]:.3f} "
              f"direction/band {t[(n, 'direction')] / t[(n, 'band')]:.3f} "
              f"(kernel {1e3 * t[(n, 'kernel')]:.2f} ms, band {1e3 * t[(n, 'band')]:.2f} ms)")
    n = SIZES[-1]
    print(f"overhead N={n} evaluate={t[(n, 'evaluate')] / t[(n, 'kernel')]:.4f} "
          f"direction={t[(n, 'direction')] / t[(n, 'band')]:.4f}")


if __name__ == "__main__":
    main()
