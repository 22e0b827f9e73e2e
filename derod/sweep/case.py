"""One sweep case, run in a worker: relax and/or stability of its scene, as a record."""

from __future__ import annotations

import itertools
import os
import socket
import time
import warnings
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from derod import __version__
from derod.output.files import to_jsonable
from derod.scene import (
    Scene,
    scene_from_dict,
)
from derod.sweep.spec import BLAS_ENV

# --------------------------------------------------------------------------------------------
# one case (runs on a worker)


def run_case(task: Mapping[str, Any]) -> dict:
    """Run one case described by :meth:`SweepSpec.task`; returns its record (plain JSON types).

    Never raises for a bad case: exceptions become ``status = "error"`` with the message, and
    warnings are recorded in ``warnings``.
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"case_id": task["case_id"], "index": task["index"],
                           "params": dict(task["params"]), "run": list(task["run"]),
                           "status": "error", "message": ""}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rec.update(_compute(task))
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded, never raised
            rec["status"] = "error"
            rec["message"] = f"{type(exc).__name__}: {exc}".strip()
    seen: list[str] = []
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.append(text)
    rec["warnings"] = seen[:20]
    rec["case_wall_s"] = time.perf_counter() - t0
    rec["computed_at"] = datetime.now(UTC).isoformat(timespec="milliseconds")
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    rec["run_id"] = task.get("run_id", "")
    rec["derod"] = __version__
    rec["scene"] = task["scene"]
    return to_jsonable(rec)


def _compute(task: Mapping[str, Any]) -> dict:
    from derod.analysis.spectrum import spectrum
    from derod.output.report import build_report
    from derod.output.rod_vtk import write_vtk
    from derod.output.state import load_start, save_state
    from derod.scene.setup import setup
    from derod.solvers.relax import relax
    from derod.studies.relax_run import relax_scene

    scene = scene_from_dict(task["scene"], task["source"])
    su = setup(scene)
    run = task["run"]
    out: dict[str, Any] = {}
    start = None
    if scene.start.state is not None:  # a start, not a scene: stiffness stays the case's
        start = load_start(scene.start.state, su.rod)
    status, message = "converged", ""
    eq_rod = None
    if "relax" in run:
        # a case keeps no dynamics frames (a sink that drops them keeps none in memory)
        run_ = relax_scene(scene, start, su=su, frame_sink=lambda t, rod: None)
        result = run_.result
        report = build_report(result, run_.comparison, None, None, scene.start.seed,
                              su.boundary)
        report.pop("provenance", None)
        out.update(report)
        if not result.accepted:
            status = "failed"
        message = result.message
        eq_rod = result.rod
    if "stability" in run:
        opts = task["stability"] or {}
        st: dict[str, Any] = {}
        if eq_rod is None:
            res = relax(start if start is not None else su.rod, su.boundary, "newton",
                        tol=scene.solver.tol, max_iter=scene.solver.max_iter)
            st["relax_status"] = res.outcome
            st["relax_iterations"] = res.iterations
            st["relax_residual"] = res.residual
            if not res.accepted:
                status = "failed"
            message = res.message
            eq_rod = res.rod
        t1 = time.perf_counter()
        mw = bool(opts.get("mass_weighted", True))
        k = int(opts.get("modes", 4))
        if np.isfinite(eq_rod.nodes).all():
            sp = spectrum(eq_rod, su.boundary, k=k, mass_weighted=mw,
                          density=scene.solver.density, vectors=False, warn=False)
            st.update(eigenvalues=sp.eigenvalues, morse_index=sp.morse_index,
                      negative_eigenvalues=sp.negative_eigenvalues,
                      inertia_consistent=sp.inertia_consistent, singular=sp.singular,
                      nullity=sp.nullity, symmetries=list(sp.symmetries),
                      residual=sp.residual, equilibrium=sp.equilibrium, stable=sp.stable)
        else:
            st.update(eigenvalues=None, morse_index=None, equilibrium=False, stable=False)
        st["mass_weighted"] = mw
        st["edges"] = eq_rod.n_edges
        if opts.get("critical"):
            crit = _critical(scene, opts["critical"], k, mw, su.helix)
            note = crit.pop("_message")
            st.update(crit)
            message = note if status == "converged" or not message else f"{message}; {note}"
        st["wall_s"] = time.perf_counter() - t1
        out["stability"] = st
    if task.get("mesh_dir") and eq_rod is not None:
        from derod.sweep.store import mesh_folder

        d = Path(task["mesh_dir"]) / mesh_folder(task.get("params") or {}, task["case_id"])
        d.mkdir(parents=True, exist_ok=True)
        save_state(d / "state.npz", eq_rod, su.boundary, scene.raw, status)
        if np.isfinite(eq_rod.nodes).all():
            write_vtk(eq_rod, d, su.helix, su.boundary, tube_radius=scene.output.tube_radius)
        out["files"] = str(d)
    out["status"] = status
    out["message"] = message
    return out


def _critical(scene: Scene, opts: Mapping[str, Any], k: int, mw: bool, helix=None) -> dict:
    """critical.sweep along the parameter, then the first (or every) Morse-index change
    (``helix``: the scene's closed form, if set up already)."""
    from derod.analysis.critical import locate_crossings, sweep
    from derod.scene.family import scene_family

    param = opts["param"]
    values = [float(v) for v in opts["values"]]
    from derod.studies.helix_stability import on_helix

    if on_helix(scene):
        return _helix_critical(scene, param, values, opts, k, mw, helix)
    sopts = {"mass_weighted": mw, "density": scene.solver.density}
    sopts_spectrum = dict(sopts)
    family = scene_family(scene, param, max_value=max(values), helix=helix)
    sopts = {**sopts, "tol": scene.solver.tol}
    pts = sweep(family, values, k=k, **sopts)
    good = [p for p in pts if p.converged]
    pairs = [(a, b) for a, b in itertools.pairwise(good) if a.morse_index != b.morse_index]
    out: dict[str, Any] = {
        "critical_param": param,
        "sweep": {"values": [p.value for p in pts], "edges": [p.edges for p in pts],
                  "morse_index": [p.morse_index for p in pts],
                  "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in pts],
                  "nullity": [p.nullity for p in pts],
                  "converged": [p.converged for p in pts]},
        "critical": None, "critical_bracket": None, "critical_resolved": None,
        "critical_edges": None, "critical_direction": None, "critical_morse": None,
        "critical_sweep_bracket": None,
    }
    if not pairs:
        out["_message"] = (f"no change of the Morse index for {param} in "
                           f"[{values[0]:g}, {values[-1]:g}]")
        return out
    a, b = pairs[0]
    out["critical_sweep_bracket"] = [a.value, b.value]
    crossings = locate_crossings(family, pts, name=param,
                                 first_only=not opts.get("all"), **sopts)
    extrap = {}
    if opts.get("extrapolate"):
        from derod.studies.extrapolation import extrapolate_crossing

        extrap = {id(c): extrapolate_crossing(scene, param, pts, c, sopts_spectrum)
                  for c in crossings}
    if opts.get("all"):
        out["crossings"] = [c.as_dict() | ({"extrapolated": extrap[id(c)]} if extrap else {})
                            for c in crossings]
    # the first crossing (it may lie up to one sample spacing past the first bracket: the
    # branch followed from a folds just past b, see locate_crossings)
    first = crossings[0] if crossings else None
    if first is None:
        out["_message"] = (f"the Morse index changes between {param} = {a.value:g} and "
                           f"{b.value:g} but the crossing could not be located")
        return out
    out.update(critical=first.value, critical_bracket=list(first.bracket),
               critical_resolved=first.resolved, critical_edges=first.edges,
               critical_direction=first.direction,
               critical_morse=[first.morse_before, first.morse_after],
               critical_kind=first.kind, critical_multiplicity=first.multiplicity,
               critical_reason=first.reason, critical_followed_from=first.followed_from)
    if extrap:
        out["critical_extrapolated"] = extrap[id(first)]
    note = f" ({first.kind})" if first.resolved else f" (not located: {first.reason})"
    out["_message"] = f"first critical {param} = {first.value:.8g}{note}"
    return out


def _helix_critical(scene: Scene, param: str, values: list[float], opts: Mapping[str, Any],
                    k: int, mw: bool, helix=None) -> dict:
    """The helix's own critical points (the study ``derod stability --sweep`` runs,
    :func:`derod.studies.helix_stability.helix_study`): ``crossings`` lists them all, the
    ``critical_*`` keys describe the first, ``critical_fold`` the fold of the branch that
    bifurcates there (where a slightly imperfect rod jumps)."""
    from derod.studies.helix_stability import helix_study

    st = helix_study(scene, param, values, k=k, mass_weighted=mw,
                     extrapolate=bool(opts.get("extrapolate")), helix=helix,
                     first_only=not opts.get("all"))
    st.pop("points"), st.pop("crossings")
    crit = st["critical"]
    out: dict[str, Any] = {
        "critical_param": param, "critical_method": "helix",
        "sweep": {key: st["sweep"][key] for key in ("values", "edges", "morse_index",
                                                     "lowest_eigenvalue", "nullity",
                                                     "converged")},
        "critical": None, "critical_bracket": None, "critical_resolved": None,
        "critical_edges": None, "critical_direction": None, "critical_morse": None,
        "critical_sweep_bracket": None, "crossings": crit,
    }
    if not crit:
        out["_message"] = (f"no change of the helix's Morse index for {param} in "
                           f"[{values[0]:g}, {values[-1]:g}]")
        return out
    first = crit[0]
    out.update(critical=first["value"] if first["resolved"] else None,
               critical_bracket=first["bracket"], critical_resolved=first["resolved"],
               critical_edges=first["edges"], critical_direction=first["direction"],
               critical_morse=[first["morse_before"], first["morse_after"]],
               critical_kind=first["kind"], critical_multiplicity=first["multiplicity"],
               critical_reason=first["reason"], critical_sweep_bracket=first["bracket"],
               critical_fold=first.get("fold"))
    if "extrapolated" in first:
        out["critical_extrapolated"] = first["extrapolated"]
    if first["resolved"]:
        fold = first.get("fold")
        tail = (f"; the bifurcating branch folds at {fold['value']:.8g}" if fold else "")
        out["_message"] = (f"first critical {param} = {first['value']:.8g} (the helix loses "
                           f"stability: {first['kind']}){tail}")
    else:
        out["_message"] = f"first critical {param} not located: {first['reason']}"
    return out


def warmup() -> dict:
    """A tiny relax + spectrum so the worker loads the Numba kernels before the first case."""
    from derod.analysis.spectrum import spectrum
    from derod.scene.setup import setup
    from derod.solvers.relax import relax

    scene = scene_from_dict({"rod": {"length": 1.0, "edges": 8, "bending": 1.0,
                                     "twisting": 0.9},
                             "boundary": {"start": "clamp", "end": "clamp", "end_rotation": 1.0},
                             "start": {"perturbation": 0.01}}, "<warm-up>")
    su = setup(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = relax(su.start, su.boundary, "newton", tol=1e-9, max_iter=20)
        spectrum(res.rod, su.boundary, k=2, vectors=False, warn=False)
    return {"pid": os.getpid(), "env": {k: os.environ.get(k) for k in BLAS_ENV}}


def _error_record(task: Mapping[str, Any], exc: BaseException) -> dict:
    return to_jsonable({
        "case_id": task["case_id"], "index": task["index"], "params": dict(task["params"]),
        "run": list(task["run"]), "status": "error",
        "message": f"{type(exc).__name__}: {exc}".strip(), "warnings": [],
        "case_wall_s": None, "computed_at": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "worker": None, "run_id": task.get("run_id", ""), "derod": __version__,
        "scene": task["scene"],
    })


