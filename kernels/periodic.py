"""Energy, gradient and banded Hessian of a closed rod: periodic stencils, O(N) assembly.

A closed rod (docs/physics.md §9) has N nodes and N edges, edge j from x_j to x_{(j+1) mod N},
and N vertices: vertex i sits at node i between edges i−1 (mod N) and i. Every vertex carries a
bend–twist stencil (the same local kernels as an open rod, :mod:`.bend_twist`), every edge a
stretching stencil. The stencil of vertex 0 reads θ^0 + Φ for the angle of edge "N": the
material frame closes up to a rotation Φ (``closure``, rad) about t^0, which imposes the link
(docs/physics.md §9).

Unknowns follow the folded layout of :mod:`.layout` (:func:`~.layout.closed_node_dof`), so the
stencils are gathered into local copies and scattered into an ordinary upper band of
half-bandwidth :data:`~.layout.CLOSED_HALF_BANDWIDTH`; the storage is LAPACK's symmetric upper
form ``hband[ku + r − c, c] = H[r, c]`` (r ≤ c), as for open rods. Per-vertex arrays have N
rows, row i for vertex i.
"""

from __future__ import annotations

import numpy as np

from .bend_twist import (
    N_PAR,
    bend_twist_energy_local,
    bend_twist_grad_hess_local,
    new_scratch,
    stencil_params,
)
from .jit import jit
from .layout import (
    PART_BEND,
    PART_STRETCH,
    PART_TWIST,
    STENCIL_SIZE,
    closed_node_dof,
    closed_theta_dof,
)
from .stretch import stretch_energy_local, stretch_grad_hess_local


@jit(inline="always")
def _add_upper(hband, ku, r, c, h):
    """Add h to H[r, c] if it lies in the stored upper triangle (r ≤ c)."""
    if r <= c:
        hband[ku + r - c, c] += h


@jit(inline="always")
def stencil_dofs(i, n_edges, out):
    """Global indices (11,) of the unknowns of vertex i's stencil: x_{i-1}, θ^{i-1}, x_i, θ^i,
    x_{i+1} (indices mod N) in the folded layout."""
    a = closed_node_dof(i - 1, n_edges)
    b = closed_node_dof(i, n_edges)
    c = closed_node_dof(i + 1, n_edges)
    for k in range(3):
        out[k] = a + k
        out[4 + k] = b + k
        out[8 + k] = c + k
    out[3] = closed_theta_dof(i - 1, n_edges)
    out[7] = closed_theta_dof(i, n_edges)


@jit(inline="always")
def _vertex_scratch():
    """Work arrays of one periodic bend–twist stencil (allocated once per call, outside the
    loops): parameters, local gradient/Hessian/unknowns, DOF indices, two edges' frames."""
    return (np.empty(N_PAR), np.empty(STENCIL_SIZE), np.empty((STENCIL_SIZE, STENCIL_SIZE)),
            np.empty(STENCIL_SIZE), np.empty(STENCIL_SIZE, dtype=np.int64), np.empty((2, 3)),
            np.empty((2, 3)))


@jit
def assemble_closed(q, u, a, ref_old, rest_len, B, B2, C, EA, kbar, mbar, closure, want, grad,
                    hband, ref_out, parts):
    """Energy (returned), gradient and banded Hessian of a closed rod.

    q: unknowns (4N,) (folded layout); u, a: stored reference tangents/directors (N, 3);
    ref_old: stored reference twists (N,), row i for vertex i; rest_len, B (B1), B2, C, EA:
    per edge (N,); kbar (N, 4), mbar (N,): rest material curvatures and twists per vertex;
    closure: Φ (rad). want: 0 energy only, 1 + gradient, 2 + Hessian. grad (4N,) and hband
    (ku + 1, 4N) are overwritten (untouched when not wanted); ref_out (N,) receives the
    reference twists; parts (3,) the energy parts (:mod:`.layout`).
    """
    n_edges = rest_len.shape[0]
    n = q.shape[0]
    ku = hband.shape[0] - 1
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
    # stretching of edge j: nodes j and j+1 (mod N)
    e = np.empty(3)
    ge = np.empty(3)
    He = np.empty((3, 3))
    es = 0.0
    for j in range(n_edges):
        o0 = closed_node_dof(j, n_edges)
        o1 = closed_node_dof(j + 1, n_edges)
        for k in range(3):
            e[k] = q[o1 + k] - q[o0 + k]
        if want == 0:
            es += stretch_energy_local(e, rest_len[j], EA[j])
            continue
        es += stretch_grad_hess_local(e, rest_len[j], EA[j], ge, He, want >= 2)
        for k in range(3):
            grad[o0 + k] -= ge[k]
            grad[o1 + k] += ge[k]
        if want >= 2:
            for r in range(3):
                for c in range(3):
                    h = He[r, c]
                    _add_upper(hband, ku, o0 + r, o0 + c, h)
                    _add_upper(hband, ku, o1 + r, o1 + c, h)
                    _add_upper(hband, ku, o0 + r, o1 + c, -h)
                    _add_upper(hband, ku, o1 + r, o0 + c, -h)
    parts[PART_STRETCH] = es
    # bending and twisting at every vertex
    par, g11, H11, q11, idx, u2, a2 = _vertex_scratch()
    V, M, Z8, Z88 = new_scratch()
    for i in range(n_edges):
        im = (i - 1) % n_edges
        stencil_dofs(i, n_edges, idx)
        for k in range(STENCIL_SIZE):
            q11[k] = q[idx[k]]
        if i == 0:
            q11[7] += closure  # θ^N = θ^0 + Φ: the frame's closure
        for k in range(3):
            u2[0, k] = u[im, k]
            u2[1, k] = u[i, k]
            a2[0, k] = a[im, k]
            a2[1, k] = a[i, k]
        stencil_params(par, B[im], B2[im], B[i], B2[i], 0.5 * (C[im] + C[i]),
                       0.5 * (rest_len[im] + rest_len[i]), kbar[i], mbar[i], ref_old[i])
        if want == 0:
            ref_out[i] = bend_twist_energy_local(q11, u2, a2, par, V, parts)
            continue
        ref_out[i] = bend_twist_grad_hess_local(q11, u2, a2, par, want >= 2, g11, H11, V, M, Z8,
                                                Z88, parts)
        for k in range(STENCIL_SIZE):
            grad[idx[k]] += g11[k]
        if want >= 2:
            for r in range(STENCIL_SIZE):
                for c in range(STENCIL_SIZE):
                    _add_upper(hband, ku, idx[r], idx[c], H11[r, c])
    return parts[PART_BEND] + parts[PART_TWIST] + parts[PART_STRETCH]


@jit
def closure_gradient_column(q, u, a, ref_old, rest_len, B, B2, C, kbar, mbar, closure, out):
    """out (4N,) = ∂g/∂Φ: the derivative of the gradient in the closure angle Φ.

    Φ enters only the stencil of vertex 0, as a shift of its local θ^N, so ∂g/∂Φ is that
    stencil's Hessian column of θ^N (local index 7), scattered (exact; for continuation).
    """
    n_edges = rest_len.shape[0]
    for k in range(out.shape[0]):
        out[k] = 0.0
    par, g11, H11, q11, idx, u2, a2 = _vertex_scratch()
    parts = np.zeros(3)
    V, M, Z8, Z88 = new_scratch()
    im = n_edges - 1
    stencil_dofs(0, n_edges, idx)
    for k in range(STENCIL_SIZE):
        q11[k] = q[idx[k]]
    q11[7] += closure
    for k in range(3):
        u2[0, k] = u[im, k]
        u2[1, k] = u[0, k]
        a2[0, k] = a[im, k]
        a2[1, k] = a[0, k]
    stencil_params(par, B[im], B2[im], B[0], B2[0], 0.5 * (C[im] + C[0]),
                   0.5 * (rest_len[im] + rest_len[0]), kbar[0], mbar[0], ref_old[0])
    bend_twist_grad_hess_local(q11, u2, a2, par, True, g11, H11, V, M, Z8, Z88, parts)
    for k in range(STENCIL_SIZE):
        out[idx[k]] += H11[k, 7]
