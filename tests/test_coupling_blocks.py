"""A coupling of 3 × 3 node blocks (Coupling.from_blocks, the form self-contact emits): its
matrix, restriction to free unknowns, scaling and the reordered band's solves and inertia,
each against the dense matrix built here from the blocks."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy import linalg
from derod.energy.free_dofs import FreeDofs
from derod.energy.linalg import Hessian
from derod.energy.rod_energy import dense_from_band
from derod.energy.term import Coupling
from derod.kernels.assemble import band_inf_norm, band_matvec

NODE = 4  # unknowns per node block of the layout: x, y, z and an angle


def _blocks(n_nodes: int, seed: int, hairpin: bool = True):
    """Blocks (u, v, vals) of a hairpin's two strands (node i with nodes n−1−i, n−i) and
    every node with itself (a symmetric block), u ≤ v the nodes' first unknowns."""
    rng = np.random.default_rng(seed)
    u, v, vals = [], [], []
    for i in range(n_nodes):
        s = rng.standard_normal((3, 3))
        u.append(NODE * i)
        v.append(NODE * i)
        vals.append((s + s.T).ravel())
        for j in ((n_nodes - 1 - i, n_nodes - i) if hairpin else (i + 3,)):
            if i < j < n_nodes:
                u.append(NODE * i)
                v.append(NODE * j)
                vals.append(rng.standard_normal(9))
    return np.array(u), np.array(v), np.array(vals)


def _dense_of_blocks(n: int, u, v, vals) -> np.ndarray:
    S = np.zeros((n, n))
    for a, b, w in zip(u, v, vals, strict=True):
        S[a:a + 3, b:b + 3] += w.reshape(3, 3)
        if a != b:
            S[b:b + 3, a:a + 3] += w.reshape(3, 3).T
    return S


def test_the_blocks_are_the_matrix_they_describe():
    n_nodes = 30
    n = NODE * n_nodes
    u, v, vals = _blocks(n_nodes, 1)
    cp = Coupling.from_blocks(u, v, vals)
    S = _dense_of_blocks(n, u, v, vals)
    T = np.zeros((n, n))
    np.add.at(T, (cp.rows, cp.cols), cp.vals)  # the triplets made from the blocks
    assert np.array_equal(T, S) and np.array_equal(S, S.T)
    x = np.random.default_rng(0).standard_normal(n)
    assert np.allclose(cp.matvec(x), S @ x, rtol=1e-13, atol=1e-13)
    assert np.array_equal(cp.touched(n), np.abs(S).sum(axis=0) > 0)
    assert cp.size == vals.size


@pytest.mark.parametrize("lo, hi", [(0, 120), (8, 112), (8, 120), (0, 100)])
def test_blocks_restricted_to_a_range_are_the_principal_submatrix(lo, hi):
    n_nodes = 30
    n = NODE * n_nodes
    u, v, vals = _blocks(n_nodes, 2)
    S = _dense_of_blocks(n, u, v, vals)
    free = FreeDofs(n, np.concatenate([np.arange(lo), np.arange(hi, n)]))
    H = free.hessian(np.zeros((1, n)), Coupling.from_blocks(u, v, vals))
    assert H.coupling.blocks is not None  # node-aligned ranges keep the block form
    assert np.array_equal(H.dense(), S[lo:hi, lo:hi])


def test_blocks_partly_in_the_range_fall_back_to_the_triplets():
    n_nodes = 30
    n = NODE * n_nodes
    u, v, vals = _blocks(n_nodes, 3)
    S = _dense_of_blocks(n, u, v, vals)
    lo, hi = 9, 110  # not on node boundaries: blocks cut in two
    free = FreeDofs(n, np.concatenate([np.arange(lo), np.arange(hi, n)]))
    H = free.hessian(np.zeros((1, n)), Coupling.from_blocks(u, v, vals))
    assert H.coupling.blocks is None
    assert np.array_equal(H.dense(), S[lo:hi, lo:hi])


def test_scaled_blocks_are_w_h_w():
    n_nodes = 30
    n = NODE * n_nodes
    rng = np.random.default_rng(4)
    u, v, vals = _blocks(n_nodes, 4)
    band = rng.standard_normal((5, n))
    H = Hessian(band, Coupling.from_blocks(u, v, vals))
    w = rng.uniform(0.5, 2.0, n)
    D = dense_from_band(band) + _dense_of_blocks(n, u, v, vals)
    Hw = H.scaled(w)
    assert Hw.coupling.blocks is not None
    assert np.allclose(Hw.dense(), w[:, None] * D * w[None, :], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_large_block_coupling_reorders_solves_and_counts_as_dense_numpy(monkeypatch, seed):
    monkeypatch.setattr(linalg, "MAX_COUPLED", 100)  # the reordered path at a dense-able size
    n_nodes = 200
    n = NODE * n_nodes
    rng = np.random.default_rng(seed)
    u, v, vals = _blocks(n_nodes, 10 + seed)
    band = rng.standard_normal((8, n))
    band[-1] += 3.0 * rng.standard_normal(n)
    D = dense_from_band(band) + _dense_of_blocks(n, u, v, vals)
    groups = np.arange(n) // NODE
    H = Hessian(band, Coupling.from_blocks(u, v, vals), groups, linalg.OrderingCache())
    perm, hp = H._reordered()
    assert np.array_equal(dense_from_band(hp.band), D[np.ix_(perm, perm)])
    w = np.linalg.eigvalsh(D)
    for shift in (0.0, 0.5, float(np.median(w))):
        assert H.inertia(shift) == (int(np.sum(w < shift)), 0)
    b = rng.standard_normal(n)
    x = H.lu_solve(b)
    assert np.linalg.norm(D @ x - b) <= 1e-10 * np.linalg.norm(D, 2) * np.linalg.norm(x)
    # the same matrix as triplets, in a second Hessian reusing the first one's ordering
    cp = Coupling.from_blocks(u, v, vals)
    H2 = Hessian(band, Coupling(cp.rows, cp.cols, cp.vals), groups, H.reuse)
    perm2, hp2 = H2._reordered()
    assert np.array_equal(perm2, perm)
    assert np.allclose(hp2.band, hp.band, rtol=0.0, atol=1e-14 * np.abs(hp.band).max())


def test_band_matvec_and_inf_norm_are_the_dense_ones():
    rng = np.random.default_rng(5)
    for ku, n in ((0, 7), (3, 40), (10, 8), (23, 300)):
        band = rng.standard_normal((ku + 1, n))
        A = dense_from_band(band)
        x = rng.standard_normal(n)
        scale = np.abs(A).sum() * np.abs(x).max()
        assert np.abs(band_matvec(band, x, np.empty(n)) - A @ x).max() <= 1e-14 * scale
        norm = np.abs(A).sum(axis=1).max()
        assert abs(band_inf_norm(band) - norm) <= 1e-14 * norm
