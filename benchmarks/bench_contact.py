"""Self-contact: the broad phase (KD-tree on edge midpoints) and the narrow phase (energy,
gradient and COO Hessian of the candidate pairs) on an ideal plectoneme of N edges.

The rod runs up one strand of a two-strand ply (radius R = 1.05 a, pitch angle 20°: the
strands' axes 2R apart) and back down the other, edges of length a (seeded jitter of 1 % of
a on the nodes), so the candidate pairs per edge do not depend on N. Median of repeats; the
exponent is the least-squares slope of log t against log N. Last line:
``contact broad_phase exponent=E ...``.
"""

from __future__ import annotations

import time

import numpy as np

from derod.energy.contact import candidate_pairs
from derod.kernels import contact as kc
from derod.kernels.layout import pack_q

SEED = 20240601
A = 0.01
GHAT = 0.1 * A
ALPHA = np.deg2rad(20.0)


def plectoneme_nodes(n_edges: int, rng: np.random.Generator) -> np.ndarray:
    """Nodes (n_edges + 1, 3): up one strand of the ply, down the other, edge length ≈ a."""
    n_half = n_edges // 2
    R = 1.05 * A
    s = A * np.arange(n_half + 1)  # arclength along a strand
    phi = s * np.sin(ALPHA) / R  # a helix of radius R at pitch angle α
    z = s * np.cos(ALPHA)
    up = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    down = np.column_stack([R * np.cos(phi + np.pi), R * np.sin(phi + np.pi), z])[::-1]
    x = np.vstack([up, down[: n_edges - n_half]])
    return x + 0.01 * A * rng.standard_normal(x.shape)


def median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    rng = np.random.default_rng(SEED)
    sizes = [1000, 10000, 100000]
    # warm-up (JIT of the narrow phase, KD-tree code paths)
    x = plectoneme_nodes(200, rng)
    rest = np.linalg.norm(np.diff(x, axis=0), axis=1)
    pa, pb = candidate_pairs(x, rest, A, GHAT)
    q = pack_q(x, np.zeros(200))
    buf = (np.zeros(q.size), np.empty(144 * pa.size, np.int64), np.empty(144 * pa.size, np.int64),
           np.empty(144 * pa.size), np.zeros((200, 3)), np.empty(kc.N_SUMMARY))
    kc.contact_assemble(q, 200, False, pa, pb, rest, A, GHAT, 1.0, 2, *buf)
    rows = []
    print(f"{'N':>8} {'pairs':>8} {'broad_s':>10} {'narrow_s':>10} {'active':>8}")
    for n in sizes:
        x = plectoneme_nodes(n, rng)
        rest = np.linalg.norm(np.diff(x, axis=0), axis=1)
        repeats = 7 if n <= 10000 else 3
        tb = median_time(lambda x=x, rest=rest: candidate_pairs(x, rest, A, GHAT), repeats)
        pa, pb = candidate_pairs(x, rest, A, GHAT)
        q = pack_q(x, np.zeros(n))
        m = 144 * pa.size
        buf = (np.zeros(q.size), np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m),
               np.zeros((n, 3)), np.empty(kc.N_SUMMARY))

        def narrow(q=q, n=n, pa=pa, pb=pb, rest=rest, buf=buf):
            kc.contact_assemble(q, n, False, pa, pb, rest, A, GHAT, 1.0, 2, *buf)

        tn = median_time(narrow, repeats)
        rows.append((n, pa.size, tb, tn, int(buf[5][kc.SUM_ACTIVE])))
        print(f"{n:>8} {pa.size:>8} {tb:>10.4f} {tn:>10.4f} {rows[-1][4]:>8}")
    ln = np.log([r[0] for r in rows])
    eb = np.polyfit(ln, np.log([r[2] for r in rows]), 1)[0]
    en = np.polyfit(ln, np.log([r[3] for r in rows]), 1)[0]
    last = rows[-1]
    print(f"contact broad_phase exponent={eb:.3f} narrow_exponent={en:.3f} N_max={last[0]} "
          f"pairs={last[1]} broad_s={last[2]:.4f} narrow_s={last[3]:.4f}")


if __name__ == "__main__":
    main()
