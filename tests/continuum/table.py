"""Print the continuum reference tables of the clamped Lancret helix's critical lengths.

Run from the repository root: ``python -m tests.continuum.table`` (about a minute).
All cases: M3 = 0.05, C = 0.9 B, clamped at both ends; inextensible (EA = inf) and with
derod's default EA = 4 B / r², r = 0.05 (EA = 1600 B).
"""

from __future__ import annotations

import time

import numpy as np

from .jacobi import conjugate_points

M3 = 0.05
RADIUS = 0.05  # derod's DEFAULT_RADIUS (derod/model/rod.py); EA = 4 B / r²
L_MAX = 130.0

CASES = {
    "(a) B = 1, kF(0) = 0.24": (lambda s: 1.0 + 0.0 * s, 0.24),
    "(b) B = 1 + 0.007 s, kF(0) = 0.24": (lambda s: 1.0 + 0.007 * s, 0.24),
    "(c) B = 1 + 0.1 sin(0.04 s + 2), kF(0) = 0.22":
        (lambda s: 1.0 + 0.1 * np.sin(0.04 * s + 2.0), 0.22),
}
EPSILONS = [0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.0175, 0.02]
FRACTIONS = [0.0, 0.25, 0.5, 0.75, 0.9, 1.0]


def points(B, kappa0: float, K0: float = 0.0, n: int | None = 5, L_max: float = L_MAX):
    """(inextensible, extensible) conjugate points [(L, multiplicity)] for C = 0.9 B."""
    C = lambda s: 0.9 * B(s)  # noqa: E731
    EA = lambda s: 4.0 * B(s) / RADIUS**2  # noqa: E731
    return (conjugate_points(B, C, M3, kappa0, K0=K0, L_max=L_max, n=n),
            conjugate_points(B, C, M3, kappa0, K0=K0, L_max=L_max, n=n, EA=EA))


def fmt(pts) -> str:
    return ", ".join(f"{L:.6f}" + ("" if m == 1 else f" (x{m})") for L, m in pts) or "none"


def main() -> None:
    t0 = time.perf_counter()
    print(f"# clamped Lancret helix, M3 = {M3}, C = 0.9 B: conjugate points (critical lengths)")
    print("# inextensible | with EA = 4B/r^2, r = 0.05; multiplicity 1 unless (xm)\n")
    print("## first five conjugate points, L <= 130")
    print("| case | k | inextensible | EA = 1600 B | EA shift |")
    print("|---|---|---|---|---|")
    for name, (B, k0) in CASES.items():
        pi, pe = points(B, k0)
        for k, ((li, mi), (le, _)) in enumerate(zip(pi, pe, strict=True), 1):
            mult = "" if mi == 1 else f" (x{mi})"
            print(f"| {name} | {k} | {li:.6f}{mult} | {le:.6f} | {le - li:+.1e} |")
    print("\n## epsilon-map: B = 1 + eps s, kF(0) = 0.24, first conjugate point")
    print("| eps | inextensible | EA = 1600 B |")
    print("|---|---|---|")
    for eps in EPSILONS:
        pi, pe = points(lambda s, e=eps: 1.0 + e * s, 0.24, n=1)
        print(f"| {eps:g} | {fmt(pi)} | {fmt(pe)} |")
    print("\n## intrinsic curvature K0 = f kF(0) B(0): first conjugate point (L <= 130) and")
    print("## the number of conjugate points below 130 (Morse index of the 130-long helix)")
    print("| case | f | first, inextensible | first, EA = 1600 B | index at 130 | all below 130 |")
    print("|---|---|---|---|---|---|")
    for name, (B, k0) in CASES.items():
        for f in FRACTIONS:
            pi, pe = points(B, k0, K0=f * k0 * B(0.0), n=None)
            first_i = f"{pi[0][0]:.6f}" if pi else "> 130"
            first_e = f"{pe[0][0]:.6f}" if pe else "> 130"
            index = sum(m for _, m in pi)
            print(f"| {name.split()[0]} | {f:g} | {first_i} | {first_e} | {index} | {fmt(pi)} |")
    print(f"\n# wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
