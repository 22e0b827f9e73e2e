"""Constraints as objects: sets of held unknowns.

A :class:`Fixed` holds some unknowns of ``q`` (the layout of :mod:`derod.kernels.layout`):
components of a node (any node, interior ones included), or the angle of an edge, at their
current values or at prescribed ones (``at``: a prescribed motion). The supports at the ends
(:class:`derod.model.boundary.End`) are made of the same sets
(:meth:`derod.model.boundary.Boundary.fixed_dofs`); what remains free is an index set
(:class:`derod.energy.free_dofs.FreeDofs`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.errors import DerodError
from derod.kernels.layout import closed_node_dof, closed_theta_dof, node_dof, theta_dof

AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Fixed:
    """Held unknowns: ``components`` (0 x, 1 y, 2 z) of node ``node``, or the angle of edge
    ``edge`` (exactly one of the two). Negative indices count from the end (−1: the last).
    ``at``: prescribed values (one per component, or the angle in rad), None: held where
    they are. Bad input raises a DerodError naming the field."""

    node: int | None = None
    components: tuple[int, ...] = (0, 1, 2)
    edge: int | None = None
    at: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if (self.node is None) == (self.edge is None):
            raise DerodError(f"fixed: give exactly one of node and edge, got node={self.node!r}"
                             f", edge={self.edge!r}")
        comps = tuple(AXES.get(c, c) if isinstance(c, str) else c for c in self.components)
        if not comps or len(set(comps)) != len(comps) or \
                not all(isinstance(c, int | np.integer) and 0 <= c <= 2 for c in comps):
            raise DerodError(f"fixed.components must be distinct of 0, 1, 2 (x, y, z), got "
                             f"{self.components!r}")
        object.__setattr__(self, "components", tuple(int(c) for c in comps))
        if self.at is not None:
            at = np.atleast_1d(np.asarray(self.at, dtype=float))
            want = 1 if self.edge is not None else len(self.components)
            if at.shape != (want,) or not np.isfinite(at).all():
                raise DerodError(f"fixed.at must be {want} finite number(s), got {self.at!r}")
            object.__setattr__(self, "at", tuple(float(v) for v in at))

    def _index(self, i: int, count: int, what: str) -> int:
        k = i + count if i < 0 else i
        if not 0 <= k < count:
            raise DerodError(f"fixed.{what}: {i!r} is out of range for {count} {what}s")
        return k

    def dofs(self, n_edges: int, closed: bool = False) -> np.ndarray:
        """The held unknowns (sorted int64)."""
        if self.edge is not None:
            j = self._index(self.edge, n_edges, "edge")
            return np.array([closed_theta_dof(j, n_edges) if closed else theta_dof(j)])
        i = self._index(self.node, n_edges + (0 if closed else 1), "node")
        o = closed_node_dof(i, n_edges) if closed else node_dof(i)
        return np.array(sorted(o + c for c in self.components), dtype=np.int64)

    def apply(self, rod) -> None:
        """Move the held unknowns of ``rod`` (in place) to ``at`` (nothing if None)."""
        if self.at is None:
            return
        if self.edge is not None:
            rod.theta[self._index(self.edge, rod.n_edges, "edge")] = self.at[0]
            return
        i = self._index(self.node, rod.n_nodes, "node")
        rod.nodes[i, list(self.components)] = self.at
