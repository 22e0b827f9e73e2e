"""Inertia of a symmetric banded matrix from an LDLᵀ factorization without pivoting.

By Sylvester's law of inertia the numbers of negative, zero and positive pivots d_j equal
those of the eigenvalues (docs/physics.md §6). Input in LAPACK upper band storage
``ab[ku + i − j, j] = A[i, j]`` (i ≤ j).
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def band_ldlt_inertia(ab, shift, out_d):
    """Pivots of A − shift·I (written to out_d, (n,)); returns (n_negative, n_zero).

    A zero pivot stops the factorization (the remaining pivots are set to NaN and counted as
    zero). O(n ku²) work, O(n ku) memory.
    """
    ku = ab.shape[0] - 1
    n = ab.shape[1]
    # Lb[k, j] = L[j + k, j] for k = 1..ku
    Lb = np.zeros((ku + 1, n))
    neg = 0
    zero = 0
    for j in range(n):
        lo = max(0, j - ku)
        dj = ab[ku, j] - shift
        for k in range(lo, j):
            ljk = Lb[j - k, k]
            dj -= ljk * ljk * out_d[k]
        out_d[j] = dj
        if dj == 0.0 or not np.isfinite(dj):
            for r in range(j, n):
                out_d[r] = np.nan
            zero += n - j
            return neg, zero
        if dj < 0.0:
            neg += 1
        hi = min(n - 1, j + ku)
        for i in range(j + 1, hi + 1):
            # A[i, j] with i > j is ab[ku + j − i, i]
            s = ab[ku + j - i, i]
            lo_i = max(0, i - ku)
            for k in range(max(lo, lo_i), j):
                s -= Lb[i - k, k] * Lb[j - k, k] * out_d[k]
            Lb[i - j, j] = s / dj
    return neg, zero
