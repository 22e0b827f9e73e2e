"""VTK export of rods through meshio: centerlines, tubes, time series and mode animations.

Conventions (all arrays are float64 numpy arrays, lengths in the rod's length unit):

* a rod with ``N`` edges has nodes ``x`` of shape ``(N+1, 3)``; edge ``j`` joins nodes ``j`` and
  ``j+1``;
* per-edge material directors ``d1``, ``d2`` have shape ``(N, 3)`` (unit, normal to the edge
  tangent);
* node fields have shape ``(N+1,)`` (scalars) or ``(N+1, k)`` (vectors, usually ``k = 3``);
  edge (cell) fields have shape ``(N,)`` or ``(N, k)``.

Files are written atomically (:func:`derod.output.files.atomic_write`); ``.vtu`` is VTK XML, binary,
zlib-compressed, readable by ParaView and ``vtkXMLUnstructuredGridReader``; ``.vtk`` is the
legacy binary format (meshio writes version 5.1, which needs VTK >= 9.1 to read).
"""

from __future__ import annotations

import base64
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import meshio
import numpy as np
from numpy.typing import ArrayLike, NDArray

from derod.errors import DerodError
from derod.output.files import atomic_write, atomic_write_text

__all__ = [
    "centerline_mesh",
    "closed_centerline_mesh",
    "closed_node_frames",
    "closed_tube_mesh",
    "edge_to_node",
    "node_to_edge",
    "node_frames",
    "tube_geometry",
    "tube_triangles",
    "tube_mesh",
    "tube_normals",
    "tube_radius",
    "write_mesh",
    "write_polyline",
    "write_collection",
    "write_series",
    "read_series",
    "mode_meshes",
    "STRIPE_HALF_WIDTH",
]

FloatArray = NDArray[np.float64]

#: Half-width (rad) of the ``stripe`` band of :func:`tube_mesh`: the band covers 1/8 of the
#: circumference, centered on ``d1``.
STRIPE_HALF_WIDTH = math.pi / 8

_FORMATS = {".vtu": "vtu", ".vtk": "vtk"}


# --------------------------------------------------------------------------------------------
# validation helpers


def _nodes(x: ArrayLike) -> FloatArray:
    """``x`` as a float64 ``(N+1, 3)`` array with ``N >= 1`` and finite entries."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 2:
        raise ValueError(f"nodes x must have shape (N+1, 3) with N >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("nodes x contain NaN or inf")
    return np.ascontiguousarray(arr)


def _field(name: str, values: ArrayLike, n: int, where: str) -> np.ndarray:
    """A data array of length ``n`` (``(n,)`` or ``(n, k)``), in a dtype VTK files can hold."""
    arr = np.asarray(values)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    elif arr.dtype.kind not in "iuf":
        raise ValueError(f"{where} field '{name}' must be numeric, got dtype {arr.dtype}")
    if arr.ndim not in (1, 2) or arr.shape[0] != n:
        raise ValueError(
            f"{where} field '{name}' must have length {n} (shape ({n},) or ({n}, k)), "
            f"got shape {arr.shape}"
        )
    return np.ascontiguousarray(arr)


def _unit_rows(v: FloatArray) -> tuple[FloatArray, NDArray[np.float64]]:
    """Row-normalized copy of ``v`` and the row norms (zero rows stay zero)."""
    norm = np.linalg.norm(v, axis=1)
    safe = np.where(norm > 0.0, norm, 1.0)
    return v / safe[:, None], norm


# --------------------------------------------------------------------------------------------
# centerline


def edge_to_node(values: ArrayLike) -> np.ndarray:
    """Average per-edge values ``(N,)``/``(N, k)`` to the nodes ``(N+1,)``/``(N+1, k)``.

    Interior node ``i`` gets the mean of edges ``i-1`` and ``i``; the two end nodes copy their
    single edge. Averaged unit vectors (e.g. ``d1``) are not unit any more: normalize if needed.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (1, 2) or v.shape[0] < 1:
        raise ValueError(f"edge values must have shape (N,) or (N, k) with N >= 1, got {v.shape}")
    out = np.empty((v.shape[0] + 1,) + v.shape[1:], dtype=np.float64)
    out[0] = v[0]
    out[-1] = v[-1]
    out[1:-1] = 0.5 * (v[:-1] + v[1:])
    return out


def node_to_edge(values: ArrayLike) -> np.ndarray:
    """Average per-node values ``(N+1,)``/``(N+1, k)`` to the edges: ``(v[j] + v[j+1]) / 2``."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (1, 2) or v.shape[0] < 2:
        raise ValueError(
            f"node values must have shape (N+1,) or (N+1, k) with N >= 1, got {v.shape}"
        )
    return 0.5 * (v[:-1] + v[1:])


def centerline_mesh(
    x: ArrayLike,
    point_data: Mapping[str, ArrayLike] | None = None,
    cell_data: Mapping[str, ArrayLike] | None = None,
) -> meshio.Mesh:
    """The rod centerline as a polyline mesh.

    Points are the nodes ``x`` ``(N+1, 3)``; one ``"line"`` cell block holds the ``N`` edges
    ``[j, j+1]``. ``point_data`` arrays must have length ``N+1``, ``cell_data`` arrays length
    ``N`` (per-edge vectors such as ``d1`` can go either here or, through :func:`edge_to_node`,
    into ``point_data``). Raises ``ValueError`` naming a field whose length is wrong.
    """
    pts = _nodes(x)
    n_edges = pts.shape[0] - 1
    pdata = {k: _field(k, v, n_edges + 1, "point") for k, v in (point_data or {}).items()}
    cdata = {k: [_field(k, v, n_edges, "cell")] for k, v in (cell_data or {}).items()}
    j = np.arange(n_edges, dtype=np.int64)
    lines = np.stack([j, j + 1], axis=1)
    return meshio.Mesh(pts, [("line", lines)], point_data=pdata, cell_data=cdata)


# --------------------------------------------------------------------------------------------
# tube


def node_frames(x: ArrayLike, d1: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Orthonormal frames ``(t, e1, e2)`` at the nodes, each of shape ``(N+1, 3)``.

    ``t[i]`` is the normalized mean of the unit tangents of the edges adjacent to node ``i`` (the
    single edge tangent at the ends). ``e1[i]`` is the node average of ``d1`` (``(N, 3)``, see
    :func:`edge_to_node`) with its component along ``t[i]`` removed, normalized; ``e2 = t × e1``.
    Degenerate cases (a cusp where adjacent tangents cancel, or averaged directors that cancel
    or are parallel to ``t``) fall back to an adjacent edge's tangent / director, then to an
    arbitrary normal, so the frame is always orthonormal.
    """
    pts = _nodes(x)
    n_edges = pts.shape[0] - 1
    dir1 = np.asarray(d1, dtype=np.float64)
    if dir1.shape != (n_edges, 3):
        raise ValueError(f"d1 must have shape (N, 3) = ({n_edges}, 3), got {dir1.shape}")
    if not np.all(np.isfinite(dir1)):
        raise ValueError("d1 contains NaN or inf")
    edge_t, edge_len = _unit_rows(np.diff(pts, axis=0))
    if np.any(edge_len == 0.0):
        raise ValueError(f"edge {int(np.argmin(edge_len))} has zero length")

    t, t_norm = _unit_rows(edge_to_node(edge_t))
    bad_t = t_norm < 1e-8
    if np.any(bad_t):  # cusp: use the incoming edge's tangent
        idx = np.flatnonzero(bad_t)
        t[idx] = edge_t[np.maximum(idx - 1, 0)]

    def project(v: FloatArray) -> tuple[FloatArray, NDArray[np.float64]]:
        return _unit_rows(v - np.sum(v * t, axis=1)[:, None] * t)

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
    if int(n_sides) != n_sides or n_sides < 3:
        raise ValueError(f"n_sides must be an integer >= 3, got {n_sides}")
    n_sides = int(n_sides)
    pts = _nodes(x)
    n_nodes = pts.shape[0]
    r = _radii(radius, n_nodes)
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
    pts = _nodes(x)
    n_nodes = pts.shape[0]
    points, tris = tube_geometry(pts, d1, radius, n_sides, caps=caps)
    n_sides = int(n_sides)
    fields = {k: _field(k, v, n_nodes, "point") for k, v in (point_data or {}).items()}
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


def closed_centerline_mesh(
    x: ArrayLike,
    point_data: Mapping[str, ArrayLike] | None = None,
    cell_data: Mapping[str, ArrayLike] | None = None,
) -> meshio.Mesh:
    """The centerline of a closed rod: ``N`` points ``x`` ``(N, 3)`` and ``N`` line cells
    ``[j, (j+1) mod N]`` (the last joins x_{N−1} to x_0, so the polyline closes); point and
    cell data both have length ``N``."""
    pts = _nodes(x)
    n = pts.shape[0]
    pdata = {k: _field(k, v, n, "point") for k, v in (point_data or {}).items()}
    cdata = {k: [_field(k, v, n, "cell")] for k, v in (cell_data or {}).items()}
    j = np.arange(n, dtype=np.int64)
    lines = np.stack([j, (j + 1) % n], axis=1)
    return meshio.Mesh(pts, [("line", lines)], point_data=pdata, cell_data=cdata)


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
    pts = _nodes(x)
    dir1 = np.asarray(d1, dtype=np.float64)
    n = pts.shape[0]
    if dir1.shape != (n, 3) or not np.all(np.isfinite(dir1)):
        raise ValueError(f"d1 must be a finite (N, 3) = ({n}, 3) array, got {dir1.shape}")
    edge_t, edge_len = _unit_rows(np.roll(pts, -1, axis=0) - pts)
    if np.any(edge_len == 0.0):
        raise ValueError(f"edge {int(np.argmin(edge_len))} has zero length")
    prev_d1 = np.roll(dir1, 1, axis=0)
    prev_d1[0] = _rotate_about(dir1[-1:], edge_t[-1:], -float(closure))[0]
    t, t_norm = _unit_rows(np.roll(edge_t, 1, axis=0) + edge_t)
    bad = t_norm < 1e-8
    t[bad] = edge_t[bad]
    avg = 0.5 * (prev_d1 + dir1)
    avg -= np.sum(avg * t, axis=1)[:, None] * t
    e1, e1_norm = _unit_rows(avg)
    bad = e1_norm < 1e-8
    if np.any(bad):
        alt, _ = _unit_rows(dir1 - np.sum(dir1 * t, axis=1)[:, None] * t)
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
    if int(n_sides) != n_sides or n_sides < 3:
        raise ValueError(f"n_sides must be an integer >= 3, got {n_sides}")
    n_sides = int(n_sides)
    pts = _nodes(x)
    n = pts.shape[0]
    r = _radii(radius, n)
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
        pdata[name] = np.repeat(_field(name, v, n, "point"), n_sides, axis=0)
    wrapped = np.abs(np.angle(np.exp(1j * theta)))
    ring = (wrapped <= STRIPE_HALF_WIDTH * (1.0 + 1e-12)).astype(np.float64)
    pdata["stripe"] = np.tile(ring, n)
    pdata["Normals"] = offsets.reshape(-1, 3)
    return meshio.Mesh(points, [("triangle", tris)], point_data=pdata)


def tube_normals(x: ArrayLike, d1: ArrayLike, n_sides: int = 16, caps: bool = True
                 ) -> FloatArray:
    """Unit outward normals ``(P, 3)`` of the points of :func:`tube_geometry`."""
    pts = _nodes(x)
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
        pts = _nodes(x)
        if pts.shape[0] != b.shape[0]:
            raise ValueError(f"B has length {b.shape[0]} but x has {pts.shape[0]} nodes")
        r0 = 0.01 * float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    if not math.isfinite(r0) or r0 <= 0.0:
        raise ValueError(f"r0 must be positive and finite, got {r0}")
    return r0 * (b / b[0]) ** 0.25


# --------------------------------------------------------------------------------------------
# files


def _format(path: Path) -> str:
    try:
        return _FORMATS[path.suffix.lower()]
    except KeyError:
        raise ValueError(
            f"cannot write '{path}': unsupported suffix '{path.suffix}' (use .vtu or .vtk)"
        ) from None


def write_mesh(path: str | os.PathLike[str], mesh: meshio.Mesh,
               field_data: Mapping[str, float] | None = None,
               comment: str | None = None) -> Path:
    """Write ``mesh`` atomically; ``.vtu`` → VTK XML (binary, zlib), ``.vtk`` → legacy binary.

    In ``.vtu`` files a point field ``"Normals"`` is marked as the active normals (ParaView
    then shades the surface smoothly with no filter), ``field_data`` (numbers) is written as
    VTK field data (``TimeValue`` is the time ParaView shows for a frame), and ``comment``
    (e.g. the derod version) as an XML comment: string field data is left out because meshio
    cannot read it back. meshio writes none of these, so they are added to its XML.
    """
    target = Path(path)
    fmt = _format(target)
    extra = dict(field_data or {})
    if fmt != "vtu" and (extra or comment):
        raise ValueError(f"field data needs a .vtu file, got '{target.name}'")

    def write(tmp: Path) -> None:
        meshio.write(tmp, mesh, file_format=fmt, binary=True)
        if fmt == "vtu":
            _finish_vtu(tmp, "Normals" in mesh.point_data, extra, comment)

    return atomic_write(target, write)


def _vtp_array(name: str, values: np.ndarray) -> str:
    """One binary (base64, UInt32 byte-count header) ``DataArray`` of a VTK XML file."""
    arr = np.ascontiguousarray(values)
    kind = {"f": "Float64", "i": "Int64", "u": "UInt8"}[arr.dtype.kind]
    arr = arr.astype({"Float64": "<f8", "Int64": "<i8", "UInt8": "u1"}[kind], copy=False)
    comps = 1 if arr.ndim == 1 else arr.shape[1]
    raw = arr.tobytes()
    blob = base64.b64encode(np.uint32(len(raw)).tobytes() + raw).decode("ascii")
    named = f' Name="{name}"' if name else ""
    return (f'<DataArray type="{kind}"{named} NumberOfComponents="{comps}" format="binary">'
            f"{blob}</DataArray>")


def write_polyline(path: str | os.PathLike[str], x: ArrayLike,
                   point_data: Mapping[str, ArrayLike] | None = None,
                   field_data: Mapping[str, float] | None = None, comment: str | None = None,
                   closed: bool = False) -> Path:
    """The centerline as ONE polyline cell in a VTK XML PolyData file (``.vtp``), atomically.

    ParaView's Tube filter (``vtkTubeFilter``) takes it directly, without Extract Surface, and
    makes one smooth tube. ``x`` ``(n, 3)`` points; ``closed``: the polyline returns to point 0
    (a ring). ``point_data`` arrays ``(n,)``/``(n, k)``; a single polyline has no per-edge cells,
    so edge fields must be given as node values. ``field_data`` and ``comment`` as in
    :func:`write_mesh`. meshio cannot write polylines, so the XML is written here."""
    target = Path(path)
    if target.suffix.lower() != ".vtp":
        raise ValueError(f"cannot write '{target}': a polyline file must end with .vtp")
    pts = _nodes(x)
    n = pts.shape[0]
    fields = {k: _field(k, v, n, "point") for k, v in (point_data or {}).items()}
    conn = np.arange(n + 1 if closed else n, dtype=np.int64) % n
    parts = ['<?xml version="1.0"?>\n']
    if comment:
        parts.append(f"<!--{comment.replace('--', '- -')}-->\n")
    parts.append('<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
                 'header_type="UInt32">\n<PolyData>\n')
    if field_data:
        body = "".join(_field_array(k, v) for k, v in field_data.items())
        parts.append(f"<FieldData>{body}</FieldData>\n")
    parts.append(f'<Piece NumberOfPoints="{n}" NumberOfVerts="0" NumberOfLines="1" '
                 'NumberOfStrips="0" NumberOfPolys="0">\n<PointData>')
    parts.extend(_vtp_array(k, v) for k, v in fields.items())
    parts.append("</PointData>\n<Points>" + _vtp_array("", pts) + "</Points>\n<Lines>")
    parts.append(_vtp_array("connectivity", conn).replace(' NumberOfComponents="1"', ""))
    parts.append(_vtp_array("offsets", np.array([conn.size], dtype=np.int64))
                 .replace(' NumberOfComponents="1"', ""))
    parts.append("</Lines>\n</Piece>\n</PolyData>\n</VTKFile>\n")
    return atomic_write_text(target, "".join(parts))


def _field_array(name: str, value: float) -> str:
    v = float(value)
    text = repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                            ("inf" if v > 0 else "-inf"))
    return (f'<DataArray type="Float64" Name="{name}" NumberOfTuples="1" format="ascii">'
            f"{text}</DataArray>")


def _finish_vtu(path: Path, normals: bool, field_data: Mapping[str, float],
                comment: str | None) -> None:
    """Mark the active normals, add field data and a comment to a ``.vtu`` written by meshio."""
    if not normals and not field_data and not comment:
        return
    data = path.read_bytes()
    if comment:
        text = comment.replace("--", "- -")
        data = data.replace(b"<UnstructuredGrid>", f"<!--{text}-->\n<UnstructuredGrid>".encode(),
                            1)
    if normals:
        data = data.replace(b"<PointData>", b'<PointData Normals="Normals">', 1)
    if field_data:
        body = "".join(_field_array(k, v) for k, v in field_data.items())
        data = data.replace(b"<UnstructuredGrid>",
                            f"<UnstructuredGrid>\n<FieldData>{body}</FieldData>".encode(), 1)
    path.write_bytes(data)


def write_series(
    path_pvd: str | os.PathLike[str],
    meshes: Sequence[meshio.Mesh],
    times: Sequence[float],
    field_data: Mapping[str, float] | None = None,
    frame_data: Sequence[Mapping[str, float]] | None = None,
) -> Path:
    """Write a time series as ``.vtu`` frames plus a ParaView ``.pvd`` collection.

    Frame ``k`` goes to ``<stem>_frames/frame_{k:05d}.vtu`` next to ``path_pvd`` (the directory
    is created if needed), each atomically; the ``.pvd`` (``<VTKFile type="Collection">`` with
    one ``<DataSet timestep=... file=...>`` per frame, relative POSIX paths, times written with
    ``repr`` so they read back exactly) is written atomically last, so it never names a missing
    frame. Frames left over in that directory from an earlier, longer series are not removed.
    ``field_data`` (e.g. an eigenvalue) goes into every frame beside ``TimeValue``, and
    ``frame_data[k]`` into frame ``k`` alone.
    """
    pvd = Path(path_pvd)
    if pvd.suffix.lower() != ".pvd":
        raise ValueError(f"time series file must end with .pvd, got '{pvd}'")
    if len(meshes) != len(times):
        raise ValueError(f"{len(meshes)} meshes but {len(times)} times")
    if len(meshes) == 0:
        raise ValueError("a time series needs at least one frame")
    if frame_data is not None and len(frame_data) != len(meshes):
        raise ValueError(f"{len(meshes)} meshes but {len(frame_data)} frame_data entries")
    ts = [float(t) for t in times]
    if not all(math.isfinite(t) for t in ts):
        raise ValueError("times must be finite")
    frames_dir = pvd.parent / f"{pvd.stem}_frames"
    frames_dir.mkdir(exist_ok=True)
    entries = []
    for k, (mesh, t) in enumerate(zip(meshes, ts, strict=True)):
        frame = frames_dir / f"frame_{k:05d}.vtu"
        own = frame_data[k] if frame_data is not None else {}
        write_mesh(frame, mesh, {**(field_data or {}), **own, "TimeValue": t})
        entries.append((t, f"{frames_dir.name}/{frame.name}"))
    return write_collection(pvd, entries)


def write_collection(path_pvd: str | os.PathLike[str],
                     entries: Sequence[tuple[float, str]]) -> Path:
    """Write the ParaView ``.pvd`` collection of frames already written, atomically:
    ``entries`` (time, frame path relative to the ``.pvd``'s directory, '/'-separated), times
    written with ``repr`` so they read back exactly (see :func:`write_series`)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for t, rel in entries:
        ET.SubElement(collection, "DataSet", timestep=repr(float(t)), group="", part="0",
                      file=rel)
    ET.indent(root)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    return atomic_write_text(Path(path_pvd), text)


def read_series(path_pvd: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """Read a ``.pvd`` collection: ``[(time, frame path), ...]`` in file order.

    Relative frame paths are resolved against the directory of the ``.pvd``. Raises
    :class:`~derod.errors.DerodError` if the file is not a VTK collection.
    """
    pvd = Path(path_pvd)
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError as exc:
        raise DerodError(f"'{pvd}' is not a valid .pvd file: {exc}") from exc
    collection = root.find("Collection")
    if root.tag != "VTKFile" or root.get("type") != "Collection" or collection is None:
        raise DerodError(f"'{pvd}' is not a VTK collection (.pvd) file")
    out: list[tuple[float, Path]] = []
    for ds in collection.iter("DataSet"):
        file = ds.get("file")
        if file is None:
            raise DerodError(f"'{pvd}': a DataSet has no 'file' attribute")
        try:
            t = float(ds.get("timestep", "0"))
        except ValueError as exc:
            raise DerodError(f"'{pvd}': bad timestep {ds.get('timestep')!r}") from exc
        out.append((t, pvd.parent / file))
    return out


# --------------------------------------------------------------------------------------------
# modes


def mode_meshes(
    x: ArrayLike,
    mode_dx: ArrayLike,
    amplitude: float,
    n_frames: int = 24,
    point_data: Mapping[str, ArrayLike] | None = None,
    closed: bool = False,
    cell_data: Mapping[str, ArrayLike] | None = None,
) -> tuple[list[meshio.Mesh], list[float]]:
    """Centerline meshes animating a mode shape, for :func:`write_series`.

    ``mode_dx`` ``(N+1, 3)`` is the nodal displacement of the mode. Frame ``k`` (``k = 0 ..
    n_frames-1``) has points ``x + amplitude sin(2πk/n_frames) mode_dx / max_i |mode_dx[i]|``, so
    the largest nodal displacement swings between ±``amplitude`` (reached exactly when
    ``n_frames`` is a multiple of 4) and frame 0 is ``x``. Every frame carries the point vectors
    ``"mode"`` (= ``mode_dx``) and ``"displacement"`` (its offset from ``x``) plus the fields in
    ``point_data`` (and the cell fields of ``cell_data``, one value per edge). Times are the phase
    ``k / n_frames`` (fraction of a period). ``closed``:
    the nodes (N, 3) of a closed rod (:func:`closed_centerline_mesh`).
    """
    pts = _nodes(x)
    dx = np.asarray(mode_dx, dtype=np.float64)
    if dx.shape != pts.shape:
        raise ValueError(f"mode_dx must have the shape of x {pts.shape}, got {dx.shape}")
    scale = float(np.max(np.linalg.norm(dx, axis=1)))
    if not math.isfinite(scale) or scale == 0.0:
        raise ValueError("mode_dx must be finite and not identically zero")
    if int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames}")
    if not math.isfinite(amplitude):
        raise ValueError(f"amplitude must be finite, got {amplitude}")
    n_frames = int(n_frames)
    for reserved in ("mode", "displacement"):
        if point_data and reserved in point_data:
            raise ValueError(f"point field '{reserved}' is reserved by mode_meshes")
    unit = dx / scale
    meshes: list[meshio.Mesh] = []
    times: list[float] = []
    for k in range(n_frames):
        offset = (amplitude * math.sin(2.0 * math.pi * k / n_frames)) * unit
        pdata = {"mode": dx, "displacement": offset, **(point_data or {})}
        mesh = closed_centerline_mesh if closed else centerline_mesh
        meshes.append(mesh(pts + offset, point_data=pdata, cell_data=cell_data))
        times.append(k / n_frames)
    return meshes, times
