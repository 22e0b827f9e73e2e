"""The public path of one Newton step: energy terms and the linear-algebra layer, N = 1e3 … 1e5.

``evaluate``: ``RodEnergy(rod, Boundary.clamped()).evaluate(q, 2)`` (every term, buffers
reused) on a seeded perturbed helix. ``direction``: ``Problem.newton_direction`` on the
stress-free clamped helix (the free unknowns, the reduced Hessian, banded Cholesky). Both exist
in every version since the layers, so the script times old and new trees alike
(``benchmarks/compare_trees.py``). Round-robin medians after a JIT warm-up. Last line:
``layers N=100000 evaluate_s=<float> direction_s=<float>``.

    python benchmarks/bench_layers.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import interleaved_medians, jit_warmup, machine_line, perturbed_helix  # noqa: E402

from derod.energy.rod_energy import RodEnergy  # noqa: E402
from derod.model.boundary import Boundary  # noqa: E402
from derod.solvers.problem import Problem  # noqa: E402

SIZES = (1_000, 10_000, 100_000)
ROUNDS = 7


def cases_for(n_edges: int) -> dict:
    b = Boundary.clamped()
    rod = perturbed_helix(n_edges)
    en = RodEnergy(rod, b)
    q = rod.q
    p = Problem(perturbed_helix(n_edges, frac=0.0), b)
    ev = p.evaluate(p.rod.q, 2)
    return {(n_edges, "evaluate"): lambda: en.evaluate(q, 2),
            (n_edges, "direction"): lambda: p.newton_direction(ev)}


def main() -> None:
    t_jit = jit_warmup()
    cases: dict = {}
    for n in SIZES:
        cases.update(cases_for(n))
    t = interleaved_medians(cases, rounds=ROUNDS)
    print(machine_line())
    print(f"# JIT warm-up {t_jit:.2f} s; {ROUNDS} interleaved rounds; ms, medians")
    print(f"{'N':>8} {'evaluate':>10} {'direction':>10}")
    for n in SIZES:
        print(f"{n:>8} {1e3 * t[(n, 'evaluate')]:10.3f} {1e3 * t[(n, 'direction')]:10.3f}")
    n = SIZES[-1]
    print(f"layers N={n} evaluate_s={t[(n, 'evaluate')]:.6f} "
          f"direction_s={t[(n, 'direction')]:.6f}")


if __name__ == "__main__":
    main()
