"""Time to the 6 lowest eigenpairs of the clamped fig1b rod at N = 10,000 edges.

The spectrum (mass-weighted Hessian on the free unknowns, inertia-bisected shift and
shift-invert Lanczos with a banded LU; Morse index by banded LDLᵀ) is timed after a warm-up,
median of 3. A timing only: at this N the smallest eigenvalues are ill-conditioned (accuracy
studies stay at N ≤ 4000). Last line: ``stability N=10000 eig_s=<float>``.
"""

from __future__ import annotations

import time

import numpy as np

from derod.analysis.spectrum import spectrum
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.relax import relax


def main() -> None:
    n = 10_000
    scene = load_scene("fig1b", {"rod.edges": n, "start.perturbation": 0.0})
    su = setup(scene)
    res = relax(su.rod, su.boundary, "newton", tol=1e-7, max_iter=30)  # floor ~1e-8 here
    spectrum(res.rod, su.boundary, k=6, warn=False)  # warm-up (JIT, caches)
    times = []
    for _ in range(3):
        t = time.perf_counter()
        sp = spectrum(res.rod, su.boundary, k=6, warn=False)
        times.append(time.perf_counter() - t)
    print(f"relax: {res.status.name}, residual {res.residual:.2e}")
    print("eigenvalues:", np.array2string(sp.eigenvalues, precision=4))
    print(f"Morse index {sp.morse_index}, consistent with the signs: {sp.inertia_consistent}")
    print(f"stability N={n} eig_s={float(np.median(times)):.3f}")


if __name__ == "__main__":
    main()
