"""Stiffness profiles of the closed-form Lancret helix (derod.model.lancret): B(s), C(s) from a
callable, a number or per-edge values, checked finite and positive; and the torsional moment of
a twisted straight rod (:func:`straight_rod_M3`). Scaled units as in derod.model.lancret."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import quad

from derod.errors import DerodError

Array = NDArray[np.float64]
Stiffness = Callable[[Array], ArrayLike] | ArrayLike | float


def _real(name: str, value: float) -> float:
    """``value`` as a finite float, else a ``DerodError`` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DerodError(f"{name} must be a finite real number, got {value!r}") from None
    if not np.isfinite(x):
        raise DerodError(f"{name} must be finite, got {x!r}")
    return x


class _Stiffness:
    """A stiffness profile s -> value (vectorized), from a callable, a float or per-edge values.

    Per-edge values v_j (j = 0..N-1) sit at the edge midpoints s_j = (j + 1/2) L/N. They are
    interpolated piecewise linearly through the midpoints, continued linearly over the two end
    half-edges (the end segments' slopes) up to s = 0 and s = L, and held constant beyond
    [0, L] (only the analytic continuation past L sees that part). The linear continuation
    makes a per-edge sampling of a smooth B(s) agree with B(s) to second order in L/N on the
    whole rod, including B(0), which enters r0 and beta.
    """

    def __init__(self, value: Stiffness, name: str, length: float) -> None:
        self.name = name
        self.knots: tuple[Array, Array] | None = None  # (s, value) nodes of the interpolant
        self.spacing: float | None = None  # midpoint spacing for per-edge input
        if callable(value):
            self._f = value
            # a parsed scene expression has a fast scalar path (the ODE calls it per step)
            fast = getattr(value, "scalar", None)
            self.scalar = fast if callable(fast) else self._scalar_of_callable
            return
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            c = float(arr)
            self._f = lambda s: np.full(np.shape(s), c)
            self.scalar = lambda s: c
            return
        if arr.ndim != 1 or arr.size == 0:
            raise DerodError(
                f"{name} must be a callable, a float or a 1-D array of per-edge values, "
                f"got an array of shape {arr.shape}"
            )
        n = arr.size
        if n == 1:
            c = float(arr[0])
            self._f = lambda s: np.full(np.shape(s), c)
            self.scalar = lambda s: c
            return
        h = length / n
        mid = (np.arange(n) + 0.5) * h
        v0 = arr[0] - 0.5 * (arr[1] - arr[0])
        v1 = arr[-1] + 0.5 * (arr[-1] - arr[-2])
        xp = np.concatenate(([0.0], mid, [length]))
        fp = np.concatenate(([v0], arr, [v1]))
        self.knots = (xp, fp)
        self.spacing = h
        self._f = lambda s: np.interp(s, xp, fp)
        self.scalar = lambda s: float(np.interp(s, xp, fp))

    def _scalar_of_callable(self, s: float) -> float:
        """The value at one arc length (a scalar s -> float, same value as ``self([s])[0]``)."""
        return float(self(np.array([s]))[0])

    def __call__(self, s: ArrayLike) -> Array:
        s = np.asarray(s, dtype=float)
        out = np.asarray(self._f(s), dtype=float)
        if out.shape != s.shape:
            try:
                out = np.broadcast_to(out, s.shape).copy()
            except ValueError:
                raise DerodError(
                    f"{self.name}(s) must return an array of the shape of s {s.shape}, "
                    f"got shape {out.shape}"
                ) from None
        return out

    def check(self, span: float, n: int = 8193) -> Array:
        """Sample on [0, span] (plus the knots), raise unless finite and positive; the grid."""
        grid = np.linspace(0.0, span, n)
        if self.knots is not None:
            grid = np.union1d(grid, self.knots[0][self.knots[0] <= span])
        v = self(grid)
        bad = ~(np.isfinite(v) & (v > 0.0))
        if bad.any():
            i = int(np.argmax(bad))
            raise DerodError(
                f"{self.name} must be finite and positive on [0, {span:g}], "
                f"got {v[i]!r} at s={grid[i]:g}"
            )
        return grid


def straight_rod_M3(twisting: Stiffness, length: float, end_rotation: float) -> float:
    """Torsional moment M3 = Phi / int_0^L ds/C(s) of a straight rod twisted by Phi (radians).

    ``twisting`` is given as for :class:`LancretHelix` (callable, float or per-edge array); the
    integral is exact for the piecewise-linear interpolant of per-edge values and uses
    ``scipy.integrate.quad`` for a callable.
    """
    length = _real("length", length)
    if length <= 0.0:
        raise DerodError(f"length must be > 0, got {length!r}")
    end_rotation = _real("end_rotation", end_rotation)
    C = _Stiffness(twisting, "twisting", length)
    C.check(length)
    if C.knots is not None:
        xp, fp = C.knots
        d = fp[1:] / fp[:-1] - 1.0
        safe = np.where(d == 0.0, 1.0, d)
        ratio = np.where(d == 0.0, 1.0, np.log1p(safe) / safe)  # ln(r)/(r - 1)
        integral = float(np.sum(np.diff(xp) / fp[:-1] * ratio))
    else:
        integral = quad(lambda s: 1.0 / float(C(np.array([s]))[0]), 0.0, length, limit=500)[0]
    return end_rotation / integral

