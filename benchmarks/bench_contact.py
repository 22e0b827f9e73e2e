"""Self-contact: the broad phase (KD-tree on edge midpoints) and the narrow phase (energy,
gradient, Hessian: band part and node-pair blocks) of the candidate pairs on an ideal
plectoneme of N edges.

The rod runs up one strand of a two-strand ply (radius R = 1.05 a, pitch angle 20°: the
strands' axes 2R apart) and back down the other, edges of length a (seeded jitter of 1 % of
a on the nodes), so the candidate pairs per edge do not depend on N. Median of repeats; the
exponent is the least-squares slope of log t against log N.

Then one Newton iteration as derod.solvers.newton runs it (evaluate energy, gradient and
Hessian; restrict to the free unknowns; solve H d = −g: Cholesky, or else LU; a reordered band
is factored once by LDLᵀ for both, LU its fallback) on a clamped rod through a ply in contact
(R = a + ĝ/4: the strands' gap ĝ/2 inside the barrier width ĝ = DEFAULT_WIDTH · a, node
jitter ĝ/20) of NEWTON_EDGES edges, with the contact term and without, alternated in one
process (median of repeats). As in a solve, each rod keeps one energy (its contact term keeps
its candidate list) and one ordering of its coupling, and the state moves a little between the
iterations (along the first Newton direction, by MOTION · ĝ per iteration); the contact
iteration is also timed with its ordering computed afresh (``fresh_ordering``), with a fresh
candidate list (``fresh_list``: a new energy, as after a large step) and with both (``fresh``:
a solve's first iteration). Then the parts of each (evaluate, restrict, reorder, factor, solve)
and the reordered band's half-width; and the step guard a solver's Newton step adds with
contact on (``guard``: the swept broad phase and the conservative advancement of the
Newton direction, which the iteration above leaves out). Last line: ``contact
newton_ratio=T_with/T_without with_guard_ratio=(T_with + T_guard)/T_without ...
fresh_ordering_ratio=... fresh_list_ratio=... fresh_ratio=... reordered_ku=...
broad_phase_exponent=E``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import lapack

from derod.energy.contact import (
    DEFAULT_WIDTH,
    candidate_pairs,
    contact_term,
    enable_contact,
    nodes_of,
)
from derod.energy.free_dofs import free_dofs
from derod.energy.linalg import OrderingCache
from derod.energy.rod_energy import RodEnergy
from derod.kernels import contact as kc
from derod.kernels.layout import HALF_BANDWIDTH, pack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod

SEED = 20240601
A = 0.01
GHAT = DEFAULT_WIDTH * A
ALPHA = np.deg2rad(20.0)


NEWTON_EDGES = 20000
NEWTON_PLY = 1.0 + GHAT / (4.0 * A) + np.sin(ALPHA) ** 2 / 8.0
"""Ply radius / a of the Newton state: the gap between the strands' chords 2R − 2a − 2 sag
= ĝ/2, each chord (length a) inside its arc by the sagitta a² κ/8, κ = sin²α/R ≈ sin²α/a."""
NEWTON_JITTER = 0.05 * GHAT
MOTION = 0.01
"""Motion of the state between the timed iterations: steps along the first Newton direction,
the k-th (k = 1 … repeats) moving the nodes by at most k · MOTION · ĝ in all."""


def plectoneme_nodes(n_edges: int, rng: np.random.Generator, ply: float = 1.05,
                     jitter: float = 0.01 * A) -> np.ndarray:
    """Nodes (n_edges + 1, 3): up one strand of the ply (radius ``ply`` · a), down the other,
    edge length ≈ a, each coordinate moved by a normal ``jitter`` (standard deviation)."""
    n_half = n_edges // 2
    R = ply * A
    s = A * np.arange(n_half + 1)  # arclength along a strand
    phi = s * np.sin(ALPHA) / R  # a helix of radius R at pitch angle α
    z = s * np.cos(ALPHA)
    up = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    down = np.column_stack([R * np.cos(phi + np.pi), R * np.sin(phi + np.pi), z])[::-1]
    x = np.vstack([up, down[: n_edges - n_half]])
    return x + jitter * rng.standard_normal(x.shape)


def narrow_buffers(q: np.ndarray, pa: np.ndarray) -> tuple:
    """The output and scratch arrays of ``contact_assemble`` after ``want`` (open rod)."""
    n_edges = (q.size - 3) // 4
    nb = kc.CROSS_BLOCKS_PER_PAIR * pa.size
    table = np.full(1 << (kc.TABLE_PER_PAIR * max(pa.size, 1) - 1).bit_length(), -1, np.int64)
    return (np.zeros(q.size), np.zeros((11, q.size)), table, np.empty(nb, np.int64),
            np.empty((nb, 9)), np.zeros((n_edges, 3)), np.empty(kc.N_SUMMARY))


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
    kc.contact_assemble(q, 200, False, pa, pb, rest, A, GHAT, 1.0, 2, *narrow_buffers(q, pa))
    rows = []
    print(f"{'N':>8} {'pairs':>8} {'broad_s':>10} {'narrow_s':>10} {'active':>8}")
    for n in sizes:
        x = plectoneme_nodes(n, rng)
        rest = np.linalg.norm(np.diff(x, axis=0), axis=1)
        repeats = 7 if n <= 10000 else 3
        tb = median_time(lambda x=x, rest=rest: candidate_pairs(x, rest, A, GHAT), repeats)
        pa, pb = candidate_pairs(x, rest, A, GHAT)
        q = pack_q(x, np.zeros(n))
        buf = narrow_buffers(q, pa)

        def narrow(q=q, n=n, pa=pa, pb=pb, rest=rest, buf=buf):
            kc.contact_assemble(q, n, False, pa, pb, rest, A, GHAT, 1.0, 2, *buf)

        tn = median_time(narrow, repeats)
        rows.append((n, pa.size, tb, tn, int(buf[-1][kc.SUM_ACTIVE])))
        print(f"{n:>8} {pa.size:>8} {tb:>10.4f} {tn:>10.4f} {rows[-1][4]:>8}")
    ln = np.log([r[0] for r in rows])
    eb = np.polyfit(ln, np.log([r[2] for r in rows]), 1)[0]
    en = np.polyfit(ln, np.log([r[3] for r in rows]), 1)[0]
    last = rows[-1]
    print(f"broad_phase exponent={eb:.3f} narrow_exponent={en:.3f} N_max={last[0]} "
          f"pairs={last[1]} broad_s={last[2]:.4f} narrow_s={last[3]:.4f}")
    nw = newton_iteration_times(rng)
    print(f"{'part (s)':>10} {'with':>9} {'without':>9} {'ratio':>7}   (factor: within solve)")
    pw, po = nw["parts"]["with"], nw["parts"]["without"]
    for k in pw:
        r = pw[k] / po[k] if po[k] > 1e-5 else float("nan")
        print(f"{k:>10} {pw[k]:>9.4f} {po[k]:>9.4f} {r:>7.2f}")
    print(f"half-width: reordered {nw['ku']}, without contact {HALF_BANDWIDTH}; candidate "
          f"list built {nw['builds']} times over {nw['timed']} timed iterations with it kept")
    t0 = nw["without"]
    print(f"step guard (with contact only): {nw['guard']:.4f} s, step fraction "
          f"{nw['guard_tau']:.3g}")
    print(f"contact newton_ratio={nw['with'] / t0:.3f} with_s={nw['with']:.4f} "
          f"with_guard_ratio={(nw['with'] + nw['guard']) / t0:.3f} guard_s={nw['guard']:.4f} "
          f"without_s={t0:.4f} fresh_ordering_ratio={nw['fresh_ordering'] / t0:.3f} "
          f"fresh_list_ratio={nw['fresh_list'] / t0:.3f} fresh_ratio={nw['fresh'] / t0:.3f} "
          f"edges={NEWTON_EDGES} active={nw['active']} coupled={nw['coupled']} "
          f"reordered_ku={nw['ku']} broad_phase_exponent={eb:.3f}")


def newton_iteration_times(rng: np.random.Generator, repeats: int = 5) -> dict:
    """Median seconds of one Newton iteration with and without contact (alternated, each rod
    with its own energy and ordering kept, as in a solve; the state moved along the first
    Newton direction by MOTION · ĝ before each round), and with contact computing the ordering
    afresh
    (``fresh_ordering``; later iterations of a solve reuse it,
    :class:`~derod.energy.linalg.OrderingCache`), the candidate list afresh (``fresh_list``: a
    new energy) and both (``fresh``: the first iteration of a solve); then the parts."""
    x = plectoneme_nodes(NEWTON_EDGES, rng, ply=NEWTON_PLY, jitter=NEWTON_JITTER)
    boundary = Boundary.clamped()
    lo, hi = boundary.free_range(NEWTON_EDGES)
    cases = {}
    for key in ("with", "without", "fresh_ordering", "fresh_list", "fresh"):
        rod = Rod.from_nodes(x, 1.0, 1.0, d1_first=(1.0, 0.0, 0.0), radius=A)
        if key != "without":
            enable_contact(rod, radius=A, width=GHAT)
        cases[key] = {"rod": rod, "energy": RodEnergy(rod, boundary),
                      "fd": free_dofs(boundary, NEWTON_EDGES)}
    q0 = cases["with"]["rod"].q.copy()
    info = {}

    def iteration(case):
        ev = case["energy"].evaluate(case["rod"].q, 2)
        H = case["fd"].hessian(ev.hband, ev.coupling)
        d, _ = H.solve(-ev.grad[lo:hi])
        if d is None or not np.isfinite(d).all():
            raise RuntimeError("the Newton solve failed")
        return H, d

    for key, case in cases.items():  # warm-up (JIT)
        H, d = iteration(case)
        if not np.isfinite(case["energy"].evaluate(case["rod"].q, 0).energy):
            raise RuntimeError("the Newton state is not admissible (two strands overlap)")
        if key == "with":
            step = case["fd"].expand(d)
            step *= MOTION * GHAT / np.max(np.abs(nodes_of(case["rod"], step)).sum(axis=1))
            term = contact_term(case["energy"])
            info["active"] = int(term.last[kc.SUM_ACTIVE])
            cp = H.coupling
            info["coupled"] = int(np.count_nonzero(cp.touched(H.n))) if cp is not None else 0
            big = H._reordered()
            info["ku"] = big[1].ku if big is not None else None
    builds0 = contact_term(cases["with"]["energy"]).list_builds
    ts = {k: [] for k in cases}
    for k in range(repeats):
        q = q0 + (k + 1) * step
        for key, case in cases.items():
            case["rod"].set_q(q.copy())
            if key in ("fresh_ordering", "fresh"):
                case["fd"].ordering = OrderingCache()
            if key in ("fresh_list", "fresh"):
                case["energy"] = RodEnergy(case["rod"], boundary)
            t0 = time.perf_counter()
            iteration(case)
            ts[key].append(time.perf_counter() - t0)
    out = {k: float(np.median(v)) for k, v in ts.items()} | info
    out["builds"] = contact_term(cases["with"]["energy"]).list_builds - builds0
    # the step guard a Newton step of the solvers runs with contact on (and not without):
    # the broad phase of the swept motion and the conservative advancement of its pairs,
    # for the Newton direction at the state
    case = cases["with"]
    _, d = iteration(case)
    dq = case["fd"].expand(d)
    term = contact_term(case["energy"])
    guard = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        tau = term.max_step_fraction(case["rod"], case["rod"].q, dq)
        guard.append(time.perf_counter() - t0)
    out["guard"] = float(np.median(guard))
    out["guard_tau"] = float(tau)
    out["timed"] = repeats
    out["parts"] = {k: iteration_parts(cases[k], lo, hi, repeats)
                    for k in ("with", "without")}
    return out


def iteration_parts(case: dict, lo: int, hi: int, repeats: int) -> dict:
    """Median seconds of the parts of one iteration (the case's energy and ordering kept):
    ``evaluate`` (energy, gradient, band and coupling; contact's candidate list and narrow
    phase within), ``restrict`` (to the free unknowns), ``reorder`` (a large coupling:
    P H Pᵀ, the ordering reused), ``solve`` (the rest of H.solve, factorization included)
    and, timed apart, ``factor``: the factorization within solve (the band's Cholesky; the
    reordered band's LDLᵀ)."""
    rod, energy, fd = case["rod"], case["energy"], case["fd"]
    ts: dict[str, list[float]] = {k: [] for k in ("evaluate", "restrict", "reorder", "solve",
                                                 "factor")}
    for _ in range(repeats):
        t0 = time.perf_counter()
        ev = energy.evaluate(rod.q, 2)
        t1 = time.perf_counter()
        H = fd.hessian(ev.hband, ev.coupling)
        t2 = time.perf_counter()
        big = H._reordered()
        t3 = time.perf_counter()
        H.solve(-ev.grad[lo:hi])
        t4 = time.perf_counter()
        if big is not None:
            H._ldlt = None
            H._reordered_ldlt(0.0)
        else:
            lapack.dpbtrf(np.asfortranarray(H.band).copy(order="F"), lower=0, overwrite_ab=1)
        t5 = time.perf_counter()
        for k, a, b in (("evaluate", t0, t1), ("restrict", t1, t2), ("reorder", t2, t3),
                        ("solve", t3, t4), ("factor", t4, t5)):
            ts[k].append(b - a)
    return {k: float(np.median(v)) for k, v in ts.items()}


if __name__ == "__main__":
    main()
