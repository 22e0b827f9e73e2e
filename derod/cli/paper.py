"""``derod paper --out DIR``: reproduce Figs. 1-3 of da Fonseca & Malta, "Lancret helices".

For the cases (a), (b), (c) (scenes fig1a, fig1b, fig1c) it prints r0, max |gλ| and the number
of turns beside the paper's values, relaxes each discrete rod with Newton from the scene's
perturbed start and prints its errors against the closed form, and writes to DIR:

- ``closed_form_a.csv``, ``closed_form_b.csv``, ``closed_form_c.csv``: s, kF, tauF, R, P,
  g_lambda (empty where undefined; the header says how the pitch is continued past L);
- ``fig1_centerlines.png``, ``fig2_projections.png``, ``fig3_glambda.png``;
- ``summary.json``: r0, max_glambda, turns, errors, converged flags and timings per case.

A relaxation that does not converge is reported on stderr, marked in the figure titles (its
rod is not drawn) and in summary.json, and makes the exit status 1. SIGINT, SIGTERM or SIGHUP
stop the run at the next Newton iteration: the cases done so far (the interrupted one with its
last state) go to summary.json with ``"interrupted": true`` and the closed-form tables are
written, the figures are not; the exit status is 128 + the signal (130, 143, 129).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from derod.errors import DerodError
from derod.output.figures import save_figure
from derod.output.files import atomic_write_json, atomic_write_text, prepare_output_dir
from derod.solvers.interrupt import SolverInterrupt, deferred_signals
from derod.solvers.result import CONVERGED, INTERRUPTED
from derod.studies.paper import (
    CaseResult,
    csv_text,
    figure_centerlines,
    figure_glambda,
    figure_projections,
    reproduce,
    summary,
)

FIGURES = ("fig1_centerlines.png", "fig2_projections.png", "fig3_glambda.png")


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--edges", type=int, default=1000,
                   help="edges of each discrete rod (default 1000)")
    p.add_argument("--force", action="store_true",
                   help="allow writing into a non-empty output directory")


def _fmt(v) -> str:
    return "—" if v is None else f"{v:.3e}"


def _print_case(res: CaseResult) -> None:
    c = res.case
    g = res.max_glambda
    g_txt = "—" if g is None else f"{g:.6f}" if g >= 1e-6 else f"{g:.1e}"
    bound = "= 0 (circular helix)" if c.glambda_bound is None else f"< {c.glambda_bound:g}"
    print(f"({c.key}) {c.scene}: {res.title}")
    print(f"    r0 = {res.r0:.5f}   (paper ≈ {c.r0_paper:g})")
    print(f"    max|g_lambda| = {g_txt}   (paper {bound}; pitch continued past L)")
    print(f"    turns = {res.turns:.3f}")
    r = res.result
    state = CONVERGED if res.converged else "NOT CONVERGED"
    print(f"    newton, {res.edges} edges: {state} after {r.iterations} iterations, "
          f"residual {r.residual:.2e}, relax {res.timings['relax_s']:.2f} s, "
          f"case {res.timings['total_s']:.2f} s")
    e = res.errors
    label = "errors vs closed form" if res.converged else "errors of the UNCONVERGED last iterate"
    print(f"    {label}: " + "  ".join(f"{k} {_fmt(e.get(k))}" for k in
          ("curvature", "torsion", "twist", "centerline", "clamp_force", "max_strain")))
    if not res.converged:
        print(f"derod paper: case ({c.key}) did NOT converge: {r.message}", file=sys.stderr)
    sys.stdout.flush()


def run(args: argparse.Namespace) -> int:
    if args.edges < 4:
        raise DerodError(f"--edges must be >= 4 (both ends clamped), got {args.edges}")
    out = prepare_output_dir(args.out, force=args.force)  # before any computation
    t0 = time.perf_counter()
    with SolverInterrupt() as stop:
        results = reproduce(args.edges, on_case=_print_case, callback=stop.wrap(None))
        with deferred_signals():
            for res in results:
                atomic_write_text(out / f"closed_form_{res.case.key}.csv", csv_text(res))
            if stop.requested or any(r.result.outcome == INTERRUPTED for r in results):
                data = summary(results)
                data["interrupted"] = True
                data["timings"] = {"computation_s": time.perf_counter() - t0}
                atomic_write_json(out / "summary.json", data)
                print(f"derod paper: interrupted after {len(results)} of 3 cases; summary.json "
                      f"written to {out}/", file=sys.stderr)
                return stop.exit_status()
    t1 = time.perf_counter()
    figs = (figure_centerlines(results), figure_projections(results), figure_glambda(results))
    for name, fig in zip(FIGURES, figs, strict=True):
        save_figure(fig, out / name)
    t2 = time.perf_counter()
    data = summary(results)
    data["timings"] = {"computation_s": t1 - t0, "figures_s": t2 - t1, "total_s": t2 - t0}
    atomic_write_json(out / "summary.json", data)
    print(f"computation {t1 - t0:.2f} s, figures {t2 - t1:.2f} s; written to {out}/")
    if not data["all_converged"]:
        bad = ", ".join(f"({r.case.key})" for r in results if not r.converged)
        print(f"derod paper: NOT CONVERGED: {bad}; see summary.json", file=sys.stderr)
        return 1
    return 0
