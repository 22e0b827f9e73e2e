"""Parameter studies of stability along a family of rods (docs/physics.md §6).

A *family* maps a parameter value (and optionally a number of edges) to a rod near the
equilibrium at that value and its boundary conditions: ``family(value, edges) -> (rod,
boundary)``. :func:`derod.scene.family.scene_family` makes one from a scene key; any function
of a rod built in Python serves as well. At each value the rod is relaxed by Newton to the
nearby discrete equilibrium (which may be unstable) and its spectrum taken. Each change of
the Morse index is then located on the discrete equilibrium branch followed by
pseudo-arclength continuation from the point before it, with the number of edges frozen
inside the bracket so that the branch is smooth in the parameter; folds of that branch are
followed, located and told from bifurcations.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from derod.analysis.spectrum import Spectrum, spectrum
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.defaults import RTOL
from derod.solvers.relax import relax
from derod.solvers.result import DONE

#: value, edges (None: the family's own choice) -> (rod near the equilibrium, boundary)
Family = Callable[[float, "int | None"], tuple[Rod, Boundary]]


@dataclass(frozen=True)
class StudyPoint:
    value: float
    edges: int
    eigenvalues: np.ndarray
    morse_index: int
    residual: float
    converged: bool
    spectrum: Spectrum | None = field(default=None, repr=False)
    nullity: int = 0  # zero modes from symmetry, not counted in morse_index


def newton_options(solver: Mapping[str, Any] | None = None, tol: float | None = None) -> dict:
    """The keyword options of every Newton solve of a study: ``solver`` (those of
    :func:`derod.relax`, e.g. :meth:`derod.scene.spec.SolverSpec.options` with ``"newton"``:
    tol, rtol, max_iter, stall_iter; none: the solver's defaults), ``tol`` replacing its tol
    if given."""
    opts = dict(solver or {})
    if tol is not None:
        opts["tol"] = tol
    return opts


def equilibrium_at(family: Family, value: float, edges: int | None = None,
                   tol: float | None = None, max_iter: int | None = None,
                   solver: Mapping[str, Any] | None = None):
    """(boundary, Newton result) of ``family`` at ``value`` (options: :func:`newton_options`,
    ``max_iter`` replacing its max_iter if given)."""
    rod, boundary = family(float(value), edges)
    opts = newton_options(solver, tol)
    if max_iter is not None:
        opts["max_iter"] = max_iter
    return boundary, relax(rod, boundary, "newton", **opts)


def point(family: Family, value: float, k: int = 4, edges: int | None = None,
          tol: float | None = None, keep_spectrum: bool = False,
          solver: Mapping[str, Any] | None = None, **spectrum_options) -> StudyPoint:
    """The equilibrium of ``family`` at ``value`` and its ``k`` lowest eigenvalues."""
    boundary, res = equilibrium_at(family, value, edges, tol=tol, solver=solver)
    sp = spectrum(res.rod, boundary, k=k, vectors=keep_spectrum, warn=False,
                  **spectrum_options)
    return StudyPoint(value=float(value), edges=res.rod.n_edges, eigenvalues=sp.eigenvalues,
                      morse_index=sp.morse_index, residual=res.residual,
                      converged=res.accepted, spectrum=sp if keep_spectrum else None,
                      nullity=sp.nullity)


def sweep(family: Family, values, k: int = 4,
          callback: Callable[[StudyPoint], None] | None = None, tol: float | None = None,
          solver: Mapping[str, Any] | None = None, **spectrum_options) -> list[StudyPoint]:
    """:func:`point` at every value, in order."""
    out = []
    for v in values:
        p = point(family, float(v), k=k, tol=tol, solver=solver, **spectrum_options)
        out.append(p)
        if callback is not None:
            callback(p)
    return out


@dataclass(frozen=True)
class Crossing:
    """A critical point between two sweep values where the Morse index changes.

    Located on the discrete equilibrium branch followed from the sweep point before it by
    pseudo-arclength continuation in the parameter (N frozen at that point's edges), as the
    root of the eigenvalue number ``index`` that changes sign, to a relative 1e-8
    (:func:`derod.analysis.continuation.continue_branch`). ``kind``: "fold" where the branch
    turns back in the parameter (dλ/ds changes sign; typical of a continuum bifurcation made
    imperfect by the discretization), else "bifurcation"; ``multiplicity``: eigenvalues at
    zero there; ``bracket``: the continuation step that contains it; ``followed_from``: the
    sweep value whose branch it lies on (the upper one when the lower one's branch passes the
    bracket without a critical point). ``resolved`` False comes with a ``reason`` to act on.
    """

    value: float
    edges: int
    index: int
    bracket: tuple[float, float]
    resolved: bool
    direction: str  # "loss" (Morse index grows with the parameter) or "gain"
    morse_before: int
    morse_after: int
    kind: str = "bifurcation"
    multiplicity: int = 1
    index_change: int = 0
    reason: str | None = None
    followed_from: float | None = None  # the sweep value whose branch was followed

    def as_dict(self) -> dict:
        """JSON-ready (stability.json, sweep records)."""
        d = asdict(self)
        d["bracket"] = list(self.bracket)
        d["eigenvalue_index"] = d.pop("index")
        return d


def locate_crossings(family: Family, points: list[StudyPoint],
                     max_steps: int = 60, tol: float | None = None, name: str = "parameter",
                     first_only: bool = False, callback: Callable[[object], None] | None = None,
                     solver: Mapping[str, Any] | None = None,
                     **spectrum_options) -> list[Crossing]:
    """Every change of the Morse index between consecutive converged sweep points (points where
    the relaxation failed are skipped, so a bracket may span them), located on the branch
    followed from the first point of the bracket (N frozen there) towards the second; when
    that branch passes the second point without the change (the sweep's Newton found another
    branch there), on the second point's branch followed back, then on either followed one
    sample spacing further. ``followed_from`` tells which. Where the index changes by more
    than one at separate points inside a bracket, the first change from below is located and
    the rest of the bracket is reported unresolved, with a reason. ``first_only``: only the
    first change of the index (the others are not searched). ``callback``: called with every
    point of the continuations (e.g. to stop on a signal).

    Each is located to a relative 1e-8 on the followed branch. ``max_steps``: continuation
    steps allowed inside one bracket.
    """
    opts = newton_options(solver, tol)
    out: list[Crossing] = []
    good = _on_one_branch([p for p in points if p.converged])  # skip where Newton failed
    lo_all = min((p.value for p in good), default=0.0)
    hi_all = max((p.value for p in good), default=0.0)
    for a, b in zip(good[:-1], good[1:], strict=True):
        if a.morse_index == b.morse_index:
            continue
        direction = "loss" if b.morse_index > a.morse_index else "gain"
        j = min(a.morse_index, b.morse_index)
        span = b.value - a.value
        # a's branch towards b; if it passes b without this index change, the sweep's Newton
        # went to another branch at b (near an imperfect bifurcation the discrete branches
        # fold on either side of the sample): b's branch back towards a; then each of the
        # two one sample spacing further (measured on fig1b-like helices: a's branch folds
        # just past b while b's folds just before a)
        # a's branch is followed once, to the further stop: a critical point it finds past b
        # is the third try's answer, taken only if b's branch back to a has none
        tries = ((a, b.value), (b, a.value), (a, min(b.value + span, hi_all)),
                 (b, max(a.value - span, lo_all)))
        c = failure = None
        past_b = None  # (continuation, why not, finished) of a's branch to the further stop
        for i, (p_from, stop) in enumerate(tries):
            if stop == p_from.value:
                continue
            if i == 0 and tries[2][1] > b.value:
                past_b = _first_critical(family, p_from, tries[2][1], name, opts, 2 * max_steps,
                                         j, (a.morse_index, b.morse_index), steps=12,
                                         callback=callback)
                got, why, _ = past_b
                if got is not None and min(got.critical[0]["bracket"]) >= b.value:
                    # found in a step that began past b (the first try would have stopped
                    # before it): b's branch back to a comes first
                    got, why = None, (f"the branch from {a.value:g} reached {b.value:g} "
                                      "without an index change")
            elif i == 2 and past_b is not None and past_b[2]:
                got, why, _ = past_b  # followed there already
            else:
                got, why, _ = _first_critical(family, p_from, stop, name, opts, max_steps, j,
                                              (a.morse_index, b.morse_index), callback=callback)
            if got is not None:
                c, n = got, p_from.edges
                break
            failure = failure or why
        if c is None:
            out.append(Crossing(float(0.5 * (a.value + b.value)), a.edges, j, (a.value, b.value),
                                False, direction, a.morse_index, b.morse_index, reason=failure))
            if first_only:
                break
            continue
        cr = c.critical[0]
        from_ = float(c.points[0].param)
        out.append(Crossing(value=float(cr["value"]), edges=n, followed_from=from_,
                            index=min(cr["morse_before"], cr["morse_after"]),
                            bracket=tuple(cr["bracket"]), resolved=bool(cr["resolved"]),
                            direction="loss" if cr["morse_after"] > cr["morse_before"]
                            else "gain",
                            morse_before=cr["morse_before"], morse_after=cr["morse_after"],
                            kind=cr["kind"], multiplicity=int(cr["multiplicity"]),
                            index_change=int(cr["index_change"]), reason=cr["reason"]))
        got = out[-1]
        if got.resolved and any(
                c.resolved and c is not got and abs(c.value - got.value) <= 1e-7 * abs(c.value)
                and (c.morse_before, c.morse_after) == (got.morse_before, got.morse_after)
                for c in out):
            out.pop()  # found again from the next bracket, one spacing further
        elif got.resolved and not first_only and (got.morse_before, got.morse_after) != (
                a.morse_index, b.morse_index):
            # one of several changes inside the bracket (the first from below, or the last
            # from above): the others are not searched
            if from_ < got.value:
                rest, idx = (got.value, b.value), (got.morse_after, b.morse_index)
            else:
                rest, idx = (a.value, got.value), (a.morse_index, got.morse_before)
            out.append(Crossing(
                float(0.5 * sum(rest)), n, min(idx), rest, False, direction, *idx,
                reason=(f"the Morse index changes by {b.morse_index - a.morse_index} between "
                        f"{a.value:g} and {b.value:g}; only the change at {got.value:.8g} "
                        "was located: sample more densely there")))
        if first_only:
            break
    return out


def _first_critical(family: Family, p_from: StudyPoint, stop: float, name: str, solver: dict,
                    max_steps: int, j: int, indices: tuple[int, int], steps: int = 6,
                    callback: Callable[[object], None] | None = None):
    """The branch of ``p_from`` (at its edges) followed towards ``stop`` to its first critical
    point, if that point changes the Morse index between ``indices`` (as seen with the
    parameter increasing): (the continuation, with that critical point in the order of the
    increasing parameter, None, True) or (None, why not, finished: whether the continuation
    got to ``stop`` or to a critical point). ``steps``: initial steps over the distance."""
    from derod.analysis.continuation import continue_branch

    boundary, res = equilibrium_at(family, p_from.value, p_from.edges, solver=solver)
    if not res.accepted:
        return None, (f"no equilibrium at {p_from.value:g} with {p_from.edges} edges: "
                      f"{res.message}"), False
    c = continue_branch(res.rod, boundary, name, p_from.value, stop, family=family,
                        tol=solver.get("tol"), rtol=solver.get("rtol", RTOL),
                        first_only=True, switch=False, steps=steps, max_points=max_steps,
                        k=j + 2, callback=callback)
    if not c.critical:
        if c.status != DONE:
            return None, f"continuation from {p_from.value:g} stopped: {c.message}", False
        return None, (f"the branch from {p_from.value:g} reached {stop:g} without an index "
                      "change, and so did the other sample's branch (the sweep's Newton found "
                      "different branches): sample the parameter more densely"), True
    cr = dict(c.critical[0])
    if stop < p_from.value:  # followed downwards: read before/after with λ increasing
        cr["morse_before"], cr["morse_after"] = cr["morse_after"], cr["morse_before"]
        cr["index_change"] = cr["morse_after"] - cr["morse_before"]
    lo_i, hi_i = min(indices), max(indices)
    if stop > p_from.value:  # from the lower sample: the first change must leave its index
        on_the_way = cr["morse_before"] == indices[0] and lo_i <= cr["morse_after"] <= hi_i
    else:  # from the upper sample, read with λ increasing: it must arrive at that index
        on_the_way = cr["morse_after"] == indices[1] and lo_i <= cr["morse_before"] <= hi_i
    if not on_the_way and cr["resolved"]:
        return None, (f"the branch from {p_from.value:g} has another critical point first "
                      f"(Morse index {cr['morse_before']} → {cr['morse_after']} at "
                      f"{cr['value']:.8g})"), True
    return replace(c, critical=[cr]), None, True


def _on_one_branch(points: list[StudyPoint]) -> list[StudyPoint]:
    """The points without the isolated ones whose Morse index jumps by more than one from both
    neighbours while those agree within one: Newton from the closed form went to another
    branch there (seen on fig1a at h = 0.5: index 10 between 1 and 2)."""
    keep = []
    for i, p in enumerate(points):
        if 0 < i < len(points) - 1:
            a, b = points[i - 1].morse_index, points[i + 1].morse_index
            if abs(p.morse_index - a) > 1 and abs(p.morse_index - b) > 1 and abs(a - b) <= 1:
                continue
        keep.append(p)
    return keep


def richardson(values: list[float], ratio: float = 2.0) -> dict:
    """Richardson extrapolation of critical values at h, h/ratio, h/ratio² (docs/physics.md
    §6): the observed order p = log(d₁/d₂)/log(ratio) from the differences d₁ = c₀ − c₁,
    d₂ = c₁ − c₂, the extrapolated value c₂ + (c₂ − c₁)/(ratio^p − 1), and its error estimate
    |value − c₂| (the remaining error of the finest value, if the order holds). Without a
    consistent order (differences of opposite sign or zero) only the values come back, with a
    reason."""
    c0, c1, c2 = (float(v) for v in values)
    d1, d2 = c0 - c1, c1 - c2
    out: dict = {"values": [c0, c1, c2], "order": None, "value": None, "error": None,
                 "reason": None}
    if d1 == 0.0 or d2 == 0.0 or np.sign(d1) != np.sign(d2):
        out["reason"] = ("the differences between the three values do not have one sign: no "
                         "asymptotic order (refine further or check the crossings are the same)")
        return out
    p = float(np.log(d1 / d2) / np.log(ratio))
    value = c2 + (c2 - c1) / (ratio**p - 1.0)
    out.update(order=p, value=float(value), error=float(abs(value - c2)))
    return out
