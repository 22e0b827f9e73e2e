"""Discrete rods sampled from the closed form, and perturbed starts.

Nodes ``x_i = X(s_i)`` at the arclengths of the boundary's placement (a clamped end edge is
centred on its end point, docs/physics.md §4); the material director of edge j is the
closed-form ``d1`` at the edge midpoint transported (minimal rotation) from the closed-form
tangent onto the chord. Rest lengths are the sampled chords |x_{i+1} − x_i| (h(1 − (κh)²/24
+ …) on a helix): the sampled closed form is then stretch-free, so the discretization does not
compress the rod it samples (with rest lengths h it would carry an axial force
EA (κh)²/24, docs/physics.md §4).
"""

from __future__ import annotations

import numpy as np

from derod.kernels.frames import transport_rows
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.lengths import integrate_lengths, project_to_lengths
from derod.model.placement import record
from derod.model.rod import DEFAULT_RADIUS, Rod


def _chord_directors(t_mid: np.ndarray, d1_mid: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Transport each closed-form d1 from the curve tangent onto the chord tangent (N, 3)."""
    chords = np.diff(x, axis=0)
    chords /= np.linalg.norm(chords, axis=1)[:, None]
    out = np.empty((len(chords), 3))
    transport_rows(np.ascontiguousarray(t_mid, dtype=float), chords,
                   np.ascontiguousarray(d1_mid, dtype=float), out)
    return out


def _continued_nodes(helix: LancretHelix, s: np.ndarray, rest: bool) -> np.ndarray:
    """Closed-form (or rest) centerline at arclengths outside [0, L(1 + extend)], (m, 3): its
    analytic continuation past the clamps (:meth:`LancretHelix.continued_centerline`), for the
    nodes of a centred clamp edge; a node's position depends on its arclength alone."""
    return helix.continued_centerline(s, rest=rest)


def _centerline(helix: LancretHelix, s: np.ndarray, rest: bool = False) -> np.ndarray:
    inside = (s >= 0.0) & (s <= helix.span)
    x = np.empty((s.size, 3))
    x[inside] = (helix.rest_centerline if rest else helix.centerline)(s[inside])
    if (~inside).any():
        x[~inside] = _continued_nodes(helix, s[~inside], rest)
    return x


def _per_edge_values(value, helix_profile, sm: np.ndarray):
    """Per-edge values: sampled at the midpoints ``sm`` if callable or None, else as given."""
    if value is None:
        return helix_profile(sm)
    if callable(value):
        return np.asarray(value(sm), dtype=float)
    return value


def rod_on_helix(
    helix: LancretHelix,
    n_edges: int,
    B=None,
    C=None,
    EA=None,
    radius: float = DEFAULT_RADIUS,
    *,
    boundary: Boundary | None = None,
) -> Rod:
    """The closed-form helix sampled as a discrete rod with per-edge B, C, EA (N,).

    Placement for ``boundary`` (default: both ends clamped): nodes at the arclengths of
    :meth:`Boundary.node_arclengths` — a clamped end edge is centred on its end point, its
    outer node on the analytic continuation of the closed form beyond the rod
    (docs/physics.md §4). ``B``, ``C``, ``EA``: per-edge arrays, or callables of s sampled at
    the edge midpoints; ``B``/``C`` None take the closed form's own B(s), C(s) there.
    Rest state: straight and untwisted for K0 = 0; for K0 > 0 the closed-form rest helix with
    its twist-free material frame, sampled the same way. Rest lengths are the chords of the
    sampled closed form (stretch-free there; the continuum rod is inextensible).
    """
    boundary = boundary or Boundary.clamped()
    boundary.check(n_edges)
    L = helix.length
    s = boundary.node_arclengths(L, n_edges)
    sm = 0.5 * (s[:-1] + s[1:])
    B = _per_edge_values(B, helix.bending, sm)
    C = _per_edge_values(C, helix.twisting, sm)
    if EA is not None and callable(EA):
        EA = np.asarray(EA(sm), dtype=float)
    x = _centerline(helix, s)
    t_mid, d1_mid = helix.tangent_and_d1(sm)
    rod = Rod.from_nodes(x, B, C, EA, d1=_chord_directors(t_mid, d1_mid, x), rest="straight",
                         radius=radius)
    if helix.K0 > 0:
        xr = _centerline(helix, s, rest=True)
        tr, _, _ = _rest_tangents(helix, sm)
        d1r, _, _ = helix.rest_material_frame(sm)
        rest = Rod.from_nodes(xr, B, C, EA, d1=_chord_directors(tr, d1r, xr), rest="straight",
                              radius=radius)
        rod.set_rest_from(rest)
    # the chords of the deformed closed form: its sampled shape is stretch-free (rest lengths
    # h would compress it by EA (κh)²/24, the largest part of its discrete residual)
    rod.rest_lengths = np.linalg.norm(np.diff(x, axis=0), axis=1)
    rod.s_start = float(s[0])
    record(rod, boundary)
    rod.meta["lancret"] = {"M3": helix.M3, "kappa0": helix.kappa0, "K0": helix.K0,
                           "length": L}
    return rod


def _rest_tangents(helix: LancretHelix, s: np.ndarray):
    """Tangent of the rest curve (the third vector of its material frame is the tangent)."""
    d1, d2, d3 = helix.rest_material_frame(s)
    return d3, d1, d2


def perturb(rod: Rod, amplitude: float, seed: int, scale: float, n_modes: int = 4,
            fixed: tuple[int, int] = (2, 2), held: tuple[int, int] | None = None) -> Rod:
    """A copy of ``rod`` with a smooth, seeded random perturbation of its shape.

    The nodes move normal to the centerline (a tangential move only reparametrizes the curve)
    by a sum of ``n_modes`` random sine modes times a smooth window, at most
    ``amplitude·scale`` (e.g. scale = r0, or L for a straight rod). They are then put back on
    the edge lengths of ``rod`` by the smallest tangential correction that keeps the first/last
    ``held`` nodes (those the boundary holds; default ``fixed``), see
    :mod:`derod.model.lengths`: a perturbed shape, not a stretched rod. Where no such
    correction exists (a straight rod held at both ends) the normal move is kept as it is.
    Angles move by at most ``amplitude`` radians. The perturbation vanishes on the first/last
    ``fixed`` nodes and their edges' angles. A closed rod gets periodic modes of nodes and
    angles instead (``fixed`` and ``held`` are ignored).
    """
    if not (np.isfinite(amplitude) and amplitude >= 0):
        raise ValueError(f"perturbation amplitude must be >= 0, got {amplitude!r}")
    out = rod.copy()
    if amplitude == 0:
        return out
    rng = np.random.default_rng(seed)
    n = rod.n_edges
    if rod.closed:  # periodic: Fourier modes k = 1 … n_modes around the ring, no window
        k = np.arange(1, n_modes + 1)

        def periodic(u, ncomp):
            ph = 2.0 * np.pi * np.outer(u, k)
            f = (np.cos(ph) @ rng.standard_normal((n_modes, ncomp))
                 + np.sin(ph) @ rng.standard_normal((n_modes, ncomp))) / k.size
            peak = np.abs(f).max()
            return f / peak if peak > 0 else f

        out.nodes += periodic(np.arange(n) / n, 3) * amplitude * scale
        out.theta += periodic((np.arange(n) + 0.5) / n, 1)[:, 0] * amplitude
        return out
    i0, i1 = fixed[0] - 1, n - fixed[1] + 1  # window zero at nodes i0 and i1
    u_nodes = np.clip((np.arange(n + 1) - i0) / (i1 - i0), 0.0, 1.0)
    u_edges = np.clip((np.arange(n) + 0.5 - i0) / (i1 - i0), 0.0, 1.0)

    def field(u, ncomp):
        k = np.arange(1, n_modes + 1)
        coef = rng.standard_normal((n_modes, ncomp)) / k[:, None]
        f = np.sin(np.pi * np.outer(u, k)) @ coef
        f *= (np.sin(np.pi * u) ** 2)[:, None]
        peak = np.abs(f).max()
        return f / peak if peak > 0 else f

    dx = field(u_nodes, 3)
    dth = field(u_edges, 1)[:, 0] * amplitude
    t = _node_tangents(rod.nodes)
    dx -= np.einsum("ij,ij->i", dx, t)[:, None] * t
    peak = np.linalg.norm(dx, axis=1).max()
    if peak > 0:
        dx *= amplitude * scale / peak
    dx[: fixed[0]] = 0.0
    dx[n + 1 - fixed[1] :] = 0.0
    dth[: fixed[0] - 1] = 0.0
    dth[n - fixed[1] + 1 :] = 0.0
    held = fixed if held is None else held
    x = rod.nodes + dx
    lengths = np.linalg.norm(np.diff(rod.nodes, axis=0), axis=1)
    if held[1] == 0 or held[0] == 0:
        moved = integrate_lengths(x, lengths, from_end=held[0] == 0)
        out.nodes[:] = moved if np.isfinite(moved).all() else x
    else:
        free = np.ones(n + 1)
        free[: held[0]] = 0.0
        free[n + 1 - held[1] :] = 0.0
        moved = project_to_lengths(x, lengths, free, 12, rtol=1e-10)
        out.nodes[:] = x if moved is None else moved
    out.theta += dth
    return out


def _node_tangents(x: np.ndarray) -> np.ndarray:
    """Unit tangents (n+1, 3) at the nodes: the mean of the adjacent edges' directions."""
    e = np.diff(x, axis=0)
    e /= np.linalg.norm(e, axis=1)[:, None]
    t = np.empty_like(x)
    t[0], t[-1] = e[0], e[-1]
    t[1:-1] = e[:-1] + e[1:]
    return t / np.linalg.norm(t, axis=1)[:, None]
