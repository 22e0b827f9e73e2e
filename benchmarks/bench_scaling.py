"""Scaling in N: assembly + solve time for N = 1e3 … 1e6 edges, and one Newton step at 1e6.

For each N: one energy + gradient + Hessian assembly (perturbed helix, stored frames away from
the current state) and one Newton solve (``reduce_band`` + ``solveh_banded`` on the clamped
stress-free helix; at N ≈ 1e6 its condition number ∝ N⁴ defeats Cholesky in double precision,
and a relative diagonal shift of 1e-9 is added, which does not change LAPACK's work), timed
round-robin over all N (medians), the cost per stencil, and the exponent p of a least-squares fit
``log t = p log N + c`` of (assembly + solve).

Newton step at N = 1e6: exactly the code path of ``derod.solvers.newton`` for one iteration on the
perturbed clamped helix: ``rod.refresh_frames()``, ``evaluate(q, 2)``, ``newton_direction`` (reduce,
banded Cholesky, which fails on this indefinite Hessian, then banded LU), ``step`` and one
line-search evaluation ``evaluate(q_full, 1)``; each part is timed too.

    python benchmarks/bench_scaling.py [--plot]    # --plot writes docs/scaling.png

Last line: ``scaling exponent=<float> ns_per_stencil=<float> N_max=<int> newton_step_s=<float>``
(ns_per_stencil: assembly time per interior-vertex stencil at N_max).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _common import (  # noqa: E402
    Buffers,
    assemble_rod,
    cholesky_band,
    fit_exponent,
    interleaved_medians,
    jit_warmup,
    machine_line,
    median_time,
    perturbed_helix,
    solve_reduced,
)

from derod.model.boundary import Boundary  # noqa: E402
from derod.solvers.problem import Problem  # noqa: E402

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
ROUNDS = 5
PLOT = Path(__file__).resolve().parents[1] / "docs" / "scaling.png"
TARGETS = {"exponent": 1.1, "newton_step_s": 4.0}


def scaling_table() -> tuple[dict, dict]:
    cases: dict = {}
    shifted = {}
    for n in SIZES:
        rod = perturbed_helix(n)
        q = rod.q
        buf = Buffers.for_rod(rod)
        hb, lo, hi, shifted[n] = cholesky_band(n)
        g = np.ones(hb.shape[1])
        cases[(n, "asm")] = lambda rod=rod, q=q, buf=buf: assemble_rod(rod, q, 2, buf)
        cases[(n, "solve")] = lambda hb=hb, g=g, lo=lo, hi=hi: solve_reduced(hb, g, lo, hi)
    return interleaved_medians(cases, rounds=ROUNDS), shifted


def newton_step(n_edges: int, repeat: int = 3) -> dict[str, float]:
    """One iteration of derod's Newton solver on the perturbed clamped helix, and its parts."""
    p = Problem(perturbed_helix(n_edges), Boundary.clamped())
    info = {}

    def step():
        p.rod.refresh_frames()
        q = p.rod.q
        ev = p.evaluate(q, 2)
        d, pd = p.newton_direction(ev)
        q_full = p.step(q, d, 1.0)
        p.evaluate(q_full, 1)
        info["pd"] = pd
        return d

    out = {"step": median_time(step, repeat)}
    q = p.rod.q
    ev = p.evaluate(q, 2)
    parts = {
        "refresh_frames": lambda: p.rod.refresh_frames(),
        "rod.q": lambda: p.rod.q,
        "evaluate(2)": lambda: p.evaluate(q, 2),
        "newton_direction": lambda: p.newton_direction(ev),
        "evaluate(1)": lambda: p.evaluate(q, 1),
    }
    out.update(interleaved_medians(parts, rounds=repeat))
    out["pd"] = info["pd"]
    return out


def plot(t: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ns = np.array(SIZES, float)
    asm = np.array([t[(n, "asm")] for n in SIZES])
    sol = np.array([t[(n, "solve")] for n in SIZES])
    fig = Figure(figsize=(6.0, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.loglog(ns, asm + sol, "o-", label="assembly + solve")
    ax.loglog(ns, asm, "s--", label="assembly (E, g, H)")
    ax.loglog(ns, sol, "^--", label="banded Cholesky solve")
    mid = len(SIZES) // 2
    ax.loglog(ns, (asm + sol)[mid] * ns / ns[mid], "k:", label="∝ N¹")
    ax.set_xlabel("edges N")
    ax.set_ylabel("time per call (s)")
    ax.set_title("derod: one Newton linearization")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", action="store_true", help=f"write {PLOT}")
    args = ap.parse_args(argv)
    t_jit = jit_warmup()  # the rods are seeded (numpy Generator); nothing else is random
    t0 = time.perf_counter()
    t, shifted = scaling_table()
    print(machine_line())
    print(f"# JIT warm-up {t_jit:.2f} s; {ROUNDS} interleaved rounds over all N "
          f"({time.perf_counter() - t0:.0f} s); medians")
    print(f"{'N':>9} {'assemble_s':>11} {'solve_s':>10} {'total_s':>10} "
          f"{'asm ns/stencil':>14} {'total ns/stencil':>16}")
    for n in SIZES:
        a, s = t[(n, "asm")], t[(n, "solve")]
        note = "  (Cholesky on shifted band)" if shifted[n] else ""
        print(f"{n:>9} {a:11.5f} {s:10.5f} {a + s:10.5f} {1e9 * a / (n - 1):14.0f} "
              f"{1e9 * (a + s) / (n - 1):16.0f}{note}")
    tot = [t[(n, "asm")] + t[(n, "solve")] for n in SIZES]
    p_tot, _ = fit_exponent(SIZES, tot)
    p_asm, _ = fit_exponent(SIZES, [t[(n, "asm")] for n in SIZES])
    p_sol, _ = fit_exponent(SIZES, [t[(n, "solve")] for n in SIZES])
    print(f"# fitted exponents: total {p_tot:.3f}, assembly {p_asm:.3f}, solve {p_sol:.3f} "
          f"(target total <= {TARGETS['exponent']})")
    n_max = SIZES[-1]
    ns_st = 1e9 * t[(n_max, "asm")] / (n_max - 1)
    nw = newton_step(n_max)
    print(f"# Newton step at N={n_max} (derod.solvers.newton path; Hessian "
          f"{'SPD: Cholesky' if nw['pd'] else 'indefinite: Cholesky fails, banded LU'}): "
          f"{nw['step']:.3f} s (target < {TARGETS['newton_step_s']} s)")
    print("#   parts: " + ", ".join(f"{k} {nw[k]:.3f} s" for k in
                                    ("refresh_frames", "rod.q", "evaluate(2)",
                                     "newton_direction", "evaluate(1)")))
    if args.plot:
        plot(t, PLOT)
        print(f"# wrote {PLOT}")
    print(f"scaling exponent={p_tot:.4f} ns_per_stencil={ns_st:.1f} N_max={n_max} "
          f"newton_step_s={nw['step']:.4f}")


if __name__ == "__main__":
    main()
