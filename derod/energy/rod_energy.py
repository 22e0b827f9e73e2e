"""Energy, gradient and banded Hessian of a rod with its end loads (calls the kernels).

:class:`RodEnergy` binds a rod's parameters and loads and evaluates at unknowns ``q`` for
the reference frames stored in the rod; buffers are allocated once and reused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.errors import DerodError
from derod.kernels.assemble import assemble_auto, band_matvec
from derod.kernels.layout import CLOSED_HALF_BANDWIDTH, HALF_BANDWIDTH, unpack_q
from derod.kernels.periodic import assemble_closed
from derod.model.boundary import Boundary
from derod.model.rod import Rod


@dataclass
class Evaluation:
    """Energy parts, gradient (n_dofs,) and symmetric upper band (11, n_dofs) (or None)."""

    energy: float
    bend: float
    twist: float
    stretch: float
    work: float  # potential of the dead loads (−work done)
    grad: np.ndarray
    hband: np.ndarray | None
    ref_twist: np.ndarray


def check_kernel_sizes(rod: Rod, q: np.ndarray | None = None) -> None:
    """DerodError unless every array the kernels index is float64 of the size they assume.

    The kernels do not check bounds: a short ``ref_twist`` or ``C`` would be read and written
    past its end. For N = ``rod.n_edges``: per edge (N,), per interior vertex (N-1,) or
    (N-1, 4), frames (N, 3), and ``q`` (4N+3,).
    """
    n = rod.n_edges
    if rod.nodes.ndim != 2 or rod.nodes.shape[1] != 3 or n < (3 if rod.closed else 1):
        raise DerodError(f"rod arrays: nodes must have shape ({'N' if rod.closed else 'N+1'}, "
                         f"3), got {rod.nodes.shape}")
    nv = rod.n_vertices
    want = {"nodes": (rod.n_nodes, 3), "theta": (n,), "B": (n,), "C": (n,), "EA": (n,),
            "rest_lengths": (n,), "rest_kappa": (nv, 4), "rest_twist": (nv,),
            "ref_tangents": (n, 3), "ref_directors": (n, 3), "ref_twist": (nv,)}
    if rod.B2 is not None:
        want["B2"] = (n,)
    arrays = {k: getattr(rod, k) for k in want}
    if q is not None:
        want["q"] = (rod.n_dofs,)
        arrays["q"] = q
    for key, shape in want.items():
        a = arrays[key]
        if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != shape:
            got = (f"{a.dtype} {a.shape}" if isinstance(a, np.ndarray)
                   else type(a).__name__)
            raise DerodError(f"rod arrays: {key} must be float64 of shape {shape} for "
                             f"{n} edges, got {got}")


class EndCouple:
    """Conservative couple M on a non-clamped end (docs/physics.md §7): potential

        V = −|M⊥| φ − (M·t₀) θ_end,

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
    the semi-tangential couple, critical M L/B = π for a cantilever. It is a potential only
    while the end tangent stays along t₀ (θ is measured from a reference frame transported in
    time, which has holonomy). t₀ comes from the model, not the start
    (:func:`couple_tangents`).
    """

    def __init__(self, couple: np.ndarray, t0: np.ndarray, outward: float):
        self.axial = float(couple @ t0)
        perp = couple - self.axial * t0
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


class RodEnergy:
    """Total potential energy of ``rod`` under ``boundary`` (elastic energy + end loads)."""

    def __init__(self, rod: Rod, boundary: Boundary):
        check_kernel_sizes(rod)
        boundary.check(rod.n_edges, rod.closed)
        self.rod = rod
        self.boundary = boundary
        n = rod.n_dofs
        self._grad = np.zeros(n)
        ku = CLOSED_HALF_BANDWIDTH if rod.closed else HALF_BANDWIDTH
        self._hband = np.zeros((ku + 1, n))
        self._ref = np.zeros(rod.n_vertices)
        self._parts = np.zeros(3)
        self._load = self._load_vector()
        self._couples = self._end_couples()

    def _load_vector(self) -> np.ndarray:
        """Generalized dead forces f: the end forces at the end points and the distributed
        load lumped on every node, f_i = w_i q(s_i) (weights :meth:`Boundary.load_weights`,
        s_i the rest arclengths). Their potential is −f·q: linear, so its gradient is −f and
        its Hessian zero (docs/physics.md §4)."""
        return load_vector(self.rod, self.boundary)

    def _end_couples(self) -> list[tuple[EndCouple, int, int, int]]:
        """(couple, outer node, inner node, angle dof, sign of θ) for each loaded end.

        The reference tangent t₀ of each couple is taken at the first application and kept in
        ``rod.meta["couple_tangents"]``, so copies and later evaluations share one potential.
        """
        rod, n = self.rod, self.rod.n_edges
        if rod.closed:
            return []
        saved = couple_tangents(rod, self.boundary)
        out = []
        for side, end, outer, inner, theta in (
            ("start", self.boundary.start, 0, 1, 3),
            ("end", self.boundary.end, n, n - 1, 4 * n - 1),
        ):
            if not any(end.couple):
                continue
            t0 = np.asarray(saved[side])
            outward = 1.0 if side == "end" else -1.0
            out.append((EndCouple(np.asarray(end.couple), t0, outward), outer, inner, theta))
        return out

    def _couple_terms(self, q: np.ndarray, want: int) -> float:
        """Add the couples' gradient and Hessian into the buffers; their potential."""
        total = 0.0
        for c, outer, inner, theta in self._couples:
            e = q[4 * outer : 4 * outer + 3] - q[4 * inner : 4 * inner + 3]
            V, g, H = c.bend(e, want)
            total += V - c.axial * float(q[theta])
            if want >= 1:
                self._grad[theta] -= c.axial
                self._grad[4 * outer : 4 * outer + 3] += g
                self._grad[4 * inner : 4 * inner + 3] -= g
            if want >= 2:
                ku = self._hband.shape[0] - 1
                lo_, hi_ = min(outer, inner), max(outer, inner)
                for a in range(3):
                    for b in range(3):
                        for r0, c0, sgn in ((4 * lo_, 4 * lo_, 1.0), (4 * hi_, 4 * hi_, 1.0),
                                            (4 * lo_, 4 * hi_, -1.0)):
                            i, j = r0 + a, c0 + b
                            if i <= j:
                                self._hband[ku + i - j, j] += sgn * H[a, b]
        return total

    def evaluate(self, q: np.ndarray, want: int = 2) -> Evaluation:
        """want: 0 energy, 1 + gradient, 2 + Hessian. Arrays are reused between calls."""
        r = self.rod
        check_kernel_sizes(r, q)
        if self._grad.shape != q.shape:
            raise DerodError(f"rod arrays: the rod has {r.n_edges} edges but this energy was "
                             f"built for {(self._grad.size - 3) // 4}")
        B1, B2 = r.bending_pair()
        if r.closed:  # no ends: no loads, no couples (Boundary.check)
            e = assemble_closed(
                q, r.ref_tangents, r.ref_directors, r.ref_twist, r.rest_lengths, B1, B2, r.C,
                r.EA, r.rest_kappa, r.rest_twist, float(r.closure), want, self._grad,
                self._hband, self._ref, self._parts)
            return Evaluation(
                energy=e, bend=self._parts[0], twist=self._parts[1], stretch=self._parts[2],
                work=0.0, grad=self._grad if want >= 1 else None,
                hband=self._hband if want >= 2 else None, ref_twist=self._ref)
        e = assemble_auto(
            q, r.ref_tangents, r.ref_directors, r.ref_twist, r.rest_lengths, B1, B2, r.C, r.EA,
            r.rest_kappa, r.rest_twist, want, self._grad, self._hband, self._ref, self._parts,
        )
        work = -float(self._load @ q)
        if want >= 1:
            self._grad -= self._load
        if self._couples:
            work += self._couple_terms(q, want)
        return Evaluation(
            energy=e + work, bend=self._parts[0], twist=self._parts[1],
            stretch=self._parts[2], work=work,
            grad=self._grad if want >= 1 else None,
            hband=self._hband if want >= 2 else None, ref_twist=self._ref,
        )

    def hess_matvec(self, hband: np.ndarray, x: np.ndarray) -> np.ndarray:
        return band_matvec(hband, x, np.empty_like(x))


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


#: ``rod.meta`` key of a dead generalized load (n_dofs,) on positions and angles that makes a
#: sampled closed form an exact discrete equilibrium (docs/physics.md §6, *The helix's own
#: critical points*; :func:`derod.analysis.helix_critical.compensate`)
COMPENSATING_LOAD = "compensating_load"


def load_vector(rod: Rod, boundary: Boundary) -> np.ndarray:
    """The generalized dead forces f (n_dofs,) of ``boundary`` on ``rod`` (see
    :meth:`RodEnergy._load_vector`), zero on the angles, plus the compensating load
    ``rod.meta[COMPENSATING_LOAD]`` if the rod carries one."""
    n = rod.n_edges
    f = np.zeros(rod.n_dofs)
    extra = rod.meta.get(COMPENSATING_LOAD)
    if extra is not None:
        extra = np.asarray(extra, dtype=float)
        if extra.shape != f.shape:
            raise DerodError(f"rod.meta[{COMPENSATING_LOAD!r}] has shape {extra.shape}, the rod "
                             f"has {rod.n_dofs} unknowns")
        f += extra
    if rod.closed:  # no ends, no distributed load (Boundary.check)
        return f
    # the end force acts at the end point: the end node, or the midpoint of a centred end
    # edge (half on each of its nodes: the potential −F·(x_a + x_b)/2)
    for end, nodes, centred in ((boundary.start, (0, 1), boundary.centred[0]),
                                (boundary.end, (n, n - 1), boundary.centred[1])):
        on = nodes if centred else nodes[:1]
        for node in on:
            f[4 * node : 4 * node + 3] += np.asarray(end.force) / len(on)
    if boundary.load is not None:
        fx, _ = unpack_q(f)
        fx += lumped_load(rod, boundary)
    return f


def lumped_load(rod: Rod, boundary: Boundary) -> np.ndarray:
    """w_i q(s_i) (N+1, 3): the distributed load lumped on the nodes (zeros without one);
    q is evaluated only where the weight is positive (not at the outer node of a centred
    clamp, which lies outside [0, L])."""
    out = np.zeros((rod.n_nodes, 3))
    if boundary.load is None:
        return out
    w = boundary.load_weights(rod.rest_lengths)
    inside = w > 0
    out[inside] = w[inside, None] * boundary.load.values(rod.arclength_nodes()[inside])
    return out


def dense_from_band(hband: np.ndarray) -> np.ndarray:
    """Dense symmetric matrix from the upper band (tests and small problems only)."""
    ku = hband.shape[0] - 1
    n = hband.shape[1]
    H = np.zeros((n, n))
    for d in range(ku + 1):
        idx = np.arange(d, n)
        H[idx - d, idx] = hband[ku - d, idx]
        H[idx, idx - d] = hband[ku - d, idx]
    return H


def end_reactions(rod: Rod, boundary: Boundary) -> dict[str, np.ndarray]:
    """Force and moment that each supported end exerts on the rod.

    At a support the reaction on a fixed node is R_k = ∂E/∂x_k − f_k (equilibrium of that
    node under the elastic forces and the dead load f_k lumped on it), and
    on a clamp's fixed angle the moment ∂E/∂θ about the edge tangent; a pin takes no moment.
    Returns ``start_force``, ``start_moment``, ``end_force``, ``end_moment``, moments about the
    clamp point (the midpoint of the centred clamp edge, s = 0 or s = L, docs/physics.md §4)
    or the pinned node; NaN vectors for free ends. For a rod in equilibrium the end values are the
    internal force and moment at s = L, the start values minus those at s = 0.
    """
    if rod.closed:
        raise DerodError("end reactions: a closed rod has no ends")
    rod = rod.copy()
    rod.refresh_frames()  # the moment (∂E/∂θ) t needs the frames at this configuration
    ev = RodEnergy(rod, Boundary()).evaluate(rod.q, 1)
    g = ev.grad - load_vector(rod, boundary)  # ∂E/∂q − f: what the supports must supply
    n = rod.n_edges
    t = rod.tangents()
    out: dict[str, np.ndarray] = {}
    for name, end, nodes, theta, edge in (
        ("start", boundary.start, (0, 1), 3, 0),
        ("end", boundary.end, (n - 1, n), 4 * n - 1, n - 1),
    ):
        if end.kind == "free":
            out[f"{name}_force"] = np.full(3, np.nan)
            out[f"{name}_moment"] = np.full(3, np.nan)
            continue
        if end.kind == "pin":
            k = nodes[0] if name == "start" else nodes[1]
            out[f"{name}_force"] = g[4 * k : 4 * k + 3].copy()
            out[f"{name}_moment"] = np.zeros(3)
            continue
        force = np.zeros(3)
        moment = g[theta] * t[edge]
        point = 0.5 * (rod.nodes[nodes[0]] + rod.nodes[nodes[1]])
        for k in nodes:
            r = g[4 * k : 4 * k + 3]
            force += r
            moment += np.cross(rod.nodes[k] - point, r)
        out[f"{name}_force"] = force
        out[f"{name}_moment"] = moment
    return out
