"""Newton directions when a term couples unknowns outside the band (self-contact).

The Hessian is the band plus a sparse symmetric coupling S (COO,
:class:`derod.energy.term.Coupling`). :func:`solve_coupled` factorizes the free block of
band + S by sparse LU (SuperLU) with a symmetric fill-reducing ordering and diagonal pivots
only, which is then the LDLᵀ factorization of the permuted matrix: the signs of U's diagonal
are the inertia (Sylvester's law), so the positive-definite verdict is exact as long as no
pivot vanishes. Pivots within ZERO_PIVOT of the largest are counted as zero (a closed
rod's exact zero modes, docs/physics.md §9), not negative.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from derod.energy.term import Coupling

ZERO_PIVOT = 1e3 * float(np.finfo(float).eps)
"""|pivot| ≤ ZERO_PIVOT · max |pivot| counts as zero (round-off on an exact zero mode)."""


def band_plus_coupling(hband: np.ndarray, coupling: Coupling, lo: int, hi: int
                       ) -> sp.csc_matrix:
    """The free block [lo:hi, lo:hi] of band + S as a sparse CSC matrix."""
    ku = hband.shape[0] - 1
    n = hband.shape[1]
    rows, cols, vals = [], [], []
    for k in range(ku + 1):
        c = np.arange(k, n)
        v = hband[ku - k, k:]
        rows.append(c - k)
        cols.append(c)
        vals.append(v)
        if k:
            rows.append(c)
            cols.append(c - k)
            vals.append(v)
    rows.append(coupling.rows)
    cols.append(coupling.cols)
    vals.append(coupling.vals)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    keep = (r >= lo) & (r < hi) & (c >= lo) & (c < hi)
    m = hi - lo
    return sp.csc_matrix((v[keep], (r[keep] - lo, c[keep] - lo)), shape=(m, m))


def _factor(A: sp.csc_matrix):
    """SuperLU factor with diagonal pivots in a symmetric ordering (None if singular) and
    its number of negative pivots (None if it pivoted off the diagonal)."""
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None, None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return lu, None
    piv = lu.U.diagonal()
    tiny = ZERO_PIVOT * float(np.max(np.abs(piv))) if piv.size else 0.0
    return lu, int(np.sum(piv < -tiny))


def solve_coupled(A: sp.csc_matrix, rhs: np.ndarray) -> tuple[np.ndarray | None, bool | None]:
    """(x, positive definite) for A x = rhs, A symmetric sparse; x None if A is singular;
    the verdict None if the factorization had to pivot off the diagonal (then unknown)."""
    lu, neg = _factor(A)
    if lu is None:
        return None, False
    x = lu.solve(rhs)
    if not np.isfinite(x).all():
        return None, False
    return x, None if neg is None else neg == 0


def negative_pivots(A: sp.csc_matrix) -> int | None:
    """The number of negative eigenvalues of the symmetric A (None if unknown: see
    :func:`solve_coupled`)."""
    return _factor(A)[1]


def shifted_direction(A: sp.csc_matrix, g: np.ndarray, max_tries: int = 60,
                      bisections: int = 12) -> tuple[np.ndarray | None, float]:
    """(d, μ): d = −(A + μI)⁻¹ g with μ = 0 if A is positive definite, else about twice the
    smallest shift that makes it so (the sparse counterpart of the banded descent's
    shifted Cholesky, :mod:`derod.solvers.minimize`)."""
    def pd_solve(mu):
        lu, neg = _factor((A + mu * sp.identity(A.shape[0], format="csc")).tocsc())
        if lu is None or neg != 0:
            return None
        x = lu.solve(-g)
        return x if np.isfinite(x).all() else None

    d = pd_solve(0.0)
    if d is not None:
        return d, 0.0
    scale = max(float(np.max(np.abs(A.diagonal()))), 1e-300)
    lo, hi = 0.0, 1e-16 * scale
    for _ in range(max_tries):
        if pd_solve(hi) is not None:
            break
        lo, hi = hi, 10.0 * hi
    else:
        return None, hi
    for _ in range(bisections if lo > 0 else 0):
        mid = np.sqrt(lo * hi)
        if pd_solve(mid) is not None:
            hi = mid
        else:
            lo = mid
        if hi < 1.5 * lo:
            break
    mu = 2.0 * hi
    return pd_solve(mu), mu
