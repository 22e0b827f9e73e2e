"""The closed form's quadratures (derod.model.lancret, docs/physics.md §2): piecewise-polynomial
antiderivatives F = int f of a positive profile (here 1/B, 1/C) on adaptive cells, and the
turn integrals int (cos, sin)(omega F) of a frame turning about a fixed axis; evaluated by
derod.kernels.closed_form."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from derod.errors import DerodError
from derod.kernels.closed_form import node_values, primitive_values, turn_partials

Array = NDArray[np.float64]

#: most cells one closed-form quadrature may use (12 stiffness evaluations and 12 complex
#: exponentials each; 10^6 cells are about 0.3 GB of coefficients and a few seconds)
MAX_STEPS = 1_000_000


class _StepLimit(Exception):
    """Raised when a quadrature exceeds its cell budget (:data:`MAX_STEPS`)."""


#: Gauss–Legendre nodes per cell of the piecewise-polynomial antiderivatives
_NODES = 12
_GX, _GW = np.polynomial.legendre.leggauss(_NODES)
#: largest angle (radians) the frame may turn over one cell: the 12-point Gauss rule then
#: integrates exp(i phi) to about 1/24! relative
_CELL_ANGLE = 1.0


def _legendre(x: Array, degree: int) -> list[Array]:
    """P_0(x) … P_degree(x) (Bonnet's recursion), each of the shape of x."""
    p = [np.ones_like(x), x.copy()]
    for k in range(1, degree):
        p.append(((2 * k + 1) * x * p[k] - k * p[k - 1]) / (k + 1))
    return p[: degree + 1]


# discrete Legendre transform on the Gauss nodes (exact for the degree-11 interpolant):
# c_k = (2k + 1)/2 sum_j w_j f_j P_k(x_j)
_TRANSFORM = (np.stack(_legendre(_GX, _NODES - 1)) * _GW[None, :]
              * (np.arange(_NODES) + 0.5)[:, None])


class _Primitive:
    """F(s) = F0 + int_anchor^s f(u) du on [lo, hi] for a positive profile f (here 1/B or
    1/C), as a piecewise polynomial: on each cell the degree-11 interpolant of f at the 12
    Gauss–Legendre nodes, integrated exactly (a Legendre series).

    Cells start from ``edges`` (stiffness kinks among them) and are halved until the series'
    last two coefficients are below ``rtol`` times its mean (+ ``atol``) and ``f`` integrates
    to at most ``max_dF`` over a cell (the bound the turn rate sets; the same cells serve
    every bound in ``bounds``, :meth:`serves`). ``anchor``: "lo" or "hi", the end where
    F = F0. Raises :class:`_StepLimit` past ``limit`` cells. Shapes: evaluation takes and
    returns 1-D arrays.
    """

    def __init__(self, f: Callable[[Array], Array], edges: Array, anchor: str, F0: float,
                 rtol: float, atol: float, max_dF: float, limit: int, name: str) -> None:
        lo, hi = float(edges[0]), float(edges[-1])
        min_width = 1e-13 * max(hi - lo, 1.0)
        left, right = edges[:-1], edges[1:]
        done_a, done_b, done_c = [], [], []
        count = left.size
        # the bounds max_dF that make every decision below the same (see :meth:`serves`)
        need, below = 0.0, np.inf
        while left.size:
            if count > limit:
                raise _StepLimit
            mid, half = 0.5 * (left + right), 0.5 * (right - left)
            u = mid[:, None] + half[:, None] * _GX[None, :]
            fv = np.asarray(f(u.ravel()), dtype=float).reshape(u.shape)
            bad = ~(np.isfinite(fv) & (fv > 0.0))
            if bad.any():
                i = np.unravel_index(int(np.argmax(bad)), bad.shape)
                raise DerodError(f"{name} must be finite and positive, got 1/{name} = "
                                 f"{fv[i]!r} at s={u[i]:g}")
            c = fv @ _TRANSFORM.T
            tail = np.abs(c[:, -1]) + np.abs(c[:, -2])
            smooth = tail <= rtol * c[:, 0] + atol
            dF, tiny = 2.0 * half * c[:, 0], half <= min_width
            ok = (smooth & (dF <= max_dF)) | tiny
            if (ok & ~tiny).any():
                need = max(need, float(dF[ok & ~tiny].max()))
            if (smooth & ~ok).any():
                below = min(below, float(dF[smooth & ~ok].min()))
            done_a.append(left[ok])
            done_b.append(right[ok])
            done_c.append(c[ok])
            split = ~ok
            mids = mid[split]
            left = np.concatenate((left[split], mids))
            right = np.concatenate((mids, right[split]))
            count += int(split.sum())
        a, b = np.concatenate(done_a), np.concatenate(done_b)
        coef = np.concatenate(done_c)
        order = np.argsort(a, kind="stable")
        self.a, self.b, self.coef = a[order], b[order], coef[order]
        self.mid, self.half = 0.5 * (self.a + self.b), 0.5 * (self.b - self.a)
        delta = 2.0 * self.half * self.coef[:, 0]  # int over each cell
        if anchor == "lo":
            self.F_left = F0 + np.concatenate(([0.0], np.cumsum(delta)[:-1]))
        else:
            self.F_left = F0 - np.cumsum(delta[::-1])[::-1]
        self.anchor = anchor
        # F at every cell's own Gauss nodes (the trigonometric integrals' abscissae)
        self.F_nodes = np.empty((self.a.size, _NODES))
        node_values(self.half, self.F_left, self.coef, _GX, self.F_nodes)

        self.bounds = (need, below)

    def serves(self, max_dF: float) -> bool:
        """Whether these cells are, bit for bit, those a new integration with ``max_dF``
        would make: every cell kept has int f <= max_dF and every cell halved for its
        integral alone (its series had converged) has int f > max_dF."""
        return self.bounds[0] <= max_dF < self.bounds[1]

    @property
    def cells(self) -> int:
        return self.a.size

    def __call__(self, s: Array) -> Array:
        s = np.ascontiguousarray(s, dtype=float)
        out = np.empty(s.size)
        primitive_values(self.a, self.mid, self.half, self.F_left, self.coef, s, out)
        return out


class _Turn:
    """(C(s), S(s)) = (C0, S0) + int_anchor^s (cos, sin)(omega F(u)) du for a
    :class:`_Primitive` F: the centerline of a frame turning by omega F(s) about a fixed axis
    (12-point Gauss per cell, which turns by at most :data:`_CELL_ANGLE`)."""

    def __init__(self, prim: _Primitive, omega: float, E0: tuple[float, float] = (0.0, 0.0)
                 ) -> None:
        self.prim, self.omega = prim, float(omega)
        self.x_left: Array | None = None  # the centerline at the cells' left ends (the helix's)
        phi = self.omega * prim.F_nodes
        self.left = []
        for part, e0 in zip((np.cos(phi) @ _GW, np.sin(phi) @ _GW), E0, strict=True):
            delta = prim.half * part
            if prim.anchor == "lo":
                self.left.append(e0 + np.concatenate(([0.0], np.cumsum(delta)[:-1])))
            else:
                self.left.append(e0 - np.cumsum(delta[::-1])[::-1])

    def partial(self, s: Array) -> tuple[Array, Array, Array]:
        """Cell index of every s and the integrals from its cell's left end to s."""
        p = self.prim
        s = np.ascontiguousarray(s, dtype=float)
        cells = np.empty(s.size, dtype=np.int64)
        dc, ds = np.empty(s.size), np.empty(s.size)
        turn_partials(p.a, p.mid, p.half, p.F_left, p.coef, self.omega, _GX, _GW, s, cells,
                      dc, ds)
        return cells, dc, ds

    def __call__(self, s: Array) -> tuple[Array, Array]:
        c, dc, ds = self.partial(s)
        return self.left[0][c] + dc, self.left[1][c] + ds

