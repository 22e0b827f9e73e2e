"""Cost of a critical-length study against one stability run of the same scene.

The study is ``derod stability SCENE --sweep rod.length=5:130:26`` (Newton from the closed form
at every sample, the closed form integrated once at L = 130 and restricted; every change of the
Morse index located on the branch followed by continuation at frozen N). The single run is
``derod stability SCENE`` at L = 130 (relax + spectrum). Both go through the CLI in this
process after a JIT warm-up, in the same run. Last line:
``study crossings=<n> wall_s=<float> single_s=<float> ratio=<float>``.

    python benchmarks/bench_study.py [--scene fig1b] [--samples 26]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from derod.cli.main import main as cli


def run(argv: list[str]) -> float:
    t = time.perf_counter()
    status = cli(argv)
    wall = time.perf_counter() - t
    if status not in (0, 1):
        raise SystemExit(f"derod {' '.join(argv)} exited {status}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="fig1b")
    ap.add_argument("--samples", type=int, default=26)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(["stability", args.scene, "--edges", "40", "--quiet", "--out", str(tmp / "w")])
        single = run(["stability", args.scene, "--quiet", "--out", str(tmp / "single")])
        study = run(["stability", args.scene, "--sweep", f"rod.length=5:130:{args.samples}",
                     "--quiet", "--out", str(tmp / "study")])
        rep = json.loads((tmp / "study" / "stability.json").read_text())
    crit = rep["critical"]
    for c in crit:
        state = c["kind"] if c["resolved"] else f"NOT located ({c['reason']})"
        print(f"  L = {c['value']:.10g}  {state}, Morse {c['morse_before']} → "
              f"{c['morse_after']}, {c['edges']} edges")
    resolved = sum(c["resolved"] for c in crit)
    print(f"resolved {resolved} of {len(crit)}")
    print(f"study crossings={len(crit)} wall_s={study:.2f} single_s={single:.2f} "
          f"ratio={study / single:.1f}")


if __name__ == "__main__":
    main()
