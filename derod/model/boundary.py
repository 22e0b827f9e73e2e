"""Boundary conditions at the two ends of a rod (docs/physics.md §4, §7).

``clamp``: the end edge is *centred on the end point* (its nodes sit at s = ∓h/2 about
s = 0 or s = L) and is held with its angle: the clamp prescribes the position of the end
point (the edge midpoint) and the whole end frame (d1, d2, t). Optional: an absolute
``position`` of the clamp point, an absolute ``orientation`` of its frame, and a prescribed
``rotation`` of the end about its tangent (relative, applied once). ``pin``: the end node
sits at the end point and is held. ``slide``: a sliding clamp: the end edge is centred and its
frame held along a lab ``axis`` (its tangent along the axis, its angle with the prescribed
``rotation``), and the end point is free along the axis under the dead ``force`` (with
``lateral=True`` free across it too: the edge then translates as a whole, frame held).
``free``: nothing is held. Loads on a non-clamped end: a
dead ``force`` at the end point and a conservative ``couple`` (see
:mod:`derod.energy.rod_energy`). A free end with a couple is centred like a clamp (its edge's
frame is the end frame the couple turns), and its force then acts at the end point, the
edge midpoint (half on each node); otherwise the end point is the end node. Along the rod:
a dead load per unit length (:class:`LineLoad`, ``Boundary(load=...)``), lumped on the nodes
with the weights of :meth:`Boundary.load_weights`. Held unknowns elsewhere (an interior node,
one component, an edge angle, optionally moved to prescribed values): ``Boundary(fixed=...)``
of :class:`derod.model.constraints.Fixed`. The free unknowns are an index set
(:meth:`Boundary.fixed_dofs`; :class:`derod.energy.free_dofs.FreeDofs`); a principal
submatrix of the banded Hessian is banded, so the reduced Hessian stays banded.

Placement: with ``c`` centred ends (:attr:`Boundary.centred`: clamps, free ends with a
couple), N edges of length h = L/(N − c/2) cover [0, L] plus half an edge beyond each
(:meth:`Boundary.node_arclengths`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from derod.errors import DerodError
from derod.kernels.layout import dofs_of, node_dof, theta_dof
from derod.model.constraints import AXES, Fixed

KINDS = ("clamp", "pin", "slide", "free")
#: kinds whose end frame is held: the end edge is centred on the end point
FRAME_HELD = ("clamp", "slide")


def rotation_matrix(value) -> np.ndarray:
    """A rotation matrix (3, 3) from a 3×3 matrix or an axis-angle vector (rad).

    DerodError unless the matrix is orthonormal with det +1 (to 1e-9).
    """
    a = np.asarray(value, dtype=float)
    if a.shape == (3,):
        if not np.isfinite(a).all():
            raise DerodError(f"orientation must be finite, got {value!r}")
        return axis_angle(a)
    if a.shape != (3, 3) or not np.isfinite(a).all():
        raise DerodError(f"orientation must be a 3x3 rotation matrix or an axis-angle "
                         f"3-vector, got {value!r}")
    if np.max(np.abs(a.T @ a - np.eye(3))) > 1e-9 or np.linalg.det(a) < 0:
        raise DerodError(f"orientation must be a rotation (orthonormal, det +1), got {value!r}")
    return a


def axis_angle(w) -> np.ndarray:
    """exp of the skew matrix of the rotation vector w (3,) (Rodrigues), (3, 3)."""
    w = np.asarray(w, dtype=float)
    ang = float(np.linalg.norm(w))
    if ang == 0.0:
        return np.eye(3)
    k = w / ang
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(ang) * K + (1.0 - np.cos(ang)) * (K @ K)


class EndError(DerodError):
    """Bad end specification; ``field`` names the offending :class:`End` field."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _vec3(name: str, value) -> tuple[float, float, float]:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise EndError(name, f"{name} must be 3 finite numbers, got {value!r}")
    return tuple(float(c) for c in v)


@dataclass(frozen=True)
class End:
    """Condition at one end: ``kind`` in clamp | pin | free; loads in scaled units.

    ``position`` (3,): absolute position of a clamp's end point (None: where the rod is);
    ``orientation``: absolute clamp frame, a rotation matrix whose columns are (d1, d2, t), t
    along the rod from start to end, or an axis-angle vector of that matrix (None: as the rod
    is). Stored as a 3×3 tuple. ``axis`` ("x", "y" or "z"), ``lateral``: of a sliding clamp
    (module docstring). Bad input raises an :class:`EndError` (a DerodError) whose ``field``
    names the offending field.
    """

    kind: str = "free"
    rotation: float = 0.0  # rad, clamp and slide only
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    couple: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position: tuple[float, float, float] | None = None
    orientation: tuple | None = None
    axis: str | None = None  # slide only
    lateral: bool = False  # slide only

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise EndError("kind", f"end condition must be one of {KINDS}, got {self.kind!r}")
        if not np.isfinite(self.rotation):
            raise EndError("rotation", f"rotation must be finite, got {self.rotation!r}")
        for name in ("force", "couple"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        if self.position is not None:
            object.__setattr__(self, "position", _vec3("position", self.position))
        if self.orientation is not None:
            try:
                R = rotation_matrix(self.orientation)
            except DerodError as exc:
                raise EndError("orientation", str(exc)) from None
            object.__setattr__(self, "orientation", tuple(tuple(float(c) for c in r) for r in R))
        if self.kind == "slide":
            if self.axis not in AXES:
                raise EndError("axis", f"a sliding clamp needs an axis in {tuple(AXES)}, got "
                                       f"{self.axis!r}")
            for name, bad in (("position", self.position is not None),
                              ("orientation", self.orientation is not None),
                              ("couple", any(self.couple))):
                if bad:
                    raise EndError(name, f"a sliding clamp holds its frame along its axis: "
                                         f"it takes no {name}, got {getattr(self, name)!r}")
        else:
            for name, bad in (("axis", self.axis is not None), ("lateral", self.lateral)):
                if bad:
                    raise EndError(name, f"{name} is a field of a sliding clamp, got "
                                         f"{self.kind!r} with {name} = {getattr(self, name)!r}")
        if self.kind not in FRAME_HELD:
            for name, bad in (("rotation", self.rotation != 0.0),
                              ("position", self.position is not None),
                              ("orientation", self.orientation is not None)):
                if bad:
                    raise EndError(name, f"a prescribed {name} needs a clamped end, "
                                         f"got {self.kind!r}")
        elif self.kind == "clamp":
            for name, what in (("force", "dead force"), ("couple", "couple")):
                if any(getattr(self, name)):
                    raise EndError(name, f"a clamped end cannot carry a {what} (the clamp "
                                         f"takes it up as a reaction), got "
                                         f"{name} = {getattr(self, name)!r}")

    @property
    def loaded(self) -> bool:
        return any(self.force) or any(self.couple)

    @property
    def rotation_matrix(self) -> np.ndarray | None:
        return None if self.orientation is None else np.array(self.orientation)


@dataclass(frozen=True)
class LineLoad:
    """A dead load per unit length q(s) (force / length, lab frame), e.g. the self-weight
    (0, 0, −ρg).

    ``per_length``: three components (qx, qy, qz), each a finite number or a vectorized
    callable of the rest arclength s (an array in, an array of the same shape out). Its
    potential is −∫ q(s)·x(s) ds (docs/physics.md §4, "Distributed load").
    """

    per_length: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        comps = self.per_length
        if isinstance(comps, np.ndarray):
            comps = comps.tolist()
        if not isinstance(comps, list | tuple) or len(comps) != 3:
            raise DerodError(f"load per_length must have 3 components, got {comps!r}")
        out = []
        for c in comps:
            if callable(c):
                out.append(c)
                continue
            try:
                x = float(c)
            except (TypeError, ValueError):
                raise DerodError(f"load per_length components must be numbers or callables "
                                 f"of s, got {c!r}") from None
            if not np.isfinite(x):
                raise DerodError(f"load per_length must be finite, got {c!r}")
            out.append(x)
        object.__setattr__(self, "per_length", tuple(out))

    @property
    def is_zero(self) -> bool:
        return all(not callable(c) and c == 0.0 for c in self.per_length)

    def values(self, s: np.ndarray) -> np.ndarray:
        """q at the arclengths ``s`` (n,): an (n, 3) array; DerodError if not finite."""
        s = np.asarray(s, dtype=float)
        out = np.empty((s.shape[0], 3))
        for k, c in enumerate(self.per_length):
            out[:, k] = np.broadcast_to(np.asarray(c(s) if callable(c) else c, dtype=float),
                                        s.shape)
        if not np.isfinite(out).all():
            i, k = np.argwhere(~np.isfinite(out))[0]
            raise DerodError(f"load per_length[{k}] is not finite at s = {s[i]!r}")
        return out


@dataclass(frozen=True)
class Boundary:
    """Conditions at both ends (start: node 0, end: node N), the distributed dead load
    ``load`` (a :class:`LineLoad`, its ``per_length`` 3-tuple, or None) and further held
    unknowns ``fixed`` (:class:`~derod.model.constraints.Fixed`, e.g. an interior node)."""

    start: End = field(default_factory=End)
    end: End = field(default_factory=End)
    load: LineLoad | None = None
    fixed: tuple[Fixed, ...] = ()

    def __post_init__(self) -> None:
        fixed = (self.fixed,) if isinstance(self.fixed, Fixed) else tuple(self.fixed)
        for f in fixed:
            if not isinstance(f, Fixed):
                raise DerodError(f"boundary.fixed must hold Fixed constraints, got {f!r}")
        object.__setattr__(self, "fixed", fixed)
        if self.load is not None and not isinstance(self.load, LineLoad):
            object.__setattr__(self, "load", LineLoad(self.load))
        if self.load is not None and self.load.is_zero:
            object.__setattr__(self, "load", None)

    def load_weights(self, rest_lengths: np.ndarray) -> np.ndarray:
        """Quadrature weights (N+1,) of ∫_0^L f(s) ds on the nodes: each node's lumped
        length (half of each adjacent rest edge) inside [0, L]. The outer node of a centred
        clamp edge lies at s = ∓h/2 outside the rod and gets 0; every other node gets its
        Voronoi length (half an edge at a pinned or free end): the trapezoid / midpoint rule,
        second order (docs/physics.md §4)."""
        le = np.asarray(rest_lengths, dtype=float)
        w = np.zeros(le.shape[0] + 1)
        w[:-1] += 0.5 * le
        w[1:] += 0.5 * le
        start, end = self.centred
        if start:
            w[0] = 0.0
        if end:
            w[-1] = 0.0
        return w

    @classmethod
    def clamped(cls, start_rotation: float = 0.0, end_rotation: float = 0.0) -> Boundary:
        return cls(End("clamp", rotation=start_rotation), End("clamp", rotation=end_rotation))

    def check(self, n_edges: int, closed: bool = False) -> None:
        """DerodError unless the rod has enough edges; a closed rod (no ends) only with free,
        unloaded ends."""
        if closed:
            for side in ("start", "end"):
                end = getattr(self, side)
                if end.kind != "free" or end.loaded:
                    raise DerodError(f"boundary.{side}: a closed rod has no ends, got "
                                     f"{end.kind!r}" + (" with a load" if end.loaded else ""))
            if getattr(self, "load", None) is not None:
                raise DerodError("boundary.load: a distributed load on a closed rod is not "
                                 "supported")
            if n_edges < 3:
                raise DerodError(f"a closed rod needs at least 3 edges, got {n_edges}")
            return
        need = 4 if all(self.centred) else 3
        if n_edges < need:
            raise DerodError(
                f"boundary {self.start.kind}/{self.end.kind} needs at least {need} edges, "
                f"got {n_edges}"
            )

    def fixed_dofs(self, n_edges: int, closed: bool = False
                   ) -> tuple[np.ndarray, tuple[tuple[int, int], ...]]:
        """(held unknowns (sorted int64), ties): the ends' supports and ``fixed``. A tie
        (i, j): unknown j moves as unknown i (the lateral position of a sliding clamp's two
        nodes). A clamp holds both nodes of its edge and its angle, a pin its node, a sliding
        clamp its angle and, across its axis, its two nodes (held, or tied to each other
        when ``lateral``)."""
        self.check(n_edges, closed)
        held: list[int] = []
        ties: list[tuple[int, int]] = []
        if not closed:
            for end, nodes, edge in ((self.start, (0, 1), 0),
                                     (self.end, (n_edges, n_edges - 1), n_edges - 1)):
                if end.kind == "clamp":
                    held += [node_dof(k) + c for k in nodes for c in range(3)]
                    held.append(theta_dof(edge))
                elif end.kind == "pin":
                    held += [node_dof(nodes[0]) + c for c in range(3)]
                elif end.kind == "slide":
                    held.append(theta_dof(edge))
                    across = [c for c in range(3) if c != AXES[end.axis]]
                    if end.lateral:
                        ties += [(node_dof(nodes[0]) + c, node_dof(nodes[1]) + c)
                                 for c in across]
                    else:
                        held += [node_dof(k) + c for k in nodes for c in across]
        for f in self.fixed:
            held += [int(k) for k in f.dofs(n_edges, closed)]
        return np.unique(np.asarray(held, dtype=np.int64)), tuple(ties)

    def free_range(self, n_edges: int, closed: bool = False) -> tuple[int, int]:
        """Free unknowns q[lo:hi] (all 4N of a closed rod) when they are one range; a
        DerodError otherwise (see :meth:`fixed_dofs` and
        :class:`derod.energy.free_dofs.FreeDofs` for the index set)."""
        held, ties = self.fixed_dofs(n_edges, closed)
        n = dofs_of(n_edges, closed)
        free = np.setdiff1d(np.arange(n), held)
        if ties or (free.size and free[-1] - free[0] + 1 != free.size):
            raise DerodError("free unknowns: not one range q[lo:hi] (interior or component "
                             "supports, or a sliding clamp); use the index set "
                             "derod.energy.free_dofs.free_dofs")
        lo = int(free[0]) if free.size else 0
        return lo, lo + int(free.size)

    @property
    def centred(self) -> tuple[bool, bool]:
        """(start, end): whether that end edge is centred on its end point rather than
        ending on a node — the placement of the nodes these supports need
        (:mod:`derod.model.placement`). An end whose frame is held (a clamp) or loaded (a free
        end with a couple) is centred: the end edge's frame is then the frame at s = 0 or L
        (docs/physics.md §4). A pin holds its node, so a pinned end ends on it."""
        return tuple(e.kind in FRAME_HELD or (e.kind == "free" and any(e.couple))
                     for e in (self.start, self.end))

    def edge_length(self, length: float, n_edges: int) -> float:
        """Edge length h = L/(N − c/2) for c centred ends (each such edge is centred on its
        end point, so half of it lies beyond [0, L])."""
        c = sum(self.centred)
        return float(length) / (n_edges - 0.5 * c)

    def node_arclengths(self, length: float, n_edges: int) -> np.ndarray:
        """Arclengths of the N+1 nodes (N+1,): s_i = s_0 + i h, s_0 = −h/2 after a clamp,
        else 0; the last node is at L (+h/2 after a clamp)."""
        h = self.edge_length(length, n_edges)
        s0 = -0.5 * h if self.centred[0] else 0.0
        # the same sum as Rod.arclength_nodes, so both agree to the last bit
        return s0 + np.concatenate([[0.0], np.cumsum(np.full(n_edges, h))])

    def edge_midpoints(self, length: float, n_edges: int) -> np.ndarray:
        """Arclengths of the N edge midpoints (N,) (where per-edge stiffness is sampled)."""
        s = self.node_arclengths(length, n_edges)
        return 0.5 * (s[:-1] + s[1:])


# ---------------------------------------------------------------------- clamp placement
def clamp_edge(n_edges: int, side: str) -> tuple[int, int, int]:
    """(first node, second node, edge index) of the clamped edge at ``side``."""
    return (0, 1, 0) if side == "start" else (n_edges - 1, n_edges, n_edges - 1)


def clamp_frame(rod, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(end point (3,), frame (3, 3) with columns d1, d2, t) of the clamped edge at ``side``."""
    i, k, j = clamp_edge(rod.n_edges, side)
    d1, d2 = rod.material_frame()
    e = rod.nodes[k] - rod.nodes[i]
    t = e / np.linalg.norm(e)
    return 0.5 * (rod.nodes[i] + rod.nodes[k]), np.column_stack([d1[j], d2[j], t])


def _angle_near(rod, j: int, d1: np.ndarray, near: float) -> float:
    """The angle θ^j (near ``near``, unwrapped) that gives edge j the material director d1
    at its current tangent (reference director transported in time from the last refresh)."""
    from derod.kernels.frames import transport

    e = rod.nodes[j + 1] - rod.nodes[j]
    t = e / np.linalg.norm(e)
    a = np.empty(3)
    transport(np.ascontiguousarray(rod.ref_tangents[j]), t,
              np.ascontiguousarray(rod.ref_directors[j]), a)
    raw = float(np.arctan2(d1 @ np.cross(t, a), d1 @ a))
    return near + float(np.mod(raw - near + np.pi, 2.0 * np.pi) - np.pi)


def place_clamp(rod, side: str, position=None, frame=None, ramp: bool = True,
                length: float | None = None) -> None:
    """Move the clamped edge at ``side`` in place to end point ``position`` (3,) and frame
    ``frame`` (3, 3, columns d1, d2, t); None keeps the current one. The edge keeps its
    length unless ``length`` is given (a family whose rest lengths change with its parameter:
    the clamped edge is the family's, not the old one stretched); the angle is chosen nearest
    its current value (so steps below π keep the winding). ``ramp``: the free nodes follow the
    end point's displacement linearly in the node index (a better start for a translated
    clamp). The ramp is 0 on both nodes of the other end edge and 1 on both nodes of this
    one, so the edge of a clamp at the other end is left exactly where it is (nodes and
    angle): a held edge is never moved by the start guess of another clamp's motion."""
    n = rod.n_edges
    i, k, j = clamp_edge(n, side)
    c, R = clamp_frame(rod, side)
    pos = c if position is None else np.asarray(position, dtype=float)
    Rn = R if frame is None else np.asarray(frame, dtype=float)
    half = 0.5 * float(np.linalg.norm(rod.nodes[k] - rod.nodes[i]) if length is None
                       else length)
    shift = pos - c
    if ramp and np.any(shift != 0.0):
        w = np.clip((np.arange(n + 1) - 1.0) / (n - 2), 0.0, 1.0)  # nodes 0, 1 → 0; N−1, N → 1
        w = 1.0 - w if side == "start" else w
        rod.nodes += w[:, None] * shift[None, :]
    rod.nodes[i] = pos - half * Rn[:, 2]
    rod.nodes[k] = pos + half * Rn[:, 2]
    rod.refresh_frames()  # θ and the material frames of the other edges are unchanged
    if frame is not None:
        rod.theta[j] = _angle_near(rod, j, Rn[:, 0], float(rod.theta[j]))
