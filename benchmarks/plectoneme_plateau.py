"""The plectoneme's plateau and its convergence (issue 28; docs/physics.md, "The
plectoneme"): the problem of tests/plectoneme_checks.py (L = 200 a, F a²/B = 0.0247,
C = 3 B, Φ = 3.6 turns), at N = 200 and the default barrier width:

1. the ply by descent, then continuation in the end rotation over half a turn: at every
   accepted point the turns, the torque against the hard-core ply's, the ply radius, the
   link's error, min_gap, the contact pairs and the Morse index;
2. the barrier width ĝ from 0.1 a to 0.005 a (Newton from the ply at the default width;
   κ at its default B ĝ/a⁴): torque, radius and min_gap, and the change per halving;
3. the ply by descent at N = 400 against N = 200.

    python benchmarks/plectoneme_plateau.py [--plot plateau.png]

Last line (machine readable): ``plectoneme_plateau torque_rel=… radius=… width_halving=…
n_doubling=… link_error=… min_gap=…`` (the worst over the plateau's stable points; the
change at the default width's halving; N = 200 → 400).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import plectoneme_checks as pc  # noqa: E402

from derod import relax  # noqa: E402
from derod.analysis.continuation import continue_branch  # noqa: E402
from derod.energy.contact import DEFAULT_WIDTH, contact_summary, enable_contact  # noqa: E402

WIDTHS = (0.1, 0.05, 0.02, 0.01, 0.005)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plot", help="write the torque along the plateau and against ĝ here")
    args = ap.parse_args()
    alpha, m_ply = pc.hard_core_ply(pc.F * pc.A**2 / pc.B)
    print(f"hard-core ply: alpha = {np.degrees(alpha):.3f} deg, M a/B = {m_ply:.5f}")
    rod = pc.ply_by_descent(200)
    rows = []

    def see(p):
        link_error, gap = pc.passage_measures(p.rod, p.param / (2 * np.pi))
        rows.append({"turns": p.param / (2 * np.pi), "torque": pc.torque(p.rod),
                     "R": pc.ply_radius(p.rod.nodes) / pc.A, "link_error": link_error,
                     "min_gap": gap, "pairs": contact_summary(p.rod)["pairs"],
                     "index": p.morse_index, "z_end": float(p.rod.nodes[-1, 2])})

    r = rod.copy()
    phi0 = 2 * np.pi * pc.TURNS
    r.theta[-1] -= phi0  # the parameter adds λ to the held angle
    res = continue_branch(r, pc.BOUNDARY, "end_rotation", phi0, phi0 + np.pi, steps=20,
                          switch=False, callback=see, max_points=40)
    print(f"continuation: {res.message}")
    print(f"{'turns':>7} {'M a/B':>9} {'vs ply':>8} {'R/a':>7} {'|ΔLk|':>9} {'gap/a':>7} "
          f"{'pairs':>5} {'index':>5} {'z_end':>8}")
    for w in rows:
        print(f"{w['turns']:7.4f} {w['torque']:9.5f} {w['torque'] / m_ply - 1:+8.2%} "
              f"{w['R']:7.4f} {w['link_error']:9.1e} {w['min_gap']:7.4f} {w['pairs']:5d} "
              f"{w['index']:5d} {w['z_end']:8.3f}")
    stable = [w for w in rows if w["index"] == 0]
    worst = max(stable, key=lambda w: abs(w["torque"] / m_ply - 1))
    print(f"\nbarrier width (N = 200, Φ = {pc.TURNS} turns; default ĝ = {DEFAULT_WIDTH:g} a)")
    print(f"{'ĝ/a':>7} {'M a/B':>9} {'vs ply':>8} {'R/a':>7} {'gap/a':>7}")
    by_width = {}
    for w in WIDTHS:
        r = rod.copy()
        enable_contact(r, radius=pc.A, width=w * pc.A)
        out = relax(r, pc.BOUNDARY, "newton")
        if not out.success:
            print(f"{w:7.3f} {out.message}")
            continue
        by_width[w] = pc.torque(out.rod)
        print(f"{w:7.3f} {by_width[w]:9.5f} {by_width[w] / m_ply - 1:+8.2%} "
              f"{pc.ply_radius(out.rod.nodes) / pc.A:7.4f} "
              f"{contact_summary(out.rod)['min_gap']:7.4f}")
    halving = abs(by_width[DEFAULT_WIDTH / 2] / by_width[DEFAULT_WIDTH] - 1)
    fine = pc.ply_by_descent(400)
    m400 = pc.torque(fine)
    doubling = abs(m400 / pc.torque(rod) - 1)
    print(f"\nN = 400: M a/B = {m400:.5f} ({m400 / m_ply - 1:+.2%} vs the ply), R/a = "
          f"{pc.ply_radius(fine.nodes) / pc.A:.4f}; change from N = 200: {doubling:.2%}")
    if args.plot:
        plot(args.plot, stable, by_width, m_ply)
    print(f"plectoneme_plateau torque_rel={worst['torque'] / m_ply - 1:.4f} "
          f"radius={max(w['R'] for w in stable):.4f} width_halving={halving:.4f} "
          f"n_doubling={doubling:.4f} link_error={max(w['link_error'] for w in rows):.1e} "
          f"min_gap={min(w['min_gap'] for w in rows):.4f}")


def plot(path: str, stable: list[dict], by_width: dict, m_ply: float) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.2))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot([w["turns"] for w in stable], [w["torque"] for w in stable], ".-")
    ax1.axhline(m_ply, ls="--", color="0.4", label="hard-core ply")
    ax1.set_xlabel("end rotation (turns)")
    ax1.set_ylabel("torque M a/B")
    ax1.legend(fontsize=8)
    ws = sorted(by_width)
    ax2.semilogx(ws, [by_width[w] for w in ws], "o-")
    ax2.axhline(m_ply, ls="--", color="0.4")
    ax2.set_xlabel("barrier width ĝ/a")
    ax2.set_ylabel("torque M a/B")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
