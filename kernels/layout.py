"""Degree-of-freedom layout: the one owner of where each unknown lives in ``q``.

Unknowns are interleaved: ``q = (x_0, θ^0, x_1, θ^1, …, θ^{N-1}, x_N)`` for a rod with
``N = n_edges`` edges and ``N + 1`` nodes. Node ``i`` occupies ``q[4i:4i+3]``; the twist angle
of edge ``j`` is ``q[4j+3]``. ``n_dofs = 4N + 3``. A bend–twist stencil at interior vertex
``i`` touches the contiguous block ``q[4i-4 : 4i+7]`` (:data:`STENCIL_SIZE` = 11 unknowns), a
stretching stencil on edge ``j`` the nodes ``q[4j:4j+3]`` and ``q[4j+4:4j+7]``; the Hessian is
banded with half-bandwidth :data:`HALF_BANDWIDTH` = 10.

**Closed rods** (``rod.closed``, docs/physics.md §9) have N nodes and N edges (edge j joins
x_j and x_{(j+1) mod N}; no duplicated node) and ``n_dofs = 4N``. The unknowns come in blocks
(x_i, θ^i) of :data:`DOFS_PER_NODE`, in the *folded* order 0, N−1, 1, N−2, 2, …
(:func:`closed_block`), so that ring neighbours, including the pair (N−1, 0), are at most two
blocks apart: the cyclic Hessian becomes an ordinary band of half-bandwidth
:data:`CLOSED_HALF_BANDWIDTH` = 19, factorized in O(N) by the same banded solvers.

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
CLOSED_HALF_BANDWIDTH = 19
"""Largest |r − c| of a nonzero Hessian entry of a closed rod in the folded layout: a stencil
spans blocks up to 4 apart (x_{i-1}/θ^{i-1} to x_{i+1}), 4·4 + 3 unknowns."""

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


@jit(inline="always")
def closed_block(i: int, n_edges: int) -> int:
    """Block position of node i and angle θ^i of a closed rod (i taken mod N): the folded
    order 0, N−1, 1, N−2, … (block 2i for 2i < N, else 2(N − i) − 1)."""
    i = i % n_edges
    if 2 * i < n_edges:
        return 2 * i
    return 2 * (n_edges - i) - 1


@jit(inline="always")
def closed_node_dof(i: int, n_edges: int) -> int:
    """Index of the x-coordinate of node i (mod N) of a closed rod."""
    return DOFS_PER_NODE * closed_block(i, n_edges)


@jit(inline="always")
def closed_theta_dof(j: int, n_edges: int) -> int:
    """Index of the twist angle θ^j (j mod N) of a closed rod."""
    return DOFS_PER_NODE * closed_block(j, n_edges) + 3


def closed_order(n_edges: int) -> np.ndarray:
    """order (N,): block p of a closed rod's q holds node (and angle) order[p]."""
    i = np.arange(n_edges, dtype=np.int64)
    order = np.empty(n_edges, dtype=np.int64)
    order[np.where(2 * i < n_edges, 2 * i, 2 * (n_edges - i) - 1)] = i
    return order


def dofs_of(n_edges: int, closed: bool = False) -> int:
    """Number of unknowns: 4N + 3 for an open rod, 4N for a closed one."""
    return DOFS_PER_NODE * n_edges + (0 if closed else 3)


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


def pack_q(nodes: np.ndarray, theta: np.ndarray, closed: bool = False) -> np.ndarray:
    """The unknowns q (4N+3,) of nodes (N+1, 3) and edge angles theta (N,) (a new array).

    ``closed``: nodes (N, 3), q (4N,) in the folded block order of :func:`closed_block`.
    """
    nodes = np.asarray(nodes, dtype=float)
    theta = np.asarray(theta, dtype=float)
    n = theta.shape[0]
    if closed:
        if nodes.shape != (n, 3):
            raise ValueError(f"nodes of a closed rod must have shape ({n}, 3) for {n} angles, "
                             f"got {nodes.shape}")
        order = closed_order(n)
        q = np.empty(DOFS_PER_NODE * n)
        q4 = q.reshape(n, DOFS_PER_NODE)
        q4[:, :3] = nodes[order]
        q4[:, 3] = theta[order]
        return q
    if nodes.shape != (n + 1, 3):
        raise ValueError(f"nodes must have shape ({n + 1}, 3) for {n} angles, got {nodes.shape}")
    q = np.empty(n_dofs(n))
    nodes_q, theta_q = unpack_q(q)
    nodes_q[:] = nodes
    theta_q[:] = theta
    return q


def unpack_q(q: np.ndarray, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Views (nodes (N+1, 3), theta (N,)) into q (4N+3,): writing to them writes q.

    ``q`` must be one-dimensional (any stride); the views share its memory and writability.
    ``closed``: q (4N,) of a closed rod; returns read-only *copies* (nodes (N, 3), theta (N,))
    in node order (the folded layout is not a strided view).
    """
    if q.ndim != 1:
        raise ValueError(f"q must be one-dimensional, got shape {q.shape}")
    if closed:
        if q.shape[0] % DOFS_PER_NODE or q.shape[0] < 3 * DOFS_PER_NODE:
            raise ValueError(f"q of a closed rod must have length 4N, got {q.shape[0]}")
        n = q.shape[0] // DOFS_PER_NODE
        q4 = np.asarray(q).reshape(n, DOFS_PER_NODE)
        nodes = np.empty((n, 3))
        theta = np.empty(n)
        order = closed_order(n)
        nodes[order] = q4[:, :3]
        theta[order] = q4[:, 3]
        nodes.setflags(write=False)
        theta.setflags(write=False)
        return nodes, theta
    n = n_edges_of(q)
    s = q.strides[0]
    nodes = np.lib.stride_tricks.as_strided(
        q, shape=(n + 1, 3), strides=(DOFS_PER_NODE * s, s), writeable=q.flags.writeable
    )
    return nodes, q[3::DOFS_PER_NODE]
