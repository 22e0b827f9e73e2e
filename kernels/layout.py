"""Degree-of-freedom layout, documented once.

Unknowns are interleaved: ``q = (x_0, θ^0, x_1, θ^1, …, θ^{N-1}, x_N)`` for a rod with
``N = n_edges`` edges and ``N + 1`` nodes. Node ``i`` occupies ``q[4i:4i+3]``; the twist angle
of edge ``j`` is ``q[4j+3]``. ``n_dofs = 4N + 3``. A bend–twist stencil at interior vertex
``i`` touches the contiguous block ``q[4i-4 : 4i+7]`` (11 unknowns), a stretching stencil on
edge ``j`` the nodes ``q[4j:4j+3]`` and ``q[4j+4:4j+7]``; the Hessian is banded with
half-bandwidth :data:`HALF_BANDWIDTH` = 10.
"""

from __future__ import annotations

HALF_BANDWIDTH = 10
STENCIL_SIZE = 11


def n_dofs(n_edges: int) -> int:
    """Number of unknowns of a rod with ``n_edges`` edges."""
    return 4 * n_edges + 3


def node_dof(i: int) -> int:
    """Index of the x-coordinate of node ``i`` (y, z follow)."""
    return 4 * i


def theta_dof(j: int) -> int:
    """Index of the twist angle of edge ``j``."""
    return 4 * j + 3


def stencil_start(i: int) -> int:
    """First unknown of the bend–twist stencil at interior vertex ``i`` (1 ≤ i ≤ N-1)."""
    return 4 * i - 4
