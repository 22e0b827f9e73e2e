"""Cost of a 10-point stability study along each family parameter against one stability run.

For each parameter P (rod.length, lancret.M3, lancret.kappa0, lancret.K0) the study is
``derod stability SCENE --set rod.length=L --edges N --sweep P=LO:HI:10`` (Newton from the
closed form at every sample, every change of the Morse index located by today's
derod.analysis.critical) and the single run ``derod stability SCENE --set rod.length=L
--edges N`` (relax + spectrum), both through the CLI in this process after a JIT warm-up.
The ratio is CPU time (``time.process_time``: the machine is shared, wall time is printed
too). Also measured: the cost of one family member (:func:`derod.scene.family.scene_family`)
along P, the mean over 5 members after a first one. Per parameter, last line:
``study param=P crossings=C located=K ratio=R``.

The studies (modest sizes, a few minutes on a loaded 2-core machine at N = 60):

- rod.length: fig1b, 26 … 35 (the first critical length, 31.0 at N = 60)
- lancret.M3: fig1b at L = 32, 0.03 … 0.07
- lancret.kappa0: fig1a at L = 30, 0.2 … 0.3
- lancret.K0: fig1a at L = 30, 0 … 0.12 (0.5 kF(0) B(0))

    python benchmarks/bench_study.py [--edges 60] [--only lancret.M3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from derod.cli.main import main as cli
from derod.scene import load_scene
from derod.scene.family import scene_family

#: parameter -> (scene, rod.length, lo, hi)
STUDIES = {
    "rod.length": ("fig1b", 32.0, 26.0, 35.0),
    "lancret.M3": ("fig1b", 32.0, 0.03, 0.07),
    "lancret.kappa0": ("fig1a", 30.0, 0.2, 0.3),
    "lancret.K0": ("fig1a", 30.0, 0.0, 0.12),
}
SAMPLES = 10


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--edges", type=int, default=60)
    ap.add_argument("--only", choices=sorted(STUDIES), default=None)
    args = ap.parse_args()
    n = str(args.edges)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(["stability", "fig1a", "--edges", "20", "--set", "rod.length=10", "--quiet",
             "--out", str(tmp / "warm")])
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
            print(f"{param}: {scene} at L = {length:g}, {n} edges, {param} = {lo:g} … {hi:g} "
                  f"({SAMPLES} points); Morse indices {rep['sweep']['morse_index']}")
            for c in crit:
                state = c["kind"] if c["resolved"] else f"NOT located ({c['reason']})"
                print(f"  {param} = {c['value']:.10g}  {state}, Morse {c['morse_before']} → "
                      f"{c['morse_after']}")
            located = sum(bool(c["resolved"]) for c in crit)
            print(f"  cpu: study {study[0]:.2f} s, single {single[0]:.2f} s; wall: study "
                  f"{study[1]:.2f} s, single {single[1]:.2f} s; family member {ms:.1f} ms")
            print(f"study param={param} crossings={len(crit)} located={located} "
                  f"ratio={study[0] / single[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
