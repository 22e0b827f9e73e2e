"""Discrete strains of a configuration: material curvatures, twists, curvature, torsion
(docs/physics.md §3)."""

from __future__ import annotations

import numpy as np

from .frames import (
    curvature_binormal,
    edge_tangent,
    material_frame,
    reference_twist,
    signed_angle,
    transport,
)
from .jit import jit
from .linalg3 import cross3, dot3, norm3


@jit
def vertex_strains(x, theta, u, a, ref_old, out_kappa, out_twist, out_kb):
    """Material curvatures and twists at the interior vertices.

    x (N+1, 3), theta (N,), u, a (N, 3) stored frames, ref_old (N-1,) stored reference twists.
    out_kappa (N-1, 4): (κb·m2^{i-1}, −κb·m1^{i-1}, κb·m2^i, −κb·m1^i) with the frames of
    edges i-1 and i at their vertex angles θ^{i-1} + ψ/2 and θ^i − ψ/2 (kernels/bend_twist.py;
    the two pairs agree up to round-off); out_twist (N-1,): ψ = θ^i − θ^{i-1} + m_ref; out_kb
    (N-1, 3): curvature binormals κb_i.
    """
    n_edges = x.shape[0] - 1
    t = np.empty((n_edges, 3))
    A = np.empty((n_edges, 3))
    A2 = np.empty((n_edges, 3))
    m1 = np.empty(3)
    m2 = np.empty(3)
    for j in range(n_edges):
        edge_tangent(x, j, t[j])
        transport(u[j], t[j], a[j], A[j])
        cross3(t[j], A[j], A2[j])
    pa = np.empty(3)
    for i in range(1, n_edges):
        e0 = x[i] - x[i - 1]
        e1 = x[i + 1] - x[i]
        kb = out_kb[i - 1]
        curvature_binormal(e0, e1, norm3(e0), norm3(e1), kb)
        m_ref = reference_twist(t[i - 1], t[i], A[i - 1], A[i], ref_old[i - 1], pa)
        psi = theta[i] - theta[i - 1] + m_ref
        out_twist[i - 1] = psi
        # each edge's frame turned half the twist towards the other (kernels/bend_twist.py)
        for col in range(2):
            j = i - 1 + col
            th = theta[j] + (0.5 * psi if col == 0 else -0.5 * psi)
            material_frame(np.cos(th), np.sin(th), A[j], A2[j], m1, m2)
            out_kappa[i - 1, 2 * col] = dot3(kb, m2)
            out_kappa[i - 1, 2 * col + 1] = -dot3(kb, m1)


@jit
def binormal_torsion(x, out):
    """Discrete torsion on interior edges j = 1..N-2: the signed angle about t^j from the
    curvature binormal at vertex j to that at vertex j+1, divided by |e^j|. out: (N-2,)."""
    n_edges = x.shape[0] - 1
    b0 = np.empty(3)
    b1 = np.empty(3)
    t = np.empty(3)
    for j in range(1, n_edges - 1):
        cross3(x[j] - x[j - 1], x[j + 1] - x[j], b0)
        cross3(x[j + 1] - x[j], x[j + 2] - x[j + 1], b1)
        ln0 = norm3(b0)
        ln1 = norm3(b1)
        for k in range(3):
            b0[k] /= ln0
            b1[k] /= ln1
            t[k] = x[j + 1, k] - x[j, k]
        le = norm3(t)
        for k in range(3):
            t[k] /= le
        out[j - 1] = signed_angle(b0, b1, t) / le
