"""The stability study of a scene along one parameter, as ``stability.json`` reports it: one
function for the CLI (``derod stability --sweep``) and sweeps (:mod:`derod.sweep.case`).

With a closed form (``[lancret]``) the critical points are those of the helix itself
(:mod:`derod.analysis.helix_critical`: roots of the eigenvalues at the sampled, compensated
closed form, each classified and carrying the fold of the branch bifurcating there); without
one, the Morse-index changes of the branch Newton finds, located by continuation
(:func:`derod.analysis.critical.locate_crossings`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from derod.scene.family import scene_family
from derod.scene.spec import Scene


def on_helix(scene: Scene) -> bool:
    """Whether the study is that of the closed-form helix branch: the scene has [lancret] and
    nothing that moves the rod off it (end rotations, forces, couples, clamp displacements or
    turns, a distributed load: those scenes' equilibria are not the closed form, and are
    studied on the branch Newton finds, as scenes without one)."""
    if scene.lancret is None or scene.rod.closed or scene.load is not None:
        return False
    b = scene.boundary
    for side in ("start", "end"):
        for key in ("rotation", "force", "couple", "displacement", "turn"):
            v = getattr(b, f"{side}_{key}", None)
            if v is not None and np.any(np.asarray(v, dtype=float) != 0.0):
                return False
    return True


def _r0(scene: Scene, param: str, helix) -> Callable[[float], float] | None:
    """The helix radius r0 = κ0 B0²/(M3² + κ0² B0²) at a parameter value (docs/physics.md
    §2), the unit of a fold's distance from the helix."""
    if helix is None or helix.kappa0 <= 0:
        return None
    b0, m3, k0 = helix.B0, helix.M3, helix.kappa0

    def r0(value: float) -> float:
        m, k = (value, k0) if param == "lancret.M3" else \
            (m3, value) if param == "lancret.kappa0" else (m3, k0)
        return float(k * b0 * b0 / (m * m + (k * b0) ** 2))

    return r0


def helix_study(scene: Scene, param: str, values: Sequence[float], k: int = 4,
                mass_weighted: bool = True, extrapolate: bool = False, fold: bool = True,
                first_only: bool = False, helix=None,
                callback: Callable[[object], None] | None = None) -> dict:
    """The helix's own critical points of ``scene`` along ``param`` over ``values``:
    {"sweep": samples at the sampled closed form, "critical": [HelixCritical.as_dict(), each
    with "extrapolated" (h/2, h/4, Richardson) if ``extrapolate``]}. ``first_only``: the
    first change of the index only (the samples stop there). ``helix``: the scene's closed
    form if integrated already (its setup's)."""
    from derod.analysis.helix_critical import helix_critical_points, refined
    from derod.scene.setup import closed_form

    values = [float(v) for v in values]
    opts = {"mass_weighted": mass_weighted, "density": scene.solver.density}
    fam = scene_family(scene, param, max_value=max(values), helix=helix)
    if helix is None:
        helix = closed_form(scene)
    r0 = _r0(scene, param, helix)
    pts, crit = helix_critical_points(fam, values, k=k, name=param, fold=fold,
                                      length_scale=r0, callback=callback,
                                      first_only=first_only, **opts)
    out: list[dict[str, Any]] = []
    for c in crit:
        d = c.as_dict()
        if extrapolate and c.resolved:
            d["extrapolated"] = refined(fam, c, k=k, **opts)
        out.append(d)
    return {
        "method": "helix",
        "sweep": sweep_table(param, pts),
        "critical": out,
        "points": pts,
        "crossings": crit,
    }


def fold_distance(fold: dict | None) -> float | None:
    """The fold's distance from the helix in r0 (None without a fold)."""
    return None if not fold else fold.get("distance_r0")


def first_critical(study: dict) -> dict | None:
    """The first resolved critical point of a study (by value), or None."""
    got = [c for c in study["critical"] if c.get("resolved")]
    return min(got, key=lambda c: c["value"]) if got else None


def finite(x) -> bool:
    return x is not None and bool(np.isfinite(x))


def sweep_table(param: str, pts) -> dict[str, Any]:
    """The ``sweep`` table of stability.json and of a sweep record: per sample of ``param``,
    its value, edges, lowest and kept eigenvalues, Morse index, nullity, residual and whether
    it converged (the points of a helix or a branch study alike)."""
    return {"param": param, "values": [p.value for p in pts],
            "edges": [p.edges for p in pts],
            "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in pts],
            "eigenvalues": [p.eigenvalues for p in pts],
            "morse_index": [p.morse_index for p in pts],
            "nullity": [p.nullity for p in pts],
            "residual": [p.residual for p in pts],
            "converged": [p.converged for p in pts]}
