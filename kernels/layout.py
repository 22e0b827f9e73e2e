"""Degree-of-freedom layout: the one owner of where each unknown lives in ``q``.

Unknowns are interleaved: ``q = (x_0, θ^0, x_1, θ^1, …, θ^{N-1}, x_N)`` for a rod with
``N = n_edges`` edges and ``N + 1`` nodes. Node ``i`` occupies ``q[4i:4i+3]``; the twist angle
of edge ``j`` is ``q[4j+3]``. ``n_dofs = 4N + 3``. A bend–twist stencil at interior vertex
``i`` touches the contiguous block ``q[4i-4 : 4i+7]`` (:data:`STENCIL_SIZE` = 11 unknowns), a
stretching stencil on edge ``j`` the nodes ``q[4j:4j+3]`` and ``q[4j+4:4j+7]``; the Hessian is
banded with half-bandwidth :data:`HALF_BANDWIDTH` = 10.

The index helpers are Numba functions inlined into the kernels (free there) and callable from
plain Python; :func:`pack_q`, :func:`unpack_q` and :func:`node_slice` are NumPy helpers for
the Python side.
"""

from __future__ import annotations

import numpy as np

from .jit import jit

DOFS_PER_NODE = 4
"""Stride of the layout: 3 coordinates of a node, then the angle of the edge that follows."""
HALF_BANDWIDTH = 10
"""Largest |r − c| of a nonzero Hessian entry H[r, c] (the stencil size − 1)."""
STENCIL_SIZE = 11
"""Unknowns of one bend–twist stencil: x_{i-1}, θ^{i-1}, x_i, θ^i, x_{i+1}."""

# entries of the energy-parts array (3,) filled by the assembly
PART_BEND = 0
PART_TWIST = 1
PART_STRETCH = 2


@jit(inline="always")
def n_dofs(n_edges: int) -> int:
    """Number of unknowns of a rod with ``n_edges`` edges."""
    return DOFS_PER_NODE * n_edges + 3


@jit(inline="always")
def node_dof(i: int) -> int:
    """Index of the x-coordinate of node ``i`` (y, z follow)."""
    return DOFS_PER_NODE * i


@jit(inline="always")
def theta_dof(j: int) -> int:
    """Index of the twist angle θ^j of edge ``j``."""
    return DOFS_PER_NODE * j + 3


@jit(inline="always")
def stencil_start(i: int) -> int:
    """First unknown (that of x_{i-1}) of the bend–twist stencil at interior vertex ``i``
    (1 ≤ i ≤ N-1); the stencil is ``q[stencil_start(i) : stencil_start(i) + STENCIL_SIZE]``."""
    return node_dof(i - 1)


def node_slice(i: int) -> slice:
    """``q[node_slice(i)]`` is node ``i`` (3,)."""
    o = DOFS_PER_NODE * i
    return slice(o, o + 3)


def n_edges_of(q: np.ndarray) -> int:
    """Number of edges N of an unknown vector of length 4N + 3."""
    n = q.shape[0] - 3
    if n < 0 or n % DOFS_PER_NODE:
        raise ValueError(f"q must have length 4N + 3, got {q.shape[0]}")
    return n // DOFS_PER_NODE


def pack_q(nodes: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The unknowns q (4N+3,) of nodes (N+1, 3) and edge angles theta (N,) (a new array)."""
    nodes = np.asarray(nodes, dtype=float)
    theta = np.asarray(theta, dtype=float)
    n = theta.shape[0]
    if nodes.shape != (n + 1, 3):
        raise ValueError(f"nodes must have shape ({n + 1}, 3) for {n} angles, got {nodes.shape}")
    q = np.empty(n_dofs(n))
    nodes_q, theta_q = unpack_q(q)
    nodes_q[:] = nodes
    theta_q[:] = theta
    return q


def unpack_q(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Views (nodes (N+1, 3), theta (N,)) into q (4N+3,): writing to them writes q.

    ``q`` must be one-dimensional (any stride); the views share its memory and writability.
    """
    if q.ndim != 1:
        raise ValueError(f"q must be one-dimensional, got shape {q.shape}")
    n = n_edges_of(q)
    s = q.strides[0]
    nodes = np.lib.stride_tricks.as_strided(
        q, shape=(n + 1, 3), strides=(DOFS_PER_NODE * s, s), writeable=q.flags.writeable
    )
    return nodes, q[3::DOFS_PER_NODE]
