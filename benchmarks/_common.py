"""Shared helpers of the benchmarks: seeded test rods, a median timer, band solves.

Not a test module and not part of the installed package; the benchmark scripts import it
from their own directory (``python benchmarks/<script>.py`` puts it on ``sys.path``).
"""

from __future__ import annotations

import gc
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from derod.energy.banded import reduce_band
from derod.kernels.assemble import assemble_auto as assemble
from derod.kernels.layout import HALF_BANDWIDTH, n_dofs
from derod.model.boundary import Boundary
from derod.model.rod import Rod

SEED = 20240601
EDGES_PER_TURN = 100
"""The benchmark helix turns by 2π/100 per edge at every N, so every stencil looks alike."""


def helix_nodes(n_edges: int, edges_per_turn: int = EDGES_PER_TURN, radius: float = 1.0,
                pitch: float = 0.5) -> np.ndarray:
    """Nodes (n_edges + 1, 3) of a circular helix, vectorized (no Python loop over nodes)."""
    phi = 2.0 * np.pi * np.arange(n_edges + 1) / edges_per_turn
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                            pitch * phi / (2.0 * np.pi)])


def perturbed_helix(n_edges: int, seed: int = SEED, frac: float = 0.05,
                    frac_theta: float | None = None) -> Rod:
    """A seeded rod on a helix of ``n_edges`` edges, moved away from its stored frames.

    Rest state: the helix itself (so the rest curvatures and twists are those of the helix),
    with per-edge B, C, EA drawn in [0.5, 2] × (1, 1, 400). Then every node moves by up to
    ``frac`` of the edge length and every angle by up to ``frac_theta`` (default ``frac``)
    rad, without refreshing the stored reference frames (the derivatives are then taken away
    from the reference state). The first and last two nodes and the end angles stay put (a
    clamped helix). Random node noise makes the clamped Hessian indefinite (the soft global
    bending modes of a long helix have eigenvalues ~1e-3 at N = 300 and fall like N⁻⁴, and the
    noise prestresses them; twist noise of 0.05 rad does too), so the Cholesky benchmarks use
    ``frac=0`` (the stress-free clamped helix, positive definite; LAPACK's cost does not
    depend on the values).
    """
    rng = np.random.default_rng(seed)
    x = helix_nodes(n_edges)
    B = rng.uniform(0.5, 2.0, n_edges)
    C = rng.uniform(0.5, 2.0, n_edges)
    EA = 400.0 * rng.uniform(0.5, 2.0, n_edges)
    rod = Rod.from_nodes(x, B, C, EA, d1_first=(0.0, 0.0, 1.0), rest="initial")
    h = float(np.linalg.norm(x[1] - x[0]))
    dx = frac * h * rng.uniform(-1.0, 1.0, x.shape)
    dx[:2] = 0.0
    dx[-2:] = 0.0
    dth = (frac if frac_theta is None else frac_theta) * rng.uniform(-1.0, 1.0, n_edges)
    dth[0] = 0.0
    dth[-1] = 0.0
    rod.nodes += dx
    rod.theta += dth
    return rod


@dataclass
class Buffers:
    """Output arrays of :func:`derod.kernels.assemble.assemble` for one rod."""

    grad: np.ndarray
    hband: np.ndarray
    ref: np.ndarray
    parts: np.ndarray

    @classmethod
    def for_rod(cls, rod: Rod) -> Buffers:
        n = n_dofs(rod.n_edges)
        return cls(np.zeros(n), np.zeros((HALF_BANDWIDTH + 1, n)), np.zeros(rod.n_edges - 1),
                   np.zeros(3))


def assemble_rod(rod: Rod, q: np.ndarray, want: int, buf: Buffers) -> float:
    """One call of the assembly kernel on the rod's stored frames and parameters."""
    return assemble(q, rod.ref_tangents, rod.ref_directors, rod.ref_twist, rod.rest_lengths,
                    *rod.bending_pair(), rod.C, rod.EA, rod.rest_kappa, rod.rest_twist, want,
                    buf.grad, buf.hband, buf.ref, buf.parts)


def clamped_range(rod: Rod) -> tuple[int, int]:
    """Free unknowns q[lo:hi] of the rod clamped at both ends."""
    return Boundary.clamped().free_range(rod.n_edges)


def solve_reduced(hband: np.ndarray, grad: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Newton direction on the free unknowns: reduce the band, banded Cholesky (LAPACK pbsv).

    Raises ``numpy.linalg.LinAlgError`` if the reduced Hessian is not positive definite.
    """
    H = reduce_band(hband, lo, hi)
    return sla.solveh_banded(H, -grad[lo:hi], check_finite=False)


SHIFT = 1e-9
"""Relative diagonal shift of :func:`cholesky_band` (see there)."""


def cholesky_band(n_edges: int) -> tuple[np.ndarray, int, int, bool]:
    """Full upper band of the clamped, stress-free benchmark helix, ready for Cholesky.

    Returns (hband, lo, hi, shifted). The reduced Hessian of the stress-free helix is positive
    definite, but its condition number grows like N⁴ (Cartesian unknowns, soft global bending
    modes), and at N ≈ 1e6 round-off makes banded Cholesky fail near the end. Then (only then)
    ``SHIFT · max diag`` is added to the diagonal (``shifted`` True): LAPACK's operation count
    does not depend on the values, so the timing is that of the unshifted factorization.
    """
    rod = perturbed_helix(n_edges, frac=0.0)
    buf = Buffers.for_rod(rod)
    assemble_rod(rod, rod.q, 2, buf)
    lo, hi = clamped_range(rod)
    rhs = np.ones(n_dofs(n_edges))
    try:
        solve_reduced(buf.hband, rhs, lo, hi)
        return buf.hband, lo, hi, False
    except np.linalg.LinAlgError:
        buf.hband[HALF_BANDWIDTH] += SHIFT * float(np.max(buf.hband[HALF_BANDWIDTH]))
        solve_reduced(buf.hband, rhs, lo, hi)
        return buf.hband, lo, hi, True


def jit_warmup() -> float:
    """Load (or compile) every kernel the benchmarks call on a small rod; returns seconds."""
    t0 = time.perf_counter()
    rod = perturbed_helix(10)
    buf = Buffers.for_rod(rod)
    for want in (0, 1, 2):
        assemble_rod(rod, rod.q, want, buf)
    rod.copy().refresh_frames()
    return time.perf_counter() - t0


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1) -> float:
    """Median wall time (s) of ``fn()`` over ``repeat`` runs after ``warmup`` untimed runs.

    The garbage collector is disabled during each timed call (and run between calls).
    """
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        gc.collect()
        gc.disable()
        try:
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        finally:
            gc.enable()
    return float(np.median(times))


def interleaved_medians(cases: dict[str, Callable[[], object]], rounds: int = 7,
                        min_time: float = 0.02) -> dict[str, float]:
    """Median time (s) per call of each case, measured round-robin.

    On a shared machine the load changes during a run; timing all cases in every round (instead
    of one case after the other) exposes them to the same load, so their ratios (e.g. the cost
    per stencil at different N) are meaningful. Each case is warmed up once; cases faster than
    ``min_time`` are repeated in a batch so that one timing lasts about ``min_time``.
    """
    batch = {}
    for name, fn in cases.items():
        t0 = time.perf_counter()
        fn()
        dt = max(time.perf_counter() - t0, 1e-9)
        batch[name] = max(1, int(min_time / dt))
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            gc.collect()
            gc.disable()
            try:
                t0 = time.perf_counter()
                for _ in range(batch[name]):
                    fn()
                times[name].append((time.perf_counter() - t0) / batch[name])
            finally:
                gc.enable()
    return {name: float(np.median(ts)) for name, ts in times.items()}


def fit_exponent(ns, ts) -> tuple[float, float]:
    """Least-squares fit log t = p log N + c; returns (p, exp(c))."""
    p, c = np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(ts, float)), 1)
    return float(p), float(np.exp(c))


def machine_line() -> str:
    """One line describing the machine (for the table headers)."""
    import numba
    import scipy

    return (f"# {platform.machine()} {os.cpu_count()} cpu(s), Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
            f"numba {numba.__version__}")
