"""What a run writes: ``report.json`` and ``state.npz``, then the VTK files (:mod:`.rod_vtk`)."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import meshio
import numba
import numpy as np

import derod
from derod.analysis.compare import Comparison
from derod.analysis.equilibrium import Equilibrium
from derod.analysis.writhe import held_link, total_twist, writhe
from derod.energy.contact import contact_summary
from derod.model.boundary import FRAME_HELD, Boundary
from derod.model.lancret import LancretHelix
from derod.output.files import atomic_write_json
from derod.output.rod_vtk import FrameWriter, write_frames, write_vtk
from derod.output.state import save_state
from derod.solvers.result import RelaxResult

WRITHE_MAX_EDGES = 4000
"""Reports compute the O(N²) writhe up to this many edges (about 15 s at the limit)."""


def provenance(scene_raw: dict | None, argv: list[str] | None, seed: int | None) -> dict:
    return {
        "derod": derod.__version__, "numpy": np.__version__, "numba": numba.__version__,
        "meshio": meshio.__version__, "python": platform.python_version(),
        "command": list(argv) if argv is not None else list(sys.argv), "seed": seed,
        "scene": scene_raw or {},
    }


def _finite_or_none(v: float) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def build_report(result: RelaxResult, comparison: Comparison | None, scene_raw: dict | None,
                 argv: list[str] | None, seed: int | None,
                 boundary: Boundary | None = None, morse_index: int | None = None,
                 nullity: int | None = None, symmetries: tuple[str, ...] = (),
                 equilibrium: Equilibrium | None = None) -> dict:
    """The content of ``report.json`` (keys documented in docs/outputs.md).

    ``energy.total`` is the sum of its parts: bend + twist + stretch + load (the potential of
    the dead loads, −work). ``reactions`` holds what each supported end exerts on the rod
    (force, and moment about the end node; a pin takes none), for the ends that are supported;
    read from ``equilibrium`` (the final state's, :class:`derod.analysis.equilibrium.
    Equilibrium`; default: one made here).
    """
    rod = result.rod
    reactions: dict[str, dict] = {}
    if boundary is not None and rod.is_finite() and not rod.closed:
        eq = equilibrium if equilibrium is not None else Equilibrium(rod, boundary)
        reac = eq.reactions
        for side, end in (("start", boundary.start), ("end", boundary.end)):
            if end.kind != "free":
                reactions[side] = {"kind": end.kind, "force": reac[f"{side}_force"],
                                   "moment": reac[f"{side}_moment"]}
    errors = dict.fromkeys(("curvature", "torsion", "twist", "centerline", "clamp_force"))
    errors["max_strain"] = float(np.max(np.abs(rod.strain())))
    clamp_moment = None
    cf_moment = None
    if comparison is not None:
        errors.update({k: comparison.errors[k] for k in errors if k in comparison.errors})
        clamp_moment = comparison.clamp_moment
        cf_moment = comparison.closed_form_moment
    return {
        "converged": result.accepted,
        "status": result.outcome,
        "reason": result.status.name.lower(),
        "message": result.message,
        "method": result.method,
        "iterations": result.iterations,
        "residual": result.residual,
        "residual_relative": result.residual_relative,
        "residual_floor": result.residual_floor,
        "positive_definite": result.positive_definite,
        "morse_index": morse_index,  # on the complement of the symmetry zero modes
        "nullity": nullity,
        "symmetries": list(symmetries),
        # robustness fields (issue 12): tolerance applied, round-off stop, self-contact, how
        # newton found the state, the start's equilibrium for dynamics
        "tol": _finite_or_none(result.tol),
        "limited_by": result.limited_by,
        "self_intersecting": result.self_intersecting,
        "self_passages": result.self_passages,  # edges that passed through each other
        "self_passages_net": result.self_passages_net,  # signed (≠ 0: another topology)
        "min_distance": _finite_or_none(result.min_distance),
        "contact_radius": _finite_or_none(result.contact_radius),
        "strategy": result.strategy,
        "start_equilibrium": result.start_equilibrium,
        "left_start_equilibrium": result.left_start_equilibrium,
        "energy": dict(result.energy_parts),  # bend, twist, stretch, load, other terms, total
        "wall_s": result.wall_s,
        "edges": rod.n_edges,
        "tip": rod.nodes[-1],
        "reactions": reactions,
        "errors": errors,
        "clamp_moment": clamp_moment,
        "closed_form_moment": cf_moment,
        "clamp_moment_error": None if comparison is None else comparison.errors["clamp_moment"],
        "closed": _closed_fields(rod),
        # a rod held at both ends (clamp or slide): Tw, Wr of it closed far along its end
        # tangents, and link_turns = Tw + Wr (None otherwise)
        "held": _held_fields(rod, boundary),
        # self-contact (None without [contact]): active pairs, min_gap/a, total force
        "contact": contact_summary(rod) if rod.is_finite() else None,
        "provenance": provenance(scene_raw, argv, seed),
    }


def _held_fields(rod, boundary: Boundary | None) -> dict | None:
    """For an open rod whose two ends are held (clamp or slide): Tw, the writhe of the rod
    closed far along its end tangents and link_turns = Tw + Wr, in turns
    (:func:`derod.analysis.writhe.held_link`; the writhe is O(N²): None above
    WRITHE_MAX_EDGES edges)."""
    if (rod.closed or boundary is None or boundary.start.kind not in FRAME_HELD
            or boundary.end.kind not in FRAME_HELD or rod.n_edges > WRITHE_MAX_EDGES):
        return None
    return held_link(rod)


def _closed_fields(rod) -> dict | None:
    """For a closed rod: the frame's closure Φ/2π, the twist Tw = Σm/2π, the writhe Wr (Gauss
    integral; None above WRITHE_MAX_EDGES edges, O(N²)) and the link Lk = Tw + Wr
    (Călugăreanu; conserved while the rod does not pass through itself), all in turns
    (docs/physics.md §9)."""
    if not rod.closed:
        return None
    ok = rod.is_finite()
    tw = total_twist(rod) if ok else None
    wr = writhe(rod) if ok and rod.n_edges <= WRITHE_MAX_EDGES else None
    return {"closure_turns": float(rod.closure) / (2.0 * np.pi), "twist_turns": tw,
            "writhe": wr, "link_turns": None if wr is None or tw is None else tw + wr}


def write_run(out: Path, result: RelaxResult, boundary: Boundary, helix: LancretHelix | None,
              comparison: Comparison | None, scene_raw: dict | None,
              argv: list[str] | None = None, seed: int | None = None,
              meshes: bool = True, tube_radius: float | None = None,
              morse_index: int | None = None, nullity: int | None = None,
              symmetries: tuple[str, ...] = (), frames: bool = False,
              equilibrium: Equilibrium | None = None,
              frame_writer: FrameWriter | None = None) -> dict:
    """Write state.npz, report.json and the meshes (and, ``frames``, the dynamics frames kept
    in the result) of a finished (or failed) run. ``frame_writer``: the sink the run streamed
    its frames to; its collections are written here.

    ``report["complete"]`` is false until every file is written: the report is written first
    (never lost to the meshes) saying the meshes are still missing, and again once they are
    all there, so a run whose meshes could not be written (disk full) is not reported as
    complete. ``equilibrium``: the final state's (default: one made here), which the report
    and the meshes read their reactions and internal resultants from."""
    eq = equilibrium if equilibrium is not None else Equilibrium(result.rod, boundary)
    report = build_report(result, comparison, scene_raw, argv, seed, boundary, morse_index,
                          nullity, symmetries, equilibrium=eq)
    meshes = meshes and bool(np.isfinite(result.rod.nodes).all() and np.isfinite(result.energy))
    frames = frames and meshes and bool(result.frames)
    report["complete"] = not meshes
    save_state(out / "state.npz", result.rod, boundary, scene_raw, result.outcome)
    atomic_write_json(out / "report.json", report)  # before the meshes: never lost to them
    if meshes:
        report["files"] = [p.name for p in write_vtk(
            result.rod, out, helix, boundary, tube_radius=tube_radius,
            field_data={"energy": result.energy, "residual": result.residual},
            resultants=eq.resultants)]
        if frames:
            report["files"].append(write_frames(out, result, boundary, tube_radius).name)
        if frame_writer is not None and frame_writer.count:
            report["files"].append(frame_writer.finish().name)
        report["complete"] = True
        atomic_write_json(out / "report.json", report)
    elif frame_writer is not None:
        frame_writer.finish()  # the frames streamed are finite states: name them
    return report
