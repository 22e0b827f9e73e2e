"""Closed-form Lancret helix of an inhomogeneous Kirchhoff rod (da Fonseca & Malta).

Scaled units throughout: arclength ``s`` and lengths in units of length, ``B(s)`` and ``C(s)``
(bending and twisting coefficients) in units of moment x length, the torsional moment ``M3`` in
units of moment; curvatures, torsions and twist densities in 1/length; angles in radians.

The intrinsically straight rod (paper Sec. IV) has, for any B(s) and C(s),

    tauF = M3 / B,   kF = beta M3 / B,   beta = tan(alpha) = kF(0) B(0) / M3,
    k3 = M3 / C,     xi' = M3 (B - C) / (B C),   F = 0,   M = (M3 / cos(alpha)) a,

with the constant helical axis a = cos(alpha) t + sin(alpha) b = e_z. The centerline solves the
Frenet-Serret equations with the paper's initial conditions (Sec. IV):
t(0) = (0, sin a, cos a), n(0) = (-1, 0, 0), b(0) = (0, -cos a, sin a), x(0) = (r0, 0, 0),
xi(0) = 0, where r0 = kF(0) B(0)^2 / (M3^2 + kF(0)^2 B(0)^2) (Eq. X0). Their Darboux vector is
(M3 t + kF(0) B(0) b) / B(s), a fixed direction over B, so the frame turns rigidly about the
axis by |w| int_0^s du/B and the solution is a set of quadratures (docs/physics.md §2):
piecewise-polynomial int 1/B, int 1/C and Gauss sums of int (cos, sin) of the angle, evaluated
by derod.kernels.closed_form.

Intrinsic curvature (paper Sec. VII). ``M3`` and ``kappa0`` always give the *deformed* shape
(kF = beta M3/B, tauF = M3/B, i.e. T + T0 = M3 with B kF = K + K0, B tauF = T + T0) and ``K0``
the amount of intrinsic curvature, 0 <= K0 <= kF(0) B(0) (Eq. int_a: B k°F = K0). Then

    K = kF(0) B(0) - K0,  m3 = M3 K / (K + K0),  T = (B/C) m3 (Eq. TT),  T0 = M3 - T,

and the rest helix has k°F = K0/B, tau°F = T0/B (Eqs. int_a, int_b). The deformed rod keeps the
same xi(s) as its rest shape (chi = xi, paper Sec. VII); we choose xi' = -tau°F so that the rest
material frame is twist free (k3° = 0). With K0 = 0 this is exactly the straight rod above
(m3 = M3, xi' = M3 (B - C)/(B C)), and the torsional moment is m3 = C (k3 - k3°) = C T/B
(Eq. M3C); for K0 > 0 it is m3, not M3. For K0 > 0 the paper requires B/C constant.

Free-standing relation (derived here; the paper does not spell it out, and its Eqs. (icd),
(ice) lack the factors k2, k1 on the C-terms, compare Eqs. (d), (e)). With
k1 = kF sin xi, k2 = kF cos xi (Eqs. hchi_1, hchi_2 with chi = xi) and the rest strains
(Eqs. ks0_1..ks0_3), B (k1 - k1°) d1 + B (k2 - k2°) d2 = B (kF - k°F) (sin xi d1 + cos xi d2)
= K b, because sin xi d1 + cos xi d2 = b (Eq. def_xi). Hence (Eq. lincons)

    M = K b + m3 t,   M' = K b' + m3 t' = (m3 kF - K tauF) n          (Eq. serret)

(using m3 constant, i.e. B/C constant). The balance M' = F x d3 (Eq. kir1_b) with F = 0
(Eq. kir1_a, free standing) therefore holds iff m3 kF = K tauF, i.e. multiplying by B,

    m3 (K + K0) = K (T + T0).

Equivalently f1 = sin xi (m3 kF - K tauF), f2 = cos xi (m3 kF - K tauF) must vanish. Our
parametrization satisfies it by construction: m3 (K + K0) = M3 K = K (T + T0). Then, with
tan(alpha) = (K + K0)/(T + T0) = K/m3 (Eq. tanalfa_ic), M = (m3 / cos(alpha)) a: the constant
moment of the straight rod with M3 replaced by m3; M = 0 when K0 = kF(0) B(0) (unstressed).
"""


from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from derod.errors import DerodError
from derod.model.lancret_quadrature import (
    _CELL_ANGLE,
    MAX_STEPS,
    _Primitive,
    _StepLimit,
    _Turn,
)
from derod.model.lancret_stiffness import Stiffness, _real, _Stiffness, straight_rod_M3
from derod.model.lancret_turns import turn_end

__all__ = ["LancretHelix", "straight_rod_M3"]

Array = NDArray[np.float64]

_TWO_PI = 2.0 * np.pi


class LancretHelix:
    """Free-standing Lancret helix of a rod with bending B(s) and twisting C(s) (paper Sec. IV).

    Parameters: ``bending``, ``twisting`` -- B(s), C(s) as a vectorized callable, a float, or a
    1-D array of N per-edge values at the edge midpoints (j + 1/2) L/N (see ``_Stiffness``:
    piecewise linear through the midpoints, linear over the end half-edges, constant beyond
    [0, L]); ``M3`` -- sets the torsion tauF = M3/B (the torsional moment when K0 = 0);
    ``kappa0`` -- curvature kF(0) >= 0 (0: straight rod); ``length`` -- L > 0; ``K0`` --
    intrinsic curvature constant B k°F, 0 <= K0 <= kappa0 B(0) (needs B/C constant if > 0);
    ``rtol``, ``atol`` -- tolerances of the quadratures' cells (the tail of each cell's
    Legendre series of 1/B, 1/C against rtol times its mean plus atol); ``extend`` -- the
    closed form is evaluated on [0, L (1 + extend)] (analytic continuation past L, used by
    :meth:`pitch`).

    All methods take arclengths ``s`` (scalar or 1-D, within [0, L (1 + extend)]); scalar
    quantities come back with the shape of ``s``, vectors as (m, 3) arrays.
    """

    def __init__(
        self,
        bending: Stiffness,
        twisting: Stiffness,
        M3: float,
        kappa0: float,
        length: float,
        K0: float = 0.0,
        rtol: float = 1e-12,
        atol: float = 1e-13,
        extend: float = 1.0,
    ) -> None:
        length = _real("length", length)
        if length <= 0.0:
            raise DerodError(f"length must be > 0, got {length!r}")
        extend = _real("extend", extend)
        if extend < 0.0:
            raise DerodError(f"extend must be >= 0, got {extend!r}")
        rtol = _real("rtol", rtol)
        if rtol <= 0.0:
            raise DerodError(f"rtol must be > 0, got {rtol!r}")
        atol = _real("atol", atol)
        if atol <= 0.0:
            raise DerodError(f"atol must be > 0, got {atol!r}")
        self.length = length
        self.extend = extend
        self.span = length * (1.0 + extend)
        # dense continuations of the closed form past 0 and span (derod.model.discretize),
        # keyed (side, rest); shared by the copies (restricted) of this closed form
        self.continuations: dict = {}
        if not np.isfinite(self.span):
            raise DerodError(f"closed form: the integration range length * (1 + extend) = "
                             f"{length!r} * {1.0 + extend!r} overflows; use a shorter rod.length")
        self._B = _Stiffness(bending, "bending", length)
        self._C = _Stiffness(twisting, "twisting", length)
        grid = self._B.check(self.span)
        self._C.check(self.span)
        self.B0 = float(self._B(np.array([0.0]))[0])
        self.rtol, self.atol = rtol, atol
        # the polar grid's scale (turn_end), and the quadratures' initial cell width (they
        # refine themselves; a per-edge interpolant's knots are cell boundaries)
        self._max_step = length / 500.0
        for stiff in (self._B, self._C):
            if stiff.spacing is not None:
                self._max_step = min(self._max_step, stiff.spacing / 2.0)
        self._cell = length / 100.0
        # what depends on the stiffness alone (the quadratures of 1/B and 1/C, the stiffness
        # grid), shared by the copies of :meth:`with_parameters`
        self._quadratures: dict = {"grid": grid}
        self._set_parameters(M3, kappa0, K0)
        self._integrate()

    def _set_parameters(self, M3: float, kappa0: float, K0: float) -> None:
        """M3, kappa0, K0 checked, and everything that follows from them alone."""
        kappa0 = _real("kappa0", kappa0)
        if kappa0 < 0.0:
            raise DerodError(f"kappa0 must be >= 0, got {kappa0!r}")
        M3 = _real("M3", M3)
        if M3 == 0.0 and kappa0 > 0.0:
            raise DerodError(f"M3 must be nonzero when kappa0 > 0, got {M3!r}")
        K0 = _real("K0", K0)
        self.M3 = M3
        self.kappa0 = kappa0
        kb0 = kappa0 * self.B0  # kF(0) B(0) = K + K0
        if K0 < 0.0 or K0 > kb0 * (1.0 + 1e-12):
            raise DerodError(f"K0 must lie in [0, kappa0*B(0)] = [0, {kb0!r}], got {K0!r}")
        K0 = min(K0, kb0)
        if K0 > 0.0:
            q = self._quadratures
            if "ratio" not in q:
                q["ratio"] = self._B(q["grid"]) / self._C(q["grid"])
            ratio = q["ratio"]
            if np.ptp(ratio) > 1e-10 * np.max(ratio):
                raise DerodError(
                    f"K0 > 0 requires B/C constant (paper Eq. TT), got B/C in "
                    f"[{ratio.min()!r}, {ratio.max()!r}] (K0={K0!r})"
                )
        self.K0 = K0
        self.K = kb0 - K0
        self.m3 = M3 * self.K / kb0 if kb0 > 0.0 else M3
        self._kb0 = kb0

        self.beta = kb0 / M3 if kappa0 > 0.0 else 0.0
        self.alpha = float(np.arctan(self.beta))
        self.r0 = kb0 * self.B0 / (M3**2 + kb0**2) if kappa0 > 0.0 else 0.0
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        self._t0 = np.array([0.0, sa, ca])
        self._n0 = np.array([-1.0, 0.0, 0.0])
        self._b0 = np.array([0.0, -ca, sa])
        self._x0 = np.array([self.r0, 0.0, 0.0])

        # The Darboux vector is omega = tauF t + kF b = (M3 t + kF(0)B(0) b) / B(s): a fixed
        # direction (the helical axis) times 1/B, so the Frenet frame turns rigidly about the
        # fixed axis a = w/|w|, w = M3 t(0) + kF(0)B(0) b(0), by the angle |w| Theta(s),
        # Theta = int_0^s du/B. Then x = x(0) + (a.t0) a s + t0perp Re E + (a x t0) Im E with
        # E = int_0^s exp(i |w| Theta) du, and xi = m3 Gamma - M3 Theta, Gamma = int_0^s du/C
        # (docs/physics.md §2). Only E depends on M3 and kappa0 through |w|.
        w = M3 * self._t0 + kb0 * self._b0
        self._omega = float(np.linalg.norm(w))
        self._a = w / self._omega if self._omega > 0.0 else self._t0.copy()
        # the rest helix (K0 > 0, B/C = rho constant): omega° = (T0 t° + K0 b°)/B, the same
        # structure with w° = T0 t(0) + K0 b(0), T0 = M3 - m3 rho; straight for K0 = 0
        if K0 > 0.0:
            rho = self.B0 / float(self._C(np.array([0.0]))[0])
            w_r = (M3 - self.m3 * rho) * self._t0 + K0 * self._b0
            self._omega_r = float(np.linalg.norm(w_r))
            self._a_r = w_r / self._omega_r if self._omega_r > 0.0 else self._t0.copy()
        else:
            self._omega_r, self._a_r = 0.0, self._t0.copy()

    def _integrate(self) -> None:
        """Theta = int du/B and Gamma = int du/C (reused from ``_quadratures`` where this turn
        rate makes the same cells), then the turn integral E."""
        self._check_steps()
        q = self._quadratures
        bound = self._cell_angle_bound()
        if "theta" not in q or not (q["theta"].serves(bound) and q["gamma"].serves(bound)):
            q["theta"] = self._primitive(self._B, "B", 0.0, self.span, "lo", 0.0)
            q["gamma"] = self._primitive(self._C, "C", 0.0, self.span, "lo", 0.0)
        self._theta, self._gamma = q["theta"], q["gamma"]
        self._turn = _Turn(self._theta, self._omega)
        self._sol = self._state
        self._parts: dict = {}  # the rotation's parts for an axis (_frames)
        # the rest curve's turn and the polar-angle grid, made on first use; like
        # ``continuations`` shared by the copies (a length family restricts one closed form
        # to every member)
        self._lazy: dict = {}

    def with_parameters(self, M3: float | None = None, kappa0: float | None = None,
                        K0: float | None = None) -> LancretHelix:
        """The closed form of the same rod (stiffness, length, tolerances) with other
        ``M3``, ``kappa0``, ``K0`` (None: this one's). Theta and Gamma do not depend on them:
        their quadratures are shared with this closed form where the new turn rate |w| makes
        the same cells (:meth:`_Primitive.serves`; where the cell size is set by the
        stiffness, not by the turn, always), else integrated again; the turn integrals are
        made anew (a few cos/sin per cell). The result is, bit for bit, the closed form
        constructed with these parameters."""
        out = copy.copy(self)
        out.continuations = {}
        out._set_parameters(self.M3 if M3 is None else M3,
                            self.kappa0 if kappa0 is None else kappa0,
                            self.K0 if K0 is None else K0)
        bound = out._cell_angle_bound()
        q = out._quadratures
        if not (q["theta"].serves(bound) and q["gamma"].serves(bound)):
            # another turn rate makes other cells: a new integration, not shared back
            out._quadratures = {k: v for k, v in self._quadratures.items()
                                if k in ("grid", "ratio", "inverse_B")}
        out._integrate()
        return out

    # -- quadrature helpers --------------------------------------------------------------
    def __repr__(self) -> str:
        return (f"LancretHelix(M3={self.M3:.6g}, kappa0={self.kappa0:.6g}, "
                f"length={self.length:.6g}, K0={self.K0:.6g}, r0={self.r0:.6g})")

    def _cell_angle_bound(self) -> float:
        """Largest int du/B over one cell: |w| and |w°| times it at most :data:`_CELL_ANGLE`."""
        omega = max(self._omega, self._omega_r)
        return _CELL_ANGLE / omega if omega > 0.0 else np.inf

    def _check_steps(self) -> None:
        """Refuse up front a quadrature that would take more than :data:`MAX_STEPS` cells.

        Estimate: the larger of the initial cells (span / (L/100) plus the per-edge knots)
        and the angle the frames turn, max(|w|, |w°|) int ds/B (on the stiffness grid), over
        :data:`_CELL_ANGLE` per cell.
        """
        q = self._quadratures
        with np.errstate(over="ignore", invalid="ignore"):
            if "inverse_B" not in q:
                grid = q["grid"]
                b = self._B(grid)
                q["inverse_B"] = float(np.sum(0.5 * (1.0 / b[1:] + 1.0 / b[:-1])
                                              * np.diff(grid)))
            turned = q["inverse_B"] * max(self._omega, self._omega_r)
            knots = sum(s.knots[0].size for s in (self._B, self._C) if s.knots is not None)
            need = max(self.span / self._cell + knots, turned / _CELL_ANGLE)
        if not need <= MAX_STEPS:
            raise DerodError(
                f"closed form: integrating over [0, {self.span:g}] would take about "
                f"{need:.3g} steps (the frame turns {turned / _TWO_PI:.3g} times), more than the "
                f"limit of {MAX_STEPS}; use a shorter rod.length, a smaller kappa0 or M3, or "
                "fewer per-edge stiffness values")

    def _primitive(self, stiff: Callable[[Array], Array], name: str, lo: float, hi: float,
                   anchor: str, F0: float) -> _Primitive:
        """int du/stiff on [lo, hi] from ``anchor`` (:class:`_Primitive`), cells of at most
        L/100 from the anchor outwards, split at the per-edge knots."""
        n = max(1, int(np.ceil((hi - lo) / self._cell * (1.0 - 1e-12))))
        edges = np.linspace(lo, hi, n + 1)
        knots = [p.knots[0] for p in (self._B, self._C) if p.knots is not None]
        if knots:
            k = np.concatenate(knots)
            k = np.unique(k[(k > lo) & (k < hi)])
            if k.size:  # a knot replaces a grid point closer than 1e-9 of a cell
                j = np.searchsorted(k, edges)
                near = np.minimum(np.abs(edges - k[np.maximum(j - 1, 0)]),
                                  np.abs(edges - k[np.minimum(j, k.size - 1)]))
                keep = near > 1e-9 * self._cell
                keep[0] = keep[-1] = True
                edges = np.union1d(edges[keep], k)
        try:
            with np.errstate(all="ignore"):
                return _Primitive(lambda u: 1.0 / stiff(u), edges, anchor, F0, self.rtol,
                                  self.atol, self._cell_angle_bound(), MAX_STEPS, name)
        except _StepLimit:
            raise DerodError(
                f"closed form: the integration over [{lo:g}, {hi:g}] did not finish within "
                f"{MAX_STEPS} steps; use a shorter rod.length or a smaller kappa0 or M3"
            ) from None

    @staticmethod
    def _turned(a: Array, vectors: Array) -> tuple[Array, Array, Array]:
        """R(a, phi) v = (a.v) a + cos(phi) (v - (a.v) a) + sin(phi) (a x v) for the rows v of
        ``vectors`` (k, 3): the three parts, each flattened to (3k,)."""
        av = vectors @ a
        along = av[:, None] * a[None, :]
        return along.ravel(), (vectors - along).ravel(), np.cross(a, vectors).ravel()

    def _frames(self, a: Array, phi: Array) -> tuple[Array, Array, Array]:
        """(t, n, b), each (3, m): the initial Frenet frame turned by phi about the axis a."""
        key = ("frame", a.tobytes())
        parts = self._parts.get(key)
        if parts is None:
            parts = self._parts[key] = self._turned(a, np.stack((self._t0, self._n0, self._b0)))
        along, perp, cross = parts
        f = along[:, None] + perp[:, None] * np.cos(phi) + cross[:, None] * np.sin(phi)
        return f[0:3], f[3:6], f[6:9]

    def _centerline_of(self, turn: _Turn, a: Array, s: Array) -> Array:
        """x(0) + int_0^s of t(0) turned about a by ``turn``'s angle: (3, m). That is
        x(0) + (a.t0) a s + (t0 - (a.t0) a) C(s) + (a x t0) S(s); evaluated as its value at
        the cell's left end (kept on ``turn``) plus the part from there, so that nearby points
        share the large part's rounding (like a dense output's step)."""
        along, perp, cross = self._turned(a, self._t0[None, :])
        if turn.x_left is None:
            cl, sl = turn.left
            turn.x_left = (self._x0[None, :] + along[None, :] * turn.prim.a[:, None]
                           + perp[None, :] * cl[:, None] + cross[None, :] * sl[:, None])
        c, dc, ds = turn.partial(s)
        x = (turn.x_left[c] + along[None, :] * (s - turn.prim.a[c])[:, None]
             + perp[None, :] * dc[:, None] + cross[None, :] * ds[:, None])
        return x.T

    def _state(self, s: Array) -> Array:
        """State (13, m) at 1-D arclengths in [0, span]: t, n, b, x, xi."""
        s = np.asarray(s, dtype=float).ravel()
        theta = self._theta(s)
        t, n, b = self._frames(self._a, self._omega * theta)
        x = self._centerline_of(self._turn, self._a, s)
        xi = self.m3 * self._gamma(s) - self.M3 * theta
        return np.concatenate((t, n, b, x, xi[None, :]))

    def _s(self, s: ArrayLike) -> Array:
        s = np.asarray(s, dtype=float)
        if s.ndim > 1:
            raise DerodError(f"s must be a scalar or 1-D array, got shape {s.shape}")
        tol = 1e-12 * self.span
        if s.size and not (
            np.all(np.isfinite(s)) and s.min() >= -tol and s.max() <= self.span + tol
        ):
            raise DerodError(
                f"s must lie in [0, L*(1+extend)] = [0, {self.span:g}], "
                f"got values in [{np.nanmin(s)!r}, {np.nanmax(s)!r}]"
            )
        return np.clip(s, 0.0, self.span)

    def _y(self, s: ArrayLike) -> Array:
        """State (13, m) at 1-D arclengths."""
        s = np.atleast_1d(self._s(s))
        return self._sol(s).reshape(13, s.size)

    # -- stiffness and closed-form strains -------------------------------------------------
    def bending(self, s: ArrayLike) -> Array:
        """B(s) as used by the closed form (interpolated for per-edge input)."""
        return self._B(self._s(s))

    def twisting(self, s: ArrayLike) -> Array:
        """C(s) as used by the closed form (interpolated for per-edge input)."""
        return self._C(self._s(s))

    def kF(self, s: ArrayLike) -> Array:
        """Frenet curvature kF = beta M3 / B = kF(0) B(0) / B(s) (Eq. kf_1), 1/length."""
        return self._kb0 / self.bending(s)

    def tauF(self, s: ArrayLike) -> Array:
        """Frenet torsion tauF = M3 / B (Eq. tf_1). For kappa0 = 0 (straight rod) this is only a
        property of the integrated Frenet frame (which then rotates about t), not of the line."""
        return self.M3 / self.bending(s)

    def k3(self, s: ArrayLike) -> Array:
        """Twist density k3 = m3 / C (Eq. k3; m3 = M3 when K0 = 0)."""
        return self.m3 / self.twisting(s)

    def xi_prime(self, s: ArrayLike) -> Array:
        """xi' = k3 - tauF = -tau°F (= M3 (B - C)/(B C) when K0 = 0, Eq. xilinha)."""
        return self.k3(s) - self.tauF(s)

    def xi(self, s: ArrayLike) -> Array:
        """Angle xi(s) = int_0^s xi' ds from the Frenet to the material frame (xi(0) = 0)."""
        return self._y(s)[12].reshape(np.shape(s))

    # -- frames and centerline -------------------------------------------------------------
    def frenet(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        """Frenet frame (t, n, b), each (m, 3), integrated from the paper's initial frame."""
        y = self._y(s)
        return y[0:3].T.copy(), y[3:6].T.copy(), y[6:9].T.copy()

    def centerline(self, s: ArrayLike) -> Array:
        """Centerline x(s), (m, 3); x(0) = (r0, 0, 0), helical axis along e_z through 0."""
        return self._y(s)[9:12].T.copy()

    def material_frame(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        """Material frame (d1, d2, d3): d1 = cos xi n + sin xi b, d2 = -sin xi n + cos xi b,
        d3 = t (Eq. def_xi), each (m, 3)."""
        y = self._y(s)
        c, sn = np.cos(y[12])[:, None], np.sin(y[12])[:, None]
        t, n, b = y[0:3].T, y[3:6].T, y[6:9].T
        return c * n + sn * b, c * b - sn * n, t.copy()

    def tangent_and_d1(self, s: ArrayLike) -> tuple[Array, Array]:
        """The tangent t and the director d1 of :meth:`material_frame`, each (m, 3), from one
        evaluation of the integrated state (what a rod placed on the helix needs at its edge
        midpoints)."""
        y = self._y(s)
        c, sn = np.cos(y[12])[:, None], np.sin(y[12])[:, None]
        return y[0:3].T.copy(), c * y[3:6].T + sn * y[6:9].T

    @property
    def axis(self) -> Array:
        """Unit helical axis a = cos(alpha) t + sin(alpha) b (Eq. v_a), (3,); equals e_z."""
        return np.cos(self.alpha) * self._t0 + np.sin(self.alpha) * self._b0

    @property
    def moment(self) -> Array:
        """Constant internal moment M = K b + m3 t = (m3 / cos(alpha)) a, (3,); = M3 a / cos(alpha)
        for K0 = 0, zero for K0 = kappa0 B(0) (unstressed)."""
        return (self.m3 / np.cos(self.alpha)) * self.axis

    # -- radius, pitch, g_lambda ---------------------------------------------------------
    def radius(self, s: ArrayLike) -> Array:
        """Distance R(s) = sqrt(x^2 + y^2) from the axis (0 for the straight rod)."""
        if self.kappa0 == 0.0:
            return np.zeros(np.shape(self._s(s)))
        x = self.centerline(s)
        return np.hypot(x[:, 0], x[:, 1]).reshape(np.shape(s))

    def turn_end(self, s: ArrayLike) -> Array:
        """Arclength where the turn starting at s ends (projection swept 2 pi about the axis);
        NaN if that is beyond the integrated range L (1 + extend) or for the straight rod
        (:func:`derod.model.lancret_turns.turn_end`)."""
        return turn_end(self, s)

    def pitch(self, s: ArrayLike) -> Array:
        """z-rise P(s) of the full turn that starts at s (the xy-projection sweeps 2 pi about the
        axis from s on). Past L it uses the analytic continuation of the closed form (the ODE is
        integrated to L (1 + extend)); NaN where the turn ends beyond that, and for kappa0 = 0.
        Use ``extend=0`` for turns that end on the rod only."""
        shape = np.shape(s)
        se = self.turn_end(s)
        out = np.full(se.shape, np.nan)
        ok = np.isfinite(se)
        if ok.any():
            s1 = np.atleast_1d(self._s(s))
            out[ok] = self._sol(se[ok])[11] - self._sol(s1[ok])[11]
        return out.reshape(shape)

    def g_lambda(self, s: ArrayLike) -> Array:
        """g_lambda = 1/sqrt(R^2 + P^2/(4 pi^2)) - sqrt(kF^2 + tauF^2) (Eq. Glamb); NaN where
        the pitch is undefined (and for the straight rod)."""
        P = self.pitch(s)
        R = self.radius(s)
        lam = np.hypot(self.kF(s), self.tauF(s))
        return 1.0 / np.sqrt(R**2 + P**2 / _TWO_PI**2) - lam

    # -- intrinsic curvature (paper Sec. VII) -----------------------------------------------
    def T(self, s: ArrayLike) -> Array:
        """T(s) = (B/C) m3 = B (tauF - tau°F) (Eqs. free_ic_c, TT); constant if K0 > 0."""
        return self.m3 * self.bending(s) / self.twisting(s)

    def T0(self, s: ArrayLike) -> Array:
        """T0(s) = M3 - T(s) = B tau°F (Eq. int_b); constant if K0 > 0."""
        return self.M3 - self.T(s)

    def rest_kF(self, s: ArrayLike) -> Array:
        """Rest (intrinsic) curvature k°F = K0 / B (Eq. int_a)."""
        return self.K0 / self.bending(s)

    def rest_tauF(self, s: ArrayLike) -> Array:
        """Rest torsion tau°F = T0 / B (Eq. int_b); = -xi'. For K0 = 0 the rest curve is a
        straight line and this is a property of its (rotating) Frenet frame only."""
        return self.T0(s) / self.bending(s)

    def _rest_turn(self) -> _Turn:
        """E°(s) = int_0^s exp(i |w°| Theta) du of the rest helix (K0 > 0), made on first use."""
        if "rest" not in self._lazy:
            self._lazy["rest"] = _Turn(self._theta, self._omega_r)
        return self._lazy["rest"]

    def _rest(self, s: ArrayLike) -> Array:
        """Rest-curve state (12, m): t°, n°, b°, x°, with k°F = K0/B, tau°F = T0/B from the
        same initial frame and x(0) as the deformed rod (a rigid-motion choice: the rest
        helix's own axis is then not e_z unless K0 = kappa0 B(0)). For K0 = 0 the straight
        line x(0) + s t(0), its frame turned about t(0) by int tau°F = -xi."""
        s = np.atleast_1d(self._s(s))
        if self.K0 > 0.0:
            t, n, b = self._frames(self._a_r, self._omega_r * self._theta(s))
            x = self._centerline_of(self._rest_turn(), self._a_r, s)
        else:
            t, n, b = self._frames(self._t0, -self._y(s)[12])
            x = self._x0[:, None] + self._t0[:, None] * s
        return np.concatenate((t, n, b, x))

    # -- the closed form past its ends (the outer nodes of centred clamp edges) ---------------
    def _stiffness_outside(self, stiff: _Stiffness, s: Array) -> Array:
        """B or C at arclengths outside [0, span]: the profile's own continuation where it is
        finite and positive, else its value at the nearest end."""
        with np.errstate(all="ignore"):
            try:
                v = np.asarray(stiff(s), dtype=float)
            except (ValueError, ArithmeticError):
                v = np.full(s.shape, np.nan)
        ok = np.isfinite(v) & (v > 0.0)
        if not ok.all():
            v = np.where(ok, v, stiff(np.clip(s, 0.0, self.span)))
        return v

    def continued_centerline(self, s: ArrayLike, rest: bool = False) -> Array:
        """The closed-form (``rest``: rest) centerline at arclengths outside [0, span], (m, 3):
        the same quadratures continued from the nearest end with the stiffness of
        :meth:`_stiffness_outside` (analytic continuation past the clamps). The quadrature from
        an end reaches span/64 · 2^k, the shortest that holds the arclength, and is kept in
        ``continuations``: a point's position depends on the point alone, not on the order of
        the requests."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = np.empty((s.size, 3))
        if s.size and not np.all(np.isfinite(s)):
            raise DerodError(f"s must be finite, got {s[~np.isfinite(s)][0]!r}")
        if rest and self.K0 == 0.0:  # the straight rest line
            return (self._x0[None, :] + s[:, None] * self._t0[None, :]).copy()
        for k, sk in enumerate(s):
            if 0.0 <= sk <= self.span:
                out[k] = (self._rest(np.array([sk]))[9:12, 0] if rest
                          else self._y(np.array([sk]))[9:12, 0])
                continue
            side = "start" if sk < 0 else "end"
            dist = -float(sk) if side == "start" else float(sk) - self.span
            reach = self.span / 64.0
            while reach < dist:
                reach *= 2.0
            key = (side, bool(rest), reach)
            turn = self.continuations.get(key)
            if turn is None:
                turn = self.continuations[key] = self._continuation(side, rest, reach)
            a = self._a_r if rest else self._a
            out[k] = self._centerline_of(turn, a, np.array([float(sk)]))[:, 0]
        return out

    def _continuation(self, side: str, rest: bool, reach: float) -> _Turn:
        """E(s) continued over ``reach`` past the end ``side`` (Theta continued with the
        outside stiffness, anchored at the end's Theta and E)."""
        end = 0.0 if side == "start" else self.span
        lo, hi = (end - reach, end) if side == "start" else (end, end + reach)
        anchor = "hi" if side == "start" else "lo"
        theta_end = float(self._theta(np.array([end]))[0])
        turn = self._rest_turn() if rest else self._turn
        E_end = tuple(float(e[0]) for e in turn(np.array([end])))
        B = self._B
        key = ("outside", side, reach)  # Theta past the end: the stiffness's alone
        prim = self._quadratures.get(key)
        if prim is None or not prim.serves(self._cell_angle_bound()):
            prim = self._quadratures[key] = self._primitive(
                lambda u: self._stiffness_outside(B, u), "B", lo, hi, anchor, theta_end)
        return _Turn(prim, self._omega_r if rest else self._omega, E_end)  # type: ignore[arg-type]

    def rest_centerline(self, s: ArrayLike) -> Array:
        """Rest (unstressed) centerline, (m, 3); starts at x(0) with tangent t(0)."""
        return self._rest(s)[9:12].T.copy()

    def rest_material_frame(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        """Twist-free rest material frame d1° = cos xi n° + sin xi b°, d2° = -sin xi n° +
        cos xi b°, d3° = t°, with the same xi(s) as the deformed rod; each (m, 3)."""
        y = self._rest(s)
        xi = self._y(s)[12]
        c, sn = np.cos(xi)[:, None], np.sin(xi)[:, None]
        t, n, b = y[0:3].T, y[3:6].T, y[6:9].T
        return c * n + sn * b, c * b - sn * n, t.copy()

    def rest_strains(self, s: ArrayLike) -> tuple[Array, Array, Array]:
        """Natural strains k1° = k°F sin xi, k2° = k°F cos xi, k3° = 0 (Eqs. ks0_1..ks0_3)."""
        kf0, xi = self.rest_kF(s), self.xi(s)
        return kf0 * np.sin(xi), kf0 * np.cos(xi), np.zeros(np.shape(xi))
