"""Global O(N) assembly of energy, gradient and banded Hessian.

Banded storage is LAPACK's symmetric upper form used by ``scipy.linalg.solveh_banded``:
``hband[HALF_BANDWIDTH + r - c, c] = H[r, c]`` for ``c - HALF_BANDWIDTH ≤ r ≤ c``.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .bend_twist import bend_twist_energy_local, bend_twist_grad_hess_local
from .jit import jit
from .stretch import stretch_energy_local, stretch_grad_hess_local

KU = 10  # half-bandwidth (see layout.HALF_BANDWIDTH)


@jit(inline="always")
def _scatter_stretch(grad, hband, o0, o1, ge, He, want):
    """Add one edge's stretching gradient/Hessian (nodes at q[o0:o0+3], q[o1:o1+3])."""
    for k in range(3):
        grad[o0 + k] -= ge[k]
        grad[o1 + k] += ge[k]
    if want >= 2:
        for r in range(3):
            for c in range(3):
                h = He[r, c]
                # (o0+r, o0+c), (o1+r, o1+c): upper parts; (o0+r, o1+c): −h
                if r <= c:
                    hband[KU + r - c, o0 + c] += h
                    hband[KU + r - c, o1 + c] += h
                hband[KU + (o0 + r) - (o1 + c), o1 + c] -= h


@jit(inline="always")
def _scatter_stencil(grad, hband, s0, g11, H11, want):
    """Add one bend–twist stencil's gradient/Hessian (unknowns q[s0:s0+11])."""
    for k in range(11):
        grad[s0 + k] += g11[k]
    if want >= 2:
        for c in range(11):
            for r in range(c + 1):
                hband[KU + r - c, s0 + c] += H11[r, c]



@jit
def assemble(q, u, a, ref_old, rest_len, B, C, EA, kbar, mbar, want, grad, hband, ref_out, parts):
    """Energy (returned), gradient and banded Hessian of a rod.

    q: unknowns (4N+3,); u, a: stored reference tangents/directors (N, 3); ref_old: stored
    reference twists (N-1,); rest_len, B, C, EA: per edge (N,); kbar: rest material curvatures
    (N-1, 4); mbar: rest twists (N-1,). want: 0 energy only, 1 + gradient, 2 + Hessian.
    grad (4N+3,), hband (11, 4N+3) are overwritten (untouched when not wanted); ref_out (N-1,)
    receives the current reference twists; parts (3,) receives (bend, twist, stretch).
    """
    n_edges = rest_len.shape[0]
    n = q.shape[0]
    parts[0] = 0.0
    parts[1] = 0.0
    parts[2] = 0.0
    if want >= 1:
        for k in range(n):
            grad[k] = 0.0
    if want >= 2:
        for r in range(hband.shape[0]):
            for c in range(n):
                hband[r, c] = 0.0
    e = np.empty(3)
    ge = np.empty(3)
    He = np.empty((3, 3))
    V = np.empty((64, 3))
    M = np.empty((16, 3, 3))
    W = np.empty((16, 3, 3))
    g8 = np.empty(8)
    H8 = np.empty((8, 8))
    gf = np.empty(8)
    Hf = np.empty((8, 8))
    g11 = np.empty(11)
    H11 = np.empty((11, 11))
    es = 0.0
    # stretching, per edge j: nodes j (4j..4j+2) and j+1 (4j+4..4j+6)
    for j in range(n_edges):
        o0 = 4 * j
        o1 = 4 * j + 4
        for k in range(3):
            e[k] = q[o1 + k] - q[o0 + k]
        if want == 0:
            es += stretch_energy_local(e, rest_len[j], EA[j])
            continue
        es += stretch_grad_hess_local(e, rest_len[j], EA[j], ge, He, want >= 2)
        _scatter_stretch(grad, hband, o0, o1, ge, He, want)
    parts[2] = es
    # bending and twisting, per interior vertex i: unknowns 4i-4 .. 4i+6
    for i in range(1, n_edges):
        s0 = 4 * i - 4
        q11 = q[s0 : s0 + 11]
        lbar = 0.5 * (rest_len[i - 1] + rest_len[i])
        cbar = 0.5 * (C[i - 1] + C[i])
        if want == 0:
            ref_out[i - 1] = bend_twist_energy_local(
                q11, u[i - 1], a[i - 1], u[i], a[i], ref_old[i - 1], B[i - 1], B[i], cbar,
                lbar, kbar[i - 1], mbar[i - 1], V, parts,
            )
            continue
        ref_out[i - 1] = bend_twist_grad_hess_local(
            q11, u[i - 1], a[i - 1], u[i], a[i], ref_old[i - 1], B[i - 1], B[i], cbar, lbar,
            kbar[i - 1], mbar[i - 1], g11, H11, want >= 2, V, M, W, g8, H8, gf, Hf, parts,
        )
        _scatter_stencil(grad, hband, s0, g11, H11, want)
    return parts[0] + parts[1] + parts[2]


@jit
def band_upper_to_general(hband, out):
    """Symmetric upper band (11, n) → general band (21, n) for ``scipy.linalg.solve_banded``.

    General form: ``out[KU + r - c, c] = H[r, c]`` for |r − c| ≤ KU.
    """
    n = hband.shape[1]
    for r in range(out.shape[0]):
        for c in range(n):
            out[r, c] = 0.0
    for c in range(n):
        for d in range(KU + 1):
            r = c - d
            if r < 0:
                break
            h = hband[KU - d, c]
            out[KU - d, c] = h  # (r, c) upper
            out[KU + d, r] = h  # (c, r) lower: row c, column r
    return out


@jit
def band_matvec(hband, x, out):
    """out = H x for H in symmetric upper band storage (11, n)."""
    n = x.shape[0]
    for k in range(n):
        out[k] = 0.0
    for c in range(n):
        for d in range(KU + 1):
            r = c - d
            if r < 0:
                break
            h = hband[KU - d, c]
            out[r] += h * x[c]
            if d > 0:
                out[c] += h * x[r]
    return out


@jit(parallel=True)
def assemble_parallel(q, u, a, ref_old, rest_len, B, C, EA, kbar, mbar, want, grad, hband,
                      ref_out, parts):
    """:func:`assemble` on all cores: stencils are coloured so that those of one colour share
    no unknowns (edges j, j+2 for stretching; vertices i, i+3 for bending–twisting), and each
    colour is split into chunks processed in parallel with their own scratch arrays."""
    n_edges = rest_len.shape[0]
    n = q.shape[0]
    nchunk = 64
    if want >= 1:
        for k in prange(n):
            grad[k] = 0.0
    if want >= 2:
        for c in prange(n):
            for r in range(hband.shape[0]):
                hband[r, c] = 0.0
    acc = np.zeros((nchunk, 3))
    for color in range(2):  # stretching
        m = (n_edges - color + 1) // 2
        for ch in prange(nchunk):
            e = np.empty(3)
            ge = np.empty(3)
            He = np.empty((3, 3))
            lo = ch * m // nchunk
            hi = (ch + 1) * m // nchunk
            for t in range(lo, hi):
                j = color + 2 * t
                o0 = 4 * j
                o1 = 4 * j + 4
                for k in range(3):
                    e[k] = q[o1 + k] - q[o0 + k]
                if want == 0:
                    acc[ch, 2] += stretch_energy_local(e, rest_len[j], EA[j])
                    continue
                acc[ch, 2] += stretch_grad_hess_local(e, rest_len[j], EA[j], ge, He, want >= 2)
                _scatter_stretch(grad, hband, o0, o1, ge, He, want)
    for color in range(3):  # bending and twisting at vertices i = 1 + color + 3t
        m = (n_edges - 1 - color + 2) // 3
        for ch in prange(nchunk):
            V = np.empty((64, 3))
            M = np.empty((16, 3, 3))
            W = np.empty((16, 3, 3))
            g8 = np.empty(8)
            H8 = np.empty((8, 8))
            gf = np.empty(8)
            Hf = np.empty((8, 8))
            g11 = np.empty(11)
            H11 = np.empty((11, 11))
            pp = np.zeros(3)
            lo = ch * m // nchunk
            hi = (ch + 1) * m // nchunk
            for t in range(lo, hi):
                i = 1 + color + 3 * t
                if i >= n_edges:
                    continue
                s0 = 4 * i - 4
                q11 = q[s0 : s0 + 11]
                lbar = 0.5 * (rest_len[i - 1] + rest_len[i])
                cbar = 0.5 * (C[i - 1] + C[i])
                if want == 0:
                    ref_out[i - 1] = bend_twist_energy_local(
                        q11, u[i - 1], a[i - 1], u[i], a[i], ref_old[i - 1], B[i - 1], B[i],
                        cbar, lbar, kbar[i - 1], mbar[i - 1], V, pp,
                    )
                    continue
                ref_out[i - 1] = bend_twist_grad_hess_local(
                    q11, u[i - 1], a[i - 1], u[i], a[i], ref_old[i - 1], B[i - 1], B[i], cbar,
                    lbar, kbar[i - 1], mbar[i - 1], g11, H11, want >= 2, V, M, W, g8, H8, gf,
                    Hf, pp,
                )
                _scatter_stencil(grad, hband, s0, g11, H11, want)
            acc[ch, 0] += pp[0]
            acc[ch, 1] += pp[1]
    parts[0] = 0.0
    parts[1] = 0.0
    parts[2] = 0.0
    for ch in range(nchunk):
        parts[0] += acc[ch, 0]
        parts[1] += acc[ch, 1]
        parts[2] += acc[ch, 2]
    return parts[0] + parts[1] + parts[2]


PARALLEL_MIN_EDGES = 4000
"""Below this many edges the threads cost more than they save."""


def assemble_auto(q, u, a, ref_old, rest_len, B, C, EA, kbar, mbar, want, grad, hband,
                  ref_out, parts):
    """:func:`assemble_parallel` for long rods, :func:`assemble` otherwise (same results to
    round-off). Threads: numba's (``NUMBA_NUM_THREADS``; sweeps pin it to 1 per worker)."""
    fn = assemble_parallel if rest_len.shape[0] >= PARALLEL_MIN_EDGES else assemble
    return fn(q, u, a, ref_old, rest_len, B, C, EA, kbar, mbar, want, grad, hband, ref_out,
              parts)
