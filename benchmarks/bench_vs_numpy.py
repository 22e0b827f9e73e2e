"""derod's Numba kernels against the vectorized NumPy implementation (numpy_der.py), N = 1e4.

Both compute the same energy, gradient and banded Hessian (``want=2``) of the same seeded
perturbed helix; the results are compared first (the same function to ~1e-12), then both are
timed round-robin in the same run after a warm-up (medians). Energy-only and gradient timings
are shown for information. Last line: ``vs_numpy N=10000 speedup=<float>`` (E+g+H).

    python benchmarks/bench_vs_numpy.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import numpy_der  # noqa: E402
from _common import (  # noqa: E402
    Buffers,
    assemble_rod,
    interleaved_medians,
    jit_warmup,
    machine_line,
    perturbed_helix,
)

N_EDGES = 10_000
ROUNDS = 9
TARGET = 10.0


def main() -> None:
    jit_warmup()  # the rod is seeded (numpy Generator); nothing else is random
    rod = perturbed_helix(N_EDGES)
    q = rod.q
    buf = Buffers.for_rod(rod)
    e_k = assemble_rod(rod, q, 2, buf)
    e_n, g_n, h_n, _, _ = numpy_der.assemble_rod(rod, q, 2)
    err = max(abs(e_n - e_k) / abs(e_k),
              float(np.abs(g_n - buf.grad).max() / np.abs(buf.grad).max()),
              float(np.abs(h_n - buf.hband).max() / np.abs(buf.hband).max()))
    if err > 1e-10:
        raise SystemExit(f"numpy_der and the kernels disagree (relative {err:.2e})")
    cases = {}
    for want in (0, 1, 2):
        cases[("numba", want)] = lambda w=want: assemble_rod(rod, q, w, buf)
        cases[("numpy", want)] = lambda w=want: numpy_der.assemble_rod(rod, q, w)
    t = interleaved_medians(cases, rounds=ROUNDS)
    print(machine_line())
    print(f"# N={N_EDGES}, {ROUNDS} interleaved rounds, medians; max relative difference of "
          f"the results {err:.1e}")
    print(f"{'':>10} {'numba_ms':>10} {'numpy_ms':>10} {'speedup':>8}")
    for want, name in ((0, "E"), (1, "E+g"), (2, "E+g+H")):
        a, b = t[("numba", want)], t[("numpy", want)]
        print(f"{name:>10} {1e3 * a:10.3f} {1e3 * b:10.3f} {b / a:8.1f}")
    speedup = t[("numpy", 2)] / t[("numba", 2)]
    print(f"# target >= {TARGET:g}x: {'met' if speedup >= TARGET else 'MISSED'}")
    print(f"vs_numpy N={N_EDGES} speedup={speedup:.2f}")


if __name__ == "__main__":
    main()
