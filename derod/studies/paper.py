"""Reproduction of da Fonseca & Malta, "Lancret helices", Figs. 1-3 (data and figures).

The three paper cases (docs/physics.md §2) are the packaged scenes ``fig1a``, ``fig1b``, ``fig1c``:
M3 = 0.05, L = 130, C = 0.9 B, and

- (a) B = 1, kF(0) = 0.24: circular helix, r0 ≈ 4;
- (b) B = 1 + 0.007 s, kF(0) = 0.24: conical helix, r0 ≈ 4, max |gλ| < 0.006;
- (c) B = 1 + 0.1 sin(0.04 s + 2), kF(0) = 0.22: r0 ≈ 4.36, max |gλ| < 0.008.

For each case :func:`run_case` evaluates the closed form on a grid (:func:`closed_form_table`:
kF, τF, radius R, pitch P and gλ of Eq. (Glamb)), counts the turns of the centerline
(:func:`count_turns`), and relaxes the discrete rod with Newton's method from the scene's
perturbed start, clamped at the closed form, then compares it with the closed form
(`compare`). The functions here return data; :func:`figure_centerlines`,
:func:`figure_projections` and :func:`figure_glambda` draw the paper's figures on matplotlib
``Figure`` objects (Agg canvas, no pyplot state); :func:`derod.output.figures.save_figure`
writes them atomically.
The ``derod paper`` command (:mod:`derod.cli.paper`) writes it all to a directory.

Pitch. P(s) is the z-rise of the full turn that starts at s. Turns that start near the end of
the rod end past s = L; there P uses the analytic continuation of the closed form (the ODE is
integrated to 2 L, ``LancretHelix(extend=1)``), so P and gλ are defined on all of [0, L].
``ClosedFormTable.s_continuation`` is the first grid arclength whose turn ends past L.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from derod.analysis.compare import compare
from derod.model.lancret import LancretHelix
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.callback import Callback
from derod.solvers.relax import relax
from derod.solvers.result import INTERRUPTED, RelaxResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "CASES",
    "CSV_COLUMNS",
    "CaseResult",
    "ClosedFormTable",
    "PaperCase",
    "closed_form_table",
    "count_turns",
    "csv_text",
    "figure_centerlines",
    "figure_glambda",
    "figure_projections",
    "reproduce",
    "run_case",
    "summary",
]

CSV_COLUMNS = ("s", "kF", "tauF", "R", "P", "g_lambda")
#: arclength spacing of the closed-form tables (scaled units)
TABLE_SPACING = 0.1
#: a marker on every MARKER_EVERY-th node of the discrete rod in Figs. 1 and 2 (and the last)
MARKER_EVERY = 10
FIG_DPI = 110


@dataclass(frozen=True)
class PaperCase:
    """One panel of the paper's Fig. 1: its scene and the values the paper states."""

    key: str  # "a", "b", "c"
    scene: str  # packaged scene name
    description: str
    r0_paper: float  # the paper's rounded r0
    glambda_bound: float | None  # the paper's bound on max |gλ| (None: not stated)


CASES: tuple[PaperCase, ...] = (
    PaperCase("a", "fig1a", "B = 1 (circular helix)", 4.0, None),
    PaperCase("b", "fig1b", "B = 1 + 0.007 s", 4.0, 0.006),
    PaperCase("c", "fig1c", "B = 1 + 0.1 sin(0.04 s + 2)", 4.36, 0.008),
)


@dataclass(frozen=True)
class ClosedFormTable:
    """The closed form sampled at arclengths ``s`` (all arrays of one length).

    ``P`` and ``g_lambda`` are NaN where the pitch is undefined (the turn starting at s would
    end past the integrated range). ``s_continuation`` is the first ``s`` whose turn ends past
    L, so that from there on P uses the analytic continuation past L (None: no such s).
    """

    s: np.ndarray
    kF: np.ndarray
    tauF: np.ndarray
    R: np.ndarray
    P: np.ndarray
    g_lambda: np.ndarray
    s_continuation: float | None

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns in order (:data:`CSV_COLUMNS`)."""
        return {name: getattr(self, name) for name in CSV_COLUMNS}


@dataclass(frozen=True)
class CaseResult:
    """Everything :func:`run_case` found for one paper case."""

    case: PaperCase
    title: str
    edges: int
    helix: LancretHelix
    table: ClosedFormTable
    turns: float
    result: RelaxResult  # the relaxation of the discrete rod (check ``converged``)
    errors: dict[str, float | None]  # compare(...).errors of the last iterate
    timings: dict[str, float] = field(default_factory=dict)  # wall seconds

    @property
    def converged(self) -> bool:
        return bool(self.result.success)

    @property
    def r0(self) -> float:
        return float(self.helix.r0)

    @property
    def max_glambda(self) -> float | None:
        """max |gλ| over the table (pitch continued past L where needed); None if undefined."""
        g = np.abs(self.table.g_lambda)
        return float(np.nanmax(g)) if np.isfinite(g).any() else None

    @property
    def max_glambda_on_rod(self) -> float | None:
        """max |gλ| over the turns that end on the rod (s + turn <= L only)."""
        t = self.table
        on = t.s < t.s_continuation if t.s_continuation is not None else np.ones_like(t.s, bool)
        g = np.abs(t.g_lambda[on])
        return float(np.nanmax(g)) if np.isfinite(g).any() else None


# --------------------------------------------------------------------------------------------
# computation


def closed_form_table(helix: LancretHelix, spacing: float = TABLE_SPACING) -> ClosedFormTable:
    """kF, τF, R, P, gλ of ``helix`` on [0, L] every ``spacing`` (the end point included)."""
    n = max(int(math.ceil(helix.length / spacing)), 1)
    s = np.linspace(0.0, helix.length, n + 1)
    ends = helix.turn_end(s)
    past = np.flatnonzero(~(ends <= helix.length))  # NaN (undefined) counts as past L
    return ClosedFormTable(
        s=s,
        kF=helix.kF(s),
        tauF=helix.tauF(s),
        R=helix.radius(s),
        P=helix.pitch(s),
        g_lambda=helix.g_lambda(s),
        s_continuation=float(s[past[0]]) if past.size else None,
    )


def count_turns(helix: LancretHelix, n: int = 20001) -> float:
    """Number of turns of the centerline about its axis e_z on [0, L]: the angle swept by
    the xy-projection, unwrapped, divided by 2π (0 for the straight rod)."""
    if helix.kappa0 == 0.0:
        return 0.0
    x = helix.centerline(np.linspace(0.0, helix.length, n))
    psi = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))
    return float(abs(psi[-1] - psi[0]) / (2.0 * np.pi))


def run_case(case: PaperCase, edges: int = 1000, callback: Callback | None = None
             ) -> CaseResult:
    """Closed form, turns and the Newton relaxation of the discrete rod of one paper case.

    The rod starts from the scene's perturbed start (5 % of r0, seed 1) with both ends clamped
    at the closed form; the solver tolerance and iteration limit are the scene's. A relaxation
    that does not converge is returned as it is (``CaseResult.converged`` is False);
    ``callback`` goes to the solver (an interrupt ends the relaxation with its last state).
    """
    t0 = time.perf_counter()
    scene = load_scene(case.scene, {"rod.edges": int(edges)})
    su = setup(scene)
    if su.helix is None:  # pragma: no cover - the packaged scenes all have [lancret]
        raise ValueError(f"scene {case.scene!r} has no [lancret] section")
    t1 = time.perf_counter()
    table = closed_form_table(su.helix)
    turns = count_turns(su.helix)
    t2 = time.perf_counter()
    result = relax(su.start, su.boundary, "newton", callback=callback,
                   **scene.solver.options("newton"))
    t3 = time.perf_counter()
    if np.isfinite(result.rod.nodes).all():
        errors = compare(result.rod, su.helix, su.boundary).errors
    else:
        errors = dict.fromkeys(("curvature", "torsion", "twist", "centerline", "clamp_force",
                                "clamp_moment", "max_strain"))
    t4 = time.perf_counter()
    timings = {"setup_s": t1 - t0, "closed_form_s": t2 - t1, "relax_s": t3 - t2,
               "compare_s": t4 - t3, "total_s": t4 - t0}
    return CaseResult(case, scene.title, int(edges), su.helix, table, turns, result, errors,
                      timings)


def reproduce(edges: int = 1000, cases: Sequence[PaperCase] = CASES,
              on_case: Callable[[CaseResult], None] | None = None,
              callback: Callback | None = None) -> list[CaseResult]:
    """:func:`run_case` for each case in order; ``on_case(result)`` after each one. A case
    whose relaxation was interrupted is the last one run."""
    out = []
    for case in cases:
        res = run_case(case, edges, callback)
        if on_case is not None:
            on_case(res)
        out.append(res)
        if res.result.outcome == INTERRUPTED:
            break
    return out


def csv_text(res: CaseResult) -> str:
    """The closed-form table of one case as CSV, with ``#`` header comments."""
    t = res.table
    h = res.helix
    cont = ("no turn ends past L" if t.s_continuation is None else
            f"turns starting at s >= {t.s_continuation:g} end past L and use it")
    lines = [
        f"# derod paper: closed form of case ({res.case.key}), scene {res.case.scene}: "
        f"{res.title}",
        f"# M3 = {h.M3:g}, kF(0) = {h.kappa0:g}, L = {h.length:g}, B(0) = {h.B0:g}, "
        f"r0 = {h.r0:.10g}; scaled units",
        "# s arclength; kF Frenet curvature; tauF torsion; R = sqrt(x^2 + y^2) radius; "
        "P pitch = z-rise of the full turn starting at s; g_lambda = Eq. (Glamb)",
        "# pitch: uses the analytic continuation of the closed form past L (ODE integrated to "
        f"{h.span:g}); {cont}; P, g_lambda empty where undefined",
        ",".join(CSV_COLUMNS),
    ]
    cols = list(t.columns().values())
    for row in zip(*cols, strict=True):
        lines.append(",".join("" if not math.isfinite(v) else f"{v:.12g}" for v in row))
    return "\n".join(lines) + "\n"


def summary(results: Sequence[CaseResult]) -> dict:
    """The content of ``summary.json``: per case r0, max |gλ|, turns, errors, converged."""
    interrupted = any(r.result.outcome == INTERRUPTED for r in results)
    cases = {}
    for r in results:
        cases[r.case.key] = {
            "scene": r.case.scene,
            "title": r.title,
            "edges": r.edges,
            "r0": r.r0,
            "r0_paper": r.case.r0_paper,
            "max_glambda": r.max_glambda,
            "max_glambda_on_rod": r.max_glambda_on_rod,
            "glambda_bound_paper": r.case.glambda_bound,
            "pitch_continuation_from_s": r.table.s_continuation,
            "turns": r.turns,
            "converged": r.converged,
            "outcome": r.result.outcome,
            "status": r.result.status.name.lower(),
            "message": r.result.message,
            "iterations": r.result.iterations,
            "residual": r.result.residual,
            # an unconverged rod is not a result: its errors are kept apart, by another name
            "errors": r.errors if r.converged else None,
            "errors_unconverged_last_iterate": None if r.converged else r.errors,
            "timings": r.timings,
        }
    return {
        "pitch": "z-rise of the turn starting at s; past L the analytic continuation of the "
                 "closed form (integrated to 2 L)",
        "all_converged": all(r.converged for r in results) and not interrupted,
        "interrupted": interrupted,
        "cases": cases,
    }


# --------------------------------------------------------------------------------------------
# figures

_CF_STYLE = {"color": "#1f4e99", "linewidth": 1.3}
_ROD_STYLE = {"color": "#d62728", "marker": "o", "markersize": 3.2, "linestyle": "none",
              "markerfacecolor": "none", "markeredgewidth": 0.9}
_UNITS = "(scaled units)"


def _marker_nodes(n_nodes: int) -> np.ndarray:
    return np.unique(np.append(np.arange(0, n_nodes, MARKER_EVERY), n_nodes - 1))


def _dense_centerline(res: CaseResult, n: int = 2601) -> np.ndarray:
    return res.helix.centerline(np.linspace(0.0, res.helix.length, n))


def _status_note(res: CaseResult) -> str:
    return f"rod NOT converged ({res.result.status.name.lower()}): not drawn"


def _rod_label(results: Sequence[CaseResult]) -> str:
    edges = sorted({r.edges for r in results})
    n = ", ".join(str(e) for e in edges)
    return f"relaxed discrete rod, N = {n} edges (every {MARKER_EVERY}th node)"


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=FIG_DPI)
    FigureCanvasAgg(fig)
    return fig


def _legend_handles():
    from matplotlib.lines import Line2D

    return [Line2D([], [], **_CF_STYLE), Line2D([], [], **_ROD_STYLE)]


def figure_centerlines(results: Sequence[CaseResult]) -> Figure:
    """Fig. 1: the 3D centerlines side by side, closed form (line) and relaxed rod (markers)."""
    from matplotlib.ticker import MaxNLocator

    fig = _new_figure(3.4 * len(results), 6.2)
    for k, res in enumerate(results):
        ax = fig.add_subplot(1, len(results), k + 1, projection="3d")
        X = _dense_centerline(res)
        ax.plot(X[:, 0], X[:, 1], X[:, 2], **_CF_STYLE)
        pts = [X]
        if res.converged:
            x = res.result.rod.nodes[_marker_nodes(res.result.rod.n_nodes)]
            ax.plot(x[:, 0], x[:, 1], x[:, 2], **_ROD_STYLE)
            pts.append(x)
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.04 * (hi - lo).max()
        lo, hi = lo - pad, hi + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo), zoom=1.22)  # equal scale on x, y, z
        ax.view_init(elev=12.0, azim=-55.0)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(nbins=3))
        ax.zaxis.set_major_locator(MaxNLocator(nbins=8))
        ax.tick_params(labelsize=7, pad=0)
        ax.set_xlabel(f"x {_UNITS}", fontsize=7, labelpad=-2)
        ax.set_ylabel(f"y {_UNITS}", fontsize=7, labelpad=-2)
        ax.set_zlabel(f"z {_UNITS}", fontsize=8, labelpad=0)
        title = f"({res.case.key}) {res.case.description}\n$r_0$ = {res.r0:.4f}, " \
                f"{res.turns:.2f} turns"
        if not res.converged:
            title += "\n" + _status_note(res)
        fig.text((k + 0.5) / len(results), 0.8, title, ha="center", va="bottom", fontsize=9,
                 color="black" if res.converged else "#b00000")
    fig.suptitle("Lancret helices (da Fonseca & Malta, Fig. 1): $M_3$ = 0.05, "
                 r"$\Gamma$ = C/B = 0.9, L = 130 (scaled units)", fontsize=10)
    fig.legend(_legend_handles(), ["closed form (Frenet-Serret integration)",
                                   _rod_label(results)],
               loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.0, right=0.96, bottom=0.07, top=0.89, wspace=0.05)
    return fig


def figure_projections(results: Sequence[CaseResult]) -> Figure:
    """Fig. 2: the projections on the xy-plane, closed form (line) and relaxed rod (markers)."""
    fig = _new_figure(3.4 * len(results), 4.0)
    axes = fig.subplots(1, len(results), squeeze=False)[0]
    for ax, res in zip(axes, results, strict=True):
        X = _dense_centerline(res)
        ax.plot(X[:, 0], X[:, 1], **_CF_STYLE)
        if res.converged:
            x = res.result.rod.nodes[_marker_nodes(res.result.rod.n_nodes)]
            ax.plot(x[:, 0], x[:, 1], **_ROD_STYLE)
        ax.plot([0.0], [0.0], marker="+", color="0.3", markersize=7)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"x {_UNITS}", fontsize=8)
        ax.set_ylabel(f"y {_UNITS}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        title = f"({res.case.key}) {res.case.description}"
        if not res.converged:
            title += "\n" + _status_note(res)
        ax.set_title(title, fontsize=9, color="black" if res.converged else "#b00000")
    fig.suptitle("Projections on the xy-plane (da Fonseca & Malta, Fig. 2); "
                 "+ marks the helical axis", fontsize=10)
    fig.legend(_legend_handles(), ["closed form", _rod_label(results)],
               loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.2, top=0.84, wspace=0.35)
    return fig


def figure_glambda(results: Sequence[CaseResult]) -> Figure:
    """Fig. 3: gλ(s) of the cases with a paper bound ((b), (c)), one panel each."""
    shown = [r for r in results if r.case.glambda_bound is not None]
    if not shown:
        raise ValueError("figure_glambda needs case (b) or (c)")
    fig = _new_figure(7.0, 2.0 + 2.0 * len(shown))
    axes = fig.subplots(len(shown), 1, sharex=True, squeeze=False)[:, 0]
    colors = {"b": "#1f4e99", "c": "#2a8a3e"}
    for ax, res in zip(axes, shown, strict=True):
        t = res.table
        bound = res.case.glambda_bound
        ax.plot(t.s, t.g_lambda, color=colors.get(res.case.key, "k"), linewidth=1.2,
                label=r"$g_\lambda(s)$, Eq. (Glamb)")
        ax.axhline(0.0, color="0.5", linewidth=0.6)
        for sign in (1.0, -1.0):
            ax.axhline(sign * bound, color="#b00000", linestyle="--", linewidth=0.9,
                       label=rf"paper's bound $\pm${bound:g}" if sign > 0 else None)
        if t.s_continuation is not None:
            ax.axvspan(t.s_continuation, t.s[-1], color="0.85", alpha=0.7, linewidth=0,
                       label="pitch from the continuation past L")
        ax.set_ylim(-1.6 * bound, 1.35 * bound)
        ax.set_xlim(t.s[0], t.s[-1])
        ax.set_ylabel(r"$g_\lambda$ (1/length, scaled units)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.set_title(f"({res.case.key}) {res.case.description}: "
                     rf"max $|g_\lambda|$ = {res.max_glambda:.5f}", fontsize=9)
        ax.legend(fontsize=7, loc="lower left", ncol=3, framealpha=0.9)
    axes[-1].set_xlabel(f"arclength s {_UNITS}", fontsize=8)
    fig.suptitle(r"$g_\lambda(s) = (R^2 + P^2/4\pi^2)^{-1/2} - (k_F^2 + \tau_F^2)^{1/2}$ "
                 "of the closed form (da Fonseca & Malta, Fig. 3)", fontsize=10)
    fig.subplots_adjust(left=0.11, right=0.98, bottom=0.1, top=0.86, hspace=0.35)
    return fig


