"""The parameter λ of a continuation (:mod:`derod.analysis.continuation`): how it enters the
rod and its boundary, and ∂g/∂λ, the derivative of the free generalized forces.

:class:`LoadParameter`: ``end_rotation`` (the held angle θ^{N-1} = θ₀ + λ of a clamped or
sliding end), ``end_force`` (a dead force λ·f̂ at the end point), ``end_displacement`` (the
clamp at s = L
translated by λ·d̂) and ``end_turn`` (that clamp turned by λ about an axis through its end
point); for the moving clamps ∂g/∂λ = H_free,fixed · ∂q_fixed/∂λ exactly.
:class:`FamilyParameter`: the value of a family ``value, edges -> (rod, boundary)``
(:mod:`derod.analysis.critical`) at a frozen number of edges, ∂g/∂λ by a central difference
(with self-contact, the contact part through its exact coupling to the held unknowns).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from derod.energy.contact import build as build_contact
from derod.energy.free_dofs import FreeDofs
from derod.energy.rod_energy import COMPENSATING_LOAD, RodEnergy
from derod.kernels.assemble import band_matvec
from derod.kernels.layout import node_slice, theta_dof
from derod.model.boundary import (
    FRAME_HELD,
    Boundary,
    End,
    axis_angle,
    clamp_edge,
    clamp_frame,
    place_clamp,
)
from derod.model.rod import Rod
from derod.solvers.problem import apply_end_rotations

PARAMS = ("end_rotation", "end_force", "end_displacement", "end_turn")


class LoadParameter:
    """Apply the parameter λ to a rod/boundary and give ∂g/∂λ on the free unknowns."""

    def __init__(self, rod: Rod, boundary: Boundary, param: str,
                 direction: tuple[float, float, float] | None):
        if param not in PARAMS:
            raise ValueError(f"continuation parameter must be one of {PARAMS}, got {param!r}")
        self.param = param
        self.base_boundary = boundary
        n = rod.n_edges
        if direction is None:
            # along the end tangent t (outward at s = L): compressive for a positive value
            # (force and displacement along −t); the turn axis is t itself
            t = rod.nodes[n] - rod.nodes[n - 1]
            t = t / np.linalg.norm(t)
            direction = tuple(t if param == "end_turn" else -t)
        if param == "end_rotation":
            if boundary.end.kind not in FRAME_HELD:
                raise ValueError(f"end_rotation continuation needs a clamped or sliding end "
                                 f"(its frame held), got {boundary.end.kind!r}")
            self.theta_end = float(rod.theta[n - 1])
        elif param in ("end_displacement", "end_turn"):
            e = boundary.end
            if e.kind != "clamp":
                raise ValueError(f"{param} continuation needs a clamped end")
            self.direction = _unit(direction, "displacement direction" if
                                   param == "end_displacement" else "rotation axis")
            placed = apply_end_rotations(rod, boundary)
            self.point, frame = clamp_frame(placed, "end")
            c, sn = np.cos(e.rotation), np.sin(e.rotation)
            d1, d2 = frame[:, 0], frame[:, 1]  # remove the rotation about t applied on top
            self.frame = np.column_stack([c * d1 - sn * d2, sn * d1 + c * d2, frame[:, 2]])
            self.rotation = e.rotation
        else:
            if boundary.end.kind == "clamp":
                raise ValueError("end_force continuation needs a free or pinned end")
            self.direction = _unit(direction, "force direction")

    def _clamp(self, lam: float) -> tuple[np.ndarray, np.ndarray]:
        """(end point, unrotated frame) of the moving clamp at λ."""
        if self.param == "end_displacement":
            return self.point + lam * self.direction, self.frame
        return self.point, axis_angle(lam * self.direction) @ self.frame

    def boundary(self, lam: float) -> Boundary:
        e = self.base_boundary.end
        if self.param == "end_force":
            return replace(self.base_boundary, end=replace(e, force=tuple(lam * self.direction)))
        if self.param in ("end_displacement", "end_turn"):
            pos, frame = self._clamp(lam)
            return replace(self.base_boundary,
                           end=End("clamp", e.rotation, position=tuple(pos), orientation=frame))
        return self.base_boundary

    def apply(self, rod: Rod, lam: float) -> None:
        if self.param == "end_rotation":
            rod.theta[rod.n_edges - 1] = self.theta_end + lam
        elif self.param in ("end_displacement", "end_turn"):
            pos, frame = self._clamp(lam)
            c, sn = np.cos(self.rotation), np.sin(self.rotation)
            d1, d2 = frame[:, 0], frame[:, 1]
            rotated = np.column_stack([c * d1 + sn * d2, -sn * d1 + c * d2, frame[:, 2]])
            place_clamp(rod, "end", pos, rotated, ramp=False)

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, free: FreeDofs,
                coupling=None) -> np.ndarray:
        """∂g/∂λ (n_free,) on the free unknowns ``free``: Tᵀ H v, v = ∂q/∂λ of the held end's
        unknowns (−Tᵀ ∂f/∂λ for an end force); ``coupling`` (a
        :class:`~derod.energy.term.Coupling` off the band, e.g. self-contact between an end
        edge and the rest) adds its Tᵀ C v."""
        n = rod.n_edges
        out = np.zeros(rod.n_dofs)
        if coupling is not None and coupling.vals.size and self.param != "end_force":
            v = self._dq_dlam(rod)
            np.add.at(out, coupling.rows, coupling.vals * v[coupling.cols])
        if self.param == "end_rotation":
            # column c of θ^{N-1}: H[r, c] = band[ku + r − c, c] above the diagonal, and
            # H[c, r] = band[ku + c − r, r] below it (the nodes after it: a slider's x_N)
            c = theta_dof(n - 1)
            ku = hband_full.shape[0] - 1
            for r in range(max(0, c - ku), c):
                out[r] += hband_full[ku + r - c, c]
            for r in range(c + 1, min(rod.n_dofs, c + ku + 1)):
                out[r] += hband_full[ku + c - r, r]
        elif self.param == "end_force":
            out -= self._force_weights(rod)
        else:
            v = self._dq_dlam(rod)
            out += band_matvec(hband_full, v, np.empty_like(v))
        return free.take(out)

    def _force_weights(self, rod: Rod) -> np.ndarray:
        """∂f/∂λ (n_dofs,) of the end force λ·f̂: on the end node, or half on each node of a
        centred end edge (a sliding clamp, a free end with a couple: the force acts at the end
        point, the edge midpoint)."""
        n = rod.n_edges
        w = np.zeros(rod.n_dofs)
        if self.base_boundary.centred[1]:
            w[node_slice(n - 1)] = 0.5 * self.direction
            w[node_slice(n)] = 0.5 * self.direction
        else:
            w[node_slice(n)] = self.direction
        return w

    def _dq_dlam(self, rod: Rod) -> np.ndarray:
        """∂q/∂λ (n_dofs,) of the held end's unknowns (end rotation, displacement or turn)."""
        n = rod.n_edges
        v = np.zeros(rod.n_dofs)
        if self.param == "end_rotation":
            v[theta_dof(n - 1)] = 1.0
        elif self.param == "end_displacement":
            v[node_slice(n - 1)] = self.direction
            v[node_slice(n)] = self.direction
        else:
            point = 0.5 * (rod.nodes[n - 1] + rod.nodes[n])
            v[node_slice(n - 1)] = np.cross(self.direction, rod.nodes[n - 1] - point)
            v[node_slice(n)] = np.cross(self.direction, rod.nodes[n] - point)
            t = rod.nodes[n] - rod.nodes[n - 1]
            v[theta_dof(n - 1)] = float(self.direction @ t) / float(np.linalg.norm(t))
        return v


def _unit(d, what: str) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
        raise ValueError(f"{what} must be a nonzero 3-vector, got {d!r}")
    return d / np.linalg.norm(d)


class FamilyParameter:
    """A family ``value, edges -> (rod, boundary)`` (:mod:`derod.analysis.critical`) at a frozen
    number of edges as a continuation parameter: at λ the rest state, stiffness and the fixed
    unknowns (clamp poses, pinned nodes) are the family's, the free unknowns the branch's.
    ∂g/∂λ by a central difference (step ``rel_step`` · max(|λ|, 1)); g itself is exact."""

    def __init__(self, family, edges: int, name: str, rel_step: float = 1e-5):
        self.family = family
        self.edges = int(edges)
        self.param = name
        self.rel_step = rel_step
        self._cache: dict[float, tuple[Rod, Boundary]] = {}

    def member(self, lam: float) -> tuple[Rod, Boundary]:
        lam = float(lam)
        if lam not in self._cache:
            if len(self._cache) > 16:
                self._cache.pop(next(iter(self._cache)))
            rod, b = self.family(lam, self.edges)
            if rod.n_edges != self.edges:
                raise ValueError(f"the family gave {rod.n_edges} edges at {lam!r}, "
                                 f"expected {self.edges}")
            self._cache[lam] = (rod, b)
        return self._cache[lam]

    def boundary(self, lam: float) -> Boundary:
        return self.member(lam)[1]

    def apply(self, rod: Rod, lam: float) -> None:
        src, b = self.member(lam)
        for name in ("B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist"):
            setattr(rod, name, np.array(getattr(src, name)))
        rod.s_start = src.s_start
        if COMPENSATING_LOAD in src.meta:  # the member's own dead load (helix_critical)
            rod.meta[COMPENSATING_LOAD] = src.meta[COMPENSATING_LOAD]
        rod.closure = src.closure  # a closed rod: rod.twist enters through the frame's closure
        n = rod.n_edges
        for side, end in (("start", b.start), ("end", b.end)):
            if end.kind == "clamp":  # the family's clamped edge: its pose and its length
                i, k, _ = clamp_edge(n, side)
                pos, frame = clamp_frame(src, side)
                place_clamp(rod, side, pos, frame, ramp=False,
                            length=float(np.linalg.norm(src.nodes[k] - src.nodes[i])))
            elif end.kind == "pin":
                k = 0 if side == "start" else n
                rod.nodes[k] = src.nodes[k]
                rod.refresh_frames()

    def _member_state(self, rod: Rod, lam: float, free: FreeDofs, contact: bool) -> Rod:
        """A copy of ``rod`` with the member at ``lam`` applied and the free unknowns
        ``free`` of ``rod`` (and those tied to them); without its self-contact unless
        ``contact``."""
        r = rod.copy()
        if not contact:
            r.meta.pop("contact", None)
        self.apply(r, lam)
        moving = free.positions() >= 0  # the free unknowns and those tied to them
        q = r.q
        q[moving] = rod.q[moving]
        r.set_q(q)
        return r

    def _grad_at(self, rod: Rod, lam: float, free: FreeDofs,
                 contact: bool = True) -> np.ndarray:
        r = self._member_state(rod, lam, free, contact)
        return free.take(RodEnergy(r, self.boundary(lam)).evaluate(r.q, 1).grad)

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, free: FreeDofs,
                lam: float | None = None, coupling=None) -> np.ndarray:
        """(g(λ + d) − g(λ − d))/(2d) (n_free,) at the free unknowns ``free`` of ``rod``: two
        members more per call. Central, because near a bifurcation the bordered system is ill
        conditioned and an O(d) error in this column stalls Newton (measured on fig1a,
        N = 50).

        With self-contact the difference is taken of the rod without it, and the contact
        part is added exactly: λ enters the contact energy through the held unknowns (the
        clamps the member places), C_free,held · ∂q_held/∂λ with C the contact coupling at
        ``rod`` (``coupling``, else evaluated) and ∂q_held/∂λ the difference of the
        members' smooth clamp poses, and through the rest lengths (the pair weights), by the
        difference at fixed positions. The difference of the whole gradient would move the
        clamp nodes by d |∂x/∂λ|, which near contact can carry a pair into the barrier
        (width ĝ) at λ ± d but not at λ: on fig1b's bifurcating branch at L = 8.19, N = 119,
        that tilted the branch tangent from dλ/ds = −0.128 to −0.009 one step before
        contact, and every corrector from it failed."""
        d = self.rel_step * max(abs(lam), 1.0)
        term = build_contact(rod, None)
        if term is None:
            return (self._grad_at(rod, lam + d, free)
                    - self._grad_at(rod, lam - d, free)) / (2 * d)
        out = (self._grad_at(rod, lam + d, free, contact=False)
               - self._grad_at(rod, lam - d, free, contact=False)) / (2 * d)
        plus = self._member_state(rod, lam + d, free, False)
        minus = self._member_state(rod, lam - d, free, False)
        v = (plus.q - minus.q) / (2 * d)  # ∂q/∂λ of the held unknowns (0 on the free ones)
        v[free.positions() >= 0] = 0.0
        if coupling is None:
            r = rod.copy()
            r.refresh_frames()
            coupling = RodEnergy(r, self.boundary(lam)).evaluate(r.q, 2).coupling
        if coupling is not None and coupling.vals.size:
            cv = np.zeros(rod.n_dofs)
            np.add.at(cv, coupling.rows, coupling.vals * v[coupling.cols])
            out += free.take(cv)
        q = np.ascontiguousarray(rod.q, dtype=float)
        weights = []
        for src in (plus, minus):  # the contact gradient with the member's rest lengths
            r = rod.copy()
            r.rest_lengths = np.array(src.rest_lengths)
            grad = np.zeros(rod.n_dofs)
            build_contact(r, None).evaluate(r, q, 1, grad)
            weights.append(free.take(grad))
        out += (weights[0] - weights[1]) / (2 * d)
        return out
