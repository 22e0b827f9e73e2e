"""Energy, gradient and banded Hessian of a rod with its dead loads (calls the kernels).

:class:`RodEnergy` binds a rod's parameters and loads and evaluates at unknowns ``q`` for
the reference frames stored in the rod; buffers are allocated once and reused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.kernels.assemble import assemble_auto, band_matvec
from derod.kernels.layout import HALF_BANDWIDTH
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


class RodEnergy:
    """Total potential energy of ``rod`` under ``boundary`` (elastic energy + dead loads)."""

    def __init__(self, rod: Rod, boundary: Boundary):
        boundary.check(rod.n_edges)
        self.rod = rod
        self.boundary = boundary
        n = rod.n_dofs
        self._grad = np.zeros(n)
        self._hband = np.zeros((HALF_BANDWIDTH + 1, n))
        self._ref = np.zeros(rod.n_edges - 1)
        self._parts = np.zeros(3)
        self._load = self._load_vector()

    def _load_vector(self) -> np.ndarray:
        """Generalized dead loads f: the load potential is −f·q (linear in q)."""
        rod, n = self.rod, self.rod.n_edges
        f = np.zeros(rod.n_dofs)
        for end, node, other, theta in (
            (self.boundary.start, 0, 1, 3),
            (self.boundary.end, n, n - 1, 4 * n - 1),
        ):
            if not end.loaded:
                continue
            force = np.asarray(end.force)
            f[4 * node : 4 * node + 3] += force
            couple = np.asarray(end.couple)
            e = rod.nodes[node] - rod.nodes[other]  # end edge pointing out of the rod
            t = e / np.linalg.norm(e)
            axial = couple @ t
            f[theta] += axial if node == n else -axial
            perp = couple - axial * t
            pair = np.cross(perp, e) / (e @ e)  # e × pair = perp
            f[4 * node : 4 * node + 3] += pair
            f[4 * other : 4 * other + 3] -= pair
        return f

    def evaluate(self, q: np.ndarray, want: int = 2) -> Evaluation:
        """want: 0 energy, 1 + gradient, 2 + Hessian. Arrays are reused between calls."""
        r = self.rod
        e = assemble_auto(
            q, r.ref_tangents, r.ref_directors, r.ref_twist, r.rest_lengths, r.B, r.C, r.EA,
            r.rest_kappa, r.rest_twist, want, self._grad, self._hband, self._ref, self._parts,
        )
        work = -float(self._load @ q)
        if want >= 1:
            self._grad -= self._load
        return Evaluation(
            energy=e + work, bend=self._parts[0], twist=self._parts[1],
            stretch=self._parts[2], work=work,
            grad=self._grad if want >= 1 else None,
            hband=self._hband if want >= 2 else None, ref_twist=self._ref,
        )

    def hess_matvec(self, hband: np.ndarray, x: np.ndarray) -> np.ndarray:
        return band_matvec(hband, x, np.empty_like(x))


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
    """Force and moment that each clamped end exerts on the rod (elastic forces only).

    At a clamp the reaction on a fixed node is R_k = ∂E/∂x_k (equilibrium of that node), and
    on the fixed angle the moment ∂E/∂θ about the edge tangent. Returns ``start_force``,
    ``start_moment``, ``end_force``, ``end_moment``, moments about the clamp point (the
    midpoint of the centred clamp edge, s = 0 or s = L, docs/physics.md §4); NaN
    vectors for ends that are not clamped. For a rod in equilibrium the end values are the
    internal force and moment at s = L, the start values minus those at s = 0.
    """
    rod = rod.copy()
    rod.refresh_frames()  # the moment (∂E/∂θ) t needs the frames at this configuration
    ev = RodEnergy(rod, Boundary()).evaluate(rod.q, 1)
    g = ev.grad
    n = rod.n_edges
    t = rod.tangents()
    out: dict[str, np.ndarray] = {}
    for name, end, nodes, theta, edge in (
        ("start", boundary.start, (0, 1), 3, 0),
        ("end", boundary.end, (n - 1, n), 4 * n - 1, n - 1),
    ):
        if end.kind != "clamp":
            out[f"{name}_force"] = np.full(3, np.nan)
            out[f"{name}_moment"] = np.full(3, np.nan)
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
