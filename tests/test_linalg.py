"""The band + coupling linear algebra (derod/energy/linalg.py) against dense numpy: inertia
(the Morse index, exact by the bordered Schur complement) at many shifts, solves, and the
principal submatrix of a band on an index set (derod/energy/free_dofs.py)."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy.free_dofs import FreeDofs
from derod.energy.linalg import Hessian
from derod.energy.rod_energy import dense_from_band
from derod.energy.term import Coupling


def _band(rng, n, ku, shift):
    A = np.zeros((ku + 1, n))
    for d in range(ku + 1):
        A[ku - d, d:] = rng.standard_normal(n - d)
    A[ku] += shift
    return A


def _coupling(rng, n, k, rank):
    dofs = rng.choice(n, k, replace=False)
    V = rng.standard_normal((k, rank))
    S = V @ np.diag(rng.choice([-3.0, 2.0], rank)) @ V.T
    return Coupling.block(dofs, S)


@pytest.mark.parametrize("seed", range(6))
def test_inertia_and_solves_match_dense(seed):
    rng = np.random.default_rng(seed)
    n, ku = 120, 10
    H = Hessian(_band(rng, n, ku, 4.0 if seed % 2 else 0.0), _coupling(rng, n, 9, 5))
    D = H.dense()
    w = np.linalg.eigvalsh(D)
    for shift in np.r_[0.0, 0.5 * (w[:-1] + w[1:])[:: 13]]:
        assert H.inertia(shift) == (int(np.sum(w < shift)), 0)
    b = rng.standard_normal(n)
    x = np.linalg.solve(D, b)
    got, pd = H.solve(b)
    assert pd == (w[0] > 0)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-9 * np.abs(x).max())
    y = rng.standard_normal(n)
    np.testing.assert_allclose(H.matvec(y), D @ y, rtol=1e-12, atol=1e-12 * np.abs(D).max())
    np.testing.assert_allclose(H.scaled(np.exp(y / 10)).dense(),
                               np.exp(y / 10)[:, None] * D * np.exp(y / 10)[None, :],
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_inertia_of_a_coupling_whose_eigenvalues_span_many_orders(seed):
    """A contact barrier's node blocks give S_KK eigenvalues from ~1e-11 to ~1e2: the count
    must still be exact (it once took negative eigenvalues of the Schur complement for zeros
    and returned a negative Morse index)."""
    rng = np.random.default_rng(100 + seed)
    n, ku, k, rank = 200, 6, 40, 30
    A = _band(rng, n, ku, 3.0)
    dofs = rng.choice(n, k, replace=False)
    V, _ = np.linalg.qr(rng.standard_normal((k, rank)))
    c = rng.choice([-1.0, 1.0], rank) * np.logspace(-12, 2, rank)
    H = Hessian(A, Coupling.block(dofs, V @ np.diag(c) @ V.T))
    w = np.linalg.eigvalsh(H.dense())
    for shift in np.r_[0.0, 0.5 * (w[:-1] + w[1:])[:: 17]]:
        assert H.inertia(shift) == (int(np.sum(w < shift)), 0)
    b = rng.standard_normal(n)
    x = np.linalg.solve(H.dense(), b)
    got, _ = H.solve(b)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-8 * np.abs(x).max())


def test_a_zero_pivot_of_the_band_falls_back_to_an_exact_count():
    """A − σI exactly singular at the count's shift (a zero eigenvalue of the band)."""
    n = 30
    A = np.zeros((2, n))
    A[1] = np.r_[0.0, np.arange(1.0, n)]  # diagonal with an exact 0 at the first pivot
    H = Hessian(A, Coupling.block(np.array([0, n - 1]), np.array([[1.0, 0.5], [0.5, 1.0]])))
    w = np.linalg.eigvalsh(H.dense())
    assert H.inertia(0.0) == (int(np.sum(w < 0)), int(np.sum(w == 0)))


def test_an_asymmetric_coupling_is_refused():
    H = Hessian(np.ones((1, 4)), Coupling(np.array([0]), np.array([3]), np.array([1.0])))
    with pytest.raises(Exception, match="symmetric"):
        H.inertia()


def test_band_on_an_index_set_is_the_principal_submatrix():
    rng = np.random.default_rng(3)
    n, ku = 60, 10
    A = _band(rng, n, ku, 0.0)
    held = np.array([0, 1, 2, 17, 18, 33, 59])
    free = FreeDofs(n, held)
    assert free.range is None
    D = dense_from_band(A)
    idx = free.index
    np.testing.assert_array_equal(dense_from_band(free.hessian(A).band), D[np.ix_(idx, idx)])
    ties = FreeDofs(n, held, ties=((20, 24), (21, 25)))
    T = ties.T().toarray()
    np.testing.assert_allclose(ties.hessian(A).dense(), T.T @ D @ T, rtol=0, atol=1e-13)
    g = rng.standard_normal(n)
    np.testing.assert_allclose(ties.take(g), T.T @ g)
    d = rng.standard_normal(ties.size)
    np.testing.assert_allclose(ties.step(g, d, 0.5) - g, 0.5 * T @ d)
