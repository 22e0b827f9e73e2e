# %% [markdown]
# # Stability of the clamped Lancret helices of the paper (the study in the README)
#
# For each of the paper's B(s) (M3 = 0.05, C = 0.9 B, the paper's kF(0)): the lowest
# eigenvalues of the sampled closed-form helix against its length L ≤ 130 at fixed edge length
# h = 130/1000, every critical length of the helix itself below 130 (roots of its eigenvalues,
# `derod.analysis.helix_critical`) with its kind, the Morse index at L = 130; each of the
# first five again at h/2 and h/4 with its Richardson value; for the first, the fold of the
# branch that bifurcates there (where a slightly imperfect rod jumps) and its distance from the
# helix; and, with helical intrinsic curvature (same deformed helix, K0 = f·kF(0)B(0)), how the
# first critical length moves with f.
#
# Run: `python examples/helix_stability.py CASE [--out DIR]` with CASE in a, b, c (one process
# per case, minutes each on one core; DIR defaults to `results/helix_stability` under the
# current directory). Writes `DIR/stability_<case>.json`; then
# `python examples/helix_stability.py plot --out DIR` draws `DIR/stability_length.png` and
# `DIR/stability_intrinsic.png` from them (`--docs docs` regenerates the figures of docs/).
# Opened as a notebook, the last cell shows the figures of the results already in DIR.

# %%
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from derod.analysis.helix_critical import helix_critical_points, refined
from derod.model.lancret import LancretHelix
from derod.output.files import atomic_write_json
from derod.scene import load_scene, scene_from_dict
from derod.scene.family import scene_family
from derod.scene.setup import closed_form
from derod.studies.helix_stability import _r0

SCENES = {"a": "fig1a", "b": "fig1b", "c": "fig1c"}
FRACTIONS = (0.0, 0.25, 0.5, 0.75, 0.9, 1.0)


def turns(helix: LancretHelix, length: float) -> float:
    s = np.linspace(0.0, length, 4001)
    x = helix.centerline(s)
    phi = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))
    return float(abs(phi[-1] - phi[0]) / (2 * np.pi))


def run_case(case: str, out: Path, intrinsic: bool = True) -> dict:
    t0 = time.perf_counter()
    base = load_scene(SCENES[case], {"start.perturbation": 0.0})
    helix = closed_form(base)
    lengths = np.arange(5.0, 130.0 + 1e-9, 5.0)
    family = scene_family(base, "rod.length", max_value=130.0, helix=helix)
    pts, cr = helix_critical_points(family, lengths, k=4, name="rod.length", fold=False)
    result: dict = {
        "case": case, "scene": SCENES[case], "edge_length": base.rod.length / base.rod.edges,
        "lengths": [p.value for p in pts], "edges": [p.edges for p in pts],
        "eigenvalues": [p.eigenvalues.tolist() for p in pts],
        "morse_index": [p.morse_index for p in pts],
        "critical": [c.as_dict() for c in cr],
        "morse_index_at_130": pts[-1].morse_index,
    }
    for d, c in zip(result["critical"][:5], cr[:5], strict=True):
        d["extrapolated"] = refined(family, c)
        print(f"({case}) critical L = {c.value:.8f} ({c.kind}, x{c.multiplicity}); "
              f"h/2, h/4: {d['extrapolated']['values'][1:]}; order "
              f"{d['extrapolated']['order']}, Richardson {d['extrapolated']['value']}",
              flush=True)
    if cr:
        first = cr[0]
        _, (with_fold,) = helix_critical_points(
            family, list(first.bracket), k=4, name="rod.length",
            length_scale=_r0(base, "rod.length", helix))
        result["critical"][0]["fold"] = with_fold.as_dict()["fold"]
        result["critical"][0]["folds"] = with_fold.as_dict()["folds"]
        result["turns_at_first_critical"] = turns(helix, first.value)
    if intrinsic:
        k0max = helix.kappa0 * helix.B0
        kstudy = []
        for f in FRACTIONS:
            sc = scene_from_dict(base.raw, base.source, overrides={"lancret.K0": f * k0max})
            famk = scene_family(sc, "rod.length", max_value=130.0)
            pk, ck = helix_critical_points(famk, lengths, k=2, name="rod.length", fold=False,
                                           first_only=True)
            kstudy.append({"fraction": f, "K0": f * k0max,
                           "first_critical": ck[0].value if ck else None,
                           "critical": [c.as_dict() for c in ck],
                           "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in pk],
                           "lengths": [p.value for p in pk]})
            print(f"({case}) K0 = {f:g} kF(0)B(0): first critical "
                  f"{kstudy[-1]['first_critical']}", flush=True)
        result["intrinsic"] = kstudy
    result["wall_s"] = time.perf_counter() - t0
    atomic_write_json(out / f"stability_{case}.json", result)
    return result


DEFAULT_OUT = Path("results/helix_stability")


# %%
def figures(out: Path) -> dict:
    """The two figures (name -> matplotlib Figure) of the results in ``out``."""
    from matplotlib.figure import Figure

    data = {c: json.loads((out / f"stability_{c}.json").read_text()) for c in SCENES
            if (out / f"stability_{c}.json").exists()}
    fig = Figure(figsize=(11, 3.8))
    for i, (c, d) in enumerate(sorted(data.items())):
        ax = fig.add_subplot(1, len(data), i + 1)
        L = np.array(d["lengths"])
        ev = np.array(d["eigenvalues"])
        for j in range(ev.shape[1]):
            ax.plot(L, ev[:, j], "-" if j == 0 else ":", lw=1.5 if j == 0 else 0.9,
                    label=f"λ{j + 1}")
        for cr in d["critical"]:
            ax.axvline(cr["value"], color="C3", lw=0.6, ls="--")
            if cr.get("fold"):  # where a slightly imperfect rod jumps
                ax.axvline(cr["fold"]["value"], color="C2", lw=0.6, ls=":")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-5)
        ax.set_xlabel("helix length L (scaled units)")
        ax.set_title(f"({c}) {d['scene']}: helix loses stability at L = "
                     f"{d['critical'][0]['value']:.3f}" if d["critical"] else f"({c})",
                     fontsize=9)
        if i == 0:
            ax.set_ylabel("lowest eigenvalues (mass-weighted)")
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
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
    ax.set_ylabel("first critical length (scaled units)")
    ax.set_ylim(0, 140)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("clamped Lancret helix: intrinsic curvature and stability", fontsize=9)
    fig.tight_layout()
    figs["stability_intrinsic.png"] = fig
    return figs


def plot(out: Path, docs: Path) -> None:
    """Write the figures of the results in ``out`` into ``docs``."""
    from derod.output.figures import save_figure

    for name, fig in figures(out).items():
        print("wrote", save_figure(fig, docs / name))


def main() -> None:
    p = argparse.ArgumentParser(description="Stability of the clamped Lancret helices of the "
                                "paper: python examples/helix_stability.py a|b|c|plot "
                                "[--out DIR] (see the first cell of this file)")
    p.add_argument("case", choices=[*SCENES, "plot"])
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"the results folder (default: {DEFAULT_OUT} under the current "
                        "directory)")
    p.add_argument("--docs", type=Path, default=None,
                   help="plot: where the PNGs go (default: --out; `--docs docs` replaces the "
                        "figures of the documentation)")
    p.add_argument("--no-intrinsic", action="store_true", help="skip the K0 study")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.case == "plot":
        plot(args.out, args.out if args.docs is None else args.docs)
        return
    r = run_case(args.case, args.out, intrinsic=not args.no_intrinsic)
    print(json.dumps({k: r[k] for k in ("case", "critical", "morse_index_at_130",
                                        "wall_s")}, default=str)[:2000])


# %%
if __name__ == "__main__" and "ipykernel" not in sys.modules:
    main()
elif __name__ == "__main__":  # in a notebook: the figures of the results computed already
    import io

    from IPython.display import Image, display

    for fig in figures(DEFAULT_OUT).values():
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=110, bbox_inches="tight")
        display(Image(data=png.getvalue(), format="png"))
