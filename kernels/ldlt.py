"""Inertia of a symmetric banded matrix from an LDLᵀ factorization without pivoting.

By Sylvester's law of inertia the numbers of negative, zero and positive pivots d_j equal
those of the eigenvalues (PHYSICS.md §6). Input in LAPACK upper band storage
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


@jit
def band_ldlt_factor(ab, out_L, out_d):
    """H = L D Lᵀ without pivoting for H in upper band storage (ku+1, n).

    out_L (ku+1, n): ``out_L[k, j] = L[j + k, j]`` (unit diagonal not stored);
    out_d (n,): the pivots. Returns (n_negative, n_zero); stops at a zero pivot.
    """
    ku = ab.shape[0] - 1
    n = ab.shape[1]
    for k in range(ku + 1):
        for j in range(n):
            out_L[k, j] = 0.0
    neg = 0
    for j in range(n):
        lo = max(0, j - ku)
        dj = ab[ku, j]
        for k in range(lo, j):
            ljk = out_L[j - k, k]
            dj -= ljk * ljk * out_d[k]
        out_d[j] = dj
        if dj == 0.0 or not np.isfinite(dj):
            return neg, n - j
        if dj < 0.0:
            neg += 1
        hi = min(n - 1, j + ku)
        for i in range(j + 1, hi + 1):
            s = ab[ku + j - i, i]
            for k in range(max(lo, i - ku), j):
                s -= out_L[i - k, k] * out_L[j - k, k] * out_d[k]
            out_L[i - j, j] = s / dj
    return neg, 0


@jit
def band_ldlt_solve(Lb, d, b, out):
    """Solve L D Lᵀ x = b with the factors of :func:`band_ldlt_factor` (out may alias b)."""
    ku = Lb.shape[0] - 1
    n = d.shape[0]
    for i in range(n):
        out[i] = b[i]
    for i in range(n):  # L y = b
        s = out[i]
        for k in range(max(0, i - ku), i):
            s -= Lb[i - k, k] * out[k]
        out[i] = s
    for i in range(n):
        out[i] /= d[i]
    for i in range(n - 1, -1, -1):  # Lᵀ x = z
        s = out[i]
        for k in range(i + 1, min(n, i + ku + 1)):
            s -= Lb[k - i, i] * out[k]
        out[i] = s
    return out
