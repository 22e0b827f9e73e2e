"""Ratio new/old of a benchmark's timings, the two source trees run alternately in one run.

    python benchmarks/compare_trees.py OLD_TREE NEW_TREE [script] [--pairs 3]

Runs ``python <tree>/benchmarks/<script>`` (default ``bench_core.py``) with ``PYTHONPATH`` =
the tree, alternating old, new, old, new, …, ``pairs`` times each, so that both meet the same
load of a shared machine. Parses the key=value floats of each run's last line and prints, per
key, the median over the runs of each tree and the ratio new/old.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys


def run(tree: str, script: str) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, os.path.join(tree, "benchmarks", script)], env=env,
                         cwd=tree, check=True, capture_output=True, text=True).stdout
    last = out.strip().splitlines()[-1]
    vals = {}
    for tok in last.split()[1:]:
        key, _, val = tok.partition("=")
        try:
            vals[key] = float(val)
        except ValueError:
            continue
    return vals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("script", nargs="?", default="bench_core.py")
    ap.add_argument("--pairs", type=int, default=3)
    a = ap.parse_args()
    got: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for _ in range(a.pairs):
        got["old"].append(run(a.old, a.script))
        got["new"].append(run(a.new, a.script))
    print(f"# {a.script}: {a.pairs} runs of each tree, alternating; medians (s)")
    for key in got["old"][0]:
        o = statistics.median(r[key] for r in got["old"])
        n = statistics.median(r[key] for r in got["new"])
        print(f"{key:>14}: old {o:.6f}  new {n:.6f}  new/old {n / o:.3f}")


if __name__ == "__main__":
    main()
