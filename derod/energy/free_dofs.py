"""The free unknowns of a rod under its constraints: an index set, not a slice.

:class:`FreeDofs` is built from the held unknowns and ties of a boundary
(:meth:`derod.model.boundary.Boundary.fixed_dofs`, :func:`free_dofs`); the solvers, the
spectrum and the continuation see the problem through it: ``take`` (gradients), ``step``
(updates), ``hessian`` (the reduced :class:`~derod.energy.linalg.Hessian`, band + coupling).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from derod.energy.banded import reduce_band
from derod.energy.linalg import Hessian, OrderingCache
from derod.energy.term import Coupling
from derod.errors import DerodError
from derod.kernels.coupling import restrict_blocks_to_range, restrict_to_range
from derod.kernels.layout import DOFS_PER_NODE, dofs_of, node_dof


def free_dofs(boundary, n_edges: int, closed: bool = False) -> FreeDofs:
    """The free unknowns of a rod of ``n_edges`` edges under ``boundary``."""
    fixed, ties = boundary.fixed_dofs(n_edges, closed)
    return FreeDofs(dofs_of(n_edges, closed), fixed, ties)


class FreeDofs:
    """The free unknowns of a rod: q_free = Tᵀ q, T the selection of the sorted ``index``
    (n_free,) of ``n_dofs`` unknowns, plus ``ties``: pairs (i, j) of free i and held-with-i j
    (q_j moves as q_i; T has a second 1 in column i at row j). Without ties and with a
    contiguous index it is the range ``lo:hi`` (the fast path)."""

    def __init__(self, n_dofs: int, fixed: np.ndarray, ties: tuple[tuple[int, int], ...] = ()):
        fixed = np.asarray(fixed, dtype=np.int64)
        mask = np.ones(n_dofs, dtype=bool)
        mask[fixed] = False
        for i, j in ties:
            if not mask[i]:
                raise DerodError(f"free unknowns: unknown {i} is tied but held")
            mask[j] = False
        self.n_dofs = int(n_dofs)
        self.index = np.flatnonzero(mask)
        self.ties = tuple((int(i), int(j)) for i, j in ties)
        idx = self.index
        self.range: tuple[int, int] | None = None
        if not self.ties and (idx.size == 0 or idx[-1] - idx[0] + 1 == idx.size):
            lo = int(idx[0]) if idx.size else 0
            self.range = (lo, lo + int(idx.size))
        self.sel = slice(*self.range) if self.range is not None else idx
        self._pos = None
        self._T = None
        self.ordering = OrderingCache()  # of this problem's large couplings (linalg)

    @property
    def size(self) -> int:
        return int(self.index.size)

    @property
    def lo(self) -> int:
        return self._range()[0]

    @property
    def hi(self) -> int:
        return self._range()[1]

    def _range(self) -> tuple[int, int]:
        if self.range is None:
            raise DerodError("free unknowns: not one range q[lo:hi] (interior or component "
                             "supports, or a sliding clamp); use the index set FreeDofs")
        return self.range

    def positions(self) -> np.ndarray:
        """pos (n_dofs,): position of each unknown among the free ones, −1 if held (a tied
        unknown gets the position of the one it follows)."""
        if self._pos is None:
            pos = np.full(self.n_dofs, -1, dtype=np.int64)
            pos[self.index] = np.arange(self.size)
            for i, j in self.ties:
                pos[j] = pos[i]
            self._pos = pos
        return self._pos

    def T(self) -> sp.csr_matrix:
        """The selection T (n_dofs, n_free) as a sparse matrix."""
        if self._T is None:
            pos = self.positions()
            rows = np.flatnonzero(pos >= 0)
            self._T = sp.csr_matrix((np.ones(rows.size), (rows, pos[rows])),
                                    shape=(self.n_dofs, self.size))
        return self._T

    def take(self, v: np.ndarray) -> np.ndarray:
        """Tᵀ v (n_free,): v on the free unknowns (a gradient: tied entries summed)."""
        if not self.ties:
            return v[self.sel]
        return self.T().T @ v

    def values(self, q: np.ndarray) -> np.ndarray:
        """The free unknowns' values (n_free,) (of a tie, the leading one)."""
        return q[self.sel]

    def expand(self, d: np.ndarray) -> np.ndarray:
        """T d (n_dofs,): a displacement of the free unknowns as one of all (0 on held)."""
        if not self.ties:
            out = np.zeros(self.n_dofs)
            out[self.sel] = d
            return out
        return self.T() @ d

    def step(self, q: np.ndarray, d: np.ndarray, alpha: float = 1.0) -> np.ndarray:
        """q + α T d (a new array)."""
        out = q.copy()
        if not self.ties:
            out[self.sel] += alpha * d
        else:
            out += alpha * (self.T() @ d)
        return out

    def free_nodes(self, n_nodes: int) -> np.ndarray:
        """(n_nodes,) float: 1 for a node whose three coordinates are all free, else 0."""
        pos = self.positions()
        o = node_dof(np.arange(n_nodes))
        return ((pos[o] >= 0) & (pos[o + 1] >= 0) & (pos[o + 2] >= 0)).astype(float)

    def hessian(self, hband: np.ndarray, coupling: Coupling | None = None) -> Hessian:
        """Tᵀ H T for H = band + coupling over all unknowns."""
        if self.ties:
            return self._tied_hessian(hband, coupling)
        if self.range is not None:
            band = reduce_band(hband, *self.range)
        else:
            band = _reduce_band_index(hband, self.index)
        return Hessian(band, self._restrict(coupling), self.groups(), self.ordering)

    def groups(self) -> np.ndarray:
        """(n_free,) the layout block (node and the angle after it) of each free unknown:
        the groups that a reordering of the Hessian keeps together."""
        return self.index // DOFS_PER_NODE

    def _restrict(self, coupling: Coupling | None) -> Coupling | None:
        if coupling is None:
            return None
        if self.range is not None and coupling.blocks is not None:
            out = _restrict_blocks(coupling, *self.range)
            if out is not None:
                return out if out.size else None
        if self.range is not None:  # positions are a shift
            r = np.empty_like(coupling.rows)
            c = np.empty_like(coupling.cols)
            keep = restrict_to_range(coupling.rows, coupling.cols, *self.range, r, c)
            if keep.all():
                return Coupling(r, c, coupling.vals)
        else:
            pos = self.positions()
            r, c = pos[coupling.rows], pos[coupling.cols]
            keep = (r >= 0) & (c >= 0)
        if not np.any(keep):
            return None
        return Coupling(r[keep], c[keep], coupling.vals[keep])

    def _tied_hessian(self, hband: np.ndarray, coupling: Coupling | None) -> Hessian:
        ku, n = hband.shape[0] - 1, hband.shape[1]
        offsets = np.arange(-ku, ku + 1)
        data = np.zeros((2 * ku + 1, n))
        for d in range(ku + 1):  # upper diagonal d: H[r, r + d] = hband[ku - d, r + d]
            data[ku + d, d:] = hband[ku - d, d:]  # dia storage: data[k, c] = A[c - off, c]
            data[ku - d, : n - d] = hband[ku - d, d:]
        A = sp.dia_matrix((data, offsets), shape=(n, n)).tocsr()
        T = self.T()
        R = (T.T @ A @ T).tocoo()
        kr = int(np.max(np.abs(R.col - R.row))) if R.nnz else 0
        kr = max(kr, ku)
        band = np.zeros((kr + 1, self.size))
        up = R.row <= R.col
        np.add.at(band, (kr + R.row[up] - R.col[up], R.col[up]), R.data[up])
        cp = coupling
        if cp is not None:
            pos = self.positions()
            r, c = pos[cp.rows], pos[cp.cols]
            keep = (r >= 0) & (c >= 0)
            cp = Coupling(r[keep], c[keep], cp.vals[keep]) if np.any(keep) else None
        return Hessian(band, cp, self.groups(), self.ordering)


def _restrict_blocks(coupling: Coupling, lo: int, hi: int) -> Coupling | None:
    """The blocks of ``coupling`` on the unknowns lo … hi−1, renumbered from 0 (a block
    wholly outside dropped); None if a block lies partly inside (then the triplets)."""
    u, v, vals = coupling.blocks
    ru, rv, rvals = np.empty_like(u), np.empty_like(v), np.empty_like(vals)
    m = restrict_blocks_to_range(u, v, vals, lo, hi, ru, rv, rvals)
    if m < 0:
        return None
    return Coupling.from_blocks(ru[:m], rv[:m], rvals[:m])


def _reduce_band_index(hband: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Upper band of the principal submatrix H[index, index] (index sorted): its entries
    stay within the band, since index[b] − index[a] ≥ b − a."""
    ku = hband.shape[0] - 1
    m = index.size
    out = np.zeros((ku + 1, m))
    for d in range(min(ku, m - 1) + 1):
        b = np.arange(d, m)
        D = index[b] - index[b - d]
        ok = D <= ku
        out[ku - d, b[ok]] = hband[ku - D[ok], index[b[ok]]]
    return out
