"""Kernels of the band plus sparse coupling linear algebra (derod/energy/linalg.py): the
restriction of a coupling to free unknowns, and its reordering into a narrower band.

H = A + S on n unknowns, A in upper band storage ``band[ku + r − c, c] = A[r, c]`` (r ≤ c),
S as COO triplets (rows, cols, vals) listing both triangles, or as 3 × 3 blocks (bu, bv,
bvals) (the ``*_blocks`` kernels; the form of derod.energy.term.Coupling.from_blocks). The
unknowns come in
``groups``: a non-decreasing group id per unknown, each group a run of consecutive unknowns
(the node blocks of the rod's layout) that a reordering keeps together and in order.

:func:`group_graph` gives the adjacency of the groups (CSR) from the nonzero entries of H,
for a bandwidth-reducing ordering of the groups (reverse Cuthill–McKee); with the
unknowns' inverse permutation ``inv`` (P H Pᵀ [inv r, inv c] = H[r, c]),
:func:`permuted_half_width` and :func:`permuted_band` give the band of P H Pᵀ. Exact zeros
of H are left out of the pattern (they add nothing), so the permuted band holds every
nonzero entry of H.
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def group_graph(band, rows, cols, vals, groups, n_groups):
    """(indptr (n_groups + 1,), indices): the symmetric adjacency of the groups, without
    self loops, sorted within each row; g ~ h when some nonzero H[r, c] has r in g, c in h."""
    ku = band.shape[0] - 1
    n = band.shape[1]
    # candidate edges g < h, with the runs of one column of the band or one block of the
    # coupling emitted once (later duplicates are removed per row below)
    m_max = n * ku + rows.shape[0]
    eg = np.empty(m_max, dtype=np.int64)
    eh = np.empty(m_max, dtype=np.int64)
    m = 0
    for c in range(n):
        gc = groups[c]
        last = -1
        for d in range(1, ku + 1):
            r = c - d
            if r < 0:
                break
            if band[ku - d, c] != 0.0:
                gr = groups[r]
                if gr != gc and gr != last:
                    eg[m] = gr
                    eh[m] = gc
                    m += 1
                    last = gr
    lg = -1
    lh = -1
    for k in range(rows.shape[0]):
        if vals[k] == 0.0:
            continue
        gr = groups[rows[k]]
        gc = groups[cols[k]]
        if gr < gc and (gr != lg or gc != lh):
            eg[m] = gr
            eh[m] = gc
            m += 1
            lg = gr
            lh = gc
    # both directions, bucketed by row (counting sort), then duplicates dropped per row
    deg = np.zeros(n_groups + 1, dtype=np.int64)
    for k in range(m):
        deg[eg[k] + 1] += 1
        deg[eh[k] + 1] += 1
    for g in range(n_groups):
        deg[g + 1] += deg[g]
    fill = deg[:n_groups].copy()
    raw = np.empty(2 * m, dtype=np.int64)
    for k in range(m):
        raw[fill[eg[k]]] = eh[k]
        fill[eg[k]] += 1
        raw[fill[eh[k]]] = eg[k]
        fill[eh[k]] += 1
    seen = np.full(n_groups, -1, dtype=np.int64)
    indptr = np.zeros(n_groups + 1, dtype=np.int64)
    out = np.empty(2 * m, dtype=np.int64)
    nz = 0
    for g in range(n_groups):
        start = nz
        for k in range(deg[g], deg[g + 1]):
            h = raw[k]
            if seen[h] != g:
                seen[h] = g
                out[nz] = h
                nz += 1
        out[start:nz].sort()
        indptr[g + 1] = nz
    return indptr, out[:nz].copy()


@jit
def permuted_half_width(band, rows, cols, vals, inv):
    """max |inv r − inv c| over the nonzero entries H[r, c] (0 for a diagonal H)."""
    return max(_band_half_width(band, inv), _triplets_half_width(rows, cols, vals, inv))


@jit
def permuted_half_width_blocks(band, bu, bv, bvals, inv):
    """:func:`permuted_half_width` for a coupling of 3 × 3 blocks (block b: H[bu[b] + j,
    bv[b] + i] = bvals[b, 3j + i] and its transpose; derod.energy.term.Coupling)."""
    kp = _band_half_width(band, inv)
    for b in range(bu.shape[0]):
        for j in range(3):
            pr = inv[bu[b] + j]
            for i in range(3):
                if bvals[b, 3 * j + i] != 0.0:
                    kp = max(kp, abs(pr - inv[bv[b] + i]))
    return kp


@jit
def _band_half_width(band, inv):
    ku = band.shape[0] - 1
    n = band.shape[1]
    kp = 0
    for c in range(n):
        for d in range(1, ku + 1):
            r = c - d
            if r < 0:
                break
            if band[ku - d, c] != 0.0:
                kp = max(kp, abs(inv[r] - inv[c]))
    return kp


@jit
def _triplets_half_width(rows, cols, vals, inv):
    kp = 0
    for k in range(rows.shape[0]):
        if vals[k] != 0.0:
            kp = max(kp, abs(inv[rows[k]] - inv[cols[k]]))
    return kp


@jit
def permuted_band(band, rows, cols, vals, inv, out):
    """The upper band of P H Pᵀ into ``out`` (kp + 1, n), zeroed here. Returns the largest
    |inv r − inv c| of a nonzero entry: when it exceeds kp, the entries beyond kp were left
    out (P H Pᵀ does not fit: take kp from :func:`permuted_half_width`). Duplicates of the
    coupling add up."""
    widest = _permuted_band_part(band, inv, out)
    kp = out.shape[0] - 1
    for k in range(rows.shape[0]):
        v = vals[k]
        if v == 0.0:
            continue
        pr = inv[rows[k]]
        pc = inv[cols[k]]
        widest = max(widest, abs(pr - pc))
        if pr <= pc and pc - pr <= kp:  # the upper triangle: each off-diagonal pair once
            out[kp + pr - pc, pc] += v
    return widest


@jit
def permuted_band_blocks(band, bu, bv, bvals, inv, out):
    """:func:`permuted_band` for a coupling of 3 × 3 blocks (see
    :func:`permuted_half_width_blocks`): each entry of a block with bu ≠ bv is added once,
    into the upper triangle, as itself or as its transpose."""
    widest = _permuted_band_part(band, inv, out)
    kp = out.shape[0] - 1
    for b in range(bu.shape[0]):
        diagonal = bu[b] == bv[b]
        for j in range(3):
            pr = inv[bu[b] + j]
            for i in range(3):
                v = bvals[b, 3 * j + i]
                if v == 0.0:
                    continue
                pc = inv[bv[b] + i]
                lo = min(pr, pc)
                hi = max(pr, pc)
                widest = max(widest, hi - lo)
                if hi - lo > kp or (diagonal and pr > pc):
                    continue  # (a diagonal block lists both triangles itself)
                out[kp + lo - hi, hi] += v
    return widest


@jit
def _permuted_band_part(band, inv, out):
    """Zero ``out`` and add the band of P A Pᵀ into it; the largest |inv r − inv c|."""
    ku = band.shape[0] - 1
    n = band.shape[1]
    kp = out.shape[0] - 1
    for r in range(kp + 1):
        for c in range(n):
            out[r, c] = 0.0
    widest = 0
    for c in range(n):
        pc = inv[c]
        for d in range(0, min(ku, c) + 1):
            v = band[ku - d, c]
            if v != 0.0:
                pr = inv[c - d]
                lo = min(pr, pc)
                hi = max(pr, pc)
                widest = max(widest, hi - lo)
                if hi - lo <= kp:
                    out[kp + lo - hi, hi] += v
    return widest


@jit
def blocks_touched(bu, bv, out):
    """Mark in ``out`` (n,) bool the unknowns of the 3 × 3 blocks (rows and columns)."""
    for b in range(bu.shape[0]):
        for j in range(3):
            out[bu[b] + j] = True
            out[bv[b] + j] = True


@jit
def restrict_blocks_to_range(bu, bv, bvals, lo, hi, out_u, out_v, out_vals):
    """The 3 × 3 blocks wholly on the unknowns lo … hi−1, renumbered from 0, into out_u,
    out_v, out_vals (each at least as long as bu), those wholly outside (a row or column set
    all out) dropped; returns their number, or −1 if a block lies partly inside."""
    m = 0
    for b in range(bu.shape[0]):
        a = min(bu[b], bv[b])
        c = max(bu[b], bv[b])
        if a >= lo and c + 2 < hi:
            out_u[m] = bu[b] - lo
            out_v[m] = bv[b] - lo
            for t in range(9):
                out_vals[m, t] = bvals[b, t]
            m += 1
        elif not (a + 2 < lo or a >= hi or c + 2 < lo or c >= hi):
            return -1
    return m


@jit
def block_triplets(bu, bv, bvals, rows, cols, vals):
    """COO triplets (rows, cols, vals), each at least (18 · nb,), of the nb 3 × 3 blocks
    (see :func:`permuted_half_width_blocks`), both triangles; returns their number."""
    nt = 0
    for b in range(bu.shape[0]):
        u = bu[b]
        v = bv[b]
        for j in range(3):
            for i in range(3):
                h = bvals[b, 3 * j + i]
                rows[nt] = u + j
                cols[nt] = v + i
                vals[nt] = h
                nt += 1
                if u != v:  # the transpose (a block on the diagonal lists it itself)
                    rows[nt] = v + i
                    cols[nt] = u + j
                    vals[nt] = h
                    nt += 1
    return nt


@jit
def restrict_to_range(rows, cols, lo, hi, out_rows, out_cols):
    """The entries of a coupling on unknowns lo … hi−1, renumbered from 0, into out_rows,
    out_cols (each at least rows.size); returns a mask (rows.size,) of the entries kept."""
    keep = np.empty(rows.shape[0], dtype=np.bool_)
    for k in range(rows.shape[0]):
        r = rows[k]
        c = cols[k]
        keep[k] = lo <= r < hi and lo <= c < hi
        out_rows[k] = r - lo
        out_cols[k] = c - lo
    return keep
