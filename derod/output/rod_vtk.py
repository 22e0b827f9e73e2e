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
  ``force_magnitude``.

``tube.vtu`` carries the scalar point fields plus ``B``, ``C`` (node averages), ``d1``, ``d2``
and ``Normals`` (the active normals); its radius is ``tube_radius`` (default: the rod's section
radius, :data:`derod.model.rod.DEFAULT_RADIUS` unless the scene sets ``rod.radius``), scaled
along the rod by (B/B(0))^(1/4) as for a solid section of one material (√(B1 B2) for B of an
anisotropic rod).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

import derod
from derod.energy.resultants import internal_resultants
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import DEFAULT_RADIUS, Rod
from derod.output.vtk import (
    centerline_mesh,
    edge_to_node,
    tube_mesh,
    write_mesh,
    write_series,
)
from derod.output.vtk import tube_radius as scaled_radius
from derod.solvers.result import RelaxResult


def _vertex_to_node(v: np.ndarray) -> np.ndarray:
    """Interior-vertex values (N-1,) as node values (N+1,), NaN at the two end nodes."""
    return np.concatenate([[np.nan], v, [np.nan]])


def rod_fields(rod: Rod, helix: LancretHelix | None = None,
               boundary: Boundary | None = None) -> tuple[dict, dict]:
    """(point data, cell data) of ``rod.vtu`` (see the module docstring)."""
    n = rod.n_edges
    s = rod.arclength_nodes()
    d1, d2 = rod.material_frame()
    tors_edges = np.concatenate([[np.nan], rod.torsion(), [np.nan]])
    force, moment = internal_resultants(rod, boundary)
    pd = {
        "s": s,
        "curvature": _vertex_to_node(rod.curvature()),
        "torsion": edge_to_node(tors_edges),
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
    return pd, cd


def node_fields(rod: Rod, helix: LancretHelix | None = None,
                boundary: Boundary | None = None) -> dict[str, np.ndarray]:
    """Every field of :func:`rod_fields` as node values (cell fields averaged to the nodes):
    what ``tube.vtu`` and ``derod show`` colour by."""
    pd, cd = rod_fields(rod, helix, boundary)
    out = dict(pd)
    for k, v in cd.items():
        out.setdefault(k, edge_to_node(v))
    return out


def write_vtk(rod: Rod, out_dir: str | Path, helix: LancretHelix | None = None,
              boundary: Boundary | None = None, *, tube_radius: float | None = None,
              field_data: Mapping[str, float] | None = None) -> list[Path]:
    """Write ``rod.vtu`` (centerline), ``tube.vtu`` and, with a closed form,
    ``closed_form.vtu`` into ``out_dir`` (which must exist); the paths written.

    ``boundary`` (default: free ends) only changes the force on clamped end edges (see
    :func:`derod.energy.resultants.internal_resultants`); ``field_data`` (e.g. energy,
    residual) goes into every file, and the derod version into an XML comment.
    """
    out = Path(out_dir)
    fd = dict(field_data or {})
    note = f"written by derod {derod.__version__}"
    pd, cd = rod_fields(rod, helix, boundary)
    written = [write_mesh(out / "rod.vtu", centerline_mesh(rod.nodes, pd, cd), fd, note)]
    d1, _ = rod.material_frame()
    nodal = node_fields(rod, helix, boundary)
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


def write_frames(out: Path, result: RelaxResult, boundary: Boundary | None = None) -> Path:
    """The recorded dynamics frames as a ParaView collection ``dynamics.pvd`` (frames in
    ``dynamics_frames/``): centerlines with the point and cell fields of ``rod.vtu`` (internal
    ``force`` and ``moment`` included; ``boundary`` as in :func:`write_vtk`) and field data
    ``TimeValue`` (the frame's time)."""
    meshes, times = [], []
    for t, rod in result.frames:
        pd, cd = rod_fields(rod, None, boundary)
        meshes.append(centerline_mesh(rod.nodes, pd, cd))
        times.append(float(t))
    return write_series(out / "dynamics.pvd", meshes, times)
