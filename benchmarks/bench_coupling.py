"""The inertia (Morse index) and a solve of H = band + S, S a sparse coupling, N = 250 … 1e5.

S: ``n_springs`` springs between distant node pairs (the block of each on its 6 unknowns),
added to the clamped Hessian of the seeded perturbed helix. Timed (round-robin medians):
``band``: the banded LDLᵀ count of the band alone (the path without coupling); ``bordered``:
:meth:`derod.energy.linalg.Hessian.inertia` (the band count plus the Schur complement of the
bordered system: exact); ``solve``: :meth:`Hessian.lu_solve` (banded LU + Woodbury);
``dense_ldl``: the inertia from ``scipy.linalg.ldl`` of the dense matrix (exact, O(N³), up to
N = 2000); ``splu``: one ``scipy.sparse.linalg.splu`` solve of the sparse H (no inertia).
Each row also checks that the bordered count equals the dense one (where computed).

    python benchmarks/bench_coupling.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from _common import interleaved_medians, jit_warmup, machine_line, perturbed_helix  # noqa: E402

from derod.energy.free_dofs import free_dofs  # noqa: E402
from derod.energy.linalg import Hessian  # noqa: E402
from derod.energy.rod_energy import RodEnergy  # noqa: E402
from derod.energy.term import Coupling  # noqa: E402
from derod.kernels.layout import node_slice  # noqa: E402
from derod.model.boundary import Boundary  # noqa: E402

SIZES = (250, 500, 1000, 2000, 10_000, 100_000)
DENSE_MAX = 2000
ROUNDS = 5


def coupled_hessian(n_edges: int, n_springs: int, k: float = 50.0) -> Hessian:
    rod = perturbed_helix(n_edges)
    b = Boundary.clamped()
    ev = RodEnergy(rod, b).evaluate(rod.q, 2)
    rng = np.random.default_rng(1)
    blocks = []
    for _ in range(n_springs):
        a, c = sorted(rng.choice(np.arange(2, n_edges - 1), 2, replace=False))
        u = rng.standard_normal(3)
        u /= np.linalg.norm(u)
        K = k * np.outer(u, u) - 0.3 * k * (np.eye(3) - np.outer(u, u))  # indefinite
        dofs = np.r_[np.arange(node_slice(a).start, node_slice(a).stop),
                     np.arange(node_slice(c).start, node_slice(c).stop)]
        blocks.append(Coupling.block(dofs, np.block([[K, -K], [-K, K]])))
    free = free_dofs(b, n_edges)
    return free.hessian(ev.hband, Coupling.join(blocks))


def main() -> None:
    jit_warmup()
    cases, checks = {}, {}
    for n in SIZES:
        for m in (1, 8):
            H = coupled_hessian(n, m)
            rhs = np.ones(H.n)
            cases[(n, m, "band")] = lambda H=H: Hessian(H.band).inertia(0.0)
            cases[(n, m, "bordered")] = lambda H=H: H.inertia(0.0)
            cases[(n, m, "solve")] = lambda H=H, rhs=rhs: H.lu_solve(rhs)
            S = sp.csc_matrix(H.dense()) if n <= DENSE_MAX else None
            if n <= DENSE_MAX:
                D = H.dense()
                cases[(n, m, "dense_ldl")] = lambda D=D: sla.ldl(D)
                cases[(n, m, "splu")] = lambda S=S, rhs=rhs: spla.splu(S).solve(rhs)
                _, d, _ = sla.ldl(D)
                checks[(n, m)] = (H.inertia(0.0)[0], int(np.sum(np.linalg.eigvalsh(d) < 0)))
    t = interleaved_medians(cases, rounds=ROUNDS)
    print(machine_line())
    print("# ms, medians; index: bordered / dense (ldl of the dense matrix)")
    print(f"{'N':>7} {'springs':>7} {'band':>8} {'bordered':>9} {'solve':>8} {'dense_ldl':>10} "
          f"{'splu':>8} {'index':>9}")
    for n in SIZES:
        for m in (1, 8):
            row = [1e3 * t[(n, m, key)] if (n, m, key) in t else float("nan")
                   for key in ("band", "bordered", "solve", "dense_ldl", "splu")]
            idx = "{} / {}".format(*checks[(n, m)]) if (n, m) in checks else "-"
            print(f"{n:>7} {m:>7} " + " ".join(f"{v:8.2f}" for v in row) + f" {idx:>9}")


if __name__ == "__main__":
    main()
