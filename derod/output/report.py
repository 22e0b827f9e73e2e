"""What a run writes: mesh fields of a rod, its VTK files, ``report.json`` and ``state.npz``."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import meshio
import numba
import numpy as np

import derod
from derod.analysis.compare import Comparison, compare
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.output.files import atomic_write_json
from derod.output.state import save_state
from derod.output.vtk import centerline_mesh, edge_to_node, tube_mesh, tube_radius, write_mesh
from derod.solvers.result import RelaxResult, Status


def _vertex_to_node(v: np.ndarray) -> np.ndarray:
    """Interior-vertex values (N-1,) as node values (N+1,), NaN at the two end nodes."""
    return np.concatenate([[np.nan], v, [np.nan]])


def rod_fields(rod: Rod, helix: LancretHelix | None = None) -> tuple[dict, dict]:
    """(point data, cell data) for the centerline and tube meshes.

    Point data: ``s``, ``curvature``, ``torsion``, ``twist`` (NaN where undefined: end nodes),
    ``B``, ``C`` (node averages), ``d1``, ``d2`` (node-averaged material frame), and with a
    closed form ``*_closed_form`` and ``*_error`` for curvature, torsion and twist plus
    ``centerline_error`` (|x − X(s)|). Cell data per edge: ``edge_length``, ``strain``, ``B``,
    ``C``.
    """
    n = rod.n_edges
    s = rod.arclength_nodes()
    d1, d2 = rod.material_frame()
    tors_edges = np.concatenate([[np.nan], rod.torsion(), [np.nan]])
    pd = {
        "s": s,
        "curvature": _vertex_to_node(rod.curvature()),
        "torsion": edge_to_node(tors_edges),
        "twist": _vertex_to_node(rod.twist_density()),
        "B": edge_to_node(rod.B),
        "C": edge_to_node(rod.C),
        "d1": edge_to_node(d1),
        "d2": edge_to_node(d2),
    }
    if helix is not None:
        L = helix.length
        sn = np.linspace(0.0, L, n + 1)
        kf = helix.kF(sn)
        pd["curvature_closed_form"] = kf
        pd["curvature_error"] = pd["curvature"] - kf
        if helix.kappa0 > 0:
            tf = helix.tauF(sn)
            pd["torsion_closed_form"] = tf
            pd["torsion_error"] = pd["torsion"] - tf
        k3 = helix.k3(sn)
        pd["twist_closed_form"] = k3
        pd["twist_error"] = pd["twist"] - k3
        pd["centerline_error"] = np.linalg.norm(rod.nodes - helix.centerline(sn), axis=1)
    cd = {
        "edge_length": np.linalg.norm(np.diff(rod.nodes, axis=0), axis=1),
        "strain": rod.strain(),
        "B": rod.B,
        "C": rod.C,
    }
    return pd, cd


def write_meshes(out: Path, rod: Rod, helix: LancretHelix | None = None,
                 tube_r0: float | None = None) -> list[Path]:
    """``rod.vtu`` (centerline), ``tube.vtu`` and, with a closed form, ``closed_form.vtu``."""
    pd, cd = rod_fields(rod, helix)
    written = [write_mesh(out / "rod.vtu", centerline_mesh(rod.nodes, pd, cd))]
    d1, _ = rod.material_frame()
    radius = tube_radius(pd["B"], tube_r0, x=rod.nodes)
    tube_pd = {k: v for k, v in pd.items() if v.ndim == 1 or k in ("d1", "d2")}
    tube = tube_mesh(rod.nodes, d1, radius, point_data=tube_pd)
    written.append(write_mesh(out / "tube.vtu", tube))
    if helix is not None:
        m = max(4 * rod.n_edges, 400)
        sc = np.linspace(0.0, helix.length, m + 1)
        X = helix.centerline(sc)
        cf = {"s": sc, "curvature": helix.kF(sc), "twist": helix.k3(sc)}
        if helix.kappa0 > 0:
            cf["torsion"] = helix.tauF(sc)
            cf["g_lambda"] = helix.g_lambda(sc)
        written.append(write_mesh(out / "closed_form.vtu", centerline_mesh(X, cf)))
    return written


def provenance(scene_raw: dict | None, argv: list[str] | None, seed: int | None) -> dict:
    return {
        "derod": derod.__version__, "numpy": np.__version__, "numba": numba.__version__,
        "meshio": meshio.__version__, "python": platform.python_version(),
        "command": list(argv) if argv is not None else list(sys.argv), "seed": seed,
        "scene": scene_raw or {},
    }


def _finite_or_none(v: float) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def run_status(result: RelaxResult) -> str:
    if result.status == Status.SUCCESS:
        return "converged"
    if result.status == Status.INTERRUPTED:
        return "interrupted"
    return "failed"


def build_report(result: RelaxResult, comparison: Comparison | None, scene_raw: dict | None,
                 argv: list[str] | None, seed: int | None) -> dict:
    """The content of ``report.json`` (keys documented in the README)."""
    rod = result.rod
    errors = dict.fromkeys(("curvature", "torsion", "twist", "centerline", "clamp_force"))
    errors["max_strain"] = float(np.max(np.abs(rod.strain())))
    clamp_moment = None
    cf_moment = None
    if comparison is not None:
        errors.update({k: comparison.errors[k] for k in errors if k in comparison.errors})
        clamp_moment = comparison.clamp_moment
        cf_moment = comparison.closed_form_moment
    return {
        "converged": bool(result.success),
        "status": run_status(result),
        "reason": result.status.name.lower(),
        "message": result.message,
        "method": result.method,
        "iterations": result.iterations,
        "residual": result.residual,
        "residual_relative": result.residual_relative,
        "residual_floor": result.residual_floor,
        "positive_definite": result.positive_definite,
        # robustness fields (issue 12): tolerance applied, round-off stop, self-contact, how
        # newton found the state, the start's equilibrium for dynamics
        "tol": _finite_or_none(result.tol),
        "limited_by": result.limited_by,
        "self_intersecting": result.self_intersecting,
        "min_distance": _finite_or_none(result.min_distance),
        "contact_radius": _finite_or_none(result.contact_radius),
        "strategy": result.strategy,
        "start_equilibrium": result.start_equilibrium,
        "left_start_equilibrium": result.left_start_equilibrium,
        "energy": {k: result.energy_parts[k] for k in ("bend", "twist", "stretch", "total")},
        "wall_s": result.wall_s,
        "edges": rod.n_edges,
        "errors": errors,
        "clamp_moment": clamp_moment,
        "closed_form_moment": cf_moment,
        "clamp_moment_error": None if comparison is None else comparison.errors["clamp_moment"],
        "provenance": provenance(scene_raw, argv, seed),
    }


def write_run(out: Path, result: RelaxResult, boundary: Boundary, helix: LancretHelix | None,
              scene_raw: dict | None, argv: list[str] | None = None, seed: int | None = None,
              meshes: bool = True) -> dict:
    """Write state.npz, report.json and the meshes of a finished (or failed) run."""
    comparison = compare(result.rod, helix, boundary) if helix is not None else None
    report = build_report(result, comparison, scene_raw, argv, seed)
    save_state(out / "state.npz", result.rod, boundary, scene_raw, report["status"])
    atomic_write_json(out / "report.json", report)  # before the meshes: never lost to them
    if meshes and np.isfinite(result.rod.nodes).all() and np.isfinite(result.energy):
        report["files"] = [p.name for p in write_meshes(out, result.rod, helix)]
        atomic_write_json(out / "report.json", report)
    return report


def write_frames(out: Path, result: RelaxResult, helix: LancretHelix | None = None) -> Path:
    """The recorded dynamics frames as a ParaView collection ``dynamics.pvd`` (frames in
    ``dynamics_frames/``).

    Each frame is a centerline with point data ``s`` and the node-averaged ``d1``.
    """
    from derod.output.vtk import write_series

    meshes, times = [], []
    s = result.rod.arclength_nodes()
    for t, nodes, d1 in result.frames:
        meshes.append(centerline_mesh(nodes, {"s": s, "d1": edge_to_node(d1)}))
        times.append(float(t))
    return write_series(out / "dynamics.pvd", meshes, times)
