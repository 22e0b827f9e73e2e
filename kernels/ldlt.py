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


FLUSH = 1e-200
"""Entries of a Cholesky factor below FLUSH · sqrt(max diagonal) are set to zero: fill that
has decayed to the subnormal range (the folded band of a closed rod, docs/physics.md §9)
would otherwise cost ~100× per operation and change nothing."""


@jit
def band_cholesky(ab, out):
    """Upper Cholesky factor U (A = UᵀU) of a symmetric positive definite band, in the LAPACK
    upper band layout of ``ab`` (ku+1, n), written to ``out`` (same shape; the layout
    ``dpbtrs`` reads). Returns 0, or j+1 if the leading minor of order j+1 is not positive
    (``dpbtrf``'s info). Entries that fall below FLUSH times the scale are set to 0."""
    ku = ab.shape[0] - 1
    n = ab.shape[1]
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, abs(ab[ku, j]))
    tiny = FLUSH * np.sqrt(dmax)
    for c in range(n):
        for r in range(ku + 1):
            out[r, c] = ab[r, c]
    # column-oriented: U[i, j] for i ≤ j is out[ku + i − j, j]
    for j in range(n):
        lo = max(0, j - ku)
        for i in range(lo, j + 1):
            s = out[ku + i - j, j]
            klo = max(lo, i - ku)
            for k in range(klo, i):
                s -= out[ku + k - i, i] * out[ku + k - j, j]
            if i < j:
                v = s / out[ku, i]
                out[ku + i - j, j] = v if abs(v) >= tiny else 0.0
            else:
                if not s > 0.0:
                    return j + 1
                out[ku, j] = np.sqrt(s)
    return 0


@jit
def band_ldlt_factor(ab, shift, lb):
    """LDLᵀ of A − shift·I without pivoting (A: upper band ``ab`` (ku+1, n)), right-looking.

    ``lb`` (n · (ku+1),) flat, column j at lb[j·(ku+1) :]: d_j, then L[j + i, j] for
    i = 1 … ku (the layout :func:`band_ldlt_solve` reads). Returns (n_negative, n_zero,
    n_done): as :func:`band_ldlt_inertia` (Sylvester), a zero or non-finite pivot stops the
    factorization at n_done = its column and counts the rest as zero; n_done = n when it ran
    through. Entries that fall below FLUSH times the scale are set to 0 (as in
    :func:`band_cholesky`).
    """
    ku = ab.shape[0] - 1
    n = ab.shape[1]
    st = ku + 1  # stride of a column in lb
    dmax = 0.0
    for j in range(n):
        dmax = max(dmax, abs(ab[ku, j] - shift))
    tiny = FLUSH * dmax
    for j in range(n):
        m = min(ku, n - 1 - j)
        lb[j * st] = ab[ku, j] - shift
        for i in range(1, m + 1):
            lb[j * st + i] = ab[ku - i, j + i]  # A[j + i, j] = A[j, j + i]
        for i in range(m + 1, st):
            lb[j * st + i] = 0.0
    w = np.zeros(st)  # column j after the updates: d_j l
    neg = 0
    for j in range(n):
        dj = lb[j * st]
        if dj == 0.0 or not np.isfinite(dj):
            for r in range(j, n):
                lb[r * st] = np.nan
            return neg, n - j, j
        if dj < 0.0:
            neg += 1
        m = min(ku, n - 1 - j)
        inv = 1.0 / dj
        for i in range(1, m + 1):
            v = lb[j * st + i]
            w[i] = v if abs(v) >= tiny else 0.0
        for k in range(1, m + 1):  # A[j+k+t, j+k] −= l_{k+t} d_j l_k
            f = w[k] * inv
            base = (j + k) * st
            for t in range(0, m - k + 1):
                lb[base + t] -= w[k + t] * f
        for i in range(1, m + 1):
            lb[j * st + i] = w[i] * inv
    return neg, 0, n


@jit
def band_ldlt_solve(lb, rhs, out):
    """x = (L D Lᵀ)⁻¹ rhs into ``out`` (n,), from :func:`band_ldlt_factor` run through
    (lb (n · (ku+1),), n = rhs.size)."""
    n = rhs.shape[0]
    st = lb.shape[0] // n
    for j in range(n):
        out[j] = rhs[j]
    for j in range(n):  # L y = rhs
        y = out[j]
        if y != 0.0:
            for i in range(1, min(st - 1, n - 1 - j) + 1):
                out[j + i] -= lb[j * st + i] * y
    for j in range(n):  # D z = y
        out[j] /= lb[j * st]
    for j in range(n - 1, -1, -1):  # Lᵀ x = z
        s = out[j]
        for i in range(1, min(st - 1, n - 1 - j) + 1):
            s -= lb[j * st + i] * out[j + i]
        out[j] = s
    return out
