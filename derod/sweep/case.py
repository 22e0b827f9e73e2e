"""One sweep case, run in a worker: relax and/or stability of its scene, as a record."""

from __future__ import annotations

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
    scene_from_dict,
)
from derod.solvers.result import CONVERGED, ERROR, FAILED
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
                           "status": ERROR, "message": ""}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rec.update(_compute(task))
        except Exception as exc:  # noqa: BLE001 - a failing case is recorded, never raised
            rec["status"] = ERROR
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
    from derod.analysis.equilibrium import Equilibrium
    from derod.output.report import build_report
    from derod.output.rod_vtk import write_vtk
    from derod.output.state import load_start, save_state
    from derod.scene.setup import setup
    from derod.studies.relax_run import relax_scene

    scene = scene_from_dict(task["scene"], task["source"])
    su = setup(scene)
    run = task["run"]
    out: dict[str, Any] = {}
    start = None
    if scene.start.state is not None:  # a start, not a scene: stiffness stays the case's
        start = load_start(scene.start.state, su.rod)
    status, message = CONVERGED, ""
    eq = None  # the final state (derod.analysis.equilibrium), read by every output below
    if "relax" in run:
        # a case keeps no dynamics frames (a sink that drops them keeps none in memory)
        run_ = relax_scene(scene, start, su=su, frame_sink=lambda t, rod: None)
        result = run_.result
        eq = run_.equilibrium
        report = build_report(result, run_.comparison, None, None, scene.start.seed,
                              su.boundary, equilibrium=eq)
        report.pop("provenance", None)
        out.update(report)
        if not result.accepted:
            status = FAILED
        message = result.message
    if "stability" in run:
        from derod.studies.stability import (
            at_equilibrium,
            first_critical,
            relax_equilibrium,
            relax_record,
            stability_sweep,
        )

        opts = task["stability"] or {}
        st: dict[str, Any] = {}
        if eq is None:
            res = relax_equilibrium(scene, su, start)
            st.update(relax_record(res))
            if not res.accepted:
                status = FAILED
            message = res.message
            eq = Equilibrium(res.rod, su.boundary)
        t1 = time.perf_counter()
        mw = bool(opts.get("mass_weighted", True))
        k = int(opts.get("modes", 4))
        st.update(at_equilibrium(scene, eq, k, mw)[1])
        if opts.get("critical"):
            crit = opts["critical"]
            values = [float(v) for v in crit["values"]]
            study = stability_sweep(scene, crit["param"], values, k=k, mass_weighted=mw,
                                    extrapolate=bool(crit.get("extrapolate")),
                                    first_only=not crit.get("all"), helix=su.helix)
            first, note = first_critical(study, values)
            st.update(first, sweep=study["sweep"], crossings=study["critical"])
            message = note if status == CONVERGED or not message else f"{message}; {note}"
        st["wall_s"] = time.perf_counter() - t1
        out["stability"] = st
    if task.get("mesh_dir") and eq is not None:
        from derod.sweep.store import mesh_folder

        d = Path(task["mesh_dir"]) / mesh_folder(task.get("params") or {}, task["case_id"])
        d.mkdir(parents=True, exist_ok=True)
        save_state(d / "state.npz", eq.rod, su.boundary, scene.raw, status)
        if np.isfinite(eq.rod.nodes).all():
            write_vtk(eq.rod, d, su.helix, su.boundary, tube_radius=scene.output.tube_radius,
                      resultants=eq.resultants)
        out["files"] = str(d)
    out["status"] = status
    out["message"] = message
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
        "run": list(task["run"]), "status": ERROR,
        "message": f"{type(exc).__name__}: {exc}".strip(), "warnings": [],
        "case_wall_s": None, "computed_at": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "worker": None, "run_id": task.get("run_id", ""), "derod": __version__,
        "scene": task["scene"],
    })


