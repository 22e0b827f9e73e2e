"""Core costs: one energy + gradient + Hessian assembly and one banded solve, N = 1e3 … 1e5.

Assembly: ``derod.kernels.assemble.assemble(..., want=2, ...)`` on a seeded perturbed helix
(stored frames from the unperturbed state, so the derivatives are taken away from the reference
state). Solve: the Newton direction of a clamped helix, ``reduce_band`` + ``solveh_banded``
(banded Cholesky) on the stress-free helix (positive definite). For information the table also
shows ``want=0`` / ``want=1`` assemblies and ``banded.solve_symmetric`` on the perturbed
helix, whose clamped Hessian is indefinite (Cholesky fails early, then banded LU).

All cases are timed round-robin (every round times every case; medians over the rounds) after a
JIT warm-up, so that the load of a shared machine hits all sizes alike. Last line:
``core N=100000 assemble_s=<float> solve_s=<float>``.

    python benchmarks/bench_core.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (  # noqa: E402
    Buffers,
    assemble_rod,
    cholesky_band,
    clamped_range,
    interleaved_medians,
    jit_warmup,
    machine_line,
    perturbed_helix,
    solve_reduced,
)

from derod.energy.banded import reduce_band, solve_symmetric  # noqa: E402

SIZES = (1_000, 10_000, 100_000)
ROUNDS = 7
TARGET_S = 0.3  # assemble + solve at N = 1e5


def cases_for(n_edges: int) -> tuple[dict, dict]:
    """Timed cases of one size, and facts about them (positive definiteness, shift)."""
    rod = perturbed_helix(n_edges)
    q = rod.q
    buf = Buffers.for_rod(rod)
    assemble_rod(rod, q, 2, buf)
    lo, hi = clamped_range(rod)
    H_ind = buf.hband.copy()
    g_ind = buf.grad.copy()
    hb, lo_c, hi_c, shifted = cholesky_band(n_edges)
    _, pd = solve_symmetric(reduce_band(H_ind, lo, hi), -g_ind[lo:hi])
    cases = {
        (n_edges, "asm0"): lambda: assemble_rod(rod, q, 0, buf),
        (n_edges, "asm1"): lambda: assemble_rod(rod, q, 1, buf),
        (n_edges, "asm2"): lambda: assemble_rod(rod, q, 2, buf),
        (n_edges, "solve"): lambda: solve_reduced(hb, g_ind, lo_c, hi_c),
        (n_edges, "sym"): lambda: solve_symmetric(reduce_band(H_ind, lo, hi), -g_ind[lo:hi]),
    }
    return cases, {"shifted": shifted, "sym_pd": pd}


def main() -> None:
    t_jit = jit_warmup()  # the rods are seeded (numpy Generator); nothing else is random
    cases: dict = {}
    facts: dict = {}
    for n in SIZES:
        c, f = cases_for(n)
        cases.update(c)
        facts[n] = f
    t = interleaved_medians(cases, rounds=ROUNDS)
    print(machine_line())
    print(f"# JIT warm-up (cache load or compile): {t_jit:.2f} s; {ROUNDS} interleaved rounds")
    print("# ms, medians. E / E+g / E+g+H: assemble want = 0 / 1 / 2 on a perturbed helix;")
    print("# solve = reduce_band + solveh_banded (clamped stress-free helix, SPD);")
    print("# solve_sym = banded.solve_symmetric on the perturbed helix (indefinite: LU)")
    print(f"{'N':>8} {'E':>9} {'E+g':>9} {'E+g+H':>9} {'ns/stencil':>10} {'solve':>9} "
          f"{'asm+solve':>10} {'solve_sym':>10}")
    for n in SIZES:
        a0, a1, a2 = (t[(n, k)] for k in ("asm0", "asm1", "asm2"))
        note = " (Cholesky on shifted band)" if facts[n]["shifted"] else ""
        note += " (sym: was SPD)" if facts[n]["sym_pd"] else ""
        print(f"{n:>8} {1e3 * a0:9.3f} {1e3 * a1:9.3f} {1e3 * a2:9.3f} "
              f"{1e9 * a2 / (n - 1):10.0f} {1e3 * t[(n, 'solve')]:9.3f} "
              f"{1e3 * (a2 + t[(n, 'solve')]):10.3f} {1e3 * t[(n, 'sym')]:10.3f}{note}")
    n0, n1 = SIZES[0], SIZES[-1]
    total = t[(n1, "asm2")] + t[(n1, "solve")]
    lin = (t[(n1, "asm2")] / (n1 - 1)) / (t[(n0, "asm2")] / (n0 - 1))
    print(f"# assemble+solve at N={n1}: {total:.3f} s (target < {TARGET_S} s: "
          f"{'met' if total < TARGET_S else 'MISSED'}); assembly cost per stencil at N={n1} / "
          f"at N={n0}: {lin:.2f} (1 = linear)")
    print(f"core N={n1} assemble_s={t[(n1, 'asm2')]:.6f} solve_s={t[(n1, 'solve')]:.6f}")


if __name__ == "__main__":
    main()
