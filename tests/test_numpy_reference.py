"""The vectorized NumPy implementation (benchmarks/numpy_der.py) against derod's kernels.

On random rods (N = 5..50 edges, per-edge B, C, EA, random rest curvatures, twists and lengths,
random angles, stored reference frames and reference twists from a different configuration,
the latter shifted by random multiples of 2π) the energy, its parts, the reference twists, the
gradient and the banded Hessian of both must agree to 1e-12 relative to their largest entry.
The NumPy reference itself is checked against central finite differences, so that the agreement
is one between two independent implementations of docs/physics.md §3, not a copy of one another.

Not skippable: the reference is loaded from its file; a missing or broken file is an error.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import random_curve  # the shared test helper (tests/ is on sys.path)

from derod.energy.rod_energy import RodEnergy
from derod.kernels.assemble import assemble
from derod.kernels.layout import HALF_BANDWIDTH, n_dofs
from derod.model.boundary import Boundary
from derod.model.rod import Rod

REF_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_der.py"
TOL = 1e-12


def _load_reference():
    spec = importlib.util.spec_from_file_location("derod_bench_numpy_der", REF_PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # raises (the test errors) if the file is missing/broken
    return module


npder = _load_reference()


def random_rod(rng: np.random.Generator, n_edges: int, move: float = 0.3) -> Rod:
    """A random rod whose configuration is away from the state of its stored frames.

    The stored tangents, directors and reference twists are those of a first random curve
    (random material frame); the nodes are then moved by up to ``move`` times the shortest edge
    and the angles drawn at random, without refreshing the frames.
    """
    x0 = random_curve(rng, n_edges)
    rod = Rod.from_nodes(
        x0, rng.uniform(0.3, 3.0, n_edges), rng.uniform(0.3, 3.0, n_edges),
        rng.uniform(0.3, 3.0, n_edges), d1=rng.standard_normal((n_edges, 3)), rest="initial",
    )
    rod.rest_kappa = rod.rest_kappa + 0.3 * rng.standard_normal((n_edges - 1, 4))
    rod.rest_twist = rod.rest_twist + 0.3 * rng.standard_normal(n_edges - 1)
    rod.rest_lengths = rod.rest_lengths * rng.uniform(0.8, 1.2, n_edges)
    rod.ref_twist = rod.ref_twist + 2.0 * np.pi * rng.integers(-2, 3, n_edges - 1)
    lmin = float(np.linalg.norm(np.diff(x0, axis=0), axis=1).min())
    d = rng.standard_normal(x0.shape)
    d /= np.linalg.norm(d, axis=1)[:, None]
    rod.nodes = x0 + move * lmin * rng.uniform(0.0, 1.0, (n_edges + 1, 1)) * d
    rod.theta = rng.uniform(-np.pi, np.pi, n_edges)
    return rod


def kernel_eval(rod: Rod, q: np.ndarray, want: int):
    n = n_dofs(rod.n_edges)
    grad = np.full(n, np.nan)
    hband = np.full((HALF_BANDWIDTH + 1, n), np.nan)
    ref = np.zeros(rod.n_edges - 1)
    parts = np.zeros(3)
    e = assemble(q, rod.ref_tangents, rod.ref_directors, rod.ref_twist, rod.rest_lengths,
                 *rod.bending_pair(), rod.C, rod.EA, rod.rest_kappa, rod.rest_twist, want, grad,
                 hband, ref, parts)
    return e, grad, hband, ref, parts


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| / max |b| (b is the kernels' value)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert np.isfinite(a).all() and np.isfinite(b).all()
    scale = float(np.max(np.abs(b)))
    assert scale > 0.0
    return float(np.max(np.abs(a - b))) / scale


SEEDS = list(range(24))


@pytest.mark.parametrize("seed", SEEDS)
def test_energy_gradient_hessian_match_kernels(seed):
    rng = np.random.default_rng(1000 + seed)
    n_edges = int(rng.integers(5, 51)) if seed > 1 else (5, 50)[seed]
    rod = random_rod(rng, n_edges)
    q = rod.q
    e_k, g_k, h_k, ref_k, parts_k = kernel_eval(rod, q, 2)
    e_n, g_n, h_n, ref_n, parts_n = npder.assemble_rod(rod, q, 2)
    assert abs(e_n - e_k) <= TOL * abs(e_k)
    assert rel_err(parts_n, parts_k) <= TOL
    assert rel_err(ref_n, ref_k) <= TOL
    assert rel_err(g_n, g_k) <= TOL
    assert h_n.shape == h_k.shape == (HALF_BANDWIDTH + 1, n_dofs(n_edges))
    assert rel_err(h_n, h_k) <= TOL
    # the banded storage leaves the unused upper-left triangle zero in both
    for d in range(1, HALF_BANDWIDTH + 1):
        assert not h_n[HALF_BANDWIDTH - d, :d].any()
        assert not h_k[HALF_BANDWIDTH - d, :d].any()
    # the energy-only and gradient-only paths are the same function
    for want in (0, 1):
        e_k2, g_k2, _, ref_k2, _ = kernel_eval(rod, q, want)
        e_n2, g_n2, h_n2, ref_n2, _ = npder.assemble_rod(rod, q, want)
        assert abs(e_n2 - e_k) <= TOL * abs(e_k)
        assert abs(e_k2 - e_k) <= TOL * abs(e_k)
        assert rel_err(ref_n2, ref_k) <= TOL
        assert h_n2 is None
        if want == 1:
            assert rel_err(g_n2, g_k) <= TOL
            assert rel_err(g_k2, g_k) <= TOL


def test_matches_kernels_right_after_refresh():
    """At the reference state of the stored frames (λ = 0), through RodEnergy."""
    rng = np.random.default_rng(7)
    rod = random_rod(rng, 20)
    rod.refresh_frames()
    q = rod.q
    ev = RodEnergy(rod, Boundary()).evaluate(q, 2)
    e_n, g_n, h_n, _, _ = npder.assemble_rod(rod, q, 2)
    assert abs(e_n - ev.energy) <= TOL * abs(ev.energy)
    assert rel_err(g_n, ev.grad) <= TOL
    assert rel_err(h_n, ev.hband) <= TOL


def _dense(hband: np.ndarray) -> np.ndarray:
    ku = hband.shape[0] - 1
    n = hband.shape[1]
    H = np.zeros((n, n))
    for c in range(n):
        for r in range(max(0, c - ku), c + 1):
            H[r, c] = H[c, r] = hband[ku + r - c, c]
    return H


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numpy_reference_against_finite_differences(seed):
    """The reference's gradient and Hessian are the derivatives of its own energy."""
    rng = np.random.default_rng(50 + seed)
    rod = random_rod(rng, 6)
    q = rod.q
    _, g, hband, _, _ = npder.assemble_rod(rod, q, 2)
    H = _dense(hband)
    h = 1e-5
    g_fd = np.empty_like(q)
    H_fd = np.empty((q.size, q.size))
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = h
        ep = npder.assemble_rod(rod, q + dq, 1)
        em = npder.assemble_rod(rod, q - dq, 1)
        g_fd[k] = (ep[0] - em[0]) / (2.0 * h)
        H_fd[:, k] = (ep[1] - em[1]) / (2.0 * h)
    assert np.max(np.abs(g_fd - g)) <= 1e-7 * np.max(np.abs(g))
    assert np.max(np.abs(H_fd - H)) <= 1e-6 * np.max(np.abs(H))
    assert np.max(np.abs(H_fd - H_fd.T)) <= 1e-6 * np.max(np.abs(H))
