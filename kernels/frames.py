"""Reference and material frames, and the discrete geometry they are built on.

The one home of: parallel transport, the edge tangent, the signed angle, the curvature
binormal :func:`curvature_binormal`, the material frame :func:`material_frame` and the
reference twist with its 2π unwrap :func:`reference_twist`.

Parallel transport from unit tangent ``u`` to unit tangent ``t`` (docs/physics.md §3):
``P(v) = c v + b × v + (b·v) b / (1 + c)``, ``b = u × t``, ``c = u · t``.

Each edge keeps a reference director ``a`` normal to a stored tangent ``u`` (the state at the
last refresh). At the current tangent ``t = e/|e|`` its reference director is transported *in
time*, ``A(t) = P_{u→t}(a)``, and ``A2 = t × A``. For ``a ⟂ u`` this is the rational function
``A(t) = (u·t) a − (a·t) u + (t·w)(u × t)/(1 + u·t)`` with ``w = a × u``, which we differentiate
exactly (for any ``t``, not only at ``t = u``).
"""

from __future__ import annotations

import numpy as np

from .jit import jit
from .linalg3 import cross3, dot3, norm3


@jit
def transport(u, t, v, out):
    """out = P_{u→t}(v) for unit vectors u, t (shape (3,))."""
    b0 = u[1] * t[2] - u[2] * t[1]
    b1 = u[2] * t[0] - u[0] * t[2]
    b2 = u[0] * t[1] - u[1] * t[0]
    c = dot3(u, t)
    bv = b0 * v[0] + b1 * v[1] + b2 * v[2]
    f = bv / (1.0 + c)
    out[0] = c * v[0] + (b1 * v[2] - b2 * v[1]) + f * b0
    out[1] = c * v[1] + (b2 * v[0] - b0 * v[2]) + f * b1
    out[2] = c * v[2] + (b0 * v[1] - b1 * v[0]) + f * b2


@jit
def transport_rows(u, t, v, out):
    """out[j] = P_{u[j]→t[j]}(v[j]) for each row j of the (m, 3) arrays."""
    for j in range(u.shape[0]):
        transport(u[j], t[j], v[j], out[j])


@jit(inline="always")
def edge_tangent(x, j, out):
    """out = unit tangent of edge j of the nodes x (N+1, 3); returns the edge length."""
    for k in range(3):
        out[k] = x[j + 1, k] - x[j, k]
    ln = norm3(out)
    for k in range(3):
        out[k] /= ln
    return ln


@jit
def signed_angle(a, b, axis):
    """Angle (rad, in (-π, π]) rotating unit vector a onto b about the unit axis."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return np.arctan2(cx * axis[0] + cy * axis[1] + cz * axis[2], dot3(a, b))


@jit(inline="always")
def curvature_binormal(e0, e1, n0, n1, out):
    """out = κb = 2 e0 × e1 / D of consecutive edges e0, e1 (3,) with |e0| = n0, |e1| = n1;
    returns D = |e0||e1| + e0·e1 (docs/physics.md §3)."""
    cross3(e0, e1, out)
    den = n0 * n1 + dot3(e0, e1)
    for k in range(3):
        out[k] = 2.0 * out[k] / den
    return den


@jit(inline="always")
def material_frame(c, s, A, A2, out_m1, out_m2):
    """Material directors m1 = c A + s A2, m2 = −s A + c A2 with c = cos θ, s = sin θ.

    Linear in (A, A2), so it also maps derivatives of the reference frame (gradients, rows of
    Jacobians) to those of the material frame.
    """
    for k in range(3):
        out_m1[k] = c * A[k] + s * A2[k]
        out_m2[k] = -s * A[k] + c * A2[k]


@jit(inline="always")
def unwrap_angle(m, near):
    """m + 2πk with the integer k that brings it nearest to ``near`` (rad)."""
    return m + 2.0 * np.pi * np.round((near - m) / (2.0 * np.pi))


@jit
def reference_twist(t0, t1, A0, A1, ref_old, tmp):
    """Reference twist at a vertex: the signed angle about t1 from P_{t0→t1}(A0) to A1,
    unwrapped to the 2π nearest ``ref_old``. tmp: (3,) scratch."""
    transport(t0, t1, A0, tmp)
    return unwrap_angle(signed_angle(tmp, A1, t1), ref_old)


@jit
def space_parallel_frames(x, a_first, out_t, out_a):
    """Reference directors transported in space along the rod (zero reference twist).

    x: nodes (N+1, 3); a_first: director of edge 0, made normal to its tangent;
    out_t, out_a: (N, 3) unit tangents and directors.
    """
    n_edges = x.shape[0] - 1
    tmp = np.empty(3)
    for j in range(n_edges):
        edge_tangent(x, j, out_t[j])
    d = dot3(a_first, out_t[0])
    for k in range(3):
        out_a[0, k] = a_first[k] - d * out_t[0, k]
    ln = norm3(out_a[0])
    for k in range(3):
        out_a[0, k] /= ln
    for j in range(1, n_edges):
        transport(out_t[j - 1], out_t[j], out_a[j - 1], tmp)
        d = dot3(tmp, out_t[j])
        for k in range(3):
            tmp[k] -= d * out_t[j, k]
        ln = norm3(tmp)
        for k in range(3):
            out_a[j, k] = tmp[k] / ln


@jit
def reference_twists(t, a, ref_twist_old, out):
    """Reference twist at each interior vertex, unwrapped to the nearest 2π of the old value.

    The reference twist of vertex i is the signed angle about t[i] from the space-parallel
    transport of a[i-1] to a[i]. t, a: (N, 3); ref_twist_old, out: (N-1,).
    """
    pa = np.empty(3)
    for i in range(1, t.shape[0]):
        out[i - 1] = reference_twist(t[i - 1], t[i], a[i - 1], a[i], ref_twist_old[i - 1], pa)


@jit
def refresh_frames(x, u, a, out_u, out_a):
    """Time-parallel transport of each edge's director from tangent u to the current tangent.

    x: nodes (N+1, 3); u, a: stored tangents/directors (N, 3); results in out_u, out_a
    (may alias u, a).
    """
    t = np.empty(3)
    tmp = np.empty(3)
    for j in range(x.shape[0] - 1):
        edge_tangent(x, j, t)
        transport(u[j], t, a[j], tmp)
        d = dot3(tmp, t)
        for k in range(3):
            tmp[k] -= d * t[k]
        ln = norm3(tmp)
        for k in range(3):
            out_a[j, k] = tmp[k] / ln
            out_u[j, k] = t[k]


@jit
def material_directors(x, theta, u, a, out_d1, out_d2):
    """Material frame (d1, d2) on each edge (N, 3), see :func:`material_frame`; x (N+1, 3),
    theta (N,) rad, u, a (N, 3) stored reference tangents/directors."""
    t = np.empty(3)
    A = np.empty(3)
    A2 = np.empty(3)
    for j in range(x.shape[0] - 1):
        edge_tangent(x, j, t)
        transport(u[j], t, a[j], A)
        cross3(t, A, A2)
        material_frame(np.cos(theta[j]), np.sin(theta[j]), A, A2, out_d1[j], out_d2[j])
