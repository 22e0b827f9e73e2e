"""A rod as VTK files for ParaView: its fields, the centerline, the tube, the closed form and
dynamics series (the mesh builders are in :mod:`.vtk`).

Fields of ``rod.vtu`` (lab frame, scaled units; docs/physics.md §8):

* point data (per node): ``s``, ``curvature``, ``torsion``, ``twist`` (NaN where undefined:
  the end nodes), ``d1``, ``d2`` (node-averaged material frame), ``moment`` (the internal
  moment at each vertex: what the part beyond exerts on the part before, about the vertex),
  ``moment_magnitude``; with a closed form ``*_closed_form`` and ``*_error`` for curvature,
  torsion and twist, and ``centerline_error`` (|x − X(s)|);
* cell data (per edge): ``edge_length``, ``strain``, ``B`` (an anisotropic rod has ``B1``, the
  stiffness against k1, and ``B2``, against k2, instead), ``C``, ``force`` (the internal force
  resultant on the edge: what the part beyond exerts on the part before) and
  ``force_magnitude``;
* with the boundary, the fields of the energy's terms (:meth:`Term.fields
  <derod.energy.term.Term.fields>`, per node or per edge), e.g. ``dead_force`` (the dead
  load on each node).

``tube.vtu`` carries the scalar point fields plus ``B``, ``C`` (node averages), ``d1``, ``d2``
and ``Normals`` (the active normals); its radius is ``tube_radius`` (default: the rod's section
radius, :data:`derod.model.rod.DEFAULT_RADIUS` unless the scene sets ``rod.radius``), scaled
along the rod by (B/B(0))^(1/4) as for a solid section of one material (√(B1 B2) for B of an
anisotropic rod).

A closed rod (docs/physics.md §9) has N points and N cells: the polyline's last cell joins
x_{N−1} to x_0, the tube closes on itself (no caps), every vertex field is defined, and
``force``/``moment`` are NaN (a ring cut once stays connected).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np

import derod
from derod.energy.contact import contact_forces
from derod.energy.resultants import internal_resultants
from derod.energy.rod_energy import RodEnergy
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import DEFAULT_RADIUS, Rod
from derod.output.vtk import (
    centerline_mesh,
    closed_centerline_mesh,
    closed_node_frames,
    closed_tube_mesh,
    edge_to_node,
    tube_mesh,
    write_collection,
    write_mesh,
    write_polyline,
)
from derod.output.vtk import tube_radius as scaled_radius
from derod.solvers.result import RelaxResult

log = logging.getLogger(__name__)


def _interior_edges_to_node(t: np.ndarray) -> np.ndarray:
    """Values (N-2,) on the interior edges 1 … N-2 (the torsion: it needs a vertex at each end
    of its edge) as node values (N+1,): the mean of the defined adjacent edges, so only the two
    end nodes (whose single edge has none) are NaN."""
    edges = np.concatenate([[np.nan], t, [np.nan]])
    out = edge_to_node(edges)
    if t.size:
        out[1], out[-2] = t[0], t[-1]
    return out


def _vertex_to_node(v: np.ndarray) -> np.ndarray:
    """Interior-vertex values (N-1,) as node values (N+1,), NaN at the two end nodes."""
    return np.concatenate([[np.nan], v, [np.nan]])


def _closed_fields(rod: Rod) -> tuple[dict, dict]:
    """Fields of a closed rod: N nodes, vertex i at node i (all defined), edge values averaged
    cyclically; ``force`` and ``moment`` are NaN (a ring cut once stays connected: its
    resultants are not sums over one side of the cut)."""
    n = rod.n_edges
    _, e1, e2 = closed_node_frames(rod.nodes, rod.material_frame()[0], rod.closure)
    tors = rod.torsion()
    nan3 = np.full((n, 3), np.nan)
    pd = {
        "s": rod.arclength_nodes()[:-1],
        "curvature": rod.curvature(),
        "torsion": 0.5 * (np.roll(tors, 1) + tors),
        "twist": rod.twist_density(),
        "d1": e1, "d2": e2,
        "moment": nan3, "moment_magnitude": np.full(n, np.nan),
    }
    cd = {
        "edge_length": np.linalg.norm(rod.edges(), axis=1),
        "strain": rod.strain(), "B": rod.B, "C": rod.C,
        "force": nan3, "force_magnitude": np.full(n, np.nan),
    }
    return pd, cd


def rod_fields(rod: Rod, helix: LancretHelix | None = None,
               boundary: Boundary | None = None,
               resultants: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[dict, dict]:
    """(point data, cell data) of ``rod.vtu`` (see the module docstring). ``resultants``:
    the internal (force, moment) if computed already (:attr:`derod.analysis.equilibrium.
    Equilibrium.resultants`, under the same ``boundary``)."""
    pd, cd = _rod_fields(rod, helix, boundary, resultants)
    if rod.is_finite():
        f = contact_forces(rod)
        if f is not None:
            cd["contact_force"] = f
    return pd, cd


def _rod_fields(rod: Rod, helix: LancretHelix | None = None,
                boundary: Boundary | None = None,
                resultants: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[dict, dict]:
    if rod.closed:
        return _closed_fields(rod)
    n = rod.n_edges
    s = rod.arclength_nodes()
    d1, d2 = rod.material_frame()
    force, moment = internal_resultants(rod, boundary) if resultants is None else resultants
    pd = {
        "s": s,
        "curvature": _vertex_to_node(rod.curvature()),
        "torsion": _interior_edges_to_node(rod.torsion()),
        "twist": _vertex_to_node(rod.twist_density()),
        "d1": edge_to_node(d1),
        "d2": edge_to_node(d2),
        "moment": moment,
        "moment_magnitude": np.linalg.norm(moment, axis=1),
    }
    if helix is not None:
        # the closed form at the rod's own arclengths; NaN at the nodes beyond [0, L] (the
        # outer nodes of centred clamps)
        sn = rod.arclength_nodes()
        inside = (sn >= 0.0) & (sn <= helix.length)

        def sample(fn) -> np.ndarray:
            out = np.full(n + 1, np.nan)
            out[inside] = fn(sn[inside])
            return out

        kf = sample(helix.kF)
        pd["curvature_closed_form"] = kf
        pd["curvature_error"] = pd["curvature"] - kf
        if helix.kappa0 > 0:
            tf = sample(helix.tauF)
            pd["torsion_closed_form"] = tf
            pd["torsion_error"] = pd["torsion"] - tf
        k3 = sample(helix.k3)
        pd["twist_closed_form"] = k3
        pd["twist_error"] = pd["twist"] - k3
        err = np.full(n + 1, np.nan)
        err[inside] = np.linalg.norm(rod.nodes[inside] - helix.centerline(sn[inside]), axis=1)
        pd["centerline_error"] = err
    B1, B2 = rod.bending_pair()
    bending = {"B1": B1, "B2": B2} if rod.anisotropic else {"B": rod.B}
    cd = {
        "edge_length": np.linalg.norm(np.diff(rod.nodes, axis=0), axis=1),
        "strain": rod.strain(),
        **bending,
        "C": rod.C,
        "force": force,
        "force_magnitude": np.linalg.norm(force, axis=1),
    }
    if boundary is not None:  # the fields of the energy's terms (derod/energy/term.py)
        for key, v in RodEnergy(rod, boundary).fields(rod.q).items():
            (pd if v.shape[0] == n + 1 else cd).setdefault(key, v)
    return pd, cd


def node_fields(rod: Rod, helix: LancretHelix | None = None,
                boundary: Boundary | None = None,
                fields: tuple[dict, dict] | None = None) -> dict[str, np.ndarray]:
    """Every field of :func:`rod_fields` as node values (cell fields averaged to the nodes):
    what ``tube.vtu`` and ``derod show`` colour by. ``fields``: those of :func:`rod_fields`
    if computed already."""
    pd, cd = rod_fields(rod, helix, boundary) if fields is None else fields
    out = dict(pd)
    for k, v in cd.items():
        out.setdefault(k, 0.5 * (np.roll(v, 1, axis=0) + v) if rod.closed else edge_to_node(v))
    return out


def write_vtk(rod: Rod, out_dir: str | Path, helix: LancretHelix | None = None,
              boundary: Boundary | None = None, *, tube_radius: float | None = None,
              field_data: Mapping[str, float] | None = None,
              resultants: tuple[np.ndarray, np.ndarray] | None = None) -> list[Path]:
    """Write ``rod.vtu`` (centerline, one line cell per edge with the exact per-edge fields),
    ``rod.vtp`` (the same centerline as one polyline for ParaView's Tube filter, every field as
    node values), ``tube.vtu`` and, with a closed form, ``closed_form.vtu`` into ``out_dir``
    (created if missing); the paths written.

    ``boundary`` (default: free ends) only changes the force on clamped end edges (see
    :func:`derod.energy.resultants.internal_resultants`); ``field_data`` (e.g. energy,
    residual) goes into every file, and the derod version into an XML comment.
    ``resultants``: as in :func:`rod_fields`. The fields are computed once for every file.
    """
    out = Path(out_dir)
    fd = dict(field_data or {})
    note = f"written by derod {derod.__version__}"
    out.mkdir(parents=True, exist_ok=True)
    pd, cd = rod_fields(rod, helix, boundary, resultants)
    nodal = node_fields(rod, fields=(pd, cd))
    polyline = write_polyline(out / "rod.vtp", rod.nodes, nodal, fd, note, closed=rod.closed)
    log.info("write_vtk: %s (%d edges%s)", out, rod.n_edges, ", closed" if rod.closed else "")
    if rod.closed:
        radius = scaled_radius(nodal["B"], DEFAULT_RADIUS if tube_radius is None
                               else float(tube_radius))
        tube_pd = {k: v for k, v in nodal.items() if v.ndim == 1 or k in ("d1", "d2")}
        return [write_mesh(out / "rod.vtu", closed_centerline_mesh(rod.nodes, pd, cd), fd,
                           note), polyline,
                write_mesh(out / "tube.vtu", closed_tube_mesh(
                    rod.nodes, rod.material_frame()[0], radius, rod.closure,
                    point_data=tube_pd), fd, note)]
    written = [write_mesh(out / "rod.vtu", centerline_mesh(rod.nodes, pd, cd), fd, note),
               polyline]
    d1, _ = rod.material_frame()
    r0 = DEFAULT_RADIUS if tube_radius is None else float(tube_radius)
    B = nodal["B"] if "B" in nodal else np.sqrt(nodal["B1"] * nodal["B2"])
    radius = scaled_radius(B, r0)
    tube_pd = {k: v for k, v in nodal.items() if v.ndim == 1 or k in ("d1", "d2")}
    written.append(write_mesh(out / "tube.vtu", tube_mesh(rod.nodes, d1, radius,
                                                          point_data=tube_pd), fd, note))
    if helix is not None:
        m = max(4 * rod.n_edges, 400)
        sc = np.linspace(0.0, helix.length, m + 1)
        cf = {"s": sc, "curvature": helix.kF(sc), "twist": helix.k3(sc)}
        if helix.kappa0 > 0:
            cf["torsion"] = helix.tauF(sc)
            cf["g_lambda"] = helix.g_lambda(sc)
        written.append(write_mesh(out / "closed_form.vtu",
                                  centerline_mesh(helix.centerline(sc), cf), fd, note))
    return written


def centerline_of(rod: Rod, nodes: np.ndarray | None = None,
                  point_data: Mapping[str, np.ndarray] | None = None,
                  cell_data: Mapping[str, np.ndarray] | None = None):
    """The centerline mesh of ``rod`` (its nodes, or ``nodes`` of the same shape): an open
    polyline, or the closed one of a closed rod."""
    mesh = closed_centerline_mesh if rod.closed else centerline_mesh
    return mesh(rod.nodes if nodes is None else nodes, point_data, cell_data)


def mesh_arclengths(rod: Rod) -> np.ndarray:
    """Arclength of each mesh point: the N+1 nodes, or the N nodes of a closed rod."""
    s = rod.arclength_nodes()
    return s[:-1] if rod.closed else s


def write_frames(out: Path, result: RelaxResult, boundary: Boundary | None = None,
                 tube_radius: float | None = None) -> Path:
    """The dynamics frames kept in ``result.frames`` as ParaView collections (those of
    :class:`FrameWriter`, which writes them as they come)."""
    writer = FrameWriter(out, boundary, tube_radius)
    for t, rod in result.frames:
        writer(t, rod)
    path = writer.finish()
    if path is None:
        raise ValueError("a time series needs at least one frame")
    return path


class FrameWriter:
    """A frame sink for :func:`derod.solvers.dynamics.dynamics` (``frame_sink``): each frame
    is written when it comes, so memory does not grow with the number of frames.

    Frame k goes to ``dynamics_frames/frame_{k:05d}.vtu`` (the centerline with the point and
    cell fields of ``rod.vtu``, internal ``force`` and ``moment`` included; ``boundary`` as in
    :func:`write_vtk`) and ``dynamics_tube_frames/frame_{k:05d}.vtu`` (the tube of
    ``tube.vtu``, radius ``tube_radius``), each atomically; :meth:`finish` then writes the
    collections ``dynamics.pvd`` and ``dynamics_tube.pvd`` naming them.

    The damped dynamics takes adaptive steps that grow geometrically, so the collections'
    time is the frame index k = 0, 1, 2, … (ParaView's animation steps through the frames
    evenly); every frame carries field data ``time`` (its physical time, scaled units),
    ``frame`` (k) and ``TimeValue`` (= k)."""

    STEMS = ("dynamics", "dynamics_tube")

    def __init__(self, out: Path, boundary: Boundary | None = None,
                 tube_radius: float | None = None) -> None:
        self.out = Path(out)
        self.boundary = boundary
        self.radius = DEFAULT_RADIUS if tube_radius is None else float(tube_radius)
        self.times: list[float] = []  # physical time of each frame written

    @property
    def count(self) -> int:
        """Frames written so far."""
        return len(self.times)

    def __call__(self, t: float, rod: Rod) -> None:
        k = len(self.times)
        pd, cd = rod_fields(rod, None, self.boundary)
        line = centerline_of(rod, None, pd, cd)
        nodal = node_fields(rod, fields=(pd, cd))
        B = nodal["B"] if "B" in nodal else np.sqrt(nodal["B1"] * nodal["B2"])
        tube_pd = {k_: v for k_, v in nodal.items() if v.ndim == 1 or k_ in ("d1", "d2")}
        d1 = rod.material_frame()[0]
        r = scaled_radius(B, self.radius)
        tube = (closed_tube_mesh(rod.nodes, d1, r, rod.closure, point_data=tube_pd)
                if rod.closed else tube_mesh(rod.nodes, d1, r, point_data=tube_pd))
        data = {"time": float(t), "frame": float(k), "TimeValue": float(k)}
        for stem, mesh in zip(self.STEMS, (line, tube), strict=True):
            folder = self.out / f"{stem}_frames"
            folder.mkdir(exist_ok=True)
            write_mesh(folder / f"frame_{k:05d}.vtu", mesh, data)
        self.times.append(float(t))

    def finish(self) -> Path | None:
        """Write the two collections of the frames written; the path of ``dynamics.pvd``, or
        None when no frame was written."""
        if not self.times:
            return None
        for stem in reversed(self.STEMS):  # dynamics.pvd last
            path = write_collection(self.out / f"{stem}.pvd", [
                (float(k), f"{stem}_frames/frame_{k:05d}.vtu") for k in range(self.count)])
        return path
