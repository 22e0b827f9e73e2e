"""The discrete elastic rod: state, stiffness, rest strains and reference frames.

A rod with ``N = n_edges`` edges has nodes ``x`` (N+1, 3) and one twist angle ``θ^j`` per
edge, measured from a reference director ``a_j`` that is carried along by parallel transport
(docs/physics.md §3). Per-edge stiffness ``B`` (bending), ``C`` (twisting), ``EA`` (stretching), and
for an anisotropic section ``B2``: then ``B`` is B1, resisting the curvature k1 (bending about
d1), and ``B2`` resists k2 (bending about d2) (docs/physics.md §3, "Anisotropic bending");
rest strains at the interior vertices: material curvatures ``rest_kappa`` (N-1, 4) in the two
adjacent frames and twists ``rest_twist`` (N-1,), with rest lengths ``rest_lengths`` (N,).
The unknown vector ``q`` (4N+3,) interleaves nodes and angles (see :mod:`derod.kernels.layout`).

A *closed* rod (``closed=True``, docs/physics.md §9) has N nodes (N, 3) and N edges, edge j
from x_j to x_{(j+1) mod N}, and N vertices (vertex i at node i, between edges i−1 and i): the
per-vertex arrays have N rows, row i for vertex i, and q (4N,) is in the folded layout. Its
material frame closes up to the rotation ``closure`` = Φ (rad) about t^0 (θ^N = θ^0 + Φ), which
fixes the link Lk = Φ/2π + (the reference frame's own link).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from derod.kernels import frames as kf
from derod.kernels import strains as ks
from derod.kernels.layout import dofs_of, pack_q, unpack_q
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
    closed: bool = False  # a ring: N nodes, edge N−1 joins x_{N−1} to x_0 (docs/physics.md §9)
    closure: float = 0.0  # closed rods: Φ (rad), θ^N = θ^0 + Φ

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
        s_i = i L/N; the rod records which placement it has (:mod:`derod.model.placement`),
        so a solve under other supports re-places it first: building with or without
        ``boundary`` gives the same model. ``B``, ``C``, ``EA`` (and ``B2`` of an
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
        from derod.model.placement import record  # (placement imports this module)

        record(rod, boundary)
        return rod

    @classmethod
    def ring(cls, length: float, n_edges: int, B, C, EA=None, *, twist: float = 0.0,
             radius: float = DEFAULT_RADIUS, nodes=None, B2=None) -> Rod:
        """A closed, naturally straight rod of rest length L: a regular N-gon of side L/N in
        the xy-plane (circumradius L/(2N sin(π/N)) → L/2π), or the closed polygon ``nodes``
        (N, 3) (rest lengths: L/N each, the polygon's own shape is the start only).

        ``twist``: the total twist Tw = Σ m_i/2π of the start, in turns (docs/physics.md §9):
        the reference frame is transported in space from d1 = e_z (the normal of the plane
        for the regular polygon), the closure is Φ = 2π·twist − Σ m_ref (the holonomy of that
        frame; 0 for a planar polygon), and the angles θ^j make the twist uniform, m_i =
        2π·twist/N. The link Lk = Tw + Wr (Călugăreanu) is then fixed: twist for a planar
        start.
        ``B``, ``C``, ``EA`` (and ``B2``) may be callables of s, sampled at the edge midpoints.

        ``B2``: an anisotropic section (``B`` is B1, against k1; B2 against k2; default EA
        4 √(B1 B2)/radius²). Its material frame is a physical object, so it must close up to
        the section's half-turn symmetry: Φ a multiple of π, i.e. twist a multiple of ½ turn
        for a planar start (docs/physics.md §9, "Anisotropic rings"); anything else is a
        ValueError naming the nearest admissible twist.
        """
        if not (np.isfinite(length) and length > 0):
            raise ValueError(f"length must be positive, got {length!r}")
        if int(n_edges) != n_edges or n_edges < 3:
            raise ValueError(f"n_edges must be an integer >= 3, got {n_edges!r}")
        if not np.isfinite(twist):
            raise ValueError(f"twist must be finite, got {twist!r}")
        n = int(n_edges)
        h = float(length) / n
        sm = (np.arange(n) + 0.5) * h
        B, C, EA, B2 = (v(sm) if callable(v) else v for v in (B, C, EA, B2))
        if nodes is None:
            phi = 2.0 * np.pi * np.arange(n) / n
            rc = h / (2.0 * np.sin(np.pi / n))
            x = np.column_stack([rc * np.cos(phi), rc * np.sin(phi), np.zeros(n)])
        else:
            x = np.ascontiguousarray(np.asarray(nodes, dtype=float))
            if x.shape != (n, 3):
                raise ValueError(f"nodes of a closed rod must have shape ({n}, 3), got {x.shape}")
        x = _check_nodes(np.vstack([x, x[:1]]))[:-1].copy()
        Bv = _per_edge("B", B, n)
        B2v = None if B2 is None else _per_edge("B2", B2, n)
        Cv = _per_edge("C", C, n)
        Bmean = Bv if B2v is None else np.sqrt(Bv * B2v)
        EAv = default_stretching(Bmean, radius) if EA is None else _per_edge("EA", EA, n)
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be positive, got {radius!r}")
        xe = np.vstack([x, x[:1]])
        t = np.empty((n, 3))
        a = np.empty((n, 3))
        t0 = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])
        kf.space_parallel_frames(xe, _director_normal(t0, (0.0, 0.0, 1.0)), t, a)
        ref = _closed_ref_twists(t, a, np.zeros(n))
        per_vertex = 2.0 * np.pi * float(twist) / n
        theta = np.concatenate([[0.0], np.cumsum(per_vertex - ref[1:])])  # m_i = per_vertex
        closure = 2.0 * np.pi * float(twist) - float(np.sum(ref))
        if B2v is not None:
            _check_half_turn_closure(closure, float(twist), float(np.sum(ref)))
        return cls(
            nodes=x, theta=theta, B=Bv, C=Cv, EA=EAv,
            rest_lengths=np.full(n, h), rest_kappa=np.zeros((n, 4)), rest_twist=np.zeros(n),
            ref_tangents=t, ref_directors=a, ref_twist=ref, radius=float(radius),
            closed=True, closure=closure, B2=B2v,
        )

    def set_rest_from(self, rest: Rod) -> None:
        """Take rest lengths, curvatures and twists from the configuration of ``rest``."""
        if rest.n_edges != self.n_edges or rest.closed != self.closed:
            raise ValueError(f"rest shape has {rest.n_edges} edges, the rod {self.n_edges}"
                             + (" (one is closed, the other open)"
                                if rest.closed != self.closed else ""))
        kappa, twist, _ = rest.strains()
        self.rest_lengths = np.linalg.norm(rest.edges(), axis=1)
        self.rest_kappa = kappa
        self.rest_twist = twist

    # ------------------------------------------------------------------ sizes and packing
    @property
    def n_edges(self) -> int:
        return self.nodes.shape[0] - (0 if self.closed else 1)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_vertices(self) -> int:
        """Vertices carrying a bend–twist stencil: N−1 (open), N (closed)."""
        return self.n_edges - (0 if self.closed else 1)

    @property
    def n_dofs(self) -> int:
        return dofs_of(self.n_edges, self.closed)

    @property
    def q(self) -> np.ndarray:
        """The interleaved unknowns (4N+3,), or (4N,) folded for a closed rod (a new array)."""
        return pack_q(self.nodes, self.theta, self.closed)

    def set_q(self, q: np.ndarray) -> None:
        nodes, theta = unpack_q(q, self.closed)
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
        return (f"Rod(edges={self.n_edges}, {'closed, ' if self.closed else ''}"
                f"length={float(np.sum(self.rest_lengths)):.6g}, "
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
        kf.refresh_frames(self.edge_nodes(), self.ref_tangents, self.ref_directors, u, a)
        if self.closed:
            new = _closed_ref_twists(u, a, self.ref_twist)
        else:
            new = np.empty_like(self.ref_twist)
            kf.reference_twists(u, a, self.ref_twist, new)
        # assigned together at the end, so an interrupt never leaves them inconsistent
        self.ref_tangents, self.ref_directors, self.ref_twist = u, a, new

    def symmetry_generators(self) -> np.ndarray:
        """The 7 candidate zero-mode generators (n_dofs, 7) at this state, in the layout of q:
        translations x, y, z; rotations about x, y, z through the centroid (unit angular rate
        times the largest node distance from the centroid, so node moves are O(1)), with the
        spin δθ^j = e·t^j of the material frame that the time-parallel reference frame does
        not carry; a uniform twist δθ^j = 1. Frames are those of the last refresh. (The one
        home of these generators: stability's zero modes, docs/physics.md §6, and the
        Newton step of closed rods, §9.)"""
        n = self.n_edges
        x = self.nodes
        c = x.mean(axis=0)
        extent = max(float(np.max(np.linalg.norm(x - c, axis=1))), 1e-300)
        t = self.tangents()
        G = np.zeros((self.n_dofs, 7))
        zero_x, zero_th = np.zeros_like(x), np.zeros(n)
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            G[:, k] = pack_q(zero_x + e, zero_th, self.closed)
            G[:, 3 + k] = pack_q(np.cross(e, x - c) / extent, t[:, k] / extent, self.closed)
        G[:, 6] = pack_q(zero_x, zero_th + 1.0, self.closed)
        return G

    def material_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Material directors (d1, d2), each (N, 3)."""
        d1 = np.empty((self.n_edges, 3))
        d2 = np.empty((self.n_edges, 3))
        kf.material_directors(self.edge_nodes(), self.theta, self.ref_tangents,
                              self.ref_directors, d1, d2)
        return d1, d2

    def edge_nodes(self) -> np.ndarray:
        """Nodes as the edges see them (N+1, 3): ``nodes``, with x_0 repeated at the end of a
        closed rod (edge j joins rows j and j+1)."""
        return np.vstack([self.nodes, self.nodes[:1]]) if self.closed else self.nodes

    def edges(self) -> np.ndarray:
        """Edge vectors e^j (N, 3)."""
        return np.diff(self.edge_nodes(), axis=0)

    def tangents(self) -> np.ndarray:
        e = self.edges()
        return e / np.linalg.norm(e, axis=1)[:, None]

    def strains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(material curvatures (V, 4), twists (V,), curvature binormals (V, 3)) for the V
        vertices (N−1 interior vertices; N for a closed rod, row i = vertex i)."""
        n = self.n_edges
        if self.closed:
            return _closed_strains(self)
        kappa = np.empty((n - 1, 4))
        twist = np.empty(n - 1)
        kb = np.empty((n - 1, 3))
        ks.vertex_strains(self.nodes, self.theta, self.ref_tangents, self.ref_directors,
                          self.ref_twist, kappa, twist, kb)
        return kappa, twist, kb

    @property
    def voronoi_lengths(self) -> np.ndarray:
        """l̄_i = (|ē^{i-1}| + |ē^i|)/2 at the interior vertices (N-1,) (closed: (N,))."""
        if self.closed:
            return 0.5 * (np.roll(self.rest_lengths, 1) + self.rest_lengths)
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
        """Binormal torsion on the interior edges 1..N-2 (N-2,) (docs/physics.md §5)."""
        if self.closed:  # every edge j: binormals at vertices j and j+1 (rows j+1 … of x)
            x = np.vstack([self.nodes[-1:], self.nodes, self.nodes[:2]])
            out = np.empty(self.n_edges + 1)
            ks.binormal_torsion(x, out)
            return out[:-1]
        out = np.empty(self.n_edges - 2)
        ks.binormal_torsion(self.nodes, out)
        return out

    def strain(self) -> np.ndarray:
        """Axial strain |e|/|ē| − 1 per edge (N,)."""
        return np.linalg.norm(self.edges(), axis=1) / self.rest_lengths - 1.0

    def arclength_nodes(self) -> np.ndarray:
        """Rest arclength of each node (N+1,), from ``s_start`` (−h/2 after a centred clamp,
        so that the clamp point is s = 0)."""
        return self.s_start + np.concatenate([[0.0], np.cumsum(self.rest_lengths)])

    def arclength_vertices(self) -> np.ndarray:
        """Rest arclength of the interior vertices (N-1,) (closed: of all N vertices)."""
        if self.closed:
            return self.arclength_nodes()[:-1]
        return self.arclength_nodes()[1:-1]

    def arclength_edges(self) -> np.ndarray:
        """Rest arclength of the edge midpoints (N,)."""
        s = self.arclength_nodes()
        return 0.5 * (s[:-1] + s[1:])


#: how far (rad) the closure Φ of an anisotropic ring may be from a multiple of π (round-off
#: of the reference holonomy Σ m_ref)
HALF_TURN_ATOL = 1e-9


def _check_half_turn_closure(closure: float, twist: float, holonomy: float) -> None:
    """ValueError unless Φ = ``closure`` is a multiple of π: the frame of an anisotropic ring
    closes on itself (whole turns) or on its half-turn image (d1 → −d1, the section's
    symmetry); any other Φ gives edge 0 two different sections (docs/physics.md §9)."""
    k = round(closure / np.pi)
    if abs(closure - k * np.pi) > HALF_TURN_ATOL:
        nearest = (k * np.pi + holonomy) / (2.0 * np.pi)
        raise ValueError(
            f"twist = {twist!r} turns: an anisotropic ring (B2 given) closes its material "
            f"frame only up to a half turn, so 2π·twist − Σ m_ref = {closure!r} rad must be a "
            f"multiple of π (nearest admissible twist {nearest!r} turns)")


def _closed_ref_twists(t: np.ndarray, a: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Reference twists (N,) of a closed rod, row i for vertex i (edges i−1 → i, mod N), each
    unwrapped next to ``old``; t, a (N, 3) tangents and directors."""
    te = np.vstack([t, t[:1]])
    ae = np.vstack([a, a[:1]])
    out = np.empty(t.shape[0])
    kf.reference_twists(te, ae, np.roll(old, -1), out)  # out[k] is vertex k+1 (mod N)
    return np.roll(out, 1)


def _closed_strains(rod: Rod) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`Rod.strains` of a closed rod: every vertex i = 0 … N−1 (row i), with the
    closure θ^N = θ^0 + Φ at vertex 0."""
    x = rod.nodes
    n = rod.n_edges
    xe = np.vstack([x, x[:2]])  # N+2 nodes, N+1 edges: edge N is edge 0 again
    th = np.concatenate([rod.theta, [rod.theta[0] + rod.closure]])
    u = np.vstack([rod.ref_tangents, rod.ref_tangents[:1]])
    a = np.vstack([rod.ref_directors, rod.ref_directors[:1]])
    kappa = np.empty((n, 4))
    twist = np.empty(n)
    kb = np.empty((n, 3))
    ks.vertex_strains(xe, th, u, a, np.roll(rod.ref_twist, -1), kappa, twist, kb)
    return np.roll(kappa, 1, axis=0), np.roll(twist, 1), np.roll(kb, 1, axis=0)


_ARRAY_FIELDS = (
    "nodes", "theta", "B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist",
    "ref_tangents", "ref_directors", "ref_twist",
)
