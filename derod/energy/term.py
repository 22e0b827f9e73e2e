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

import numpy as np

from derod.kernels.coupling import block_triplets, blocks_touched


class Coupling:
    """A sparse symmetric matrix S over the global unknowns, in one of two forms.

    *Triplets*: ``Coupling(rows, cols, vals)``, (m,) int64, int64, float64; S[r, c] = Σ vals
    over the entries at (r, c). S must be symmetric (both triangles listed).

    *3 × 3 blocks* (:meth:`from_blocks`, e.g. the node-pair blocks of self-contact): block b
    holds S[u_b + j, v_b + i] = vals[b, 3j + i] and, for u_b ≠ v_b (then |u_b − v_b| ≥ 3:
    the block and its transpose do not overlap), its transpose; the form
    the linear algebra consumes without expanding it (:mod:`derod.energy.linalg`). Its
    triplets ``rows``, ``cols``, ``vals`` are made when first asked for.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray):
        self._triplets: tuple[np.ndarray, np.ndarray, np.ndarray] | None = (rows, cols, vals)
        self.blocks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_blocks(cls, u: np.ndarray, v: np.ndarray, vals: np.ndarray) -> Coupling:
        """The blocks (u (nb,) int64, v (nb,) int64, vals (nb, 9)) of the class docstring:
        a block with u ≠ v stands for itself and its transpose, one with u = v (symmetric
        itself) for itself."""
        out = cls.__new__(cls)
        out._triplets = None
        out.blocks = (np.ascontiguousarray(u, dtype=np.int64),
                      np.ascontiguousarray(v, dtype=np.int64),
                      np.ascontiguousarray(vals, dtype=float).reshape(-1, 9))
        return out

    def _expand(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._triplets is None:
            u, v, bv = self.blocks
            m = 18 * u.size
            rows, cols = np.empty(m, np.int64), np.empty(m, np.int64)
            vals = np.empty(m)
            m = block_triplets(u, v, bv, rows, cols, vals)
            self._triplets = (rows[:m], cols[:m], vals[:m])
        return self._triplets

    @property
    def rows(self) -> np.ndarray:
        return self._expand()[0]

    @property
    def cols(self) -> np.ndarray:
        return self._expand()[1]

    @property
    def vals(self) -> np.ndarray:
        return self._expand()[2]

    @property
    def size(self) -> int:
        """Number of values stored (triplets, or 9 per block); 0: S = 0."""
        if self.blocks is not None:
            return self.blocks[2].size
        return self._triplets[2].size

    def touched(self, n: int) -> np.ndarray:
        """Mask (n,) of the unknowns that some stored entry lies on (a row or column)."""
        out = np.zeros(n, dtype=bool)
        if self.blocks is not None:
            blocks_touched(self.blocks[0], self.blocks[1], out)
        else:
            out[self.rows] = True  # (symmetric: the columns are the same set)
        return out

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
        parts = [p for p in parts if p is not None and p.size]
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
