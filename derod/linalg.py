"""Banded linear algebra on the free unknowns (scipy.linalg banded solvers)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from derod.kernels.assemble import band_upper_to_general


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
    """Solve H x = rhs by banded Cholesky; None if H is not positive definite."""
    try:
        return sla.solveh_banded(hband, rhs, check_finite=False)
    except sla.LinAlgError:
        return None


def lu_solve(hband: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """Solve H x = rhs by banded LU with partial pivoting; None if singular."""
    ku = hband.shape[0] - 1
    general = band_upper_to_general(hband, np.empty((2 * ku + 1, hband.shape[1])))
    try:
        x = sla.solve_banded((ku, ku), general, rhs, check_finite=False)
    except (sla.LinAlgError, ValueError):
        return None
    if not np.isfinite(x).all():
        return None
    return x


def solve_symmetric(hband: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """Cholesky when positive definite, banded LU otherwise: returns (x, positive_definite)."""
    x = cholesky_solve(hband, rhs)
    if x is not None:
        return x, True
    return lu_solve(hband, rhs), False
