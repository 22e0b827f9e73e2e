"""Smallest node moves that change edge lengths: the projection onto the rest lengths.

With unit tangents tᵢ of edges eᵢ = x_{i+1} − x_i, a node move δx changes the lengths by
A δx to first order, (A δx)ᵢ = tᵢ·(δx_{i+1} − δx_i). The smallest move (least squares) with
A δx = c is δx = Aᵀλ with (A Aᵀ) λ = c, and A Aᵀ is tridiagonal. Fixed nodes (clamps) do not
move: their columns of A are dropped.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded


def length_multipliers(t: np.ndarray, free: np.ndarray, change: np.ndarray) -> np.ndarray | None:
    """λ (n,) of the smallest move δx = Aᵀλ with tᵢ·(δx_{i+1} − δx_i) = changeᵢ.

    ``t``: unit tangents (n, 3); ``free``: 1.0 for a node that may move, 0.0 for a fixed one
    (n+1,); ``change``: wanted length changes (n,). None if A Aᵀ is singular.
    """
    n = t.shape[0]
    diag = free[:-1] + free[1:]
    off = -np.einsum("ij,ij->i", t[:-1], t[1:]) * free[1:-1]  # (i, i+1)
    active = diag > 0
    ab = np.zeros((3, n))
    ab[0, 1:] = off
    ab[1] = np.where(active, diag, 1.0)
    ab[2, :-1] = off
    try:
        lam = solve_banded((1, 1), ab, np.where(active, change, 0.0))
    except (np.linalg.LinAlgError, ValueError):
        return None
    return lam if np.isfinite(lam).all() else None


def tangent_moves(t: np.ndarray, lam: np.ndarray, free: np.ndarray) -> np.ndarray:
    """δx = Aᵀλ (n+1, 3), zero on the fixed nodes."""
    dx = np.zeros((t.shape[0] + 1, 3))
    dx[:-1] -= t * lam[:, None]
    dx[1:] += t * lam[:, None]
    return dx * free[:, None]


def project_to_lengths(nodes: np.ndarray, lengths: np.ndarray, free: np.ndarray,
                       iterations: int = 6, rtol: float | None = None) -> np.ndarray | None:
    """Nodes (n+1, 3) moved by ``iterations`` Gauss–Newton steps of smallest displacement
    towards every edge having the given length (n,); the fixed nodes stay. None if a step is
    singular or not finite (a curve folded so much that it cannot be projected), or, with
    ``rtol``, if the lengths are not then within rtol (relative) of those given."""
    with np.errstate(all="ignore"):  # an absurd start overflows: None, not a warning
        return _project(nodes, lengths, free, iterations, rtol)


def _project(nodes, lengths, free, iterations, rtol):
    x = nodes.copy()
    for _ in range(iterations):
        e = np.diff(x, axis=0)
        length = np.linalg.norm(e, axis=1)
        if not np.all(length > 0):
            return None
        t = e / length[:, None]
        lam = length_multipliers(t, free, lengths - length)
        if lam is None:
            return None
        x += tangent_moves(t, lam, free)
    if not np.isfinite(x).all():
        return None
    if rtol is not None:
        error = np.abs(np.linalg.norm(np.diff(x, axis=0), axis=1) / lengths - 1.0)
        if not np.all(error <= rtol):
            return None
    return x


def integrate_lengths(nodes: np.ndarray, lengths: np.ndarray, from_end: bool = False) -> np.ndarray:
    """Nodes (n+1, 3) with every edge's direction kept and its length set to ``lengths`` (n,),
    chained from node 0 (or from node n with ``from_end``), which stays put: the exact
    projection for a rod held at one end at most."""
    e = np.diff(nodes, axis=0)
    with np.errstate(all="ignore"):
        e *= (lengths / np.linalg.norm(e, axis=1))[:, None]
    x = np.empty_like(nodes)
    if from_end:
        x[-1] = nodes[-1]
        x[:-1] = nodes[-1] - np.cumsum(e[::-1], axis=0)[::-1]
    else:
        x[0] = nodes[0]
        x[1:] = nodes[0] + np.cumsum(e, axis=0)
    return x
