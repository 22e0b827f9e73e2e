"""The interface of one energy term, and the coupling part of a Hessian.

The total potential of a rod is a sum of **terms** (:class:`Term`): the elastic energy
(:mod:`derod.energy.elastic`), the dead loads (:mod:`derod.energy.dead_loads`), the end
couples (:mod:`derod.energy.end_couples`), and whatever a contributor adds.
:class:`derod.energy.rod_energy.RodEnergy` builds the terms that apply to a rod and its
boundary from the registry :data:`derod.energy.registry.TERMS` and sums them.

How a term is written
---------------------
One module, one class and one factory; then one registration line.

1. Subclass :class:`Term` and set ``name`` (a short lowercase word: the term's name in
   messages and its scene table) and ``parts`` (the names it adds to ``energy_parts``;
   terms may share a name: every dead load adds to ``"load"``).
2. Implement :meth:`Term.add`: at the unknowns ``q`` (n_dofs,) of ``rod`` (the layout of
   :mod:`derod.kernels.layout`; use its helpers ``node_dof``, ``theta_dof``, ``node_slice``,
   never ``4 * i``), *add* the term's energy into ``parts[name]`` for each of its part names,
   and, as ``want`` asks (0 energy, 1 + gradient, 2 + Hessian), its gradient into ``grad``
   (n_dofs,) and the part of its Hessian within the band into ``hband`` (upper band storage,
   ``hband[ku + r - c, c] = H[r, c]`` for ``c - ku ≤ r ≤ c``, ku = ``hband.shape[0] - 1``:
   10 for an open rod, 19 for a closed one). Never overwrite: other terms have written there
   before. Per-stencil local energy/gradient/Hessian belong in a kernel
   (``kernels/<term>.py``) apart from its global assembly loop, as for stretching and
   bending.
3. A term that couples unknowns farther apart than the band (contact, a tether between
   two points, a joint) returns that part from :meth:`Term.coupling` as a
   :class:`Coupling` — COO triplets (rows, cols, vals) over the global unknowns whose sum
   is a *symmetric* matrix S: list both (r, c) and (c, r) off the diagonal; duplicates add.
   It may also put everything it has there (band entries included): the Hessian is
   ``band + S`` either way. It is called only when ``want == 2``, after :meth:`Term.add` at
   the same ``q``. The linear algebra (:mod:`derod.energy.linalg`) solves and counts the
   inertia (Morse index) of ``band + S`` exactly; it is cheap while S touches few unknowns
   (its cost grows with the square of their number).
4. Optionally :meth:`Term.fields`: arrays for output, per node (n_nodes, …) or per edge
   (n_edges, …), keyed by field name.
5. A factory ``build(rod, boundary) -> Term | None``: the term bound to this rod and
   boundary, or None when it does not apply (e.g. no load given). It may read the term's
   parameters from the boundary or from ``rod.meta`` (as the compensating load does), so
   copies of the rod carry them.
6. Register the factory: ``derod.energy.registry.register(build)`` (a library term: one
   line in :data:`derod.energy.registry.TERMS`).

Every new gradient and Hessian is checked against finite differences with a Taylor
remainder slope test (2 for the gradient, 3 for the Hessian), as ``tests/test_spring_term.py``
does for a spring between two distant nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Coupling:
    """A sparse symmetric matrix S as COO triplets over the global unknowns.

    ``rows``, ``cols`` (m,) int64 and ``vals`` (m,) float64; S[r, c] = Σ vals over the
    entries at (r, c). S must be symmetric (both triangles listed).
    """

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray

    @classmethod
    def empty(cls) -> Coupling:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))

    @classmethod
    def block(cls, dofs: np.ndarray, H: np.ndarray) -> Coupling:
        """The dense symmetric block H (k, k) on the unknowns ``dofs`` (k,)."""
        dofs = np.asarray(dofs, dtype=np.int64)
        r, c = np.meshgrid(dofs, dofs, indexing="ij")
        return cls(r.ravel(), c.ravel(), np.asarray(H, dtype=float).ravel())

    @staticmethod
    def join(parts: list[Coupling]) -> Coupling | None:
        """All the entries of ``parts`` (None if there are none)."""
        parts = [p for p in parts if p is not None and p.vals.size]
        if not parts:
            return None
        if len(parts) == 1:
            return parts[0]
        return Coupling(np.concatenate([p.rows for p in parts]),
                        np.concatenate([p.cols for p in parts]),
                        np.concatenate([p.vals for p in parts]))

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """S x for x (n,)."""
        out = np.zeros_like(x)
        np.add.at(out, self.rows, self.vals * x[self.cols])
        return out


class Term:
    """One additive part of the potential energy of a rod (see the module docstring)."""

    name: str = ""
    parts: tuple[str, ...] = ()

    def add(self, rod, q: np.ndarray, want: int, grad: np.ndarray, hband: np.ndarray,
            parts: dict[str, float]) -> None:
        """Add the energy into ``parts``, the gradient into ``grad`` (want ≥ 1) and the
        banded Hessian into ``hband`` (want ≥ 2)."""
        raise NotImplementedError

    def coupling(self, rod, q: np.ndarray) -> Coupling | None:
        """The Hessian entries outside the band (want == 2), or None."""
        return None

    def fields(self, rod, q: np.ndarray) -> dict[str, np.ndarray]:
        """Output arrays of this term at ``q``, per node or per edge."""
        return {}
