"""The discrete elastic rod: state, stiffness, rest strains and reference frames.

A rod with ``N = n_edges`` edges has nodes ``x`` (N+1, 3) and one twist angle ``θ^j`` per
edge, measured from a reference director ``a_j`` that is carried along by parallel transport
(PHYSICS.md §3). Per-edge stiffness ``B`` (bending), ``C`` (twisting), ``EA`` (stretching), and
for an anisotropic section ``B2``: then ``B`` is B1, resisting the curvature k1 (bending about
d1), and ``B2`` resists k2 (bending about d2) (docs/physics.md §3, "Anisotropic bending");
rest strains at the interior vertices: material curvatures ``rest_kappa`` (N-1, 4) in the two
adjacent frames and twists ``rest_twist`` (N-1,), with rest lengths ``rest_lengths`` (N,).
The unknown vector ``q`` (4N+3,) interleaves nodes and angles (see :mod:`derod.kernels.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from derod.kernels import frames as kf
from derod.kernels import strains as ks
from derod.kernels.layout import n_dofs, pack_q, unpack_q
from derod.model.summary import span

DEFAULT_RADIUS = 0.05
"""Section radius used for the default stretching stiffness EA = 4 B / r² (thin solid disk)."""


def default_stretching(bending: np.ndarray, radius: float = DEFAULT_RADIUS) -> np.ndarray:
    """EA of a solid circular section of radius r with bending stiffness B = E π r⁴/4."""
    return 4.0 * np.asarray(bending, dtype=float) / radius**2


def _per_edge(name: str, value, n_edges: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n_edges, float(arr))
    if arr.shape != (n_edges,):
        raise ValueError(f"{name} must have one value per edge ({n_edges}), got shape {arr.shape}")
    bad = ~np.isfinite(arr) | (arr <= 0)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be finite and positive on every edge, got {arr[j]!r} "
                         f"at edge {j}")
    return np.ascontiguousarray(arr)


def _check_nodes(nodes) -> np.ndarray:
    x = np.ascontiguousarray(np.asarray(nodes, dtype=float))
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"nodes must have shape (n_edges + 1, 3), got {x.shape}")
    if x.shape[0] < 4:
        raise ValueError(f"a rod needs at least 3 edges, got {x.shape[0] - 1}")
    if not np.isfinite(x).all():
        raise ValueError("nodes must be finite, got NaN or inf")
    lengths = np.linalg.norm(np.diff(x, axis=0), axis=1)
    if (lengths <= 1e-14 * max(1.0, float(np.abs(x).max()))).any():
        j = int(np.argmin(lengths))
        raise ValueError(f"nodes {j} and {j + 1} coincide (edge length {lengths[j]!r})")
    return x


def _director_normal(t0: np.ndarray, d1_first=None) -> np.ndarray:
    """A unit vector normal to t0: d1_first projected, or a fixed choice."""
    if d1_first is None:
        trial = np.array([1.0, 0.0, 0.0]) if abs(t0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    else:
        trial = np.asarray(d1_first, dtype=float)
    d = trial - (trial @ t0) * t0
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"director {trial!r} is parallel to the first tangent {t0!r}")
    return d / n


@dataclass
class Rod:
    """State and parameters of a discrete elastic rod (arrays are float64, C-contiguous)."""

    nodes: np.ndarray  # (N+1, 3)
    theta: np.ndarray  # (N,) twist angles from the reference directors (rad)
    B: np.ndarray  # (N,) bending stiffness per edge
    C: np.ndarray  # (N,) twisting stiffness per edge
    EA: np.ndarray  # (N,) stretching stiffness per edge
    rest_lengths: np.ndarray  # (N,)
    rest_kappa: np.ndarray  # (N-1, 4)
    rest_twist: np.ndarray  # (N-1,)
    ref_tangents: np.ndarray  # (N, 3) tangents at the last frame refresh
    ref_directors: np.ndarray  # (N, 3) reference directors at those tangents
    ref_twist: np.ndarray  # (N-1,) reference twists at the last refresh
    meta: dict = field(default_factory=dict)
    radius: float = DEFAULT_RADIUS  # section radius (EA default, rotational inertia ρr²/2)
    s_start: float = 0.0  # rest arclength of node 0 (−h/2 after a centred clamp)
    B2: np.ndarray | None = None  # (N,) stiffness against k2 (about d2); None: isotropic, = B

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_nodes(
        cls,
        nodes,
        B,
        C,
        EA=None,
        *,
        d1=None,
        d1_first=None,
        rest: str | Rod = "initial",
        radius: float = DEFAULT_RADIUS,
        B2=None,
    ) -> Rod:
        """A rod through ``nodes`` (N+1, 3).

        Stiffness per edge (a number or an (N,) array): ``B`` bending (B1, against k1, when
        ``B2`` is given: an anisotropic section whose B2 resists k2), ``C`` twisting, ``EA``
        stretching (default 4 √(B1 B2)/radius², docs/physics.md §3).

        Material frame: ``d1`` (N, 3) per edge (projected normal to each edge), or a frame
        transported in space from ``d1_first`` (zero twist). ``rest``: ``"initial"`` (this
        configuration is stress free), ``"straight"`` (straight, untwisted, same lengths), or
        another :class:`Rod` whose configuration is the rest shape.
        """
        x = _check_nodes(nodes)
        n = x.shape[0] - 1
        Bv = _per_edge("B", B, n)
        B2v = None if B2 is None else _per_edge("B2", B2, n)
        Cv = _per_edge("C", C, n)
        Bmean = Bv if B2v is None else np.sqrt(Bv * B2v)
        EAv = default_stretching(Bmean, radius) if EA is None else _per_edge("EA", EA, n)
        t = np.empty((n, 3))
        a = np.empty((n, 3))
        if d1 is None:
            t0 = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
            kf.space_parallel_frames(x, _director_normal(t0, d1_first), t, a)
        else:
            d1 = np.asarray(d1, dtype=float)
            if d1.shape != (n, 3) or not np.isfinite(d1).all():
                raise ValueError(f"d1 must be a finite (n_edges, 3) array, got shape {d1.shape}")
            t[:] = np.diff(x, axis=0)
            t /= np.linalg.norm(t, axis=1)[:, None]
            a[:] = d1 - np.sum(d1 * t, axis=1)[:, None] * t
            na = np.linalg.norm(a, axis=1)
            if (na < 1e-12).any():
                raise ValueError("d1 is parallel to an edge tangent")
            a /= na[:, None]
        ref = np.zeros(n - 1)
        kf.reference_twists(t, a, np.zeros(n - 1), ref)
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be positive, got {radius!r}")
        rod = cls(
            nodes=x.copy(), theta=np.zeros(n), B=Bv, C=Cv, EA=EAv,
            rest_lengths=np.linalg.norm(np.diff(x, axis=0), axis=1),
            rest_kappa=np.zeros((n - 1, 4)), rest_twist=np.zeros(n - 1),
            ref_tangents=t, ref_directors=a, ref_twist=ref, radius=float(radius), B2=B2v,
        )
        if isinstance(rest, Rod):
            rod.set_rest_from(rest)
        elif rest == "initial":
            rod.set_rest_from(rod)
        elif rest != "straight":
            raise ValueError(f"rest must be 'initial', 'straight' or a Rod, got {rest!r}")
        return rod

    @classmethod
    def straight(cls, length: float, n_edges: int, B, C, EA=None, *,
                 radius: float = DEFAULT_RADIUS, boundary=None, B2=None,
                 director=(1.0, 0.0, 0.0)) -> Rod:
        """A straight, untwisted, stress-free rod along +z, the continuum rod on [0, L] with
        s = z.

        ``boundary`` (a :class:`~derod.model.boundary.Boundary`) places the nodes for its end
        conditions (:meth:`~derod.model.boundary.Boundary.node_arclengths`: a clamped end edge
        is centred on its end point, docs/physics.md §4). Without it the nodes sit at
        s_i = i L/N (right for pinned and free ends only). ``B``, ``C``, ``EA`` (and ``B2`` of an
        anisotropic rod, as in :meth:`from_nodes`) may be callables of s, sampled at the edge
        midpoints. ``director``: the material d1 of every edge (projected normal to +z; default
        +x, so d2 = +y).
        """
        if not (np.isfinite(length) and length > 0):
            raise ValueError(f"length must be positive, got {length!r}")
        if int(n_edges) != n_edges or n_edges < 3:
            raise ValueError(f"n_edges must be an integer >= 3, got {n_edges!r}")
        n = int(n_edges)
        if boundary is None:
            z = np.linspace(0.0, length, n + 1)
        else:
            boundary.check(n)
            z = boundary.node_arclengths(length, n)
        sm = 0.5 * (z[:-1] + z[1:])
        B, C, EA, B2 = (v(sm) if callable(v) else v for v in (B, C, EA, B2))
        x = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        rod = cls.from_nodes(x, B, C, EA, d1_first=director, rest="straight", radius=radius,
                             B2=B2)
        rod.s_start = float(z[0])
        return rod

    def set_rest_from(self, rest: Rod) -> None:
        """Take rest lengths, curvatures and twists from the configuration of ``rest``."""
        if rest.n_edges != self.n_edges:
            raise ValueError(f"rest shape has {rest.n_edges} edges, the rod {self.n_edges}")
        kappa, twist, _ = rest.strains()
        self.rest_lengths = np.linalg.norm(np.diff(rest.nodes, axis=0), axis=1)
        self.rest_kappa = kappa
        self.rest_twist = twist

    # ------------------------------------------------------------------ sizes and packing
    @property
    def n_edges(self) -> int:
        return self.nodes.shape[0] - 1

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_dofs(self) -> int:
        return n_dofs(self.n_edges)

    @property
    def q(self) -> np.ndarray:
        """The interleaved unknowns (4N+3,) (a new array)."""
        return pack_q(self.nodes, self.theta)

    def set_q(self, q: np.ndarray) -> None:
        nodes, theta = unpack_q(q)
        self.nodes[:] = nodes
        self.theta[:] = theta

    @property
    def anisotropic(self) -> bool:
        """True when the rod has its own B2 (B1 = ``B`` and B2 may differ)."""
        return self.B2 is not None

    def bending_pair(self) -> tuple[np.ndarray, np.ndarray]:
        """(B1, B2), each (N,): the stiffness against k1 (about d1) and against k2 (about
        d2); both are ``B`` for an isotropic rod (not copies)."""
        return self.B, (self.B if self.B2 is None else self.B2)

    def __repr__(self) -> str:
        bend = (f"B={span(self.B)}" if self.B2 is None
                else f"B1={span(self.B)}, B2={span(self.B2)}")
        return (f"Rod(edges={self.n_edges}, length={float(np.sum(self.rest_lengths)):.6g}, "
                f"{bend}, C={span(self.C)}, EA={span(self.EA)})")

    def is_finite(self) -> bool:
        """All arrays that define the state (positions, angles, reference frames) are finite."""
        return all(bool(np.isfinite(a).all()) for a in (
            self.nodes, self.theta, self.ref_tangents, self.ref_directors, self.ref_twist))

    def copy(self) -> Rod:
        return replace(
            self, **{k: np.array(getattr(self, k)) for k in _ARRAY_FIELDS}, meta=dict(self.meta),
            B2=None if self.B2 is None else np.array(self.B2),
        )

    # ------------------------------------------------------------------ frames and strains
    def refresh_frames(self) -> None:
        """Transport the reference frames in time to the current configuration.

        The material frame, the energy and θ are unchanged; derivatives taken afterwards are
        those with respect to perturbations of the current configuration.
        """
        u = np.empty_like(self.ref_tangents)
        a = np.empty_like(self.ref_directors)
        kf.refresh_frames(self.nodes, self.ref_tangents, self.ref_directors, u, a)
        new = np.empty_like(self.ref_twist)
        kf.reference_twists(u, a, self.ref_twist, new)
        # assigned together at the end, so an interrupt never leaves them inconsistent
        self.ref_tangents, self.ref_directors, self.ref_twist = u, a, new

    def material_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Material directors (d1, d2), each (N, 3)."""
        d1 = np.empty((self.n_edges, 3))
        d2 = np.empty((self.n_edges, 3))
        kf.material_directors(self.nodes, self.theta, self.ref_tangents, self.ref_directors,
                              d1, d2)
        return d1, d2

    def tangents(self) -> np.ndarray:
        e = np.diff(self.nodes, axis=0)
        return e / np.linalg.norm(e, axis=1)[:, None]

    def strains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(material curvatures (N-1, 4), twists (N-1,), curvature binormals (N-1, 3))."""
        n = self.n_edges
        kappa = np.empty((n - 1, 4))
        twist = np.empty(n - 1)
        kb = np.empty((n - 1, 3))
        ks.vertex_strains(self.nodes, self.theta, self.ref_tangents, self.ref_directors,
                          self.ref_twist, kappa, twist, kb)
        return kappa, twist, kb

    @property
    def voronoi_lengths(self) -> np.ndarray:
        """l̄_i = (|ē^{i-1}| + |ē^i|)/2 at the interior vertices (N-1,)."""
        return 0.5 * (self.rest_lengths[:-1] + self.rest_lengths[1:])

    def curvature(self) -> np.ndarray:
        """Discrete curvature κ_i = |κb_i| / l̄_i at the interior vertices (N-1,)."""
        _, _, kb = self.strains()
        return np.linalg.norm(kb, axis=1) / self.voronoi_lengths

    def twist_density(self) -> np.ndarray:
        """Twist density m_i / l̄_i at the interior vertices (N-1,)."""
        _, twist, _ = self.strains()
        return twist / self.voronoi_lengths

    def torsion(self) -> np.ndarray:
        """Binormal torsion on the interior edges 1..N-2 (N-2,) (PHYSICS.md §5)."""
        out = np.empty(self.n_edges - 2)
        ks.binormal_torsion(self.nodes, out)
        return out

    def strain(self) -> np.ndarray:
        """Axial strain |e|/|ē| − 1 per edge (N,)."""
        return np.linalg.norm(np.diff(self.nodes, axis=0), axis=1) / self.rest_lengths - 1.0

    def arclength_nodes(self) -> np.ndarray:
        """Rest arclength of each node (N+1,), from ``s_start`` (−h/2 after a centred clamp,
        so that the clamp point is s = 0)."""
        return self.s_start + np.concatenate([[0.0], np.cumsum(self.rest_lengths)])

    def arclength_vertices(self) -> np.ndarray:
        """Rest arclength of the interior vertices (N-1,)."""
        return self.arclength_nodes()[1:-1]

    def arclength_edges(self) -> np.ndarray:
        """Rest arclength of the edge midpoints (N,)."""
        s = self.arclength_nodes()
        return 0.5 * (s[:-1] + s[1:])


_ARRAY_FIELDS = (
    "nodes", "theta", "B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist",
    "ref_tangents", "ref_directors", "ref_twist",
)
