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

The tube meshes are in :mod:`derod.output.tube_mesh`, the validated arrays and edge/node
averages in :mod:`derod.output.mesh_arrays`; both are re-exported here.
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
from numpy.typing import ArrayLike

from derod.errors import DerodError
from derod.output.files import atomic_write, atomic_write_text
from derod.output.mesh_arrays import as_field, as_nodes, edge_to_node, node_to_edge
from derod.output.tube_mesh import (  # re-exported: the one import path of every mesh builder
    STRIPE_HALF_WIDTH,
    closed_node_frames,
    closed_tube_mesh,
    node_frames,
    tube_geometry,
    tube_mesh,
    tube_normals,
    tube_radius,
    tube_triangles,
)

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

_FORMATS = {".vtu": "vtu", ".vtk": "vtk"}


# --------------------------------------------------------------------------------------------
# centerline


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
    pts = as_nodes(x)
    n_edges = pts.shape[0] - 1
    pdata = {k: as_field(k, v, n_edges + 1, "point") for k, v in (point_data or {}).items()}
    cdata = {k: [as_field(k, v, n_edges, "cell")] for k, v in (cell_data or {}).items()}
    j = np.arange(n_edges, dtype=np.int64)
    lines = np.stack([j, j + 1], axis=1)
    return meshio.Mesh(pts, [("line", lines)], point_data=pdata, cell_data=cdata)


def closed_centerline_mesh(
    x: ArrayLike,
    point_data: Mapping[str, ArrayLike] | None = None,
    cell_data: Mapping[str, ArrayLike] | None = None,
) -> meshio.Mesh:
    """The centerline of a closed rod: ``N`` points ``x`` ``(N, 3)`` and ``N`` line cells
    ``[j, (j+1) mod N]`` (the last joins x_{N−1} to x_0, so the polyline closes); point and
    cell data both have length ``N``."""
    pts = as_nodes(x)
    n = pts.shape[0]
    pdata = {k: as_field(k, v, n, "point") for k, v in (point_data or {}).items()}
    cdata = {k: [as_field(k, v, n, "cell")] for k, v in (cell_data or {}).items()}
    j = np.arange(n, dtype=np.int64)
    lines = np.stack([j, (j + 1) % n], axis=1)
    return meshio.Mesh(pts, [("line", lines)], point_data=pdata, cell_data=cdata)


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
    pts = as_nodes(x)
    n = pts.shape[0]
    fields = {k: as_field(k, v, n, "point") for k, v in (point_data or {}).items()}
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
    pts = as_nodes(x)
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
