"""Self-contact of a rod of radius a: segment–segment distance, barrier, local derivatives,
assembly and continuous collision detection (docs/physics.md, "Self-contact").

**Distance.** For edges A = [p₁, q₁], B = [p₂, q₂] (a pair's 12 coordinates
``x = (p₁, q₁, p₂, q₂)``) the squared distance is the minimum over the box (s, t) ∈ [0, 1]² of
the convex quadratic ``D(x; s, t) = |r|²``, ``r = p₁ + s d₁ − p₂ − t d₂``, ``d₁ = q₁ − p₁``,
``d₂ = q₂ − p₂``. Its minimum is either the interior stationary point (edge–edge) or lies on
one of the four sides of the box, each a point–segment problem (point–edge, or point–point
when the projection is clamped too). :func:`segment_closest` evaluates the candidates in
closed form, in a form that stays accurate for near-parallel edges (see there); for parallel
edges (sin²∠(d₁, d₂) ≤ :data:`PARALLEL_SIN2`) the interior candidate is skipped: their
minimum is attained on a side of the box as well (within ``PARALLEL_SIN2 · |d₁|²`` of D), so
the result never divides by the vanishing determinant.

**Derivatives.** With the parameters u that are free (strictly inside (0, 1)) at the
minimizer, the envelope theorem gives ``∇D = 2 cₖ r`` on node k (c = (1−s, s, −(1−t), −t))
and the exact Hessian ``∇²D = D_xx − D_xu D_uu⁻¹ D_ux`` (the minimizer moves with x), with
``D_xx = 2 c cᵀ ⊗ I₃``, ``∂_s ∇D = 2(∂_s c ⊗ r + c ⊗ d₁)``, ``∂_t ∇D = 2(∂_t c ⊗ r − c ⊗ d₂)``
and ``D_uu = 2 [[d₁·d₁, −d₁·d₂], [−d₁·d₂, d₂·d₂]]`` restricted to the free parameters. Then
``d = √D``: ``∇d = ∇D/(2d)``, ``∇²d = ∇²D/(2d) − ∇D ∇Dᵀ/(4d³)``.

**Barrier.** In the gap ``g = d − 2a`` and width ĝ: ``b(g) = −(g/ĝ − 1)² ln(g/ĝ)`` for
0 < g < ĝ, 0 for g ≥ ĝ, +∞ for g ≤ 0; C² at g = ĝ (b = b' = b'' = 0 there). A pair's energy
is ``κ l̄_A l̄_B b(g)`` with the rest lengths l̄ of its edges, a quadrature of the double
integral ``κ ∫∫ b ds ds'`` that a line contact converges to as h → 0.
"""

from __future__ import annotations

import numpy as np

from .jit import jit
from .layout import closed_node_dof, node_dof

PARALLEL_SIN2 = 1e-28
"""sin² of the angle between two edges below which they are treated as parallel (the
interior edge–edge candidate skipped)."""

# closest-point cases returned by segment_closest
CASE_EDGE_EDGE = 0
CASE_POINT_EDGE = 1
CASE_POINT_POINT = 2

# entries of the summary array (N_SUMMARY,) filled by contact_assemble
SUM_ACTIVE = 0
"""Number of pairs with gap below the barrier width (the active pairs)."""
SUM_MIN_GAP = 1
"""Smallest gap d − 2a over the pairs given (+∞ if none)."""
SUM_N_BLOCKS = 2
"""Number of node-pair blocks outside the band (want = 2), summed over the pairs."""
SUM_FORCE = 3
"""Total contact force: Σ over the active pairs of the magnitude w |b'(g)| of the equal and
opposite forces of a pair (want ≥ 1)."""
N_SUMMARY = 4

LOCAL_SIZE = 12
"""Unknowns of one pair: the 4 nodes (p₁, q₁, p₂, q₂) × 3 coordinates."""
# rows of the scratch ``work`` (WORK_ROWS, LOCAL_SIZE) of the local derivatives
WORK_GS = 0
"""∂_s ∇D / 2 (12,)."""
WORK_GT = 1
"""∂_t ∇D / 2 (12,)."""
WORK_R = 2
"""r = closest point on A − closest point on B (first 3 entries)."""
WORK_C = 3
"""c = (1 − s, s, −(1 − t), −t) (first 4 entries)."""
WORK_D1 = 4
"""d₁ = q₁ − p₁ (first 3 entries)."""
WORK_D2 = 5
"""d₂ = q₂ − p₂ (first 3 entries)."""
WORK_ROWS = 6

CROSS_BLOCKS_PER_PAIR = 10
"""Node pairs (u ≤ v) of one pair of edges (4 nodes) that can lie outside the band."""
TRIPLETS_PER_BLOCK = 18
"""COO triplets of one node-pair block: 3 × 3 entries and their transposes."""
TABLE_PER_PAIR = 2 * CROSS_BLOCKS_PER_PAIR
"""Slots per pair of the node-pair table of :func:`contact_assemble` (at most half full)."""


@jit(inline="always")
def _clamp01(u):
    return min(max(u, 0.0), 1.0)


@jit(inline="always")
def _dist2(x, s, t):
    """|p₁ + s d₁ − p₂ − t d₂|², evaluated from the points (no cancelling expansion)."""
    D = 0.0
    for k in range(3):
        r = (1.0 - s) * x[k] + s * x[3 + k] - (1.0 - t) * x[6 + k] - t * x[9 + k]
        D += r * r
    return D


@jit
def segment_closest(x):
    """Closest points of the edges [x[0:3], x[3:6]] and [x[6:9], x[9:12]].

    Returns (D, s, t, free_s, free_t): the squared distance, the parameters of the closest
    points p₁ + s d₁ and p₂ + t d₂, and whether each parameter is free (strictly inside
    (0, 1)) at the minimum. Edges of zero length are points.

    The interior candidate is found as s = argmin |w₀ + s w₁|² with w = the parts of r₀ = p₁ − p₂
    and d₁ normal to d₂, then t = t*(s) (the optimal t for that s): the pair stays on the
    valley of D even where s itself is ill-determined (near-parallel edges), so D is accurate
    to rounding at any angle; edges with |w₁|² ≤ PARALLEL_SIN2 |d₁|² are parallel (their
    minimum is on a side of the box).
    """
    d1x = x[3] - x[0]
    d1y = x[4] - x[1]
    d1z = x[5] - x[2]
    d2x = x[9] - x[6]
    d2y = x[10] - x[7]
    d2z = x[11] - x[8]
    r0x = x[0] - x[6]
    r0y = x[1] - x[7]
    r0z = x[2] - x[8]
    A = d1x * d1x + d1y * d1y + d1z * d1z
    E = d2x * d2x + d2y * d2y + d2z * d2z
    B = d1x * d2x + d1y * d2y + d1z * d2z
    C = d1x * r0x + d1y * r0y + d1z * r0z
    F = d2x * r0x + d2y * r0y + d2z * r0z
    if A > 0.0 and E > 0.0:
        # w₁ = d₁ − (B/E) d₂, w₀ = r₀ − (F/E) d₂
        w1x = d1x - (B / E) * d2x
        w1y = d1y - (B / E) * d2y
        w1z = d1z - (B / E) * d2z
        w11 = w1x * w1x + w1y * w1y + w1z * w1z
        if w11 > PARALLEL_SIN2 * A:
            w01 = ((r0x - (F / E) * d2x) * w1x + (r0y - (F / E) * d2y) * w1y
                   + (r0z - (F / E) * d2z) * w1z)
            s = -w01 / w11
            if 0.0 < s < 1.0:
                t = (F + B * s) / E
                if 0.0 < t < 1.0:
                    return _dist2(x, s, t), s, t, True, True
    # the four sides of the box: each endpoint against the other edge
    best = np.inf
    bs = 0.0
    bt = 0.0
    for side in range(4):
        if side < 2:  # s fixed at 0 or 1, t = argmin
            s = float(side)
            t = _clamp01((F + B * s) / E) if E > 0.0 else 0.0
        else:  # t fixed, s = argmin
            t = float(side - 2)
            s = _clamp01((B * t - C) / A) if A > 0.0 else 0.0
        D = _dist2(x, s, t)
        if D < best:
            best = D
            bs = s
            bt = t
    # a parameter is free only if it is the projected (not the fixed) one and inside (0, 1)
    free_s = 0.0 < bs < 1.0
    free_t = 0.0 < bt < 1.0
    return best, bs, bt, free_s, free_t


@jit
def segment_distance(x):
    """Distance between the edges [x[0:3], x[3:6]] and [x[6:9], x[9:12]] (x: (12,))."""
    D, _, _, _, _ = segment_closest(x)
    return np.sqrt(D)


@jit
def closest_case(x):
    """:data:`CASE_EDGE_EDGE`, :data:`CASE_POINT_EDGE` or :data:`CASE_POINT_POINT` of a pair."""
    _, _, _, fs, ft = segment_closest(x)
    if fs and ft:
        return CASE_EDGE_EDGE
    if fs or ft:
        return CASE_POINT_EDGE
    return CASE_POINT_POINT


@jit
def distance_grad_hess_local(x, grad, hess, want_hess):
    """Distance d of a pair (x: (12,)), its gradient (12,) and exact Hessian (12, 12) written
    into grad and hess (hess only if want_hess). Returns d; at d = 0 the derivatives are
    undefined and grad/hess are set to nan."""
    D, s, t, fs, ft = segment_closest(x)
    work = np.empty((WORK_ROWS, LOCAL_SIZE))
    d = _distance_derivatives(x, D, s, t, fs, ft, grad, hess, want_hess, work)
    if want_hess and d > 0.0:  # ∇²d = ∇²D/(2d) − ∇d ∇dᵀ/d
        for p in range(LOCAL_SIZE):
            for q in range(LOCAL_SIZE):
                hess[p, q] = (hess[p, q] - grad[p] * grad[q]) / d
    return d


@jit
def _distance_derivatives(x, D, s, t, fs, ft, grad, hess, want_hess, work):
    """From the closest points (D, s, t, fs, ft) of x: d, ∇d into grad and ∇²D/2 (not yet
    ∇²d) into hess (want_hess); ``work`` (WORK_ROWS, 12) scratch. nan derivatives at d = 0."""
    d = np.sqrt(D)
    c0 = 1.0 - s
    c1 = s
    c2 = -(1.0 - t)
    c3 = -t
    r = work[WORK_R]
    for k in range(3):
        r[k] = c0 * x[k] + c1 * x[3 + k] + c2 * x[6 + k] + c3 * x[9 + k]
    if not d > 0.0:
        grad[:] = np.nan
        if want_hess:
            hess[:, :] = np.nan
        return d
    cc = work[WORK_C]
    cc[0] = c0
    cc[1] = c1
    cc[2] = c2
    cc[3] = c3
    for n in range(4):
        for k in range(3):
            grad[3 * n + k] = cc[n] * r[k] / d  # ∇D/(2d)
    if not want_hess:
        return d
    # ∇²D/2 = c cᵀ ⊗ I − (1/2) G K⁻¹ Gᵀ over the free parameters (G = D_xu, K = D_uu)
    for n in range(4):
        for m in range(4):
            cnm = cc[n] * cc[m]
            for k in range(3):
                for j in range(3):
                    hess[3 * n + k, 3 * m + j] = cnm if k == j else 0.0
    nfree = (1 if fs else 0) + (1 if ft else 0)
    if nfree > 0:
        d1 = work[WORK_D1]
        d2 = work[WORK_D2]
        for k in range(3):
            d1[k] = x[3 + k] - x[k]
            d2[k] = x[9 + k] - x[6 + k]
        Gs = work[WORK_GS]  # ∂_s ∇D / 2
        Gt = work[WORK_GT]  # ∂_t ∇D / 2
        for k in range(3):
            Gs[k] = -r[k] + c0 * d1[k]
            Gs[3 + k] = r[k] + c1 * d1[k]
            Gs[6 + k] = c2 * d1[k]
            Gs[9 + k] = c3 * d1[k]
            Gt[k] = -c0 * d2[k]
            Gt[3 + k] = -c1 * d2[k]
            Gt[6 + k] = r[k] - c2 * d2[k]
            Gt[9 + k] = -r[k] - c3 * d2[k]
        A = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
        E = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
        Bm = -(d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2])
        # K/2 = [[A, Bm], [Bm, E]] (free rows only); subtract G (K/2)⁻¹ Gᵀ (the /2's cancel)
        if nfree == 2:
            # A E − (d₁·d₂)² = E |w₁|² (w₁: the part of d₁ normal to d₂), without cancellation
            det = 0.0
            for k in range(3):
                w = d1[k] + (Bm / E) * d2[k]
                det += w * w
            det *= E
            i00 = E / det
            i11 = A / det
            i01 = -Bm / det
            for p in range(LOCAL_SIZE):
                a_s = i00 * Gs[p] + i01 * Gt[p]
                a_t = i01 * Gs[p] + i11 * Gt[p]
                for q in range(LOCAL_SIZE):
                    hess[p, q] -= a_s * Gs[q] + a_t * Gt[q]
        elif fs:
            for p in range(LOCAL_SIZE):
                a_s = Gs[p] / A
                for q in range(LOCAL_SIZE):
                    hess[p, q] -= a_s * Gs[q]
        else:
            for p in range(LOCAL_SIZE):
                a_t = Gt[p] / E
                for q in range(LOCAL_SIZE):
                    hess[p, q] -= a_t * Gt[q]
    return d


@jit(inline="always")
def barrier(g, ghat):
    """b(g) = −(g/ĝ − 1)² ln(g/ĝ) for 0 < g < ĝ, 0 beyond, +∞ at and below contact."""
    if g >= ghat:
        return 0.0
    if not g > 0.0:
        return np.inf
    y = g / ghat
    return -(y - 1.0) ** 2 * np.log(y)


@jit
def barrier_derivatives(g, ghat):
    """(b, b', b'') of :func:`barrier` with respect to the gap g (b' ≤ 0, b'' ≥ 0)."""
    if g >= ghat:
        return 0.0, 0.0, 0.0
    if not g > 0.0:
        return np.inf, -np.inf, np.inf
    y = g / ghat
    ly = np.log(y)
    b = -(y - 1.0) ** 2 * ly
    db = -(2.0 * (y - 1.0) * ly + (y - 1.0) ** 2 / y)
    d2b = -(2.0 * ly + 4.0 * (y - 1.0) / y - (y - 1.0) ** 2 / (y * y))
    return b, db / ghat, d2b / (ghat * ghat)


@jit
def contact_energy_local(x, radius, ghat, weight):
    """Energy ``weight · b(d − 2a)`` of one pair (x: (12,)); weight = κ l̄_A l̄_B."""
    return weight * barrier(segment_distance(x) - 2.0 * radius, ghat)


@jit
def contact_grad_hess_local(x, radius, ghat, weight, grad, hess, want_hess):
    """Energy of one pair, its gradient (12,) and exact Hessian (12, 12) into grad/hess.

    ∇E = w b'(g) ∇d,  ∇²E = w (b''(g) ∇d ∇dᵀ + b'(g) ∇²d). Returns (energy, gap); outside
    the barrier (g ≥ ĝ) grad and hess are zero, at or below contact the energy is +∞.
    """
    e, g = _contact_grad_hess(x, radius, ghat, weight, grad, hess, want_hess,
                              np.empty((WORK_ROWS, LOCAL_SIZE)))
    if g >= ghat:
        grad[:] = 0.0
        if want_hess:
            hess[:, :] = 0.0
    return e, g


@jit
def _contact_grad_hess(x, radius, ghat, weight, grad, hess, want_hess, work):
    """:func:`contact_grad_hess_local` with the scratch ``work`` (WORK_ROWS, 12); outside
    the barrier grad and hess are left as they were."""
    D, s, t, fs, ft = segment_closest(x)
    g = np.sqrt(D) - 2.0 * radius
    if g >= ghat:  # outside the barrier: no derivatives needed
        return 0.0, g
    return _contact_grad_hess_at(x, D, s, t, fs, ft, radius, ghat, weight, grad, hess,
                                 want_hess, work)


@jit(inline="always")
def _contact_grad_hess_at(x, D, s, t, fs, ft, radius, ghat, weight, grad, hess, want_hess,
                          work):
    """:func:`_contact_grad_hess` from the closest points (D, s, t, fs, ft) of x (a pair
    within the barrier)."""
    d = _distance_derivatives(x, D, s, t, fs, ft, grad, hess, want_hess, work)
    g = d - 2.0 * radius
    b, db, d2b = barrier_derivatives(g, ghat)
    if want_hess:
        # w (b'' ∇d ∇dᵀ + b' ∇²d) with ∇²d = ∇²D/(2d) − ∇d ∇dᵀ/d (hess holds ∇²D/2)
        a_h = weight * db / d
        a_g = weight * (d2b - db / d)
        for p in range(LOCAL_SIZE):
            gp = a_g * grad[p]
            for q in range(LOCAL_SIZE):
                hess[p, q] = a_h * hess[p, q] + gp * grad[q]
    for p in range(LOCAL_SIZE):
        grad[p] = weight * db * grad[p]
    return weight * b, g


@jit(inline="always")
def _node_offset(i, n_edges, closed):
    if closed:
        return closed_node_dof(i, n_edges)
    return node_dof(i)


@jit(inline="always")
def gather_pair(q, n_edges, closed, ea, eb, x, offs):
    """The 12 coordinates x of edges ea, eb from the unknowns q and their 4 node offsets."""
    offs[0] = _node_offset(ea, n_edges, closed)
    offs[1] = _node_offset(ea + 1, n_edges, closed)
    offs[2] = _node_offset(eb, n_edges, closed)
    offs[3] = _node_offset(eb + 1, n_edges, closed)
    for n in range(4):
        for k in range(3):
            x[3 * n + k] = q[offs[n] + k]


@jit(inline="always")
def _slot(u, v, mask):
    """Home slot of the node pair (u, v) (their first unknowns) in a table of mask + 1 slots:
    8 slots per node row u, spread by v. The pairs come sorted by edge, so consecutive rows
    fill consecutive slots: the table is swept, not hit at random (cache)."""
    return (2 * u + ((v >> 2) & 7)) & mask


@jit
def contact_assemble(q, n_edges, closed, pair_a, pair_b, rest_len, radius, ghat, kappa,
                     want, grad, hband, table, block_key, block_val, edge_force, summary):
    """Self-contact energy of the pairs (pair_a[k], pair_b[k]) of edges.

    q: unknowns (kernels/layout.py; closed rods in the folded layout); rest_len (N,);
    energy of pair k = κ l̄_a l̄_b b(d − 2a). want: 0 energy only, 1 also the gradient
    (added into grad (n_dofs,)) and edge_force (N, 3) (the contact force −∇E on each edge,
    accumulated), 2 also the Hessian of the active pairs, split by node pairs (3 × 3 blocks):

    - a block whose entries all lie within the band of ``hband`` (upper band storage
      (ku + 1, n_dofs), ku = hband.shape[0] − 1; every node with itself, the two nodes of an
      edge) is *added* into hband;
    - the others (nodes of the two edges of a pair, farther apart than the band) are summed
      per node pair (u, v), u < v their first unknowns, over the pairs: block b has key
      ``block_key[b] = u · n_dofs + v`` and entries ``block_val[b, 3j + i] = H[u + j, v + i]``
      (:func:`derod.kernels.coupling.block_triplets` lists them as COO); ``block_key``
      (CROSS_BLOCKS_PER_PAIR · n_pairs,) int64, ``block_val`` (same, 9).

    ``table`` (T,) int64: scratch of the node-pair sums, all −1 on entry and left so on
    return, T a power of two ≥ :data:`TABLE_PER_PAIR` · n_pairs. summary (N_SUMMARY,): active
    pairs, smallest gap, number of node-pair blocks, total contact force (the SUM_* indices).
    Returns the energy (+∞ if any pair is at or past contact).
    """
    x = np.empty(LOCAL_SIZE)
    g12 = np.empty(LOCAL_SIZE)
    H12 = np.empty((LOCAL_SIZE, LOCAL_SIZE))
    work = np.empty((WORK_ROWS, LOCAL_SIZE))
    offs = np.empty(4, dtype=np.int64)
    ku = hband.shape[0] - 1
    n_dofs = q.shape[0]
    n_slots = table.shape[0]
    mask = np.int64(n_slots - 1)
    if want >= 2 and ((n_slots & mask) != 0
                      or n_slots < TABLE_PER_PAIR * pair_a.shape[0]
                      or block_key.shape[0] < CROSS_BLOCKS_PER_PAIR * pair_a.shape[0]):
        raise ValueError("contact_assemble: node-pair scratch too small for the pairs")
    n_blocks = 0
    energy = 0.0
    active = 0
    min_gap = np.inf
    force = 0.0
    for k in range(pair_a.shape[0]):
        ea = pair_a[k]
        eb = pair_b[k]
        gather_pair(q, n_edges, closed, ea, eb, x, offs)
        D, s, t, fs, ft = segment_closest(x)
        g = np.sqrt(D) - 2.0 * radius
        min_gap = min(min_gap, g)
        if g >= ghat:  # outside the barrier: no energy, no derivatives
            continue
        w = kappa * rest_len[ea] * rest_len[eb]
        if want == 0:
            energy += w * barrier(g, ghat)
        else:
            # (the closest points again: inlining the derivatives here changed their
            # rounding, and the Michell descent of tests/test_contact_michell.py with them)
            e, g = _contact_grad_hess(x, radius, ghat, w, g12, H12, want >= 2, work)
            energy += e
        active += 1
        if want == 0 or not g > 0.0:
            continue
        _, db, _ = barrier_derivatives(g, ghat)
        force -= w * db
        for n in range(4):
            for j in range(3):
                grad[offs[n] + j] += g12[3 * n + j]
        for j in range(3):
            edge_force[ea, j] -= g12[j] + g12[3 + j]
            edge_force[eb, j] -= g12[6 + j] + g12[9 + j]
        if want < 2:
            continue
        for n in range(4):
            for m in range(4):
                on = offs[n]
                om = offs[m]
                if abs(on - om) + 2 <= ku:  # within the band: its upper entries
                    for j in range(3):
                        for i in range(3):
                            r = on + j
                            c = om + i
                            if r <= c:
                                hband[ku + r - c, c] += H12[3 * n + j, 3 * m + i]
                    continue
                if on > om:  # (m, n) adds this block's transpose as (u, v) = (om, on)
                    continue
                key = on * n_dofs + om
                h = _slot(on, om, mask)
                while table[h] >= 0 and block_key[table[h]] != key:
                    h = (h + np.int64(1)) & mask
                b = table[h]
                if b < 0:
                    b = n_blocks
                    n_blocks += 1
                    table[h] = b
                    block_key[b] = key
                    for t in range(9):
                        block_val[b, t] = 0.0
                for j in range(3):
                    for i in range(3):
                        block_val[b, 3 * j + i] += H12[3 * n + j, 3 * m + i]
    for b in range(n_blocks):  # leave the table empty (a probe passes cleared slots)
        u = block_key[b] // n_dofs
        h = _slot(u, block_key[b] - u * n_dofs, mask)
        while table[h] != b:
            h = (h + np.int64(1)) & mask
        table[h] = -1
    summary[SUM_ACTIVE] = active
    summary[SUM_MIN_GAP] = min_gap
    summary[SUM_N_BLOCKS] = n_blocks
    summary[SUM_FORCE] = force
    return energy


@jit
def pair_gaps(q, n_edges, closed, pair_a, pair_b, radius, out):
    """The gaps d − 2a of the pairs (pair_a[k], pair_b[k]) into ``out`` (n_pairs,)."""
    x = np.empty(LOCAL_SIZE)
    offs = np.empty(4, dtype=np.int64)
    for k in range(pair_a.shape[0]):
        gather_pair(q, n_edges, closed, pair_a[k], pair_b[k], x, offs)
        out[k] = segment_distance(x) - 2.0 * radius
    return out


@jit
def pair_time_of_impact(x, dx, radius, safety, max_iter):
    """Conservative time of impact t ∈ (0, 1] of the pair x + t dx (x, dx: (12,)).

    Conservative advancement on the gap g(t) = d(t) − 2a: |g'| ≤ L, with L the largest
    speed of an edge's end relative to the mean motion of the pair's nodes (a convex
    combination moves no faster than its fastest end) summed over the two edges, so a step
    of (1 − safety)·g/L cannot reach contact. Stops when the gap has fallen to
    ``safety · g(0)`` (returns that t, before contact) or t reaches 1 (returns 1). Returns
    0 if the pair starts at or past contact; max_iter bounds the advancement steps (the t
    reached is returned, still before contact).
    """
    vm = np.zeros(3)
    for n in range(4):
        for k in range(3):
            vm[k] += 0.25 * dx[3 * n + k]
    speed = np.empty(4)
    for n in range(4):
        s2 = 0.0
        for k in range(3):
            v = dx[3 * n + k] - vm[k]
            s2 += v * v
        speed[n] = np.sqrt(s2)
    lip = max(speed[0], speed[1]) + max(speed[2], speed[3])
    g0 = segment_distance(x) - 2.0 * radius
    if not g0 > 0.0:
        return 0.0
    if lip == 0.0:
        return 1.0
    xt = np.empty(LOCAL_SIZE)
    t = 0.0
    g = g0
    target = safety * g0
    for _ in range(max_iter):
        t += (1.0 - safety) * g / lip
        if t >= 1.0:
            return 1.0
        for p in range(LOCAL_SIZE):
            xt[p] = x[p] + t * dx[p]
        g = segment_distance(xt) - 2.0 * radius
        if g <= target:
            return t
    return t


@jit
def max_step_fraction_pairs(q, dq, n_edges, closed, pair_a, pair_b, radius, safety, max_iter):
    """Smallest :func:`pair_time_of_impact` over the pairs for the step q + t dq (1 if none)."""
    x = np.empty(LOCAL_SIZE)
    dx = np.empty(LOCAL_SIZE)
    offs = np.empty(4, dtype=np.int64)
    tmin = 1.0
    for k in range(pair_a.shape[0]):
        gather_pair(q, n_edges, closed, pair_a[k], pair_b[k], x, offs)
        for n in range(4):
            for j in range(3):
                dx[3 * n + j] = dq[offs[n] + j]
        t = pair_time_of_impact(x, dx, radius, safety, max_iter)
        if t < tmin:
            tmin = t
    return tmin
