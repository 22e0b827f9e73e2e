"""Cost of a 10-point stability study along each family parameter against one stability run.

For each parameter P (rod.length, lancret.M3, lancret.kappa0, lancret.K0) the study is
``derod stability SCENE --set rod.length=L --edges N --sweep P=LO:HI:10``: a scene with
[lancret] is studied on its closed-form helix (derod.analysis.helix_critical: the Morse index
of the sampled closed form at each sample, every change located as the root of an eigenvalue
there, classified, and the branch bifurcating there followed to its fold); the single run is
``derod stability SCENE --set rod.length=L --edges N`` (relax + spectrum). Both go through the
CLI in this process after a JIT warm-up; the ratio is CPU time (``time.process_time``: the
machine is shared; wall time is printed too). Also printed: the CPU cost of one family
member (:func:`derod.scene.family.scene_family`) along P, the mean over 5 members after a
first one.

``--check`` (not timed) checks every located value independently of the study:

- at fixed parameters, the scene set up afresh (no family) at the value × (1 ∓ 1e-6): the
  eigenvalue that crosses has opposite signs there (a bracketed root, with the same edges);
- against the continuum (tests/continuum: Jacobi fields along the exact helix, EA = 1600 B
  as derod's default section): the value located again at h/2, h/4 and extrapolated
  (Richardson) against the parameter at which the continuum's first conjugate point is L.

The studies (modest sizes, under a minute each on a loaded 2-core machine at N = 60):

- rod.length: fig1b, 26 … 35 (the first critical length, 30.93 at N = 60)
- lancret.M3: fig1b at L = 32, 0.03 … 0.07
- lancret.kappa0: fig1a at L = 30, 0.2 … 0.3
- lancret.K0: fig1a at L = 30, 0 … 0.12 (0.5 kF(0) B(0))

    python benchmarks/bench_study.py [--edges 60] [--only lancret.M3] [--check]

Per parameter, the last line is ``study param=P crossings=C ratio=R`` (C: the changes of
the Morse index in the sweep; the line before says how many were located).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from derod.cli.main import main as cli
from derod.scene import load_scene
from derod.scene.family import scene_family

ROOT = Path(__file__).resolve().parents[1]

#: parameter -> (scene, rod.length, lo, hi)
STUDIES = {
    "rod.length": ("fig1b", 32.0, 26.0, 35.0),
    "lancret.M3": ("fig1b", 32.0, 0.03, 0.07),
    "lancret.kappa0": ("fig1a", 30.0, 0.2, 0.3),
    "lancret.K0": ("fig1a", 30.0, 0.0, 0.12),
}
SAMPLES = 10
#: the scenes for the continuum, written out independently of derod: B(s), kF(0) (M3 = 0.05,
#: C = 0.9 B, EA = 4 B / r² with r = 0.05, clamped)
CONTINUUM = {"fig1a": (lambda s: 1.0 + 0.0 * s, 0.24), "fig1b": (lambda s: 1.0 + 0.007 * s, 0.24)}


def run(argv: list[str]) -> tuple[float, float]:
    """(CPU s, wall s) of one CLI call."""
    c, t = time.process_time(), time.perf_counter()
    status = cli(argv)
    cpu, wall = time.process_time() - c, time.perf_counter() - t
    if status not in (0, 1):
        raise SystemExit(f"derod {' '.join(argv)} exited {status}")
    return cpu, wall


def member_ms(scene: str, length: float, edges: int, param: str, lo: float, hi: float
              ) -> float:
    """Mean CPU ms of one family member along ``param`` (5 members after a first one)."""
    sc = load_scene(scene, {"rod.length": length, "rod.edges": edges})
    fam = scene_family(sc, param, max_value=hi if param == "rod.length" else None)
    fam(lo + 0.5 * (hi - lo), None)
    c = time.process_time()
    for k in range(5):
        fam(lo + (0.3 + 0.1 * k) * (hi - lo), None)
    return (time.process_time() - c) / 5 * 1e3


def bracket_check(scene: str, length: float, param: str, crit: dict) -> tuple[float, float]:
    """λ_j of the sampled closed form (j the crossing eigenvalue) of the scene set up afresh
    at the value × (1 ∓ 1e-6), at the crossing's edges: opposite signs at a root."""
    from derod.analysis.spectrum import spectrum
    from derod.scene.setup import setup

    j, v = crit["eigenvalue_index"], crit["value"]
    out = []
    for f in (1.0 - 1e-6, 1.0 + 1e-6):
        sets = {"rod.length": length, "rod.edges": crit["edges"], "start.perturbation": 0.0,
                param: v * f}
        su = setup(load_scene(scene, sets))
        out.append(float(spectrum(su.rod, su.boundary, k=j + 2, vectors=False,
                                  warn=False).eigenvalues[j]))
    return out[0], out[1]


def continuum_value(scene: str, length: float, param: str, guess: float) -> float:
    """The parameter value at which the continuum's first conjugate point is ``length``
    (rod.length: the first conjugate point itself)."""
    from scipy.optimize import brentq

    sys.path.insert(0, str(ROOT / "tests"))
    from continuum.jacobi import conjugate_points

    B, k0 = CONTINUUM[scene]
    par = {"M3": 0.05, "kappa0": k0, "K0": 0.0}

    def first(**change) -> float:
        p = {**par, **change}
        pts = conjugate_points(B, lambda s: 0.9 * B(s), p["M3"], p["kappa0"], K0=p["K0"],
                               L_max=1.5 * length, n=1, EA=lambda s: 1600.0 * B(s))
        return pts[0][0] if pts else np.inf

    if param == "rod.length":
        return first()
    key = param.split(".")[1]
    lo, hi = guess * 0.98, guess * 1.02
    if key == "K0" and guess < 0.05:
        lo, hi = max(0.0, guess - 0.002), guess + 0.002
    return float(brentq(lambda x: first(**{key: x}) - length, lo, hi, xtol=1e-14, rtol=1e-13))


def check(scene: str, length: float, param: str, edges: int, crit: dict) -> None:
    """Print the independent checks of one located value (see the module docstring)."""
    from derod.analysis.helix_critical import HelixCritical, refined

    a, b = bracket_check(scene, length, param, crit)
    print(f"    check: λ{crit['eigenvalue_index'] + 1} of the scene set up at the value "
          f"× (1 ∓ 1e-6): {a:+.3e}, {b:+.3e} ({'opposite signs' if a * b < 0 else 'SAME SIGN'})")
    sc = load_scene(scene, {"rod.length": length, "rod.edges": edges})
    fam = scene_family(sc, param, max_value=crit["bracket"][1] * 1.1
                       if param == "rod.length" else None)
    fields = {k: v for k, v in crit.items() if k in HelixCritical.__dataclass_fields__}
    fields["bracket"] = tuple(fields["bracket"])
    fields["fold"], fields["folds"] = None, []
    ex = refined(fam, HelixCritical(**fields))
    want = continuum_value(scene, length, param, crit["value"])
    vals = ", ".join(f"{v:.10g}" for v in ex["values"])
    rel = abs(ex["value"] - want) / abs(want)
    print(f"    check: at h, h/2, h/4 {vals} (edges {ex['edges']}), order {ex['order']:.2f}, "
          f"Richardson {ex['value']:.10g}; continuum {want:.10g} (rel. {rel:.1e})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--edges", type=int, default=60)
    ap.add_argument("--only", choices=sorted(STUDIES), default=None)
    ap.add_argument("--check", action="store_true",
                    help="check every located value independently (not timed)")
    args = ap.parse_args()
    n = str(args.edges)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(["stability", "fig1a", "--edges", "20", "--set", "rod.length=10", "--quiet",
             "--out", str(tmp / "warm")])
        run(["stability", "fig1a", "--edges", "20", "--set", "rod.length=10", "--quiet",
             "--sweep", "lancret.K0=0:0.01:2", "--out", str(tmp / "warm.s")])
        for param, (scene, length, lo, hi) in STUDIES.items():
            if args.only and param != args.only:
                continue
            common = ["--set", f"rod.length={length}", "--edges", n, "--quiet"]
            single = run(["stability", scene, *common, "--out", str(tmp / f"{param}.1")])
            study = run(["stability", scene, *common, "--sweep", f"{param}={lo}:{hi}:{SAMPLES}",
                         "--out", str(tmp / f"{param}.s")])
            rep = json.loads((tmp / f"{param}.s" / "stability.json").read_text())
            ms = member_ms(scene, length, args.edges, param, lo, hi)
            crit = rep["critical"]
            index = rep["sweep"]["morse_index"]
            changes = int(sum(abs(b - a) for a, b in zip(index[:-1], index[1:], strict=True)))
            print(f"{param}: {scene} at L = {length:g}, {n} edges, {param} = {lo:g} … {hi:g} "
                  f"({SAMPLES} points); Morse indices {index}")
            for c in crit:
                if not c["resolved"]:
                    print(f"  NOT located between {c['bracket'][0]:g} and {c['bracket'][1]:g}: "
                          f"{c['reason']}")
                    continue
                f = c.get("fold")
                fold = f"; the bifurcating branch folds at {f['value']:.10g}" if f else ""
                print(f"  {param} = {c['value']:.10g}  {c['kind']}, Morse {c['morse_before']} → "
                      f"{c['morse_after']}{fold}")
                if args.check:
                    check(scene, length, param, args.edges, c)
            located = sum(abs(c["index_change"]) for c in crit if c["resolved"])
            print(f"  cpu: study {study[0]:.2f} s, single {single[0]:.2f} s; wall: study "
                  f"{study[1]:.2f} s, single {single[1]:.2f} s; family member {ms:.1f} ms; "
                  f"located {located} of {changes}")
            print(f"study param={param} crossings={changes} ratio={study[0] / single[0]:.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
