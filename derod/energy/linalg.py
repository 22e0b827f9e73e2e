"""Linear algebra of a rod's Hessian on its free unknowns: a band plus a sparse coupling.

:class:`Hessian` is H = A + S with A symmetric banded (upper band storage) and S a sparse
symmetric :class:`~derod.energy.term.Coupling` from terms that couple distant unknowns
(or None). Solves and the inertia (the Morse index) go through it.

*No coupling*: exactly the banded path (LAPACK banded Cholesky / LU, the banded LDLᵀ inertia
of :mod:`derod.kernels.ldlt`): O(N).

*With coupling*: S touches a set K of k unknowns; its k × k block is S_KK = V diag(c) Vᵀ of
rank r (c ≠ 0), so H = A + U C Uᵀ with U = P_K V diag(√|c|) (n × r) and C = diag(sign c) = C⁻¹
(the scaling keeps T below well scaled when the c span many orders). Solves by the
Woodbury identity on one banded factorization of A:

    H⁻¹ b = y − Y (C⁻¹ + Uᵀ Y)⁻¹ Uᵀ y,   y = A⁻¹ b,  Y = A⁻¹ U.

Inertia, exactly, from the bordered matrix M = [[A, U], [Uᵀ, −C⁻¹]] whose two Schur
complements are H (of −C⁻¹) and T = −C⁻¹ − Uᵀ A⁻¹ U (of A): by Haynsworth's additivity,
In(M) = In(−C⁻¹) + In(H) = In(A) + In(T), so

    neg(H) = neg(A) + neg(T) − #{c > 0},   zero(H) = zero(T)   (A nonsingular).

Cost O(N (ku² + r ku) + r³): one banded LDLᵀ count and one banded LU with r right-hand
sides, the band path's order for a few coupled unknowns (``benchmarks/bench_coupling.py``
measures it against the dense inertia). SciPy has no sparse symmetric-indefinite
factorization that reports inertia (``splu``'s pivots do not give it), so the additivity is
the exact route. When A − σI itself is exactly singular (a zero pivot), the count falls back
to the dense eigenvalues (small problems) or a shift by a few ulps of the band.

*A large coupling* (more than MAX_COUPLED unknowns, e.g. a plectoneme's strands in contact
along their length): H is reordered by reverse Cuthill–McKee on the graph of the unknowns'
``groups`` (the layout's node blocks, kept together) into a band of half-width
ku′ ≤ REORDERED_MAX_KU, P H Pᵀ, assembled in a kernel (:mod:`derod.kernels.coupling`); an
:class:`OrderingCache` keeps the ordering across a problem's Hessians. P H Pᵀ is factored
once by a banded LDLᵀ without pivoting: congruent to H, so by Sylvester's law of inertia the
signs of its pivots are H's inertia, exactly, and all positive is the Cholesky test. Its
solves are accepted when their normwise backward error is below LDLT_BACKWARD_RTOL, else the
banded LU with partial pivoting solves. A coupling whose reordered band is wider is refused
with a message (never a guess).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse.csgraph import reverse_cuthill_mckee

from derod.energy.banded import cholesky_solve, lu_solve, shift_band
from derod.energy.term import Coupling
from derod.errors import DerodError
from derod.kernels.assemble import band_inf_norm as band_inf_norm_kernel
from derod.kernels.assemble import band_matvec, band_upper_to_general
from derod.kernels.coupling import (
    group_graph,
    permuted_band,
    permuted_band_blocks,
    permuted_half_width,
    permuted_half_width_blocks,
)
from derod.kernels.ldlt import band_ldlt_factor, band_ldlt_inertia, band_ldlt_solve

#: relative size below which an eigenvalue of S_KK is dropped from its low-rank form
RANK_RTOL = 1e-14
#: a coupling on more unknowns than this is refused (the dense k × k block would dominate)
MAX_COUPLED = 2000
#: a coupling on more than MAX_COUPLED unknowns is reordered into a band (module docstring);
#: refused if that band's half-width is above this
REORDERED_MAX_KU = 400
#: a solve by the LDLᵀ of a reordered band is accepted when ‖b − Hx‖∞ ≤ this ·
#: (‖H‖∞ ‖x‖∞ + ‖b‖∞) (a backward-stable solve is near machine precision); else banded LU
LDLT_BACKWARD_RTOL = 1e-12
#: dense fallback of the inertia when A − σI has an exact zero pivot, up to this size
DENSE_MAX = 3000


class OrderingCache:
    """The last reordering of a large coupling, for the Hessians of one problem (a Newton
    solve's iterations): reused while the number of coupled unknowns is the same and the
    band it gives is no wider than it was. Any ordering is exact (P H Pᵀ is congruent to
    H); only the band's half-width, and so the cost, depends on it."""

    def __init__(self):
        self.perm: np.ndarray | None = None
        self.inv: np.ndarray | None = None
        self.half_width = 0
        self.coupled = 0


class Hessian:
    """H = band + coupling on n unknowns (the free ones of a problem, or all).

    ``band``: upper band (ku + 1, n); ``coupling``: a :class:`Coupling` on the indices
    0..n−1 of this matrix, or None; ``groups`` (n,): a non-decreasing group id per unknown
    (the node blocks of the rod's layout), runs that the reordering of a large coupling
    keeps together, or None (each unknown its own); ``reuse``: an :class:`OrderingCache`
    shared by the Hessians of one problem, or None.
    """

    def __init__(self, band: np.ndarray, coupling: Coupling | None = None,
                 groups: np.ndarray | None = None, reuse: OrderingCache | None = None):
        self.band = band
        self.coupling = coupling if coupling is not None and coupling.size else None
        self.groups = groups
        self.reuse = reuse
        self._perm: tuple[np.ndarray, Hessian] | None = None
        self._low: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._u: tuple[np.ndarray, ...] | None = None  # :meth:`_U`
        self._ldlt: tuple[np.ndarray, int, int] | None = None

    def _reordered(self) -> tuple[np.ndarray, Hessian] | None:
        """(perm, P H Pᵀ as a band Hessian) for a coupling on more than MAX_COUPLED
        unknowns; None for a small coupling (or none). DerodError if the reordered band is
        wider than REORDERED_MAX_KU."""
        cp = self.coupling
        if cp is None or not cp.size:
            return None
        if self._perm is not None:
            return self._perm
        k = int(np.count_nonzero(cp.touched(self.n)))
        if k <= MAX_COUPLED:
            return None
        band = np.ascontiguousarray(self.band)
        out = None
        old = self.reuse
        if old is not None and old.perm is not None and old.perm.size == self.n \
                and old.coupled == k:  # the last ordering, if it keeps the band as narrow
            perm, kp = old.perm, old.half_width
            out = np.empty((kp + 1, self.n))
            if _permuted_band(band, cp, old.inv, out) > kp:
                out = None
        if out is None:
            perm = self._ordering()
            inv = np.empty(self.n, dtype=np.int64)
            inv[perm] = np.arange(self.n)
            kp = int(permuted_half_width_blocks(band, *cp.blocks, inv) if cp.blocks is not None
                     else permuted_half_width(band, cp.rows, cp.cols, cp.vals, inv))
            if kp > REORDERED_MAX_KU:
                raise DerodError(f"coupling: band + coupling on {self.n} unknowns reorders "
                                 f"into a band of half-width {kp} > {REORDERED_MAX_KU} "
                                 f"(REORDERED_MAX_KU): no exact inertia or solve is attempted "
                                 f"for it")
            out = np.empty((kp + 1, self.n))
            _permuted_band(band, cp, inv, out)
            if old is not None:
                old.perm, old.inv, old.half_width, old.coupled = perm, inv, kp, k
        self._perm = (perm, Hessian(out))
        return self._perm

    def _ordering(self) -> np.ndarray:
        """perm (n,): reverse Cuthill–McKee on the graph of the groups (each unknown its own
        without ``groups``), each group's unknowns kept together in their order."""
        cp, n = self.coupling, self.n
        groups = (np.arange(n, dtype=np.int64) if self.groups is None
                  else np.ascontiguousarray(self.groups, dtype=np.int64))
        if groups.shape != (n,) or np.any(np.diff(groups) < 0):
            raise DerodError(f"Hessian: groups must be a non-decreasing array of shape ({n},), "
                             f"got shape {groups.shape}")
        _, start, size = np.unique(groups, return_index=True, return_counts=True)
        dense_id = np.repeat(np.arange(start.size, dtype=np.int64), size)  # 0..n_groups−1
        indptr, indices = group_graph(np.ascontiguousarray(self.band), cp.rows, cp.cols,
                                      cp.vals, dense_id, start.size)
        graph = sp.csr_matrix((np.ones(indices.size), indices, indptr),
                              shape=(start.size, start.size))
        order = reverse_cuthill_mckee(graph, symmetric_mode=True).astype(np.int64)
        # the unknowns of group order[0], then of order[1], …
        size_o = size[order]
        first = np.repeat(start[order] - np.cumsum(size_o) + size_o, size_o)
        return first + np.arange(n, dtype=np.int64)

    @property
    def n(self) -> int:
        return self.band.shape[1]

    @property
    def ku(self) -> int:
        return self.band.shape[0] - 1

    # ------------------------------------------------------------------ forms
    def low_rank(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K (k,) coupled unknowns, V (k, r), c (r,)) with S_KK = V diag(c) Vᵀ."""
        if self._low is None:
            cp = self.coupling
            K, inv = np.unique(np.concatenate([cp.rows, cp.cols]), return_inverse=True)
            if K.size > MAX_COUPLED:
                raise DerodError(f"coupling: {K.size} coupled unknowns, more than "
                                 f"{MAX_COUPLED}: the low-rank form is not meant for this")
            m = cp.rows.size
            S = np.zeros((K.size, K.size))
            np.add.at(S, (inv[:m], inv[m:]), cp.vals)
            asym = float(np.max(np.abs(S - S.T)))
            if asym > 1e-12 * max(float(np.max(np.abs(S))), 1e-300):
                raise DerodError(f"coupling: the matrix is not symmetric (max |S − Sᵀ| = "
                                 f"{asym:.3e}); list both (r, c) and (c, r)")
            c, V = np.linalg.eigh(0.5 * (S + S.T))
            keep = np.abs(c) > RANK_RTOL * max(float(np.max(np.abs(c))), 1e-300)
            self._low = (K, V[:, keep], c[keep])
        return self._low

    def _U(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(U (n, r) dense, s (r,) of ±1, K (k,), U_K (k, r)) with S = U diag(s) Uᵀ: the
        columns of P_K V scaled by √|c|, so that C⁻¹ = diag(s) in the capacitance and in T;
        U is zero off the rows K (Uᵀ z = U_Kᵀ z_K). Unscaled, an S whose eigenvalues span
        many orders (a contact barrier's blocks: |c| from 1e-11 to 70) puts 1/c up to 1e13
        beside O(1) entries in T, and the zero test on T's eigenvalues then took negative
        ones for zeros (a Morse index of −2 for a matrix with 3 negative eigenvalues); the
        scaling is a congruence, so the inertia is unchanged. Kept, and shared with
        :meth:`shifted` copies (the coupling is the same)."""
        if self._u is None:
            K, V, c = self.low_rank()
            UK = V * np.sqrt(np.abs(c))
            U = np.zeros((self.n, c.size))
            U[K] = UK
            self._u = (U, np.sign(c), K, UK)
        return self._u

    def shifted(self, shift: float | np.ndarray) -> Hessian:
        """H + diag(shift). The reordering and low-rank form of the coupling, where already
        computed, carry over (the pattern off the diagonal and S are unchanged)."""
        out = Hessian(shift_band(self.band, shift), self.coupling, self.groups, self.reuse)
        out._low = self._low
        out._u = self._u
        if self._perm is not None:
            perm, hp = self._perm
            out._perm = (perm, hp.shifted(shift if np.ndim(shift) == 0
                                          else np.asarray(shift)[perm]))
        return out

    def scaled(self, w: np.ndarray) -> Hessian:
        """W H W for W = diag(w) (n,). A reordering already computed carries over (W H W
        has no nonzero entry outside H's pattern)."""
        ku, n = self.ku, self.n
        out = np.array(self.band)
        for d in range(ku + 1):
            cols = np.arange(d, n)
            out[ku - d, d:] *= w[cols - d] * w[cols]
        cp = self.coupling
        if cp is not None and cp.blocks is not None:
            u, v, bv = cp.blocks
            k = np.arange(3)
            wuv = w[u[:, None] + k][:, :, None] * w[v[:, None] + k][:, None, :]
            cp = Coupling.from_blocks(u, v, bv * wuv.reshape(-1, 9))
        elif cp is not None:
            cp = Coupling(cp.rows, cp.cols, cp.vals * w[cp.rows] * w[cp.cols])
        res = Hessian(out, cp, self.groups, self.reuse)
        if self._perm is not None:
            perm, hp = self._perm
            res._perm = (perm, hp.scaled(np.asarray(w)[perm]))
        return res

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """H x for x (n,)."""
        out = band_matvec(self.band, x, np.empty_like(x))
        if self.coupling is not None:
            out += self.coupling.matvec(x)
        return out

    def dense(self) -> np.ndarray:
        """H as a dense (n, n) array (tests and small problems)."""
        ku, n = self.ku, self.n
        H = np.zeros((n, n))
        for d in range(ku + 1):
            idx = np.arange(d, n)
            H[idx - d, idx] = self.band[ku - d, idx]
            H[idx, idx - d] = self.band[ku - d, idx]
        if self.coupling is not None:
            np.add.at(H, (self.coupling.rows, self.coupling.cols), self.coupling.vals)
        return H

    def diagonal_max(self) -> float:
        """max |H_ii| (of the band: the coupling's diagonal is not included)."""
        return float(np.max(np.abs(self.band[-1]))) if self.n else 0.0

    # ------------------------------------------------------------------ solves
    def cholesky_solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """H x = rhs when H is positive definite; None otherwise."""
        if self.coupling is None:
            return cholesky_solve(self.band, rhs)
        big = self._reordered()
        if big is not None:  # P H Pᵀ is positive definite exactly when H is
            perm, _ = big
            lb, neg, zero = self._reordered_ldlt(0.0)
            if neg or zero:
                return None
            y = band_ldlt_solve(lb, np.ascontiguousarray(rhs[perm], dtype=float),
                                np.empty(self.n))
            if not np.isfinite(y).all():
                return None
            out = np.empty_like(y)
            out[perm] = y
            return out
        neg, zero = self.inertia()
        if neg or zero:
            return None
        return self.lu_solve(rhs)

    def lu_solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """H x = rhs for any nonsingular H (banded LU, with Woodbury for the coupling);
        None if singular."""
        if self.coupling is None:
            return lu_solve(self.band, rhs)
        f = self.factor()
        if f is None:
            return None
        x = f(rhs)
        return x if np.isfinite(x).all() else None

    def solve(self, rhs: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """(x, positive definite): Cholesky when H is positive definite, LU otherwise."""
        x = self.cholesky_solve(rhs)
        if x is not None:
            return x, True
        return self.lu_solve(rhs), False

    def band_factor(self, sigma: float = 0.0) -> Callable[[np.ndarray], np.ndarray] | None:
        """A solver x ↦ (A − σI)⁻¹ x of the band alone (x (n,) or (n, m)), from one banded LU
        with partial pivoting; None if A − σI is singular."""
        ku, n = self.ku, self.n
        ab = np.zeros((3 * ku + 1, n), order="F")
        band_upper_to_general(shift_band(self.band, -sigma) if sigma else self.band, ab[ku:])
        lub, piv, info = lapack.dgbtrf(ab, ku, ku, overwrite_ab=1)
        if info != 0:
            return None

        def band_solve(x: np.ndarray) -> np.ndarray:
            y, _ = lapack.dgbtrs(lub, ku, ku, x, piv)
            return y

        return band_solve

    def _reordered_ldlt(self, sigma: float) -> tuple[np.ndarray, int, int]:
        """(lb, n_negative, n_zero): the banded LDLᵀ (no pivoting) of P (H − σI) Pᵀ
        (:func:`~derod.kernels.ldlt.band_ldlt_factor`; kept for σ = 0)."""
        if sigma == 0.0 and self._ldlt is not None:
            return self._ldlt
        _, hp = self._reordered()
        lb = np.empty(hp.n * (hp.ku + 1))
        neg, zero, _ = band_ldlt_factor(np.ascontiguousarray(hp.band), float(sigma), lb)
        out = (lb, int(neg), int(zero))
        if sigma == 0.0:
            self._ldlt = out
        return out

    def _reordered_factor(self, sigma: float) -> Callable[[np.ndarray], np.ndarray] | None:
        """:meth:`factor` in the reordered band: the LDLᵀ of P (H − σI) Pᵀ (the one the
        inertia and Cholesky test use), each solve accepted when its normwise backward error
        is below LDLT_BACKWARD_RTOL (LDLᵀ without pivoting of an indefinite matrix can grow);
        otherwise, or after a zero pivot, the banded LU with partial pivoting."""
        perm, hp = self._reordered()
        lb, _, zero = self._reordered_ldlt(sigma)
        lu: list = []  # the LU solver, made when first needed

        def lu_solve_p(y: np.ndarray) -> np.ndarray | None:
            if not lu:
                lu.append(hp.factor(sigma))
            return None if lu[0] is None else lu[0](y)

        if zero:
            if lu_solve_p(np.zeros(self.n)) is None:
                return None
        band = np.ascontiguousarray(hp.band)
        a_norm = band_inf_norm(band) + abs(sigma)

        def solve_column(b: np.ndarray) -> np.ndarray:
            if not zero:
                x = band_ldlt_solve(lb, b, np.empty(b.size))
                r = band_matvec(band, x, np.empty(b.size)) - sigma * x - b
                bound = LDLT_BACKWARD_RTOL * (a_norm * np.max(np.abs(x)) + np.max(np.abs(b)))
                if np.isfinite(x).all() and np.max(np.abs(r)) <= bound:
                    return x
            y = lu_solve_p(b)
            return np.full(b.size, np.nan) if y is None else y

        def solve_reordered(x: np.ndarray) -> np.ndarray:
            xp = np.ascontiguousarray(x[perm], dtype=float)
            if xp.ndim == 1:
                yp = solve_column(xp)
            else:
                yp = np.empty_like(xp)
                for k in range(xp.shape[1]):
                    yp[:, k] = solve_column(np.ascontiguousarray(xp[:, k]))
            out = np.empty_like(yp)
            out[perm] = yp
            return out

        return solve_reordered

    def factor(self, sigma: float = 0.0) -> Callable[[np.ndarray], np.ndarray] | None:
        """A solver x ↦ (H − σI)⁻¹ x (x (n,) or (n, m)) from one banded LU of A − σI and, with
        a coupling, the Woodbury correction; None if A − σI or the capacitance is singular.
        A large coupling: in the reordered band (:meth:`_reordered_factor`)."""
        if self._reordered() is not None:
            return self._reordered_factor(sigma)
        band_solve = self.band_factor(sigma)
        if band_solve is None or self.coupling is None:
            return band_solve
        U, c, K, UK = self._U()
        Y = band_solve(U)
        cap = np.diag(1.0 / c) + UK.T @ Y[K]
        try:
            cap_lu = sla.lu_factor(cap, check_finite=True)
        except (ValueError, sla.LinAlgError):
            return None
        if not np.all(np.isfinite(cap_lu[0])) or np.any(np.diag(cap_lu[0]) == 0.0):
            return None

        def solve(x: np.ndarray) -> np.ndarray:
            y = band_solve(x)
            return y - Y @ sla.lu_solve(cap_lu, UK.T @ y[K])

        return solve

    # ------------------------------------------------------------------ inertia
    def inertia(self, shift: float = 0.0) -> tuple[int, int]:
        """(number of eigenvalues of H below ``shift``, number equal to it), exactly: the
        banded LDLᵀ count, plus the Schur complement of the bordered system with a
        coupling (module docstring)."""
        big = self._reordered()
        if big is not None:  # P H Pᵀ: the same inertia (Sylvester)
            _, neg, zero = self._reordered_ldlt(float(shift))
            return neg, zero
        d = np.empty(self.n)
        neg, zero = band_ldlt_inertia(np.ascontiguousarray(self.band), float(shift), d)
        neg, zero = int(neg), int(zero)
        if self.coupling is None:
            return neg, zero
        if zero:
            return self._dense_inertia(shift)
        U, c, K, UK = self._U()
        f = self.band_factor(shift)
        if f is None:
            return self._dense_inertia(shift)
        T = -np.diag(1.0 / c) - UK.T @ f(U)[K]
        t = np.linalg.eigvalsh(0.5 * (T + T.T))
        tiny = 64.0 * np.spacing(1.0) * max(float(np.max(np.abs(t))), 1e-300) * t.size
        n_zero = int(np.sum(np.abs(t) <= tiny))
        n_neg = int(np.sum(t < -tiny))
        return neg + n_neg - int(np.sum(c > 0)), n_zero

    def _dense_inertia(self, shift: float) -> tuple[int, int]:
        """The inertia from the dense eigenvalues (A − σI exactly singular: rare)."""
        if self.n > DENSE_MAX:
            # a shift by a few ulps of the band moves off the exact zero pivot
            eps = 16.0 * np.spacing(max(self.diagonal_max(), 1e-300))
            return self.inertia(shift - eps)[0], 0
        w = np.linalg.eigvalsh(self.dense()) - shift
        tiny = 64.0 * np.spacing(1.0) * max(float(np.max(np.abs(w))), 1e-300) * self.n
        return int(np.sum(w < -tiny)), int(np.sum(np.abs(w) <= tiny))


def _permuted_band(band: np.ndarray, cp: Coupling, inv: np.ndarray, out: np.ndarray) -> int:
    """:func:`~derod.kernels.coupling.permuted_band` of band + cp, in the coupling's form."""
    if cp.blocks is not None:
        return int(permuted_band_blocks(band, *cp.blocks, inv, out))
    return int(permuted_band(band, cp.rows, cp.cols, cp.vals, inv, out))


def band_inf_norm(band: np.ndarray) -> float:
    """‖A‖∞ (largest row sum of |A_ij|) of a symmetric matrix in upper band storage."""
    return float(band_inf_norm_kernel(np.ascontiguousarray(band))) if band.shape[1] else 0.0


def as_hessian(H: Hessian | np.ndarray) -> Hessian:
    """H itself, or the upper band H as a :class:`Hessian` without coupling."""
    return H if isinstance(H, Hessian) else Hessian(H)
