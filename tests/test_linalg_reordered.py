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
