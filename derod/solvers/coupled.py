"""Newton directions when a term couples unknowns outside the band (self-contact).

The Hessian is the band plus a sparse symmetric coupling S (COO,
:class:`derod.energy.term.Coupling`). :func:`solve_coupled` factorizes the free block of
band + S by sparse LU (SuperLU) with a symmetric fill-reducing ordering and diagonal pivots
only, which is then the LDLᵀ factorization of the permuted matrix: the signs of U's diagonal
are the inertia (Sylvester's law), so the positive-definite verdict is exact as long as no
pivot vanishes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from derod.energy.term import Coupling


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


def solve_coupled(A: sp.csc_matrix, rhs: np.ndarray) -> tuple[np.ndarray | None, bool | None]:
    """(x, positive definite) for A x = rhs, A symmetric sparse; x None if A is singular;
    the verdict None if the factorization had to pivot off the diagonal (then unknown)."""
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None, False
    x = lu.solve(rhs)
    if not np.isfinite(x).all():
        return None, False
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return x, None
    return x, bool(np.all(lu.U.diagonal() > 0.0))


def negative_pivots(A: sp.csc_matrix) -> int | None:
    """The number of negative eigenvalues of the symmetric A (None if unknown: see
    :func:`solve_coupled`)."""
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    return int(np.sum(lu.U.diagonal() < 0.0))
