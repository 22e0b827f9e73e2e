# %% [markdown]
# # Stability of the clamped Lancret helices of the paper
#
# For each of the paper's B(s) (M3 = 0.05, C = 0.9 B, the paper's kF(0), clamped at both
# ends): the lowest eigenvalues of the sampled closed-form helix against its length L ≤ 130 at
# fixed edge length h = 130/1000; every critical point of the helix itself below 130 (where
# the helix loses stability: roots of its eigenvalues, `derod.analysis.helix_critical`) with
# its kind, and the Morse index at L = 130; each of the first five again at h/2 and h/4 with
# its Richardson value; for the first, the fold of the branch that bifurcates there (**where a
# slightly imperfect rod jumps**), its distance from the helix, and the same at h/2 and h/4;
# and, with helical intrinsic curvature (the same deformed helix, K0 = f·kF(0)B(0)), where the
# helix first loses stability for each f.
#
# Run as a script, one process per helix (tens of minutes each on a shared core):
#
#     python examples/helix_stability.py a|b|c [--out DIR]
#     python examples/helix_stability.py plot [--out DIR]
#
# `DIR` defaults to `results/helix_stability` under the current directory; a case writes
# `DIR/stability_<case>.json` and prints its tables; `plot` draws `DIR/stability_length.png`
# and `DIR/stability_intrinsic.png` from the results there (nothing is written anywhere
# else: the figures of the documentation are these PNGs, copied into `docs/` by hand).
# Opened as a notebook, the last cells draw and show the figures of the results in `DIR`.

# %%
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from _common import save_and_show
from matplotlib.figure import Figure

from derod.analysis.critical import richardson
from derod.analysis.helix_critical import halved_edges, helix_critical_points, refined
from derod.model.lancret import LancretHelix
from derod.output.files import atomic_write_json
from derod.scene import load_scene, scene_from_dict
from derod.scene.family import scene_family
from derod.scene.setup import boundary_of, closed_form
from derod.studies.helix_stability import _r0

SCENES = {"a": "fig1a", "b": "fig1b", "c": "fig1c"}
#: intrinsic curvature K0 = f kF(0) B(0)
FRACTIONS = (0.0, 0.25, 0.5, 0.75, 0.9, 1.0)
#: the sampled lengths (the helix's index changes between them are located as roots)
LENGTHS = np.arange(5.0, 130.0 + 1e-9, 5.0)
DEFAULT_OUT = Path(os.environ.get("DEROD_HELIX_STABILITY_OUT", "results/helix_stability"))


def turns(helix: LancretHelix, length: float) -> float:
    """How many times the helix of ``length`` winds about its axis."""
    s = np.linspace(0.0, length, 4001)
    x = helix.centerline(s)
    phi = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))
    return float(abs(phi[-1] - phi[0]) / (2 * np.pi))


# %% [markdown]
# ## One helix: its critical points, their refinement, the fold, the intrinsic curvature

# %%
def first_fold(family, boundary, first, length_scale, factors=(1, 2, 4)) -> dict:
    """The critical point ``first`` and the fold of the branch bifurcating there at h, h/2,
    h/4 (``first.edges`` N and N' with h exactly halved, as :func:`refined`), and the
    Richardson values of both."""
    crit, folds, dist, edges = [], [], [], []
    at_h = None
    for f in factors:
        n = halved_edges(first.edges, boundary, f)

        def fixed(value, edges=None, n=n):  # the family at N' edges, whatever the value
            return family(value, n if edges is None else edges)

        _, (c,) = helix_critical_points(fixed, list(first.bracket), k=4, name="rod.length",
                                        length_scale=length_scale, first_only=True)
        crit.append(c.value)
        edges.append(c.edges)
        folds.append(c.fold.value if c.fold else None)
        dist.append(c.fold.distance_r0 if c.fold else None)
        at_h = at_h or c.as_dict()
    return {"critical": richardson(crit), "edges": edges, "at_h": at_h,
            "fold": richardson(folds) if None not in folds else {"values": folds},
            "fold_distance_r0": dist}


def run_case(case: str, out: Path, intrinsic: bool = True) -> dict:
    """The study of helix ``case`` (a, b or c), written to ``out/stability_<case>.json``."""
    t0 = time.perf_counter()
    base = load_scene(SCENES[case], {"start.perturbation": 0.0})
    helix = closed_form(base)
    family = scene_family(base, "rod.length", max_value=130.0, helix=helix)
    pts, cr = helix_critical_points(family, LENGTHS, k=4, name="rod.length", fold=False)
    result: dict = {
        "case": case, "scene": SCENES[case], "edge_length": base.rod.length / base.rod.edges,
        "lengths": [p.value for p in pts], "edges": [p.edges for p in pts],
        "eigenvalues": [p.eigenvalues.tolist() for p in pts],
        "morse_index": [p.morse_index for p in pts],
        "critical": [c.as_dict() for c in cr],
        "morse_index_at_130": pts[-1].morse_index,
    }
    print(f"({case}) {SCENES[case]}, h = {result['edge_length']:g}: the helix's critical "
          f"lengths below 130; Morse index {result['morse_index_at_130']} at L = 130")
    print("| k | h | h/2 | h/4 | order | Richardson | kind |")
    print("|---|---|---|---|---|---|---|")
    for i, (d, c) in enumerate(zip(result["critical"], cr, strict=True), 1):
        if i <= 5:
            d["extrapolated"] = ex = refined(family, c)
            v = ex["values"]
            print(f"| {i} | {v[0]:.6f} | {v[1]:.6f} | {v[2]:.6f} | {ex['order']:.2f} | "
                  f"{ex['value']:.6f} | {c.kind} |", flush=True)
        else:
            print(f"| {i} | {c.value:.6f} | | | | | {c.kind} |", flush=True)
    if cr:
        first = cr[0]
        ff = first_fold(family, boundary_of(base), first,
                        _r0(base, "rod.length", helix))
        result["first_fold"] = ff
        result["critical"][0]["fold"] = ff["at_h"]["fold"]
        result["critical"][0]["folds"] = ff["at_h"]["folds"]
        result["turns_at_first_critical"] = turns(helix, first.value)
        c, f = ff["critical"], ff["fold"]
        print(f"({case}) first point at h, h/2, h/4: "
              + ", ".join(f"{v:.6f}" for v in c["values"])
              + f" (order {c['order']:.2f}, Richardson {c['value']:.6f}); "
              f"{result['turns_at_first_critical']:.3f} turns")
        if f.get("order") is not None:
            print(f"({case}) the branch bifurcating there folds at "
                  + ", ".join(f"{v:.6f}" for v in f["values"])
                  + f" (order {f['order']:.2f}, Richardson {f['value']:.6f}), "
                  + ", ".join(f"{d:.2f}" for d in ff["fold_distance_r0"])
                  + " r0 from the helix")
        else:
            print(f"({case}) the branch bifurcating there: folds {f['values']}")
    if intrinsic:
        k0max = helix.kappa0 * helix.B0
        kstudy = []
        print(f"({case}) intrinsic curvature: the first critical length")
        print("| f = K0/(kF(0)B(0)) | first critical length | kind |")
        print("|---|---|---|")
        for f in FRACTIONS:
            sc = scene_from_dict(base.raw, base.source, overrides={"lancret.K0": f * k0max})
            famk = scene_family(sc, "rod.length", max_value=130.0)
            pk, ck = helix_critical_points(famk, LENGTHS, k=2, name="rod.length", fold=False,
                                           first_only=True)
            kstudy.append({"fraction": f, "K0": f * k0max,
                           "first_critical": ck[0].value if ck else None,
                           "critical": [c.as_dict() for c in ck],
                           "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in pk],
                           "lengths": [p.value for p in pk]})
            print(f"| {f:g} | " + (f"{ck[0].value:.6f} | {ck[0].kind} |" if ck
                                   else "> 130 | |"), flush=True)
        result["intrinsic"] = kstudy
    result["wall_s"] = time.perf_counter() - t0
    atomic_write_json(out / f"stability_{case}.json", result)
    return result


# %% [markdown]
# ## The figures
#
# Left to right (a), (b), (c): the lowest eigenvalues of the sampled helix against L (symlog
# scale), the helix's critical points (red dashed: where it loses stability) and, for the
# first, the fold of the branch that bifurcates there (green dotted: where a slightly
# imperfect rod jumps). Then the first critical length against the intrinsic curvature.

# %%
def figures(out: Path) -> dict[str, Figure]:
    """The two figures (file name -> Figure) of the results in ``out``."""
    data = {c: json.loads((out / f"stability_{c}.json").read_text()) for c in SCENES
            if (out / f"stability_{c}.json").exists()}
    if not data:
        raise FileNotFoundError(f"no stability_<case>.json in {out}: run "
                                "`python examples/helix_stability.py a|b|c --out DIR` first")
    fig = Figure(figsize=(11, 3.8))
    for i, (c, d) in enumerate(sorted(data.items())):
        ax = fig.add_subplot(1, len(data), i + 1)
        L = np.array(d["lengths"])
        ev = np.array(d["eigenvalues"])
        for j in range(ev.shape[1]):  # C2, C3 mark the critical points and the fold
            ax.plot(L, ev[:, j], "-" if j == 0 else ":", lw=1.5 if j == 0 else 0.9,
                    color=("C0", "C1", "C4", "C5", "C6", "C7")[j % 6], label=f"λ{j + 1}")
        for k, cr in enumerate(d["critical"]):
            ax.axvline(cr["value"], color="C3", lw=0.6, ls="--",
                       label="helix loses stability (critical point)" if k == 0 else None)
            if cr.get("fold"):
                ax.axvline(cr["fold"]["value"], color="C2", lw=1.0, ls=":",
                           label="its bifurcating branch folds (the rod jumps)")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-5)
        ax.set_xlabel("helix length L (scaled units)")
        crit = d["critical"]
        title = f"({c}) {d['scene']}"
        if crit:
            title += f": the helix loses stability at L = {crit[0]['value']:.3f}"
            if crit[0].get("fold"):
                title += f",\nthe rod jumps at L = {crit[0]['fold']['value']:.3f}"
        ax.set_title(title, fontsize=9)
        if i == 0:
            ax.set_ylabel("lowest eigenvalues (mass-weighted)")
        ax.grid(alpha=0.3)
    legend: dict = {}  # one legend for the panels (the fold is drawn where there is one)
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(lab, h)
    fig.tight_layout(rect=(0.0, 0.08, 1.0, 1.0))
    fig.legend(list(legend.values()), list(legend.keys()), loc="lower center",
               ncol=len(legend), fontsize=8, frameon=False)
    figs = {"stability_length.png": fig}
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot(1, 1, 1)
    for i, (c, d) in enumerate(sorted(data.items())):
        if "intrinsic" not in d:
            continue
        f = np.array([k["fraction"] for k in d["intrinsic"]])
        lc = np.array([k["first_critical"] if k["first_critical"] is not None else np.nan
                       for k in d["intrinsic"]])
        ax.plot(f, lc, "o-", color=f"C{i}", label=f"({c}) {d['scene']}")
        none = np.isnan(lc)
        ax.plot(f[none], np.full(none.sum(), 130.0 + 1.5 * i), "^", color=f"C{i}", mfc="none",
                ms=8)
    ax.plot([], [], "^", color="gray", mfc="none", label="stable up to L = 130")
    ax.set_xlabel("intrinsic curvature K0 / (kF(0) B(0))")
    ax.set_ylabel("where the helix first loses stability, L")
    ax.set_ylim(0, 140)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("clamped Lancret helix: intrinsic curvature and stability", fontsize=9)
    fig.tight_layout()
    figs["stability_intrinsic.png"] = fig
    return figs


def plot(out: Path) -> None:
    """Write (and, in a notebook, show) the figures of the results in ``out``, into ``out``."""
    for name, fig in figures(out).items():
        save_and_show(fig, out / name)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Stability of the clamped Lancret helices of the "
                                "paper: python examples/helix_stability.py a|b|c|plot "
                                "[--out DIR] (see the first cell of this file)")
    p.add_argument("case", choices=[*SCENES, "plot"])
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"the results folder, where `plot` draws too (default: {DEFAULT_OUT} "
                        "under the current directory)")
    p.add_argument("--no-intrinsic", action="store_true", help="skip the K0 study")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.case == "plot":
        plot(args.out)
        return
    r = run_case(args.case, args.out, intrinsic=not args.no_intrinsic)
    print(f"({args.case}) written to {args.out / f'stability_{args.case}.json'} "
          f"({r['wall_s']:.0f} s)")


# %% [markdown]
# ## Run
#
# As a script: the command line above. In a notebook: the figures of the results already in
# `DEFAULT_OUT` (set `DEROD_HELIX_STABILITY_OUT`, or call `plot(Path(...))`).

# %%
if __name__ == "__main__" and "ipykernel" not in sys.modules:
    main()
elif __name__ == "__main__":
    plot(DEFAULT_OUT)
