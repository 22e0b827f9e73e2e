"""Band + a large coupling (more than MAX_COUPLED unknowns): reordered into a band (reverse
Cuthill–McKee), solves and the exact inertia against dense numpy."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy import linalg
from derod.energy.linalg import Hessian
from derod.energy.term import Coupling
from derod.errors import DerodError


def _problem(n: int, ku: int, seed: int, reach: int = 1):
    """A random symmetric band (ku) plus a coupling between i and n−1−i (and neighbours up
    to ``reach``): the strands of a hairpin, every unknown coupled."""
    rng = np.random.default_rng(seed)
    band = rng.standard_normal((ku + 1, n))
    band[ku] += 2.0 * rng.standard_normal(n)
    rows, cols, vals = [], [], []
    for i in range(n):
        for k in range(reach):
            j = n - 1 - i + k
            if 0 <= j < n and j != i:
                v = rng.standard_normal()
                rows += [i, j]
                cols += [j, i]
                vals += [v, v]
    cp = Coupling(np.array(rows, np.int64), np.array(cols, np.int64), np.array(vals))
    return Hessian(band, cp)


@pytest.mark.parametrize("reach", [1, 3])
def test_a_large_coupling_solves_and_counts_as_dense_numpy(monkeypatch, reach):
    monkeypatch.setattr(linalg, "MAX_COUPLED", 100)  # the reordered path at a dense-able size
    H = _problem(800, 6, reach, reach)
    assert np.unique(H.coupling.rows).size > linalg.MAX_COUPLED
    D = H.dense()
    w = np.linalg.eigvalsh(D)
    b = np.random.default_rng(2).standard_normal(H.n)
    x = H.lu_solve(b)
    assert np.linalg.norm(D @ x - b) <= 1e-10 * np.linalg.norm(D, 2) * np.linalg.norm(x)
    for shift in (0.0, -1.5, 0.7, float(np.median(w))):
        neg, zero = H.inertia(shift)
        assert (neg, zero) == (int(np.sum(w < shift)), 0)
    f = H.factor(0.3)
    y = f(b)
    r = (D - 0.3 * np.eye(H.n)) @ y - b
    assert np.linalg.norm(r) <= 1e-10 * np.linalg.norm(D, 2) * np.linalg.norm(y)


def test_a_coupling_too_wide_to_reorder_is_refused(monkeypatch):
    monkeypatch.setattr(linalg, "MAX_COUPLED", 100)
    monkeypatch.setattr(linalg, "REORDERED_MAX_KU", 3)
    H = _problem(800, 6, 3)
    with pytest.raises(DerodError, match="REORDERED_MAX_KU"):
        H.inertia(0.0)


def _ply_rod(n_edges: int, radius: float, ply: float, seed: int):
    """A clamped rod up one strand of a two-strand ply (helix radius ply · a, pitch angle 20°)
    and down the other, edges of length a, nodes jittered by 1 % of a, contact on."""
    from derod.energy.contact import enable_contact
    from derod.model.rod import Rod

    alpha = np.deg2rad(20.0)
    R = ply * radius
    half = n_edges // 2
    s = radius * np.arange(half + 1)
    phi = s * np.sin(alpha) / R
    z = s * np.cos(alpha)
    up = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    down = np.column_stack([R * np.cos(phi + np.pi), R * np.sin(phi + np.pi), z])[::-1]
    x = np.vstack([up, down[: n_edges - half]])
    x += 0.01 * radius * np.random.default_rng(seed).standard_normal(x.shape)
    rod = Rod.from_nodes(x, 1.0, 1.0, d1_first=(1.0, 0.0, 0.0), radius=radius)
    enable_contact(rod, radius=radius, width=0.1 * radius)
    return rod


def _contact_hessian(n_edges: int):
    from derod.energy.free_dofs import free_dofs
    from derod.energy.rod_energy import RodEnergy
    from derod.model.boundary import Boundary

    rod = _ply_rod(n_edges, 0.01, 1.03, 7)
    boundary = Boundary.clamped()
    ev = RodEnergy(rod, boundary).evaluate(rod.q, 2)
    return free_dofs(boundary, n_edges).hessian(ev.hband, ev.coupling)


def test_a_ply_in_contact_reorders_by_node_blocks_and_solves_and_counts_as_dense(monkeypatch):
    """The contact Hessian of a ply (strands in contact along their length, indefinite): the
    reordering on the node blocks, its band LDLᵀ (solves, Cholesky test, inertia) against
    numpy's dense solve and eigenvalues."""
    monkeypatch.setattr(linalg, "MAX_COUPLED", 100)
    H = _contact_hessian(300)
    assert H.groups is not None and np.unique(H.coupling.rows).size > linalg.MAX_COUPLED
    D = H.dense()
    w = np.linalg.eigvalsh(D)
    perm, hp = H._reordered()
    # the node blocks stay together, in order: each run of a group is consecutive
    g = H.groups[perm]
    assert np.all(np.diff(perm)[g[1:] == g[:-1]] == 1)
    assert np.array_equal(np.sort(perm), np.arange(H.n))
    assert hp.ku <= 30 < H.n // 10  # two strands side by side: a band about twice the rod's
    np.testing.assert_allclose(hp.dense(), D[np.ix_(perm, perm)], rtol=0,
                               atol=1e-14 * np.abs(D).max())
    assert w[0] < 0  # an indefinite case: the LU-or-LDLᵀ branch of the solve
    b = np.random.default_rng(3).standard_normal(H.n)
    x, pd = H.solve(b)
    assert not pd and H.cholesky_solve(b) is None
    scale = np.linalg.norm(D, 2) * np.linalg.norm(x)
    assert np.linalg.norm(D @ x - b) <= 1e-10 * scale
    k = H.n // 2
    for shift in (0.0, 0.5 * float(w[5] + w[6]), 0.5 * float(w[k] + w[k + 1])):
        assert H.inertia(shift) == (int(np.sum(w < shift)), 0)
    sigma = 0.5 * float(w[0])
    B = np.random.default_rng(4).standard_normal((H.n, 3))
    Y = H.factor(sigma)(B)
    R = (D - sigma * np.eye(H.n)) @ Y - B
    assert np.linalg.norm(R) <= 1e-10 * np.linalg.norm(D, 2) * np.linalg.norm(Y)
    # a shift (the descent's) reuses the ordering, and stays exact
    mu = 1.1 * abs(float(w[0]))
    Hs = H.shifted(mu)
    assert Hs._perm is not None and Hs._perm[0] is perm
    assert Hs.inertia(0.0) == (int(np.sum(w + mu < 0)), 0)
    y = Hs.cholesky_solve(b)
    np.testing.assert_allclose((D + mu * np.eye(H.n)) @ y, b, rtol=0,
                               atol=1e-9 * np.abs(b).max())


def test_a_reordered_solve_whose_ldlt_grows_falls_back_to_lu(monkeypatch):
    """Pivots ~1e-13 (blocks [[δ, 1], [1, δ]] along the band): LDLᵀ without pivoting loses
    about 13 digits, the backward-error check rejects it and the banded LU solves."""
    from derod.kernels.ldlt import band_ldlt_factor, band_ldlt_solve

    monkeypatch.setattr(linalg, "MAX_COUPLED", 10)
    n, ku = 200, 2
    rng = np.random.default_rng(8)
    band = np.zeros((ku + 1, n))
    band[ku] = 1e-13 * (1.0 + rng.random(n))
    band[ku - 1, 1::2] = 1.0  # A[2i, 2i+1] = 1
    band[0, 2:] = 0.1 * rng.standard_normal(n - 2)
    rows = np.arange(n // 2, dtype=np.int64)
    cols = n - 1 - rows
    v = 0.5 * rng.standard_normal(rows.size)
    cp = Coupling(np.concatenate([rows, cols]), np.concatenate([cols, rows]),
                  np.concatenate([v, v]))
    H = Hessian(band, cp)
    D = H.dense()
    b = rng.standard_normal(n)
    perm, hp = H._reordered()
    lb = np.empty(n * (hp.ku + 1))
    band_ldlt_factor(np.ascontiguousarray(hp.band), 0.0, lb)
    y = band_ldlt_solve(lb, b[perm], np.empty(n))
    x_ldlt = np.empty(n)
    x_ldlt[perm] = y
    bad = np.linalg.norm(D @ x_ldlt - b) / (np.linalg.norm(D, 2) * np.linalg.norm(x_ldlt))
    assert bad > 1e-8  # without the check the solve would be this poor
    x = H.lu_solve(b)
    assert np.linalg.norm(D @ x - b) <= 1e-12 * np.linalg.norm(D, 2) * np.linalg.norm(x)
    w = np.linalg.eigvalsh(D)
    assert H.inertia(0.0) == (int(np.sum(w < 0)), 0)


def test_band_ldlt_factor_counts_and_solves_as_dense():
    from derod.kernels.ldlt import band_ldlt_factor, band_ldlt_inertia, band_ldlt_solve

    rng = np.random.default_rng(9)
    n, ku = 300, 7
    band = rng.standard_normal((ku + 1, n))
    band[ku] += 3.0 * rng.standard_normal(n)
    D = Hessian(band).dense()
    w = np.linalg.eigvalsh(D)
    b = rng.standard_normal(n)
    for shift in (0.0, float(w[40]) + 1e-6, 2.5):
        lb = np.empty(n * (ku + 1))
        neg, zero, done = band_ldlt_factor(band, shift, lb)
        assert (neg, zero, done) == (int(np.sum(w < shift)), 0, n)
        assert (neg, zero) == band_ldlt_inertia(band, shift, np.empty(n))
        x = band_ldlt_solve(lb, b, np.empty(n))
        r = (D - shift * np.eye(n)) @ x - b
        assert np.linalg.norm(r) <= 1e-8 * np.linalg.norm(D, 2) * np.linalg.norm(x)
    band0 = band.copy()
    band0[:, :] = 0.0
    band0[ku, :] = 1.0
    band0[ku, 10] = 0.0  # an exact zero pivot stops it there
    assert band_ldlt_factor(band0, 0.0, np.empty(n * (ku + 1))) == (0, n - 10, 10)


def test_group_graph_is_the_pattern_of_the_groups():
    from derod.kernels.coupling import group_graph

    rng = np.random.default_rng(10)
    n, ku = 60, 5
    band = rng.standard_normal((ku + 1, n)) * (rng.random((ku + 1, n)) < 0.5)
    rows = rng.integers(0, n, 40)
    cols = rng.integers(0, n, 40)
    vals = rng.standard_normal(40) * (rng.random(40) < 0.8)
    groups = np.repeat(np.arange(n // 3), 3).astype(np.int64)
    indptr, indices = group_graph(band, np.concatenate([rows, cols]).astype(np.int64),
                                  np.concatenate([cols, rows]).astype(np.int64),
                                  np.concatenate([vals, vals]), groups, n // 3)
    P = np.zeros((n, n), dtype=bool)
    for d in range(ku + 1):
        c = np.arange(d, n)
        nz = band[ku - d, d:] != 0
        P[c[nz] - d, c[nz]] = P[c[nz], c[nz] - d] = True
    nzv = vals != 0
    P[rows[nzv], cols[nzv]] = P[cols[nzv], rows[nzv]] = True
    G = np.zeros((n // 3, n // 3), dtype=bool)
    for r, c in zip(*np.nonzero(P), strict=True):
        if groups[r] != groups[c]:
            G[groups[r], groups[c]] = True
    for g in range(n // 3):
        assert list(indices[indptr[g]:indptr[g + 1]]) == list(np.flatnonzero(G[g]))


def test_an_ordering_is_reused_while_it_fits_and_recomputed_when_not(monkeypatch):
    """An OrderingCache shared by Hessians: the same pattern reuses the ordering; an entry
    that does not fit its band (the same coupled unknowns) makes a fresh one; both exact."""
    monkeypatch.setattr(linalg, "MAX_COUPLED", 100)
    cache = linalg.OrderingCache()
    H1 = _problem(600, 6, 1, 2)
    H1 = Hessian(H1.band, H1.coupling, None, cache)
    perm1, hp1 = H1._reordered()
    assert cache.perm is perm1 and cache.half_width == hp1.ku
    H2 = _problem(600, 6, 2, 2)  # other values, the same pattern
    H2 = Hessian(H2.band, H2.coupling, None, cache)
    assert H2._reordered()[0] is perm1
    cp = H2.coupling
    i, j = int(perm1[0]), int(perm1[-1])  # both coupled already, at the two ends of the band
    wide = Coupling(np.concatenate([cp.rows, [i, j]]), np.concatenate([cp.cols, [j, i]]),
                    np.concatenate([cp.vals, [0.3, 0.3]]))
    H3 = Hessian(H2.band, wide, None, cache)
    perm3, hp3 = H3._reordered()
    assert perm3 is not perm1 and cache.perm is perm3
    for H in (H2, H3):
        w = np.linalg.eigvalsh(H.dense())
        assert H.inertia(0.0) == (int(np.sum(w < 0)), 0)
        b = np.arange(H.n, dtype=float)
        x = H.lu_solve(b)
        scale = np.abs(w).max() * np.linalg.norm(x)
        assert np.linalg.norm(H.dense() @ x - b) <= 1e-10 * scale
