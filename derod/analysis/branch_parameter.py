"""The parameter λ of a continuation (:mod:`derod.analysis.continuation`): how it enters the
rod and its boundary, and ∂g/∂λ, the derivative of the free generalized forces.

:class:`LoadParameter`: ``end_rotation`` (the fixed angle θ^{N-1} = θ₀ + λ of a clamped end),
``end_force`` (a dead force λ·f̂ on the last node), ``end_displacement`` (the clamp at s = L
translated by λ·d̂) and ``end_turn`` (that clamp turned by λ about an axis through its end
point); for the moving clamps ∂g/∂λ = H_free,fixed · ∂q_fixed/∂λ exactly.
:class:`FamilyParameter`: the value of a family ``value, edges -> (rod, boundary)``
(:mod:`derod.analysis.critical`) at a frozen number of edges, ∂g/∂λ by a central difference.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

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

    def _grad_at(self, rod: Rod, lam: float, lo: int, hi: int) -> np.ndarray:
        r = rod.copy()
        self.apply(r, lam)
        q = r.q
        q[lo:hi] = rod.q[lo:hi]
        r.set_q(q)
        return RodEnergy(r, self.boundary(lam)).evaluate(r.q, 1).grad[lo:hi]

    def dg_dlam(self, rod: Rod, hband_full: np.ndarray, lo: int, hi: int,
                lam: float | None = None, g: np.ndarray | None = None) -> np.ndarray:
        """(g(λ + d) − g(λ − d))/(2d) at the free unknowns of ``rod``: two members more per
        call. Central, because near a bifurcation the bordered system is ill conditioned and
        an O(d) error in this column stalls Newton (measured on fig1a, N = 50)."""
        d = self.rel_step * max(abs(lam), 1.0)
        return (self._grad_at(rod, lam + d, lo, hi) - self._grad_at(rod, lam - d, lo, hi)) / (2 * d)
