"""Banded linear algebra on the free unknowns (scipy.linalg banded solvers)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from derod.kernels.assemble import band_upper_to_general
from derod.kernels.layout import HALF_BANDWIDTH
from derod.kernels.ldlt import band_cholesky


def reduce_band(hband: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Upper band of the principal submatrix H[lo:hi, lo:hi] (a new array)."""
    ku = hband.shape[0] - 1
    sub = np.array(hband[:, lo:hi])
    for d in range(1, ku + 1):
        sub[ku - d, : min(d, hi - lo)] = 0.0  # entries of rows above lo
    return sub


def shift_band(hband: np.ndarray, shift: float | np.ndarray) -> np.ndarray:
    """H + diag(shift) as a new upper band."""
    out = np.array(hband)
    out[-1] += shift
    return out


def cholesky_solve(hband: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """Solve H x = rhs by banded Cholesky (LAPACK dpbtrf/dpbtrs on one Fortran copy of the
    band); None if H is not positive definite."""
    if hband.shape[0] - 1 > HALF_BANDWIDTH:
        # the folded band of a closed rod: its decaying fill reaches the subnormal range,
        # which our factorization flushes (kernels/ldlt.py) and LAPACK's does not
        c = np.empty_like(hband, order="F")
        info = band_cholesky(np.ascontiguousarray(hband), c)
    else:
        ab = np.asfortranarray(hband)
        if ab is hband:
            ab = ab.copy(order="F")
        c, info = lapack.dpbtrf(ab, lower=0, overwrite_ab=1)
    if info != 0:
        return None
    x, info = lapack.dpbtrs(c, rhs, lower=0)
    if info != 0 or not np.isfinite(x).all():
        return None
    return x


def lu_solve(hband: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """Solve H x = rhs by banded LU with partial pivoting (LAPACK dgbsv, in place on one
    Fortran work array); None if singular."""
    ku = hband.shape[0] - 1
    n = hband.shape[1]
    ab = np.zeros((3 * ku + 1, n), order="F")  # ku rows of fill-in space on top
    band_upper_to_general(hband, ab[ku:])
    _, _, x, info = lapack.dgbsv(ku, ku, ab, rhs, overwrite_ab=1)
    if info != 0 or not np.isfinite(x).all():
        return None
    return x


def solve_symmetric(hband: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """Cholesky when positive definite, banded LU otherwise: returns (x, positive_definite)."""
    x = cholesky_solve(hband, rhs)
    if x is not None:
        return x, True
    return lu_solve(hband, rhs), False

