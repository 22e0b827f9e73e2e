"""The stability study of a scene, written once: ``derod stability`` (:mod:`derod.cli.stability`)
and sweeps (:mod:`derod.sweep.case`) both call it and write what it returns, with the same
keys.

- At one equilibrium: :func:`relax_equilibrium` (Newton, any Morse index, with the scene's
  options for newton) and :func:`stability_record` (the spectrum: eigenvalues, Morse index,
  nullity, symmetries, whether stable), plus, for a scene on its closed-form helix,
  :func:`helix_record` (the spectrum of the sampled closed form itself).
- Along a branch: :func:`continuation_record`, the keys of a continuation.
- Along a parameter: :func:`stability_sweep`, the helix's own critical points for a scene on
  its closed form (:func:`derod.studies.helix_stability.helix_study`), else the Morse-index
  changes of the branch Newton finds (:func:`derod.analysis.critical.locate_crossings`);
  :func:`first_critical` sums up the first of them in the flat ``critical_*`` keys of a
  sweep record (one column each in a sweep's CSV).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from derod.analysis.continuation import Continuation
from derod.analysis.critical import locate_crossings, sweep
from derod.analysis.equilibrium import Equilibrium
from derod.analysis.spectrum import Spectrum
from derod.errors import DerodError
from derod.model.rod import Rod
from derod.scene.family import scene_family
from derod.scene.setup import Setup
from derod.scene.spec import Scene
from derod.solvers.callback import Callback
from derod.solvers.relax import relax
from derod.solvers.result import RelaxResult
from derod.studies.extrapolation import extrapolate_crossing
from derod.studies.helix_stability import helix_study, on_helix, sweep_table

#: the keys of the table of a sweep along the parameter ("sweep" in stability.json and in a
#: sweep record's "stability"), one list entry per sample
SWEEP_FIELDS = ("param", "values", "edges", "lowest_eigenvalue", "eigenvalues", "morse_index",
                "nullity", "residual", "converged")


def relax_equilibrium(scene: Scene, su: Setup, start: Rod | None = None,
                      callback: Callback | None = None) -> RelaxResult:
    """The equilibrium a stability study examines: Newton (which finds unstable states too)
    from ``start`` (default: the unperturbed rod of the setup) with the scene's solver
    options for newton (:meth:`derod.scene.spec.SolverSpec.options`)."""
    return relax(su.rod if start is None else start, su.boundary, "newton",
                 callback=callback, **scene.solver.options("newton"))


def relax_record(res: RelaxResult) -> dict[str, Any]:
    """The keys of the relaxation a study ran itself."""
    return {"relax_status": res.outcome, "relax_iterations": res.iterations,
            "relax_residual": res.residual}




def stability_record(rod: Rod, sp: Spectrum | None, mass_weighted: bool) -> dict[str, Any]:
    """The keys of the spectrum at one equilibrium (``sp`` None: the rod is not finite, there
    is no spectrum)."""
    if sp is None:
        out: dict[str, Any] = {"eigenvalues": None, "morse_index": None, "equilibrium": False,
                               "stable": False}
    else:
        out = {"eigenvalues": sp.eigenvalues, "morse_index": sp.morse_index,
               "negative_eigenvalues": sp.negative_eigenvalues,
               "inertia_consistent": sp.inertia_consistent, "singular": sp.singular,
               "nullity": sp.nullity, "symmetries": list(sp.symmetries),
               "zero_window": sp.zero_window, "residual": sp.residual,
               "equilibrium": sp.equilibrium, "stable": sp.stable}
    out["mass_weighted"] = mass_weighted
    out["edges"] = rod.n_edges
    return out


def at_equilibrium(scene: Scene, eq: Equilibrium, k: int, mass_weighted: bool = True,
                   vectors: bool = False) -> tuple[Spectrum | None, dict[str, Any]]:
    """(the ``k`` lowest eigenpairs, mass-weighted with the scene's density, and
    :func:`stability_record`) at the final state ``eq`` (no spectrum if it is not finite)."""
    sp = None
    if np.isfinite(eq.rod.nodes).all():
        sp = eq.spectrum(k, mass_weighted, scene.solver.density, vectors)
    return sp, stability_record(eq.rod, sp, mass_weighted)


def helix_record(scene: Scene, su: Setup, k: int, mass_weighted: bool = True) -> dict | None:
    """For a scene on its closed-form helix (:func:`on_helix`): the spectrum of the sampled
    closed form, an exact equilibrium under its compensating load (the Hessian whose
    eigenvalues' roots are the helix's critical points); None for other scenes."""
    if not on_helix(scene):
        return None
    hp = Equilibrium(su.rod, su.boundary).spectrum(k, mass_weighted, scene.solver.density,
                                                  vectors=False)
    return {"eigenvalues": hp.eigenvalues, "morse_index": hp.morse_index,
            "stable": hp.morse_index == 0 and not hp.singular,
            "closed_form_residual": hp.residual}


def continuation_record(param: str, c: Continuation, start: Rod) -> dict[str, Any]:
    """The keys of a continuation (``derod stability --continue``): its status and message,
    the table of its points ("continuation", with each point's largest displacement from
    ``start``) and its critical points."""
    x0 = start.nodes
    return {
        "status": c.status, "message": c.message,
        "continuation": {
            "param": param, "values": [p.param for p in c.points],
            "branch": [p.branch for p in c.points],
            "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in c.points],
            "eigenvalues": [p.eigenvalues for p in c.points],
            "morse_index": [p.morse_index for p in c.points],
            "nullity": [p.neutral for p in c.points],
            "tangent_param": [p.tangent_param for p in c.points],
            "max_displacement": [float(np.max(np.linalg.norm(p.rod.nodes - x0, axis=1)))
                                 for p in c.points],
        },
        "critical": c.critical,
    }


def stability_sweep(scene: Scene, param: str, values: Sequence[float], k: int = 4,
                    mass_weighted: bool = True, extrapolate: bool = False, fold: bool = True,
                    first_only: bool = False, helix=None,
                    callback: Callable[[object], None] | None = None,
                    check: Callable[[object], None] | None = None) -> dict:
    """The stability of ``scene`` along ``param`` over ``values``: {"method": "helix" (the
    closed form's own critical points) or "branch" (the branch Newton finds), "sweep": the
    samples (:data:`SWEEP_FIELDS`), "critical": one dict per critical point (with
    "extrapolated", h/2, h/4 and Richardson, if ``extrapolate``), "points" and "crossings":
    the objects behind them}. ``first_only``: the first change of the index only. ``fold``
    (helix): follow the branch bifurcating at each critical point to its fold. ``callback``:
    called with every sample; ``check``: with every point of the continuations (e.g. to stop
    on a signal). ``helix``: the scene's closed form if integrated already."""
    values = [float(v) for v in values]
    rod = scene.rod
    if param == "rod.twist" and rod.closed and rod.bending2 is not None:
        raise DerodError(
            f"--sweep rod.twist on an anisotropic ring ({scene.name}): its link takes only "
            "whole and half turns (docs/physics.md §9), so a change of the Morse index cannot "
            "be located between samples; run `derod stability` at each admissible value "
            "(--set rod.twist=1.5) or sweep them with `derod sweep`")
    if on_helix(scene):
        def each(p) -> None:  # a sample (p), or a crossing located (None)
            if callback is not None and p is not None:
                callback(p)
            if check is not None:
                check(p)  # a signal stops the helix study too

        return helix_study(scene, param, values, k=k, mass_weighted=mass_weighted,
                           extrapolate=extrapolate, fold=fold, first_only=first_only,
                           helix=helix, callback=each)
    spectrum_opts = {"mass_weighted": mass_weighted, "density": scene.solver.density}
    newton = scene.solver.options("newton")
    family = scene_family(scene, param, max_value=max(values), helix=helix)
    pts = sweep(family, values, k=k, callback=callback, solver=newton, **spectrum_opts)
    crossings = locate_crossings(family, pts, solver=newton, name=param,
                                 first_only=first_only, callback=check, **spectrum_opts)
    critical = []
    for c in crossings:
        d = c.as_dict()
        if extrapolate:
            d["extrapolated"] = extrapolate_crossing(scene, param, pts, c, spectrum_opts,
                                                     callback=check)
        critical.append(d)
    return {
        "method": "branch",
        "sweep": sweep_table(param, pts),
        "critical": critical,
        "points": pts,
        "crossings": crossings,
    }


def first_critical(study: dict, values: Sequence[float]) -> tuple[dict[str, Any], str]:
    """The first critical point of :func:`stability_sweep` ``study`` in the flat keys of a
    sweep record (``critical`` its value, ``critical_bracket``, ``critical_kind``, …), and a
    sentence saying what was found."""
    param = study["sweep"]["param"]
    crit = study["critical"]
    out: dict[str, Any] = {
        "critical_param": param, "critical_method": study["method"],
        "critical": None, "critical_bracket": None, "critical_resolved": None,
        "critical_edges": None, "critical_direction": None, "critical_morse": None,
        "critical_sweep_bracket": None,
    }
    helix = study["method"] == "helix"
    sw = study["sweep"]
    good = [(v, m) for v, m, ok in zip(sw["values"], sw["morse_index"], sw["converged"],
                                      strict=True) if ok]
    # the first pair of converged samples whose Morse indices differ
    pairs = [[a, b] for (a, ma), (b, mb) in itertools.pairwise(good) if ma != mb]
    if not crit:
        if pairs:
            out["critical_sweep_bracket"] = pairs[0]
            a, b = pairs[0]
            return out, (f"the Morse index changes between {param} = {a:g} and {b:g} but the "
                         "crossing could not be located")
        whose = "the helix's" if helix else "the"
        return out, (f"no change of {whose} Morse index for {param} in "
                     f"[{values[0]:g}, {values[-1]:g}]")
    first = crit[0]
    out.update(critical=first["value"] if first["resolved"] else None,
               critical_bracket=list(first["bracket"]), critical_resolved=first["resolved"],
               critical_edges=first["edges"], critical_direction=first["direction"],
               critical_morse=[first["morse_before"], first["morse_after"]],
               critical_kind=first["kind"], critical_multiplicity=first["multiplicity"],
               critical_reason=first["reason"],
               critical_sweep_bracket=list(first["bracket"]) if helix or not pairs
               else pairs[0])
    if helix:
        out["critical_fold"] = first.get("fold")
    else:
        out["critical_followed_from"] = first.get("followed_from")
    if "extrapolated" in first:
        out["critical_extrapolated"] = first["extrapolated"]
    if not first["resolved"]:
        return out, f"first critical {param} not located: {first['reason']}"
    if helix:
        fold = first.get("fold")
        tail = f"; the bifurcating branch folds at {fold['value']:.8g}" if fold else ""
        return out, (f"first critical {param} = {first['value']:.8g} (the helix loses "
                     f"stability: {first['kind']}){tail}")
    return out, f"first critical {param} = {first['value']:.8g} ({first['kind']})"
