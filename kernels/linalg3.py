"""Fixed-size 3-vector and 3×3 helpers used inside the kernels (write into caller arrays)."""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit(inline="always")
def dot3(a, b):
    """a · b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit(inline="always")
def cross3(a, b, out):
    """out = a × b."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit(inline="always")
def norm3(a):
    """|a|."""
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@jit(inline="always")
def add_skew3(alpha, v, out):
    """out += alpha [v]×, where [v]× w = v × w (the diagonal of [v]× is zero: untouched)."""
    out[0, 1] -= alpha * v[2]
    out[0, 2] += alpha * v[1]
    out[1, 0] += alpha * v[2]
    out[1, 2] -= alpha * v[0]
    out[2, 0] -= alpha * v[1]
    out[2, 1] += alpha * v[0]


@jit(inline="always")
def skew_matmul3(v, b, out):
    """out = [v]× b: column m of out is v × b[:, m]."""
    for m in range(3):
        out[0, m] = v[1] * b[2, m] - v[2] * b[1, m]
        out[1, m] = v[2] * b[0, m] - v[0] * b[2, m]
        out[2, m] = v[0] * b[1, m] - v[1] * b[0, m]


@jit(inline="always")
def matmul3(a, b, out):
    """out = a b (3 × 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@jit(inline="always")
def matvec3(a, v, out):
    """out = a v."""
    for i in range(3):
        out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]


@jit(inline="always")
def matTvec3(a, v, out):
    """out = aᵀ v."""
    for i in range(3):
        out[i] = a[0, i] * v[0] + a[1, i] * v[1] + a[2, i] * v[2]
