"""Energy, gradient and Hessian of a rod with its loads: the sum of its terms.

:class:`RodEnergy` binds a rod's parameters and loads, builds the terms that apply
(:mod:`derod.energy.registry`; the interface: :mod:`derod.energy.term`) and evaluates their
sum at unknowns ``q`` for the reference frames stored in the rod; buffers are allocated once
and reused. The Hessian is a band plus, when a term couples distant unknowns, a sparse
:class:`~derod.energy.term.Coupling`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.energy.dead_loads import COMPENSATING_LOAD, load_vector, lumped_load
from derod.energy.elastic import Elastic
from derod.energy.end_couples import EndCouple, couple_tangents
from derod.energy.registry import build_terms
from derod.energy.term import Coupling, Term
from derod.errors import DerodError
from derod.kernels.assemble import band_matvec
from derod.kernels.layout import (
    CLOSED_HALF_BANDWIDTH,
    HALF_BANDWIDTH,
    node_slice,
    theta_dof,
)
from derod.model.boundary import Boundary
from derod.model.rod import Rod

__all__ = ["COMPENSATING_LOAD", "Coupling", "EndCouple", "Evaluation", "RodEnergy", "Term",
           "check_kernel_sizes", "couple_tangents", "dense_from_band", "end_reactions",
           "load_vector", "lumped_load"]


@dataclass
class Evaluation:
    """Energy, its parts by name (``parts``: bend, twist, stretch from the elastic term,
    load from the dead loads and couples, and those of any other term), gradient (n_dofs,)
    or None, symmetric upper band (ku + 1, n_dofs) or None, and the Hessian entries outside
    the band (``coupling``, None when no term has any)."""

    energy: float
    parts: dict[str, float]
    grad: np.ndarray | None
    hband: np.ndarray | None
    ref_twist: np.ndarray
    coupling: Coupling | None = None

    @property
    def bend(self) -> float:
        return self.parts.get("bend", 0.0)

    @property
    def twist(self) -> float:
        return self.parts.get("twist", 0.0)

    @property
    def stretch(self) -> float:
        return self.parts.get("stretch", 0.0)

    @property
    def work(self) -> float:
        """Potential of the dead loads and couples (−work done)."""
        return self.parts.get("load", 0.0)

    @work.setter
    def work(self, value: float) -> None:
        self.parts["load"] = float(value)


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


class RodEnergy:
    """Total potential energy of ``rod`` under ``boundary``: the sum of its terms.

    ``terms``: the terms of :func:`derod.energy.registry.build_terms` (elastic first), plus
    ``extra`` ones given here (:class:`~derod.energy.term.Term` instances).
    """

    def __init__(self, rod: Rod, boundary: Boundary, extra: tuple[Term, ...] = ()):
        check_kernel_sizes(rod)
        boundary.check(rod.n_edges, rod.closed)
        self.rod = rod
        self.boundary = boundary
        self._n_edges = rod.n_edges
        n = rod.n_dofs
        self._grad = np.zeros(n)
        ku = CLOSED_HALF_BANDWIDTH if rod.closed else HALF_BANDWIDTH
        self._hband = np.zeros((ku + 1, n))
        self.terms: list[Term] = build_terms(rod, boundary) + list(extra)
        if not self.terms or not isinstance(self.terms[0], Elastic):
            raise DerodError("energy terms: the elastic term must come first (its kernel "
                             f"writes the buffers), got {[t.name for t in self.terms]}")
        self._ref = self.terms[0].ref_twist

    def evaluate(self, q: np.ndarray, want: int = 2) -> Evaluation:
        """want: 0 energy, 1 + gradient, 2 + Hessian. Arrays are reused between calls."""
        r = self.rod
        check_kernel_sizes(r, q)
        if self._grad.shape != q.shape:
            raise DerodError(f"rod arrays: the rod has {r.n_edges} edges but this energy was "
                             f"built for {self._n_edges}")
        parts: dict[str, float] = {}
        for term in self.terms:
            term.add(r, q, want, self._grad, self._hband, parts)
        coupling = None
        if want >= 2 and len(self.terms) > 1:
            coupling = Coupling.join([t.coupling(r, q) for t in self.terms[1:]])
        energy = self.terms[0].total  # the kernel's own sum (to the last bit)
        for k, v in parts.items():
            if k not in Elastic.parts:
                energy += v
        return Evaluation(
            energy=energy, parts=parts, grad=self._grad if want >= 1 else None,
            hband=self._hband if want >= 2 else None, ref_twist=self._ref, coupling=coupling,
        )

    def fields(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Output arrays of every term at ``q`` (per node or per edge), by field name."""
        out: dict[str, np.ndarray] = {}
        for term in self.terms:
            out.update(term.fields(self.rod, q))
        return out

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
        ("start", boundary.start, (0, 1), theta_dof(0), 0),
        ("end", boundary.end, (n - 1, n), theta_dof(n - 1), n - 1),
    ):
        if end.kind == "free":
            out[f"{name}_force"] = np.full(3, np.nan)
            out[f"{name}_moment"] = np.full(3, np.nan)
            continue
        if end.kind == "pin":
            k = nodes[0] if name == "start" else nodes[1]
            out[f"{name}_force"] = g[node_slice(k)].copy()
            out[f"{name}_moment"] = np.zeros(3)
            continue
        force = np.zeros(3)
        moment = g[theta] * t[edge]
        point = 0.5 * (rod.nodes[nodes[0]] + rod.nodes[nodes[1]])
        for k in nodes:
            r = g[node_slice(k)]
            force += r
            moment += np.cross(rod.nodes[k] - point, r)
        out[f"{name}_force"] = force
        out[f"{name}_moment"] = moment
    return out
