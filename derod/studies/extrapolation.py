"""A located critical value again at h/2 and h/4, with its Richardson extrapolation
(docs/physics.md §6, *Extrapolation*)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from derod.analysis.critical import Crossing, StudyPoint, locate_crossings, point, richardson
from derod.scene.family import scene_family
from derod.scene.load import scene_from_dict
from derod.scene.spec import Scene


def extrapolate_crossing(scene: Scene, param: str, points: Sequence[StudyPoint],
                         crossing: Crossing,
                         spectrum_options: Mapping[str, Any] | None = None,
                         callback: Callable[[object], None] | None = None) -> dict:
    """``crossing`` (found on the sweep ``points`` of ``scene`` along ``param``) located again
    with exactly 2× and 4× its own edges (h/2, h/4 at the crossing: along ``rod.length`` the
    edges are frozen at the sample a branch is followed from, so the scene's h would give
    other ratios), between the converged samples on either side of it, else (the crossing
    moves with h and may leave its bracket) between those one sample spacing beyond it on
    each side, and
    :func:`derod.analysis.critical.richardson` of the three values, plus their ``edges``.
    Without a value at every h: ``order``/``value``/``error`` None and a ``reason``.
    ``callback``: called with every point (of the continuations, and None after each
    equilibrium), e.g. to stop on a signal."""
    opts = dict(spectrum_options or {})
    if not crossing.resolved:
        return {"values": [crossing.value, None, None], "edges": [crossing.edges],
                "order": None, "value": None, "error": None, "reason": "not located at h"}
    values, edges = [crossing.value], [crossing.edges]
    brackets = _brackets(points, crossing.value)
    if brackets:
        sc = scene_from_dict(scene.raw, scene.source, overrides={"start.perturbation": 0.0})
        fam = scene_family(sc, param, max_value=max(b.value for _, b in brackets))
        newton = scene.solver.options("newton")
        for factor in (2, 4):
            n = factor * crossing.edges
            found = None
            at: dict[float, StudyPoint] = {}  # the brackets may share an end
            for a, b in brackets:
                for v in (a.value, b.value):
                    if v not in at:
                        at[v] = point(fam, v, k=4, edges=n, solver=newton, **opts)
                        if callback is not None:
                            callback(None)
                ends = [at[a.value], at[b.value]]
                found = next((c for c in locate_crossings(fam, ends, solver=newton,
                                                          name=param, callback=callback,
                                                          **opts)
                              if c.resolved and (c.morse_before, c.morse_after) ==
                              (crossing.morse_before, crossing.morse_after)), None)
                if found is not None:
                    break
            if found is None:
                break
            values.append(found.value)
            edges.append(found.edges)
    if len(values) < 3:
        return {"values": values + [None] * (3 - len(values)), "edges": edges, "order": None,
                "value": None, "error": None,
                "reason": "the crossing was not located again at a finer h"}
    out = richardson(values)
    out["edges"] = edges
    return out


def _brackets(points: Sequence[StudyPoint], value: float) -> list[tuple[StudyPoint, StudyPoint]]:
    """The converged samples next to ``value`` on either side, then those one sample spacing
    further (without repeats). Near a sharply turning branch (an imperfect bifurcation, whose
    corner sharpens as h shrinks) a shorter approach leaves more of the continuation's steps
    for the corner: fig1c's first crossing at h/4 is located from L = 25, not from L = 20."""
    good = [p for p in points if p.converged]
    if not good:
        return []
    step = float(np.max(np.diff([p.value for p in points]))) if len(points) > 1 else 0.0
    out: list[tuple[StudyPoint, StudyPoint]] = []
    for d in (0.0, step):
        a = max((p for p in good if p.value <= value - d), key=lambda p: p.value,
                default=min(good, key=lambda p: p.value))
        b = min((p for p in good if p.value >= value + d), key=lambda p: p.value,
                default=max(good, key=lambda p: p.value))
        if a.value < b.value and all((a.value, b.value) != (x.value, y.value) for x, y in out):
            out.append((a, b))
    return out
