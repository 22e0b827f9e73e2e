"""Conservative end couples on non-clamped ends (docs/physics.md §7).

:class:`EndCouple` is the potential of one couple; :class:`EndCouples` the term that adds
them (their bending part couples the two nodes of the end edge, inside the band).
"""

from __future__ import annotations

import numpy as np

from derod.energy.term import Term
from derod.kernels.layout import node_dof, node_slice, theta_dof
from derod.model.boundary import Boundary
from derod.model.rod import Rod


class EndCouple:
    """Conservative couple M on a non-clamped end (docs/physics.md §7): potential

        V = −|M⊥| φ − (M·t₀) ψ_end,

    with t₀ the end tangent (start → end direction) where the couple was first applied, M⊥
    the part of M normal to t₀, and φ ∈ (−π, π] the azimuth about the fixed axis
    ê = M⊥/|M⊥| of the outward end edge e (projected on the plane normal to ê), φ = 0 at t₀'s
    outward direction. φ depends on e only through its direction, so the couple stretches
    nothing; in every planar motion about ê the potential is exactly −|M⊥| φ, the continuum's
    −Mφ (a cantilever under an end couple is then an arc of curvature M/B for |φ| < π). In
    3-D the bending part is the moment of a torque about the fixed axis ê transmitted through
    the tangent's azimuth: it is M⊥ while t ⊥ ê and always normal to t (no twisting work).
    The axial part −(M·t₀)θ acts on the end edge's twist angle: its first variation is a torque
    (M·t₀) about the current end tangent; its Hessian, in the chart of the current reference
    frame, is that of −(M·t₀) ω·t₀ (ω the rotation vector of the end frame, θ = ω·t₀ + O(3)):
    the semi-tangential couple, critical M L/B = π for a cantilever. Off t₀, θ alone is no
    function of the end frame (it is measured from a reference frame transported in time,
    which has holonomy): the axial potential is −(M·t₀)ψ, ψ = θ + const + Ω in the chart of
    the reference tangent, and :meth:`axial` adds the holonomy term −(M·t₀)Ω. t₀ comes from
    the model, not the start (:func:`couple_tangents`).
    """

    def __init__(self, couple: np.ndarray, t0: np.ndarray, outward: float):
        self.t0 = np.asarray(t0, dtype=float)
        self.axial_moment = float(couple @ t0)
        perp = couple - self.axial_moment * t0
        self.m = float(np.linalg.norm(perp))
        self.u = self.v = None
        if self.m > 0.0:
            e_hat = perp / self.m
            u = outward * t0  # outward direction at the start of the loading: φ = 0
            self.u = u - (u @ e_hat) * e_hat
            self.u /= np.linalg.norm(self.u)
            self.v = np.cross(e_hat, self.u)

    def bend(self, e: np.ndarray, want: int):
        """(V, dV/de (3,), d²V/de² (3, 3)) of the bending part for the outward edge e."""
        if self.m == 0.0:
            return 0.0, np.zeros(3), np.zeros((3, 3))
        p1, p2 = float(e @ self.u), float(e @ self.v)
        V = -self.m * float(np.arctan2(p2, p1))
        if want == 0:
            return V, None, None
        rho2 = p1 * p1 + p2 * p2
        g = -self.m * (p1 * self.v - p2 * self.u) / rho2
        if want == 1:
            return V, g, None
        A = np.vstack([self.u, self.v])  # (2, 3)
        h2 = np.array([[2 * p1 * p2, p2 * p2 - p1 * p1],
                       [p2 * p2 - p1 * p1, -2 * p1 * p2]]) / (rho2 * rho2)
        return V, g, -self.m * (A.T @ h2 @ A)

    def axial(self, e: np.ndarray, t_ref: np.ndarray, want: int):
        """(V, dV/de (3,), d²V/de² (3, 3)) of the holonomy part of the axial potential for the
        outward edge e (start → end direction) in the chart of the reference tangent t_ref.

        The axial potential is −(M·t₀) ψ, ψ the angle of the end director d1 from P(t₀→t) u₀ (P
        the minimal rotation, u₀ ⊥ t₀ fixed): a function of the end frame alone. With the
        reference director a transported in time from t_ref, ψ = θ + β_ref + Ω(t₀, t_ref, t),
        Ω the signed area of the geodesic triangle (the holonomy of the loop t₀ → t_ref → t →
        t₀; Van Oosterom–Strackee: tan(Ω/2) = t₀·(t_ref × t) / (1 + t₀·t_ref + t_ref·t +
        t·t₀)), β_ref constant in the chart. −(M·t₀)(θ + β_ref) is the part on the angle; this
        is −(M·t₀) Ω, which vanishes at t = t_ref (the energy of the current state is
        unchanged) and, at t_ref = t₀, identically (the semi-tangential Hessian is kept)."""
        if self.axial_moment == 0.0:
            return 0.0, np.zeros(3), np.zeros((3, 3))
        t0, ma = self.t0, self.axial_moment
        ln = float(np.linalg.norm(e))
        t = e / ln
        gn = np.cross(t0, t_ref)  # N = gn·t
        gd = t0 + t_ref  # D = 1 + t₀·t_ref + gd·t
        num = float(gn @ t)
        den = 1.0 + float(t0 @ t_ref) + float(gd @ t)
        V = -2.0 * ma * float(np.arctan2(num, den))
        if want == 0:
            return V, None, None
        rho = num * num + den * den
        g_t = -2.0 * ma * (den * gn - num * gd) / rho  # dV/dt, t taken in R³
        P = (np.eye(3) - np.outer(t, t)) / ln
        g = P @ g_t
        if want == 1:
            return V, g, None
        f_nn, f_dd, f_nd = -2.0 * num * den / rho**2, 2.0 * num * den / rho**2, \
            (num * num - den * den) / rho**2
        H_t = -2.0 * ma * (f_nn * np.outer(gn, gn) + f_dd * np.outer(gd, gd)
                           + f_nd * (np.outer(gn, gd) + np.outer(gd, gn)))
        gt = float(g_t @ t)
        curv = (-np.outer(g_t, t) - np.outer(t, g_t) - gt * np.eye(3)
                + 3.0 * gt * np.outer(t, t)) / ln**2  # Σ_k (dV/dt_k) ∂²t_k/∂e²
        return V, g, P @ H_t @ P + curv


class EndCouples(Term):
    """The end couples of a boundary: a list of (couple, outer node, inner node, angle dof)."""

    name = "end_couples"
    parts = ("load",)

    def __init__(self, couples: list[tuple[EndCouple, int, int, int]]):
        self.couples = couples

    def add(self, rod, q, want, grad, hband, parts):
        total = 0.0
        for c, outer, inner, theta in self.couples:
            e = q[node_slice(outer)] - q[node_slice(inner)]
            V, g, H = c.bend(e, want)
            # the axial part on the edge direction (start → end) in the chart of its reference
            # tangent; the outward edge e is that direction at the end, its opposite at the start
            j = min(outer, inner)
            sign = 1.0 if outer > inner else -1.0
            Va, ga, Ha = c.axial(sign * e, rod.ref_tangents[j], want)
            V += Va
            if want >= 1:
                g = g + sign * ga
            if want >= 2:
                H = H + Ha
            total += V - c.axial_moment * float(q[theta])
            if want >= 1:
                grad[theta] -= c.axial_moment
                grad[node_slice(outer)] += g
                grad[node_slice(inner)] -= g
            if want >= 2:
                ku = hband.shape[0] - 1
                lo_, hi_ = node_dof(min(outer, inner)), node_dof(max(outer, inner))
                for a in range(3):
                    for b in range(3):
                        for r0, c0, sgn in ((lo_, lo_, 1.0), (hi_, hi_, 1.0), (lo_, hi_, -1.0)):
                            i, j = r0 + a, c0 + b
                            if i <= j:
                                hband[ku + i - j, j] += sgn * H[a, b]
        parts["load"] = parts.get("load", 0.0) + total


def build(rod, boundary) -> EndCouples | None:
    """(couple, outer node, inner node, angle dof) for each loaded end; None without any.

    The reference tangent t₀ of each couple is taken at the first application and kept in
    ``rod.meta["couple_tangents"]``, so copies and later evaluations share one potential.
    """
    n = rod.n_edges
    if rod.closed:
        return None
    if not any(any(e.couple) for e in (boundary.start, boundary.end)):
        return None
    saved = couple_tangents(rod, boundary)
    out = []
    for side, end, outer, inner, theta in (
        ("start", boundary.start, 0, 1, theta_dof(0)),
        ("end", boundary.end, n, n - 1, theta_dof(n - 1)),
    ):
        if not any(end.couple):
            continue
        t0 = np.asarray(saved[side])
        outward = 1.0 if side == "end" else -1.0
        out.append((EndCouple(np.asarray(end.couple), t0, outward), outer, inner, theta))
    return EndCouples(out)


def couple_tangents(rod: Rod, boundary: Boundary) -> dict[str, tuple]:
    """The reference tangents t₀ of the end couples of ``boundary``, {side: (3,)}: those
    recorded in ``rod.meta["couple_tangents"]``, and for a loaded end not yet recorded its
    end tangent (start → end direction) in ``rod`` now, which is then recorded there. The
    tangent defines the couple (its split into axial and bending parts), so it must come from
    the model, not from a perturbed start: the scene path records it on the unperturbed rod
    (:func:`derod.scene.setup.setup`); the API records it on the rod first solved."""
    saved = dict(rod.meta.get("couple_tangents", {}))
    if rod.closed:
        return saved
    n = rod.n_edges
    for side, end, outer, inner in (("start", boundary.start, 0, 1),
                                    ("end", boundary.end, n, n - 1)):
        if any(end.couple) and side not in saved:
            e = rod.nodes[outer] - rod.nodes[inner]
            sign = 1.0 if side == "end" else -1.0
            saved[side] = tuple(float(c) for c in sign * e / np.linalg.norm(e))
    if saved:
        rod.meta["couple_tangents"] = saved
    return saved
