"""The tube around a rod's centerline, for ParaView: node frames, the triangulated tube of an
open rod (with caps) and of a closed one, its normals and its radius along the rod
(conventions: :mod:`derod.output.vtk`)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import meshio
import numpy as np
from numpy.typing import ArrayLike, NDArray

from derod.output.mesh_arrays import FloatArray, as_field, as_nodes, edge_to_node, unit_rows

#: Half-width (rad) of the ``stripe`` band of :func:`tube_mesh`: the band covers 1/8 of the
#: circumference, centered on ``d1``.
STRIPE_HALF_WIDTH = math.pi / 8


def node_frames(x: ArrayLike, d1: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Orthonormal frames ``(t, e1, e2)`` at the nodes, each of shape ``(N+1, 3)``.

    ``t[i]`` is the normalized mean of the unit tangents of the edges adjacent to node ``i`` (the
    single edge tangent at the ends). ``e1[i]`` is the node average of ``d1`` (``(N, 3)``, see
    :func:`edge_to_node`) with its component along ``t[i]`` removed, normalized; ``e2 = t × e1``.
    Degenerate cases (a cusp where adjacent tangents cancel, or averaged directors that cancel
    or are parallel to ``t``) fall back to an adjacent edge's tangent / director, then to an
    arbitrary normal, so the frame is always orthonormal.
    """
    pts = as_nodes(x)
    n_edges = pts.shape[0] - 1
    dir1 = np.asarray(d1, dtype=np.float64)
    if dir1.shape != (n_edges, 3):
        raise ValueError(f"d1 must have shape (N, 3) = ({n_edges}, 3), got {dir1.shape}")
    if not np.all(np.isfinite(dir1)):
        raise ValueError("d1 contains NaN or inf")
    edge_t, edge_len = unit_rows(np.diff(pts, axis=0))
    if np.any(edge_len == 0.0):
        raise ValueError(f"edge {int(np.argmin(edge_len))} has zero length")

    t, t_norm = unit_rows(edge_to_node(edge_t))
    bad_t = t_norm < 1e-8
    if np.any(bad_t):  # cusp: use the incoming edge's tangent
        idx = np.flatnonzero(bad_t)
        t[idx] = edge_t[np.maximum(idx - 1, 0)]

    def project(v: FloatArray) -> tuple[FloatArray, NDArray[np.float64]]:
        return unit_rows(v - np.sum(v * t, axis=1)[:, None] * t)

    e1, e1_norm = project(edge_to_node(dir1))
    for candidate in (np.vstack([dir1[:1], dir1]), np.vstack([dir1, dir1[-1:]])):
        bad = e1_norm < 1e-8
        if not np.any(bad):
            break
        alt, alt_norm = project(candidate)
        e1[bad], e1_norm[bad] = alt[bad], alt_norm[bad]
    bad = e1_norm < 1e-8
    if np.any(bad):  # any unit vector normal to t
        helper = np.where(np.abs(t[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        alt, _ = project(helper)
        e1[bad] = alt[bad]
    e2 = np.cross(t, e1)
    return t, e1, e2


def _tube_input(x, radius, n_sides) -> tuple[int, np.ndarray, np.ndarray]:
    """(n_sides, nodes (n, 3), radii (n,)) of a tube's arguments, checked."""
    if int(n_sides) != n_sides or n_sides < 3:
        raise ValueError(f"n_sides must be an integer >= 3, got {n_sides}")
    pts = as_nodes(x)
    return int(n_sides), pts, _radii(radius, pts.shape[0])


def _radii(radius: float | ArrayLike, n_nodes: int) -> FloatArray:
    """``radius`` as a positive, finite ``(n_nodes,)`` array."""
    r = np.asarray(radius, dtype=np.float64)
    if r.ndim == 0:
        r = np.full(n_nodes, float(r))
    if r.shape != (n_nodes,):
        raise ValueError(f"radius must be a float or have shape ({n_nodes},), got {r.shape}")
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise ValueError("radius must be positive and finite")
    return r


def tube_geometry(
    x: ArrayLike,
    d1: ArrayLike,
    radius: float | ArrayLike,
    n_sides: int = 16,
    caps: bool = True,
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Points ``(P, 3)`` and outward-oriented triangles ``(T, 3)`` of a tube around the rod.

    Layout of the points: ring ``i`` (node ``i``, ``i = 0..N``) occupies indices
    ``i*n_sides + k`` for ``k = 0..n_sides-1``, at ``x[i] + r[i] (cos θk e1[i] + sin θk e2[i])``
    with ``θk = 2πk/n_sides`` and the frame of :func:`node_frames` (so ``k = 0`` points along
    ``d1``). With ``caps`` two more points follow: the centers ``x[0]`` and ``x[N]``.

    Triangles: ``2·N·n_sides`` on the sides (two per quad between rings ``i`` and ``i+1``), then,
    with ``caps``, a fan of ``n_sides`` triangles on each end. All are counter-clockwise seen from
    outside (normals point away from the axis, ``-t`` on the first cap, ``+t`` on the last), so
    the surface is closed and consistently oriented. ``radius`` is a float or ``(N+1,)``.
    """
    n_sides, pts, r = _tube_input(x, radius, n_sides)
    n_nodes = pts.shape[0]
    _, e1, e2 = node_frames(pts, d1)

    theta = 2.0 * np.pi * np.arange(n_sides) / n_sides
    cos, sin = np.cos(theta), np.sin(theta)
    offsets = cos[None, :, None] * e1[:, None, :] + sin[None, :, None] * e2[:, None, :]
    rings = pts[:, None, :] + r[:, None, None] * offsets  # (N+1, n_sides, 3)
    points = rings.reshape(-1, 3)

    tris = tube_triangles(n_sides, np.arange(n_nodes), n_nodes, caps=caps)
    if caps:
        points = np.vstack([points, pts[:1], pts[-1:]])
    return points, tris


def tube_triangles(
    n_sides: int, ring_nodes: ArrayLike, n_nodes: int, caps: bool = True
) -> NDArray[np.int64]:
    """Triangles ``(T, 3)`` joining the rings of the nodes ``ring_nodes`` (increasing).

    Indices refer to the point layout of :func:`tube_geometry` for a rod of ``n_nodes`` nodes.
    ``ring_nodes = arange(n_nodes)`` gives the full tube; a subset gives a coarser tube through
    those rings only (used for pictures). With ``caps`` the fans close the first and last rings
    of ``ring_nodes`` on the cap centers ``n_nodes*n_sides`` and ``n_nodes*n_sides + 1`` (so
    ``ring_nodes`` should then start at 0 and end at ``n_nodes-1``).
    """
    rings = np.asarray(ring_nodes, dtype=np.int64)
    k = np.arange(n_sides)[None, :]
    k_next = (k + 1) % n_sides
    a = rings[:-1, None] * n_sides + k
    b = rings[:-1, None] * n_sides + k_next
    c = rings[1:, None] * n_sides + k_next
    d = rings[1:, None] * n_sides + k
    quads = np.stack([np.stack([a, b, c], axis=-1), np.stack([a, c, d], axis=-1)], axis=2)
    side = quads.reshape(-1, 3)
    if not caps:
        return side.astype(np.int64)
    c0 = n_nodes * n_sides
    first = rings[0] * n_sides
    last = rings[-1] * n_sides
    cap0 = np.stack([np.full(n_sides, c0), first + k_next[0], first + k[0]], axis=1)
    cap1 = np.stack([np.full(n_sides, c0 + 1), last + k[0], last + k_next[0]], axis=1)
    return np.vstack([side, cap0, cap1]).astype(np.int64)


def tube_mesh(
    x: ArrayLike,
    d1: ArrayLike,
    radius: float | ArrayLike,
    n_sides: int = 16,
    point_data: Mapping[str, ArrayLike] | None = None,
    stripe: bool = True,
    caps: bool = True,
    normals: bool = True,
) -> meshio.Mesh:
    """A triangulated tube (``"triangle"`` cells) around the centerline, for ParaView.

    ``x`` ``(N+1, 3)``, ``d1`` ``(N, 3)``, ``radius`` a float or ``(N+1,)`` (see
    :func:`tube_radius`). Geometry, point order and orientation are those of
    :func:`tube_geometry`: ``(N+1)·n_sides`` ring points (+2 cap centers), ``2·N·n_sides``
    side triangles (+``2·n_sides`` cap triangles).

    ``point_data`` holds node fields ``(N+1,)``/``(N+1, k)``; each is repeated on its node's
    ring, and the cap centers get the end nodes' values. With ``stripe`` a point field
    ``"stripe"`` is added: 1.0 on ring points within ±π/8 of ``d1`` (a band 1/8 of the
    circumference wide, centered on ``θ = 0``), 0.0 elsewhere and on the cap centers, so that the
    twist of the material frame shows as a helical stripe.

    With ``normals`` a point field ``"Normals"`` holds the unit outward normal of each point:
    radial on the rings (``cos θk e1 + sin θk e2``), ``∓t`` at the two cap centers;
    :func:`write_mesh` marks it as the active normals of the ``.vtu``.
    """
    pts = as_nodes(x)
    n_nodes = pts.shape[0]
    points, tris = tube_geometry(pts, d1, radius, n_sides, caps=caps)
    n_sides = int(n_sides)
    fields = {k: as_field(k, v, n_nodes, "point") for k, v in (point_data or {}).items()}
    pdata: dict[str, np.ndarray] = {}
    for name, v in fields.items():
        ring_values = np.repeat(v, n_sides, axis=0)
        pdata[name] = np.concatenate([ring_values, v[:1], v[-1:]]) if caps else ring_values
    if stripe:
        if "stripe" in pdata:
            raise ValueError("point field 'stripe' clashes with the stripe of the tube")
        theta = 2.0 * np.pi * np.arange(n_sides) / n_sides
        wrapped = np.abs(np.angle(np.exp(1j * theta)))  # angular distance from d1, in [0, π]
        ring = (wrapped <= STRIPE_HALF_WIDTH * (1.0 + 1e-12)).astype(np.float64)
        band = np.tile(ring, n_nodes)
        pdata["stripe"] = np.concatenate([band, [0.0, 0.0]]) if caps else band
    if normals:
        if "Normals" in pdata:
            raise ValueError("point field 'Normals' clashes with the normals of the tube")
        pdata["Normals"] = tube_normals(pts, d1, n_sides, caps=caps)
    return meshio.Mesh(points, [("triangle", tris)], point_data=pdata)


def _rotate_about(v: FloatArray, axis: FloatArray, angle: float) -> FloatArray:
    """Rows of v rotated by ``angle`` about the unit rows of ``axis`` (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    dot = np.sum(axis * v, axis=1)[:, None]
    return c * v + s * np.cross(axis, v) + (1.0 - c) * dot * axis


def closed_node_frames(x: ArrayLike, d1: ArrayLike, closure: float = 0.0
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Frames ``(t, e1, e2)`` ``(N, 3)`` at the nodes of a closed rod (x ``(N, 3)``, d1
    ``(N, 3)`` per edge, edge j from x_j to x_{j+1 mod N}): ``t_i`` the normalized mean of the
    tangents of edges i−1 and i, ``e1_i`` the mean of their d1 projected normal to ``t_i``. At
    node 0 the frame of edge N−1 is first turned back by the closure Φ about its tangent (the
    material frame continues across the seam as θ^N = θ^0 + Φ), so ``e1_0`` follows edge 0."""
    pts = as_nodes(x)
    dir1 = np.asarray(d1, dtype=np.float64)
    n = pts.shape[0]
    if dir1.shape != (n, 3) or not np.all(np.isfinite(dir1)):
        raise ValueError(f"d1 must be a finite (N, 3) = ({n}, 3) array, got {dir1.shape}")
    edge_t, edge_len = unit_rows(np.roll(pts, -1, axis=0) - pts)
    if np.any(edge_len == 0.0):
        raise ValueError(f"edge {int(np.argmin(edge_len))} has zero length")
    prev_d1 = np.roll(dir1, 1, axis=0)
    prev_d1[0] = _rotate_about(dir1[-1:], edge_t[-1:], -float(closure))[0]
    t, t_norm = unit_rows(np.roll(edge_t, 1, axis=0) + edge_t)
    bad = t_norm < 1e-8
    t[bad] = edge_t[bad]
    avg = 0.5 * (prev_d1 + dir1)
    avg -= np.sum(avg * t, axis=1)[:, None] * t
    e1, e1_norm = unit_rows(avg)
    bad = e1_norm < 1e-8
    if np.any(bad):
        alt, _ = unit_rows(dir1 - np.sum(dir1 * t, axis=1)[:, None] * t)
        e1[bad] = alt[bad]
    return t, e1, np.cross(t, e1)


def closed_tube_mesh(x: ArrayLike, d1: ArrayLike, radius: float | ArrayLike,
                     closure: float = 0.0, n_sides: int = 16,
                     point_data: Mapping[str, ArrayLike] | None = None) -> meshio.Mesh:
    """The tube of a closed rod: rings at the N nodes (frames of :func:`closed_node_frames`)
    joined by ``2·N·n_sides`` triangles and no caps, the last band joining ring N−1 to ring 0:
    the surface closes on itself and shares its points. Ring 0 seen from edge N−1 is turned
    by the closure Φ about t_0, so point k of ring N−1 is joined to point k + round(Φ n/2π) of
    ring 0 (the last band is off by at most π/n_sides). ``stripe`` (along d1, as in
    :func:`tube_mesh`) and ``Normals`` are added; where Φ is not a whole turn the stripe jumps
    at the seam, as the painted line of a twisted ring does. ``radius`` a float or ``(N,)``;
    ``point_data`` fields ``(N,)``/``(N, k)``."""
    n_sides, pts, r = _tube_input(x, radius, n_sides)
    n = pts.shape[0]
    _, e1, e2 = closed_node_frames(pts, d1, closure)
    theta = 2.0 * np.pi * np.arange(n_sides) / n_sides
    offsets = (np.cos(theta)[None, :, None] * e1[:, None, :]
               + np.sin(theta)[None, :, None] * e2[:, None, :])
    points = (pts[:, None, :] + r[:, None, None] * offsets).reshape(-1, 3)
    side = tube_triangles(n_sides, np.arange(n), n, caps=False)
    shift = int(round(float(closure) * n_sides / (2.0 * np.pi))) % n_sides
    k = np.arange(n_sides)
    a = (n - 1) * n_sides + k
    b = (n - 1) * n_sides + (k + 1) % n_sides
    c = (k + 1 + shift) % n_sides
    d = (k + shift) % n_sides
    seam = np.stack([np.stack([a, b, c], axis=-1), np.stack([a, c, d], axis=-1)],
                    axis=1).reshape(-1, 3)
    tris = np.vstack([side, seam]).astype(np.int64)
    pdata: dict[str, np.ndarray] = {}
    for name, v in (point_data or {}).items():
        pdata[name] = np.repeat(as_field(name, v, n, "point"), n_sides, axis=0)
    wrapped = np.abs(np.angle(np.exp(1j * theta)))
    ring = (wrapped <= STRIPE_HALF_WIDTH * (1.0 + 1e-12)).astype(np.float64)
    pdata["stripe"] = np.tile(ring, n)
    pdata["Normals"] = offsets.reshape(-1, 3)
    return meshio.Mesh(points, [("triangle", tris)], point_data=pdata)


def tube_normals(x: ArrayLike, d1: ArrayLike, n_sides: int = 16, caps: bool = True
                 ) -> FloatArray:
    """Unit outward normals ``(P, 3)`` of the points of :func:`tube_geometry`."""
    pts = as_nodes(x)
    t, e1, e2 = node_frames(pts, d1)
    theta = 2.0 * np.pi * np.arange(int(n_sides)) / int(n_sides)
    ring = (np.cos(theta)[None, :, None] * e1[:, None, :]
            + np.sin(theta)[None, :, None] * e2[:, None, :]).reshape(-1, 3)
    if not caps:
        return ring
    return np.vstack([ring, -t[:1], t[-1:]])


def tube_radius(B: ArrayLike, r0: float | None = None, *, x: ArrayLike | None = None) -> FloatArray:
    """Display radius per node from the bending stiffness of a solid circular section.

    ``B`` ``(N+1,)`` is the per-node bending stiffness (any unit, positive); since
    ``B = E π r⁴ / 4`` the radius is ``r0 (B / B[0])^(1/4)``, so ``r0`` is the radius at node 0.
    If ``r0`` is ``None`` it defaults to 1% of the rod length, computed from the nodes ``x``
    ``(N+1, 3)`` (then required).
    """
    b = np.asarray(B, dtype=np.float64)
    if b.ndim != 1 or b.size < 1:
        raise ValueError(f"B must have shape (N+1,), got {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b <= 0.0):
        raise ValueError("B must be positive and finite to define a tube radius")
    if r0 is None:
        if x is None:
            raise ValueError("tube_radius needs r0 or the nodes x (default r0 = 1% of the length)")
        pts = as_nodes(x)
        if pts.shape[0] != b.shape[0]:
            raise ValueError(f"B has length {b.shape[0]} but x has {pts.shape[0]} nodes")
        r0 = 0.01 * float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    if not math.isfinite(r0) or r0 <= 0.0:
        raise ValueError(f"r0 must be positive and finite, got {r0}")
    return r0 * (b / b[0]) ** 0.25
