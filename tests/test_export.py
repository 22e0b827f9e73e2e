"""Tests of derod.output.vtk (VTK files through meshio) and derod.output.figures (PNG pictures).

Every file written is read back twice: with meshio and with VTK's own readers.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np
import pytest
import vtk
from vtk.util.numpy_support import vtk_to_numpy

from derod.output.figures import render_tube_png
from derod.output.vtk import (
    STRIPE_HALF_WIDTH,
    centerline_mesh,
    edge_to_node,
    mode_meshes,
    node_to_edge,
    read_series,
    tube_mesh,
    tube_radius,
    write_mesh,
    write_series,
)

VTK_LINE = 3
VTK_TRIANGLE = 5
N_EDGES = 40


# ------------------------------------------------------------------------------------------
# a test rod


@dataclass
class Rod:
    x: np.ndarray  # (N+1, 3) nodes
    d1: np.ndarray  # (N, 3)
    d2: np.ndarray  # (N, 3)
    t: np.ndarray  # (N, 3) unit edge tangents
    node_fields: dict[str, np.ndarray]  # each (N+1,)

    @property
    def n(self) -> int:
        return self.x.shape[0] - 1


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _transport(u: np.ndarray, t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """Parallel transport of u along the rotation taking t_from to t_to (Rodrigues)."""
    axis = np.cross(t_from, t_to)
    s = np.linalg.norm(axis)
    c = float(np.dot(t_from, t_to))
    if s < 1e-15:
        return u
    k = axis / s
    return u * c + np.cross(k, u) * s + k * np.dot(k, u) * (1.0 - c)


def make_rod(n: int = N_EDGES, seed: int = 7) -> Rod:
    """A noisy helix with a twisted Bishop frame and per-node fields."""
    rng = np.random.default_rng(seed)
    phi = np.linspace(0.0, 3.0 * np.pi, n + 1)
    x = np.stack([np.cos(phi), np.sin(phi), 0.25 * phi], axis=1)
    x += 0.02 * rng.standard_normal(x.shape)
    edges = np.diff(x, axis=0)
    lengths = np.linalg.norm(edges, axis=1)
    t = edges / lengths[:, None]

    u = np.empty_like(t)  # Bishop frame: parallel transport along the centerline
    u[0] = _unit(np.cross(t[0], [0.3, -0.2, 1.0]))
    for j in range(1, n):
        u[j] = _unit(_transport(u[j - 1], t[j - 1], t[j]))
        u[j] = _unit(u[j] - np.dot(u[j], t[j]) * t[j])
    v = np.cross(t, u)
    theta = 0.35 * np.arange(n) + 0.05 * rng.standard_normal(n)  # material twist angle
    d1 = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    d2 = np.cross(t, d1)

    s = np.concatenate([[0.0], np.cumsum(lengths)])
    voronoi = np.zeros(n + 1)
    voronoi[1:-1] = 0.5 * (lengths[:-1] + lengths[1:])
    curvature = np.zeros(n + 1)
    twist = np.zeros(n + 1)
    cross = np.linalg.norm(np.cross(t[:-1], t[1:]), axis=1)
    dot = np.sum(t[:-1] * t[1:], axis=1)
    curvature[1:-1] = 2.0 * cross / (1.0 + dot) / voronoi[1:-1]
    twist[1:-1] = np.diff(theta) / voronoi[1:-1]
    B = 1.0 + 0.5 * rng.random(n + 1)
    C = 0.8 * B
    fields = {"curvature": curvature, "twist": twist, "s": s, "B": B, "C": C}
    return Rod(x=x, d1=d1, d2=d2, t=t, node_fields=fields)


@pytest.fixture
def rod() -> Rod:
    return make_rod()


def node_frame_reference(rod: Rod) -> tuple[np.ndarray, np.ndarray]:
    """Independent computation of node tangents and projected node-averaged d1."""
    n = rod.n
    t_node = np.empty((n + 1, 3))
    t_node[0], t_node[-1] = rod.t[0], rod.t[-1]
    t_node[1:-1] = rod.t[:-1] + rod.t[1:]
    t_node = _unit(t_node)
    d1_node = np.empty((n + 1, 3))
    d1_node[0], d1_node[-1] = rod.d1[0], rod.d1[-1]
    d1_node[1:-1] = 0.5 * (rod.d1[:-1] + rod.d1[1:])
    e1 = _unit(d1_node - np.sum(d1_node * t_node, axis=1)[:, None] * t_node)
    return t_node, e1


# ------------------------------------------------------------------------------------------
# VTK reading helpers


def read_vtu_with_vtk(path: Path) -> vtk.vtkUnstructuredGrid:
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() > 0, f"VTK could not read {path}"
    return grid


def read_legacy_with_vtk(path: Path) -> vtk.vtkUnstructuredGrid:
    reader = vtk.vtkUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() > 0, f"VTK could not read {path}"
    return grid


def vtk_points(grid: vtk.vtkUnstructuredGrid) -> np.ndarray:
    return vtk_to_numpy(grid.GetPoints().GetData())


def vtk_cell_types(grid: vtk.vtkUnstructuredGrid) -> np.ndarray:
    # GetCellTypesArray() is deprecated since VTK 9.6, GetCellTypes() differs before: per cell
    return np.array([grid.GetCellType(i) for i in range(grid.GetNumberOfCells())])


def vtk_connectivity(grid: vtk.vtkUnstructuredGrid, nodes_per_cell: int) -> np.ndarray:
    cells = grid.GetCells()
    offsets = vtk_to_numpy(cells.GetOffsetsArray())
    assert np.all(np.diff(offsets) == nodes_per_cell)
    return vtk_to_numpy(cells.GetConnectivityArray()).reshape(-1, nodes_per_cell)


def vtk_array(data: vtk.vtkDataSetAttributes, name: str) -> np.ndarray:
    arr = data.GetArray(name)
    assert arr is not None, f"array '{name}' missing"
    return vtk_to_numpy(arr)


def no_temp_files(directory: Path) -> bool:
    return not any(".tmp-" in p.name for p in directory.rglob("*"))


# ------------------------------------------------------------------------------------------
# edge/node averaging


def test_edge_to_node_and_back() -> None:
    v = np.array([1.0, 3.0, 7.0])
    np.testing.assert_array_equal(edge_to_node(v), [1.0, 2.0, 5.0, 7.0])
    np.testing.assert_array_equal(node_to_edge([1.0, 2.0, 5.0, 7.0]), [1.5, 3.5, 6.0])
    vec = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(edge_to_node(vec), [[0, 1, 2], [1.5, 2.5, 3.5], [3, 4, 5]])
    np.testing.assert_array_equal(edge_to_node([4.0]), [4.0, 4.0])


# ------------------------------------------------------------------------------------------
# centerline


def _centerline(rod: Rod) -> meshio.Mesh:
    pdata = dict(rod.node_fields)
    pdata["d1_node"] = edge_to_node(rod.d1)
    cdata = {"d1": rod.d1, "d2": rod.d2, "length": np.linalg.norm(np.diff(rod.x, axis=0), axis=1)}
    return centerline_mesh(rod.x, point_data=pdata, cell_data=cdata)


def test_centerline_vtu_roundtrip_meshio_and_vtk(rod: Rod, tmp_path: Path) -> None:
    path = write_mesh(tmp_path / "rod.vtu", _centerline(rod))
    assert path == tmp_path / "rod.vtu"
    assert no_temp_files(tmp_path)
    n = rod.n
    lines = np.stack([np.arange(n), np.arange(n) + 1], axis=1)

    m = meshio.read(path)
    assert m.points.dtype == np.float64
    np.testing.assert_array_equal(m.points, rod.x)
    assert len(m.cells) == 1 and m.cells[0].type == "line"
    np.testing.assert_array_equal(m.cells[0].data, lines)
    for name, values in rod.node_fields.items():
        np.testing.assert_array_equal(m.point_data[name], values)
    np.testing.assert_array_equal(m.point_data["d1_node"], edge_to_node(rod.d1))
    np.testing.assert_array_equal(m.cell_data["d1"][0], rod.d1)
    np.testing.assert_array_equal(m.cell_data["d2"][0], rod.d2)

    grid = read_vtu_with_vtk(path)
    pts = vtk_points(grid)
    assert pts.dtype == np.float64
    np.testing.assert_array_equal(pts, rod.x)
    assert grid.GetNumberOfCells() == n
    assert np.all(vtk_cell_types(grid) == VTK_LINE)
    np.testing.assert_array_equal(vtk_connectivity(grid, 2), lines)
    pd, cd = grid.GetPointData(), grid.GetCellData()
    for name, values in rod.node_fields.items():
        arr = vtk_array(pd, name)
        assert arr.shape == (n + 1,)
        np.testing.assert_array_equal(arr, values)
    assert vtk_array(pd, "d1_node").shape == (n + 1, 3)
    for name, values in (("d1", rod.d1), ("d2", rod.d2)):
        arr = vtk_array(cd, name)
        assert arr.shape == (n, 3)
        np.testing.assert_array_equal(arr, values)


def test_centerline_legacy_vtk_roundtrip(rod: Rod, tmp_path: Path) -> None:
    path = write_mesh(tmp_path / "rod.vtk", _centerline(rod))
    assert no_temp_files(tmp_path)
    m = meshio.read(path)
    np.testing.assert_array_equal(m.points, rod.x)
    np.testing.assert_array_equal(m.point_data["curvature"], rod.node_fields["curvature"])
    np.testing.assert_array_equal(m.cell_data["d1"][0], rod.d1)

    grid = read_legacy_with_vtk(path)
    np.testing.assert_array_equal(vtk_points(grid), rod.x)
    assert np.all(vtk_cell_types(grid) == VTK_LINE) and grid.GetNumberOfCells() == rod.n
    np.testing.assert_array_equal(vtk_array(grid.GetPointData(), "twist"), rod.node_fields["twist"])
    np.testing.assert_array_equal(vtk_array(grid.GetCellData(), "d2"), rod.d2)


def test_centerline_rejects_wrong_lengths(rod: Rod) -> None:
    n = rod.n
    with pytest.raises(
        ValueError, match=rf"point field 'kappa' must have length {n + 1}.*\({n},\)"
    ):
        centerline_mesh(rod.x, point_data={"kappa": np.zeros(n)})
    with pytest.raises(ValueError, match=rf"cell field 'd1' must have length {n}.*\({n + 1}, 3\)"):
        centerline_mesh(rod.x, cell_data={"d1": edge_to_node(rod.d1)})
    with pytest.raises(ValueError, match="nodes x"):
        centerline_mesh(rod.x[:, :2])


def test_write_mesh_rejects_unknown_suffix(rod: Rod, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unsupported suffix '\.obj'"):
        write_mesh(tmp_path / "rod.obj", _centerline(rod))
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------
# tube


def test_tube_radius() -> None:
    B = np.array([2.0, 2.0 * 16.0, 2.0 / 81.0])
    np.testing.assert_allclose(tube_radius(B, 0.1), [0.1, 0.2, 0.1 / 3.0], rtol=1e-15)
    x = np.array([[0.0, 0, 0], [3.0, 0, 0], [3.0, 4.0, 0]])  # length 7
    np.testing.assert_allclose(tube_radius(np.ones(3), x=x), 0.07, rtol=1e-15)
    with pytest.raises(ValueError, match="r0 or the nodes"):
        tube_radius(np.ones(3))
    with pytest.raises(ValueError, match="positive"):
        tube_radius(np.array([1.0, 0.0, 1.0]), 0.1)


@pytest.mark.parametrize("n_sides", [16, 8])
def test_tube_vtu_geometry_fields_and_stripe(rod: Rod, tmp_path: Path, n_sides: int) -> None:
    n = rod.n
    radius = tube_radius(rod.node_fields["B"], 0.05)
    mesh = tube_mesh(rod.x, rod.d1, radius, n_sides=n_sides, point_data=rod.node_fields)
    path = write_mesh(tmp_path / "tube.vtu", mesh)
    assert no_temp_files(tmp_path)
    n_ring_pts = (n + 1) * n_sides
    n_tris = 2 * n * n_sides + 2 * n_sides

    m = meshio.read(path)
    grid = read_vtu_with_vtk(path)
    pts = vtk_points(grid)
    assert pts.dtype == np.float64
    np.testing.assert_array_equal(pts, m.points)
    np.testing.assert_array_equal(pts, mesh.points)
    assert pts.shape == (n_ring_pts + 2, 3)
    assert grid.GetNumberOfCells() == n_tris
    assert np.all(vtk_cell_types(grid) == VTK_TRIANGLE)
    tris = vtk_connectivity(grid, 3)
    np.testing.assert_array_equal(tris, m.cells[0].data)
    assert m.cells[0].type == "triangle"

    # ring points: at distance radius[i] from x[i], orthogonal to the node tangent
    t_node, e1 = node_frame_reference(rod)
    rings = pts[:n_ring_pts].reshape(n + 1, n_sides, 3)
    offsets = rings - rod.x[:, None, :]
    np.testing.assert_allclose(
        np.linalg.norm(offsets, axis=2), np.repeat(radius[:, None], n_sides, 1), atol=1e-12
    )
    assert np.max(np.abs(np.einsum("ikc,ic->ik", offsets, t_node))) < 1e-12
    np.testing.assert_array_equal(pts[n_ring_pts], rod.x[0])  # cap centers
    np.testing.assert_array_equal(pts[n_ring_pts + 1], rod.x[-1])

    # the first point of each ring points along d1; the stripe is the band |angle| <= pi/8
    np.testing.assert_allclose(offsets[:, 0, :] / radius[:, None], e1, atol=1e-12)
    cos_angle = np.einsum("ikc,ic->ik", offsets, e1) / radius[:, None]
    angle = np.arccos(np.clip(cos_angle, -1.0, 1.0))
    stripe = vtk_array(grid.GetPointData(), "stripe")
    np.testing.assert_array_equal(m.point_data["stripe"], stripe)
    assert stripe.shape == (n_ring_pts + 2,)
    ring_stripe = stripe[:n_ring_pts].reshape(n + 1, n_sides)
    np.testing.assert_array_equal(ring_stripe == 1.0, angle <= STRIPE_HALF_WIDTH + 1e-9)
    assert set(np.unique(stripe)) == {0.0, 1.0}
    assert stripe[-2:].tolist() == [0.0, 0.0]
    expected_width = 2 * math.floor(n_sides / 16) + 1  # 3 of 16 points, 1 of 8
    assert np.all(ring_stripe.sum(axis=1) == expected_width)
    centroid = np.einsum("ik,ikc->ic", ring_stripe, offsets) / ring_stripe.sum(1)[:, None]
    assert np.all(np.sum(_unit(centroid) * e1, axis=1) > 1.0 - 1e-12)  # centered on d1

    # node fields repeated on the rings, cap centers get the end values
    for name, values in rod.node_fields.items():
        expected = np.concatenate([np.repeat(values, n_sides), values[[0, -1]]])
        np.testing.assert_array_equal(vtk_array(grid.GetPointData(), name), expected)
        np.testing.assert_array_equal(m.point_data[name], expected)


def test_tube_is_closed_and_outward_oriented(rod: Rod) -> None:
    n_sides = 16
    radius = 0.05
    mesh = tube_mesh(rod.x, rod.d1, radius, n_sides=n_sides)
    pts, tris = mesh.points, mesh.cells[0].data

    # every directed edge appears once and its reverse once: closed, consistently oriented
    directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    as_set = {tuple(e) for e in directed.tolist()}
    assert len(as_set) == len(directed)
    assert all((b, a) in as_set for a, b in as_set)

    # side triangles: normal points away from the axis
    n_side = 2 * rod.n * n_sides
    a, b, c = (pts[tris[:n_side, i]] for i in range(3))
    normal = np.cross(b - a, c - a)
    ring_of = tris[:n_side, 0] // n_sides
    outward = (a + b + c) / 3.0 - rod.x[ring_of]
    assert np.all(np.sum(normal * outward, axis=1) > 0.0)

    # caps: normals along -t at the start, +t at the end
    t_node, _ = node_frame_reference(rod)
    cap = tris[n_side:]
    cap_normal = np.cross(pts[cap[:, 1]] - pts[cap[:, 0]], pts[cap[:, 2]] - pts[cap[:, 0]])
    assert np.all(cap_normal[:n_sides] @ t_node[0] < 0.0)
    assert np.all(cap_normal[n_sides:] @ t_node[-1] > 0.0)

    # enclosed volume (divergence theorem) is positive and close to (polygon area) * L; the
    # twist of the rings between nodes pinches the quads inward a little, hence 10%
    volume = np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    cap_vol = (
        np.einsum("ij,ij->i", pts[cap[:, 0]], np.cross(pts[cap[:, 1]], pts[cap[:, 2]])).sum() / 6.0
    )
    length = np.linalg.norm(np.diff(rod.x, axis=0), axis=1).sum()
    polygon_area = 0.5 * n_sides * radius**2 * np.sin(2.0 * np.pi / n_sides)
    assert volume + cap_vol == pytest.approx(polygon_area * length, rel=0.1)


def test_tube_without_stripe_and_caps(rod: Rod) -> None:
    mesh = tube_mesh(
        rod.x,
        rod.d1,
        0.05,
        n_sides=6,
        stripe=False,
        caps=False,
        normals=False,
        point_data={"s": rod.node_fields["s"]},
    )
    assert mesh.points.shape == ((rod.n + 1) * 6, 3)
    assert mesh.cells[0].data.shape == (2 * rod.n * 6, 3)
    assert set(mesh.point_data) == {"s"}
    with pytest.raises(ValueError, match="n_sides"):
        tube_mesh(rod.x, rod.d1, 0.05, n_sides=2)
    with pytest.raises(ValueError, match="d1 must have shape"):
        tube_mesh(rod.x, edge_to_node(rod.d1), 0.05)
    with pytest.raises(ValueError, match="radius"):
        tube_mesh(rod.x, rod.d1, np.ones(rod.n))


def test_tube_frame_survives_flipped_directors() -> None:
    """Adjacent d1 of opposite sign average to zero: the frame falls back to an edge's d1."""
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    d1 = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    mesh = tube_mesh(x, d1, 0.1, n_sides=8)
    rings = mesh.points[:24].reshape(3, 8, 3) - x[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(rings, axis=2), 0.1, atol=1e-15)
    np.testing.assert_allclose(rings[1, 0], [0.0, 0.1, 0.0], atol=1e-15)


# ------------------------------------------------------------------------------------------
# time series


def test_series_pvd_roundtrip(rod: Rod, tmp_path: Path) -> None:
    times = [0.0, 0.1, 0.25, 1.0 / 3.0]
    meshes = []
    for k, _ in enumerate(times):
        x = rod.x + 0.01 * k
        meshes.append(centerline_mesh(x, point_data={"s": rod.node_fields["s"]}))
    pvd = write_series(tmp_path / "relax.pvd", meshes, times)
    assert pvd == tmp_path / "relax.pvd"
    assert no_temp_files(tmp_path)
    frames_dir = tmp_path / "relax_frames"
    assert sorted(p.name for p in frames_dir.iterdir()) == [
        f"frame_{k:05d}.vtu" for k in range(len(times))
    ]

    root = ET.parse(pvd).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    datasets = root.findall("./Collection/DataSet")
    assert [float(ds.get("timestep")) for ds in datasets] == times
    assert [ds.get("file") for ds in datasets] == [
        f"relax_frames/frame_{k:05d}.vtu" for k in range(len(times))
    ]

    series = read_series(pvd)
    assert [t for t, _ in series] == times
    for k, (_, frame) in enumerate(series):
        assert frame == frames_dir / f"frame_{k:05d}.vtu"
        grid = read_vtu_with_vtk(frame)
        np.testing.assert_array_equal(vtk_points(grid), rod.x + 0.01 * k)
        assert np.all(vtk_cell_types(grid) == VTK_LINE)
        np.testing.assert_array_equal(vtk_array(grid.GetPointData(), "s"), rod.node_fields["s"])
        np.testing.assert_array_equal(meshio.read(frame).points, rod.x + 0.01 * k)

    if hasattr(vtk, "vtkPVDReader"):  # ParaView's reader; not part of the vtk wheel
        reader = vtk.vtkPVDReader()
        reader.SetFileName(str(pvd))
        reader.UpdateInformation()
        assert reader.GetNumberOfTimeSteps() == len(times)


def test_series_rejects_mismatched_input(rod: Rod, tmp_path: Path) -> None:
    mesh = centerline_mesh(rod.x)
    with pytest.raises(ValueError, match="2 meshes but 1 times"):
        write_series(tmp_path / "a.pvd", [mesh, mesh], [0.0])
    with pytest.raises(ValueError, match=r"\.pvd"):
        write_series(tmp_path / "a.xml", [mesh], [0.0])
    with pytest.raises(ValueError, match="finite"):
        write_series(tmp_path / "a.pvd", [mesh], [float("nan")])
    assert not (tmp_path / "a.pvd").exists()


# ------------------------------------------------------------------------------------------
# modes


def test_mode_meshes(rod: Rod, tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    mode_dx = rng.standard_normal(rod.x.shape)
    amplitude = 0.2
    n_frames = 24
    meshes, times = mode_meshes(
        rod.x, mode_dx, amplitude, n_frames=n_frames, point_data={"s": rod.node_fields["s"]}
    )
    assert len(meshes) == n_frames
    np.testing.assert_allclose(times, np.arange(n_frames) / n_frames, rtol=0, atol=0)
    np.testing.assert_array_equal(meshes[0].points, rod.x)  # k = 0: the equilibrium

    disp = np.array([np.linalg.norm(m.points - rod.x, axis=1).max() for m in meshes])
    assert disp.max() == pytest.approx(amplitude, rel=1e-12)
    assert disp[n_frames // 4] == pytest.approx(amplitude, rel=1e-12)
    assert disp[3 * n_frames // 4] == pytest.approx(amplitude, rel=1e-12)
    # +amplitude at a quarter period, -amplitude at three quarters
    unit = mode_dx / np.linalg.norm(mode_dx, axis=1).max()
    np.testing.assert_allclose(meshes[6].points, rod.x + amplitude * unit, atol=1e-14)
    np.testing.assert_allclose(meshes[18].points, rod.x - amplitude * unit, atol=1e-14)
    for m in meshes:
        np.testing.assert_array_equal(m.point_data["mode"], mode_dx)
        np.testing.assert_allclose(m.point_data["displacement"], m.points - rod.x, atol=1e-15)

    pvd = write_series(tmp_path / "mode_0.pvd", meshes, times)
    series = read_series(pvd)
    assert [t for t, _ in series] == times
    grid0 = read_vtu_with_vtk(series[0][1])
    np.testing.assert_array_equal(vtk_points(grid0), rod.x)
    np.testing.assert_array_equal(vtk_array(grid0.GetPointData(), "mode"), mode_dx)
    grid6 = read_vtu_with_vtk(series[6][1])
    np.testing.assert_array_equal(vtk_points(grid6), meshes[6].points)

    with pytest.raises(ValueError, match="not identically zero"):
        mode_meshes(rod.x, np.zeros_like(rod.x), amplitude)


# ------------------------------------------------------------------------------------------
# render


def test_render_tube_png(rod: Rod, tmp_path: Path) -> None:
    overlay = rod.x + np.array([0.0, 0.0, 0.1])
    path = render_tube_png(
        tmp_path / "rod.png",
        rod.x,
        rod.d1,
        rod.node_fields["curvature"],
        "curvature κ",
        radius=tube_radius(rod.node_fields["B"], 0.06),
        title="test rod",
        overlay=overlay,
    )
    assert path == tmp_path / "rod.png"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
    assert no_temp_files(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rod.png"]


def test_render_subsamples_long_rods_and_handles_constant_fields(tmp_path: Path) -> None:
    n = 1000
    phi = np.linspace(0.0, 8.0 * np.pi, n + 1)
    x = np.stack([np.cos(phi), np.sin(phi), 0.05 * phi], axis=1)
    t = _unit(np.diff(x, axis=0))
    d1 = _unit(np.cross(t, [0.0, 0.0, 1.0]))
    field = np.full(n + 1, 2.0)
    field[5] = np.nan
    path = render_tube_png(tmp_path / "long.png", x, d1, field, "const", max_rings=200)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="field 'const' must have shape"):
        render_tube_png(tmp_path / "bad.png", x, d1, field[:-1], "const")
    assert not (tmp_path / "bad.png").exists()
