"""Evaluation of the closed form's piecewise-polynomial quadratures (derod.model.lancret).

A primitive F(s) = int f is stored per cell c as its value ``F_left[c]`` at the cell's left
end and the Legendre coefficients ``coef[c, k]`` of f on the cell, in the local coordinate
xi = (s - mid[c]) / half[c] in [-1, 1]: F(s) = F_left[c] + half[c] sum_k coef[c, k] J_k(xi),
J_k(xi) = int_{-1}^xi P_k (J_0 = xi + 1, J_k = (P_{k+1} - P_{k-1}) / (2k + 1)). A turn
integrates (cos, sin)(omega F) from a cell's left end to s by the Gauss rule (gx, gw) on
that sub-interval. Flat float64 arrays, one loop over the points, no allocation inside it.
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def series_integral(coef, c, xi):
    """sum_k coef[c, k] J_k(xi) (Bonnet's recursion for the P_k)."""
    n = coef.shape[1]
    p_prev = 1.0
    p = xi
    total = coef[c, 0] * (xi + 1.0)
    for k in range(1, n):
        p_next = ((2 * k + 1) * xi * p - k * p_prev) / (k + 1)
        total += coef[c, k] * (p_next - p_prev) / (2 * k + 1)
        p_prev = p
        p = p_next
    return total


@jit
def locate(lefts, s):
    """Index of the cell holding s: the last left end <= s, clipped to the cells."""
    c = np.searchsorted(lefts, s, side="right") - 1
    if c < 0:
        return 0
    if c > lefts.size - 1:
        return lefts.size - 1
    return c


@jit
def primitive_values(lefts, mid, half, F_left, coef, s, out):
    """out[i] = F(s[i]) (m,)."""
    for i in range(s.size):
        c = locate(lefts, s[i])
        xi = (s[i] - mid[c]) / half[c]
        out[i] = F_left[c] + half[c] * series_integral(coef, c, xi)


@jit
def node_values(half, F_left, coef, gx, out):
    """out[c, j] = F at the Gauss node gx[j] of cell c, (cells, nodes)."""
    for c in range(half.size):
        for j in range(gx.size):
            out[c, j] = F_left[c] + half[c] * series_integral(coef, c, gx[j])


@jit
def turn_partials(lefts, mid, half, F_left, coef, omega, gx, gw, s, cells, dc, ds):
    """cells[i]: the cell of s[i]; (dc, ds)[i] = int from its left end to s[i] of
    (cos, sin)(omega F), (m,) each."""
    for i in range(s.size):
        c = locate(lefts, s[i])
        xi = (s[i] - mid[c]) / half[c]
        frac = 0.5 * (xi + 1.0)
        sc = 0.0
        ss = 0.0
        for j in range(gx.size):
            u = -1.0 + frac * (gx[j] + 1.0)
            phi = omega * (F_left[c] + half[c] * series_integral(coef, c, u))
            sc += gw[j] * np.cos(phi)
            ss += gw[j] * np.sin(phi)
        cells[i] = c
        dc[i] = half[c] * frac * sc
        ds[i] = half[c] * frac * ss
