"""The parameter λ of a continuation (:mod:`derod.analysis.continuation`): how it enters the
rod and its boundary, and ∂g/∂λ, the derivative of the free generalized forces.

:class:`LoadParameter`: ``end_rotation`` (the fixed angle θ^{N-1} = θ₀ + λ of a clamped end),
``end_force`` (a dead force λ·f̂ on the last node), ``end_displacement`` (the clamp at s = L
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
from derod.energy.rod_energy import COMPENSATING_LOAD, RodEnergy
from derod.kernels.assemble import band_matvec
from derod.kernels.layout import node_dof, node_slice, theta_dof
from derod.model.boundary import (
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
            if boundary.end.kind != "clamp":
                raise ValueError("end_rotation continuation needs a clamped end")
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
            return replace(self.base_boundary,
                           end=End(e.kind, e.rotation, tuple(lam * self.direction), e.couple))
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

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, lo: int, hi: int,
                coupling=None) -> np.ndarray:
        """∂g/∂λ on the free unknowns [lo, hi): H v, v = ∂q/∂λ of the held end's unknowns
        (−direction for an end force); ``coupling`` (a :class:`~derod.energy.term.Coupling`
        off the band, e.g. self-contact between an end edge and the rest) adds its C v."""
        n = rod.n_edges
        out = np.zeros(hi - lo)
        if coupling is not None and coupling.vals.size and self.param != "end_force":
            v = self._dq_dlam(rod)
            cv = np.zeros(rod.n_dofs)
            np.add.at(cv, coupling.rows, coupling.vals * v[coupling.cols])
            out += cv[lo:hi]
        if self.param == "end_rotation":
            c = theta_dof(n - 1)  # column of θ^{N-1}: H[r, c] for r in [c − 10, c]
            ku = hband_full.shape[0] - 1
            for r in range(max(lo, c - ku), min(hi, c)):
                out[r - lo] += hband_full[ku + r - c, c]
        elif self.param == "end_force":
            node = node_dof(n)
            for k in range(3):
                if lo <= node + k < hi:
                    out[node + k - lo] = -self.direction[k]
        else:
            v = self._dq_dlam(rod)
            out += band_matvec(hband_full, v, np.empty_like(v))[lo:hi]
        return out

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

    def _member_state(self, rod: Rod, lam: float, lo: int, hi: int, contact: bool) -> Rod:
        """A copy of ``rod`` with the member at ``lam`` applied and the free unknowns of
        ``rod``; without its self-contact unless ``contact``."""
        r = rod.copy()
        if not contact:
            r.meta.pop("contact", None)
        self.apply(r, lam)
        q = r.q
        q[lo:hi] = rod.q[lo:hi]
        r.set_q(q)
        return r

    def _grad_at(self, rod: Rod, lam: float, lo: int, hi: int,
                 contact: bool = True) -> np.ndarray:
        r = self._member_state(rod, lam, lo, hi, contact)
        return RodEnergy(r, self.boundary(lam)).evaluate(r.q, 1).grad[lo:hi]

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, lo: int, hi: int,
                lam: float | None = None, g: np.ndarray | None = None,
                coupling=None) -> np.ndarray:
        """(g(λ + d) − g(λ − d))/(2d) at the free unknowns of ``rod``: two members more per
        call. Central, because near a bifurcation the bordered system is ill conditioned and
        an O(d) error in this column stalls Newton (measured on fig1a, N = 50).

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
            return (self._grad_at(rod, lam + d, lo, hi)
                    - self._grad_at(rod, lam - d, lo, hi)) / (2 * d)
        out = (self._grad_at(rod, lam + d, lo, hi, contact=False)
               - self._grad_at(rod, lam - d, lo, hi, contact=False)) / (2 * d)
        plus = self._member_state(rod, lam + d, lo, hi, False)
        minus = self._member_state(rod, lam - d, lo, hi, False)
        v = (plus.q - minus.q) / (2 * d)  # ∂q/∂λ of the held unknowns (0 on the free ones)
        v[lo:hi] = 0.0
        if coupling is None:
            r = rod.copy()
            r.refresh_frames()
            coupling = RodEnergy(r, self.boundary(lam)).evaluate(r.q, 2).coupling
        if coupling is not None and coupling.vals.size:
            cv = np.zeros(rod.n_dofs)
            np.add.at(cv, coupling.rows, coupling.vals * v[coupling.cols])
            out += cv[lo:hi]
        q = np.ascontiguousarray(rod.q, dtype=float)
        weights = []
        for src in (plus, minus):  # the contact gradient with the member's rest lengths
            r = rod.copy()
            r.rest_lengths = np.array(src.rest_lengths)
            grad = np.zeros(rod.n_dofs)
            build_contact(r, None).evaluate(r, q, 1, grad)
            weights.append(grad[lo:hi])
        out += (weights[0] - weights[1]) / (2 * d)
        return out
