"""Conservative end couples on non-clamped ends (docs/physics.md §4, End loads).

:class:`EndCouple` is the potential of one couple; :class:`EndCouples` the term that adds
them (their bending part couples the two nodes of the end edge, inside the band).
"""

from __future__ import annotations

import numpy as np

from derod.energy.term import Term
from derod.kernels.layout import node_dof, node_slice, theta_dof
from derod.model.boundary import Boundary
from derod.model.rod import Rod, _director_normal

#: 1 + t₀·t below which the end tangent counts as reversed (t = −t₀, where the transport
#: from t₀ defining the axial part is singular): the energy is then NaN, which the solvers'
#: line searches reject (a state there is never reported converged)
REVERSED_END = 1e-12


class EndCouple:
    """Conservative couple M on a non-clamped end (docs/physics.md §4, End loads): potential

        V = −|M⊥| φ − (M·t₀) ψ,

    with t₀ the end tangent (start → end direction) where the couple was first applied, M⊥
    the part of M normal to t₀.

    Bending part: φ ∈ (−π, π] the azimuth about the fixed axis ê = M⊥/|M⊥| of the outward end
    edge e (projected on the plane normal to ê), φ = 0 at t₀'s outward direction. φ depends
    on e only through its direction, so the couple stretches nothing; in every planar motion
    about ê the potential is exactly −|M⊥| φ, the continuum's −Mφ (a cantilever under an end
    couple is then an arc of curvature M/B for |φ| < π). In 3-D it is the moment of a torque
    about the fixed axis ê transmitted through the tangent's azimuth: it is M⊥ while t ⊥ ê
    and always normal to t (no twisting work).

    Axial part: ψ the angle about the current end tangent t from P_{t₀→t}(d1₀) to the end
    edge's material director d1 (P the minimal rotation, d1₀ ⊥ t₀ fixed by t₀ alone), a
    function of the configuration: ψ = θ + δ with θ the edge's twist angle (it carries the
    winding) and δ ∈ (−π, π] the angle about t from P_{t₀→t}(d1₀) to the edge's reference
    director P_{u→t}(a) (transported in time from the stored frame (u, a)). The work of M·t₀
    on the end rotation is then path independent: the potential of Ziegler's
    semi-tangential couple to second order about t = t₀ (ψ = ω·t₀ + O(3), ω the end
    frame's rotation vector): critical M L/B = π for a cantilever. Singular only at t = −t₀
    (the energy is NaN there, :data:`REVERSED_END`). t₀ comes from the model, not the start
    (:func:`couple_tangents`).
    """

    def __init__(self, couple: np.ndarray, t0: np.ndarray, outward: float):
        self.axial = float(couple @ t0)
        perp = couple - self.axial * t0
        self.m = float(np.linalg.norm(perp))
        self.u = self.v = None
        self.t0 = np.asarray(t0, dtype=float)
        self.d0 = _director_normal(self.t0)  # d1₀: fixed by t₀ alone
        if self.m > 0.0:
            e_hat = perp / self.m
            u = outward * t0  # outward direction at the start of the loading: φ = 0
            self.u = u - (u @ e_hat) * e_hat
            self.u /= np.linalg.norm(self.u)
            self.v = np.cross(e_hat, self.u)

    def twist(self, e: np.ndarray, u: np.ndarray, a: np.ndarray, want: int):
        """(δ, ∂δ/∂e (3,), ∂²δ/∂e² (3, 3)) for the end edge e (start → end direction) whose
        stored reference frame is (u, a): δ ∈ (−π, π] the angle about t = e/|e| from
        P_{t₀→t}(d1₀) to P_{u→t}(a), so that ψ = θ + δ. With μ_v = (v × t)/(|e| (1 + v·t)),
        the twist rate about t of a director transported from v, ∂δ/∂e = μ_{t₀} − μ_u (the
        reference twist's gradient with a fixed first edge t₀, docs/physics.md §3), and the
        Hessian is the difference of the Jacobians of μ (symmetric: δ is a function).
        NaN at t = −t₀."""
        n = float(np.linalg.norm(e))
        t = e / n
        if 1.0 + float(self.t0 @ t) <= REVERSED_END:
            nan = float("nan")
            return nan, np.full(3, nan), np.full((3, 3), nan)
        B = _transport(self.t0, t, self.d0)
        A = _transport(u, t, a)
        delta = float(np.arctan2(np.cross(B, A) @ t, B @ A))
        if want == 0:
            return delta, None, None
        g0, H0 = _twist_rate(self.t0, t, n, want)
        gu, Hu = _twist_rate(u, t, n, want)
        if want == 1:
            return delta, g0 - gu, None
        return delta, g0 - gu, H0 - Hu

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


def _transport(v: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """P_{v→t}(x), the minimal rotation taking the unit vector v to t (docs/physics.md §3)."""
    b = np.cross(v, t)
    return float(v @ t) * x + np.cross(b, x) + float(b @ x) * b / (1.0 + float(v @ t))


def _twist_rate(v: np.ndarray, t: np.ndarray, n: float, want: int):
    """μ = (v × t)/(n (1 + v·t)) (3,) and, for want ≥ 2, its Jacobian ∂μ/∂e (3, 3), e = n t:
    the rate (per unit change of e) of the rotation about t of a director transported from
    the fixed unit vector v to t."""
    w = np.cross(v, t)
    c1 = 1.0 + float(v @ t)
    mu = w / (n * c1)
    if want < 2:
        return mu, None
    proj = np.eye(3) - np.outer(t, t)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    J = (vx @ proj - np.outer(w, t) - np.outer(w, proj @ v) / c1) / (n * n * c1)
    return mu, J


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
            if c.axial != 0.0:
                # the axial part −(M·t₀)(θ + δ(e)); e_edge = ±e runs start → end
                j, sgn = min(outer, inner), (1.0 if outer > inner else -1.0)
                d, gd, Hd = c.twist(sgn * e, rod.ref_tangents[j], rod.ref_directors[j], want)
                V -= c.axial * d
                if want >= 1:
                    g = g - c.axial * sgn * gd  # d/de of δ(sgn e) = sgn ∂δ
                if want >= 2:
                    H = H - c.axial * Hd  # sgn² = 1
            total += V - c.axial * float(q[theta])
            if want >= 1:
                grad[theta] -= c.axial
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
