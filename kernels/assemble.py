"""Global O(N) assembly of energy, gradient and banded Hessian.

Banded storage is LAPACK's symmetric upper form used by ``scipy.linalg.solveh_banded``:
``hband[HALF_BANDWIDTH + r - c, c] = H[r, c]`` for ``c - HALF_BANDWIDTH ≤ r ≤ c``.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .bend_twist import (
    N_PAR,
    bend_twist_energy_local,
    bend_twist_grad_hess_local,
    new_scratch,
    stencil_params,
)
from .jit import jit
from .layout import (
    HALF_BANDWIDTH,
    PART_BEND,
    PART_STRETCH,
    PART_TWIST,
    STENCIL_SIZE,
    node_dof,
    stencil_start,
)
from .stretch import stretch_energy_local, stretch_grad_hess_local


@jit
def _stretch_edges(j0, j1, step, q, rest_len, EA, want, grad, hband):
    """Stretching of the edges j = j0, j0 + step, … < j1 (nodes j and j+1): adds their
    gradient/Hessian to grad/hband (as wanted) and returns their energy.

    The one body of the serial loop (all edges) and of each parallel chunk (edges of one
    colour share no node, so chunks may write concurrently).
    """
    e = np.empty(3)
    ge = np.empty(3)
    He = np.empty((3, 3))
    energy = 0.0
    for j in range(j0, j1, step):
        o0 = node_dof(j)
        o1 = node_dof(j + 1)
        for k in range(3):
            e[k] = q[o1 + k] - q[o0 + k]
        if want == 0:
            energy += stretch_energy_local(e, rest_len[j], EA[j])
            continue
        energy += stretch_grad_hess_local(e, rest_len[j], EA[j], ge, He, want >= 2)
        for k in range(3):
            grad[o0 + k] -= ge[k]
            grad[o1 + k] += ge[k]
        if want >= 2:
            for r in range(3):
                for c in range(3):
                    h = He[r, c]
                    # (o0+r, o0+c), (o1+r, o1+c): upper parts; (o0+r, o1+c): −h
                    if r <= c:
                        hband[HALF_BANDWIDTH + r - c, o0 + c] += h
                        hband[HALF_BANDWIDTH + r - c, o1 + c] += h
                    hband[HALF_BANDWIDTH + (o0 + r) - (o1 + c), o1 + c] -= h
    return energy


@jit
def _bend_twist_vertices(i0, i1, step, q, u, a, ref_old, rest_len, B, B2, C, kbar, mbar, want,
                         grad, hband, ref_out, parts):
    """Bending and twisting at the interior vertices i = i0, i0 + step, … < i1 (unknowns
    q[stencil_start(i) : +11]): adds their energies to parts, their gradient/Hessian to
    grad/hband (as wanted) and stores their reference twists in ref_out[i-1]. parts: (3,)
    energy parts (:mod:`.layout`), accumulated.

    The one body of the serial loop (all vertices) and of each parallel chunk (with step 3,
    stencils share no unknown, so chunks may write concurrently).
    """
    par = np.empty(N_PAR)
    g11 = np.empty(STENCIL_SIZE)
    H11 = np.empty((STENCIL_SIZE, STENCIL_SIZE))
    V, M, Z8, Z88 = new_scratch()
    for i in range(i0, i1, step):
        s0 = stencil_start(i)
        q11 = q[s0 : s0 + STENCIL_SIZE]
        stencil_params(par, B[i - 1], B2[i - 1], B[i], B2[i], 0.5 * (C[i - 1] + C[i]),
                       0.5 * (rest_len[i - 1] + rest_len[i]), kbar[i - 1], mbar[i - 1],
                       ref_old[i - 1])
        if want == 0:
            ref_out[i - 1] = bend_twist_energy_local(q11, u[i - 1 : i + 1], a[i - 1 : i + 1],
                                                     par, V, parts)
            continue
        ref_out[i - 1] = bend_twist_grad_hess_local(
            q11, u[i - 1 : i + 1], a[i - 1 : i + 1], par, want >= 2, g11, H11, V, M, Z8, Z88,
            parts,
        )
        for k in range(STENCIL_SIZE):
            grad[s0 + k] += g11[k]
        if want >= 2:
            for c in range(STENCIL_SIZE):
                for r in range(c + 1):
                    hband[HALF_BANDWIDTH + r - c, s0 + c] += H11[r, c]


@jit
def assemble(q, u, a, ref_old, rest_len, B, B2, C, EA, kbar, mbar, want, grad, hband, ref_out,
             parts):
    """Energy (returned), gradient and banded Hessian of a rod.

    q: unknowns (4N+3,); u, a: stored reference tangents/directors (N, 3); ref_old: stored
    reference twists (N-1,); rest_len, B, B2, C, EA: per edge (N,) (B: B1, the stiffness against
k1; B2 against k2; the same array twice for an isotropic rod); kbar: rest material curvatures
    (N-1, 4); mbar: rest twists (N-1,). want: 0 energy only, 1 + gradient, 2 + Hessian.
    grad (4N+3,), hband (11, 4N+3) are overwritten (untouched when not wanted); ref_out (N-1,)
    receives the current reference twists; parts (3,) receives the energy parts at
    PART_BEND, PART_TWIST, PART_STRETCH (:mod:`.layout`).
    """
    n_edges = rest_len.shape[0]
    n = q.shape[0]
    parts[PART_BEND] = 0.0
    parts[PART_TWIST] = 0.0
    parts[PART_STRETCH] = 0.0
    if want >= 1:
        for k in range(n):
            grad[k] = 0.0
    if want >= 2:
        for r in range(hband.shape[0]):
            for c in range(n):
                hband[r, c] = 0.0
    parts[PART_STRETCH] = _stretch_edges(0, n_edges, 1, q, rest_len, EA, want, grad, hband)
    _bend_twist_vertices(1, n_edges, 1, q, u, a, ref_old, rest_len, B, B2, C, kbar, mbar, want,
                         grad, hband, ref_out, parts)
    return parts[PART_BEND] + parts[PART_TWIST] + parts[PART_STRETCH]


@jit
def band_upper_to_general(hband, out):
    """Symmetric upper band (ku+1, n) → general band (2ku+1, n) for ``solve_banded``.

    General form: ``out[ku + r - c, c] = H[r, c]`` for |r − c| ≤ ku, ku = hband.shape[0] − 1
    (HALF_BANDWIDTH for an open rod, CLOSED_HALF_BANDWIDTH for a closed one); out (2ku+1, n).
    """
    n = hband.shape[1]
    ku = hband.shape[0] - 1
    for c in range(n):  # column by column: ``out`` is a slice of a Fortran-ordered array
        for r in range(out.shape[0]):
            out[r, c] = 0.0
    for c in range(n):
        for d in range(ku + 1):
            r = c - d
            if r < 0:
                break
            h = hband[ku - d, c]
            out[ku - d, c] = h  # (r, c) upper
            out[ku + d, r] = h  # (c, r) lower: row c, column r
    return out


@jit
def band_matvec(hband, x, out):
    """out = H x for H in symmetric upper band storage (ku + 1, n)."""
    n = x.shape[0]
    ku = hband.shape[0] - 1
    for k in range(n):
        out[k] = 0.0
    for c in range(n):
        for d in range(ku + 1):
            r = c - d
            if r < 0:
                break
            h = hband[ku - d, c]
            out[r] += h * x[c]
            if d > 0:
                out[c] += h * x[r]
    return out


@jit
def band_inf_norm(hband):
    """‖H‖∞ (largest row sum of |H_ij|) of H in symmetric upper band storage (ku + 1, n)."""
    n = hband.shape[1]
    ku = hband.shape[0] - 1
    rows = np.empty(n)
    for k in range(n):
        rows[k] = abs(hband[ku, k])
    for d in range(1, min(ku, n - 1) + 1):
        row = hband[ku - d]
        for c in range(d, n):
            a = abs(row[c])  # H[c − d, c] = H[c, c − d]
            rows[c - d] += a
            rows[c] += a
    norm = 0.0
    for k in range(n):
        norm = max(norm, rows[k])
    return norm


@jit(parallel=True)
def assemble_parallel(q, u, a, ref_old, rest_len, B, B2, C, EA, kbar, mbar, want, grad, hband,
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
    for color in range(2):  # stretching of edges j = color + 2t
        m = (n_edges - color + 1) // 2
        for ch in prange(nchunk):
            lo = ch * m // nchunk
            hi = (ch + 1) * m // nchunk
            acc[ch, PART_STRETCH] += _stretch_edges(
                color + 2 * lo, min(color + 2 * hi, n_edges), 2, q, rest_len, EA, want, grad, hband
            )
    for color in range(3):  # bending and twisting at vertices i = 1 + color + 3t
        m = (n_edges - 1 - color + 2) // 3
        for ch in prange(nchunk):
            pp = np.zeros(3)
            lo = ch * m // nchunk
            hi = (ch + 1) * m // nchunk
            _bend_twist_vertices(1 + color + 3 * lo, min(1 + color + 3 * hi, n_edges), 3, q, u,
                                 a, ref_old, rest_len, B, B2, C, kbar, mbar, want, grad,
                                 hband, ref_out, pp)
            acc[ch, PART_BEND] += pp[PART_BEND]
            acc[ch, PART_TWIST] += pp[PART_TWIST]
    parts[PART_BEND] = 0.0
    parts[PART_TWIST] = 0.0
    parts[PART_STRETCH] = 0.0
    for ch in range(nchunk):
        for k in range(3):
            parts[k] += acc[ch, k]
    return parts[PART_BEND] + parts[PART_TWIST] + parts[PART_STRETCH]


PARALLEL_MIN_EDGES = 4000
"""Below this many edges the threads cost more than they save."""


def assemble_auto(q, u, a, ref_old, rest_len, B, B2, C, EA, kbar, mbar, want, grad, hband,
                  ref_out, parts):
    """:func:`assemble_parallel` for long rods, :func:`assemble` otherwise (same results to
    round-off). Threads: numba's (``NUMBA_NUM_THREADS``; sweeps pin it to 1 per worker)."""
    fn = assemble_parallel if rest_len.shape[0] >= PARALLEL_MIN_EDGES else assemble
    return fn(q, u, a, ref_old, rest_len, B, B2, C, EA, kbar, mbar, want, grad, hband, ref_out,
              parts)
