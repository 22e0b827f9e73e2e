"""A scene as a one-parameter family of rods, for :mod:`derod.analysis.critical`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from derod.energy.rod_energy import couple_tangents
from derod.errors import DerodError, ExpressionError
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.scene.load import scene_from_dict
from derod.scene.schema import SCALE_MAX, SCALE_MIN, STIFFNESS_MAX, SWEEPABLE, edges_for
from derod.scene.setup import (
    closed_form,
    length_independent_closed_form,
    placed_rod,
    restricted,
    setup,
)
from derod.scene.spec import Scene

if TYPE_CHECKING:
    from derod.analysis.critical import Family

__all__ = ["SWEEPABLE", "edges_for", "scene_family"]



def scene_family(scene: Scene, param: str, max_value: float | None = None,
                 helix: LancretHelix | None = None) -> Family:
    """``value, edges -> (rod, boundary)``: ``scene`` with ``param = value`` set up on its
    unperturbed closed form (``edges`` None: :func:`edges_for`).

    Along ``rod.length`` with a stiffness given as a function of s alone (not of L), the
    closed form is integrated once, at ``max_value`` (the largest length the caller will ask
    for; without it at 1.5 × the largest length asked so far, again when exceeded), and
    restricted to each length (the integration is what a set-up costs: seconds at L = 130,
    against milliseconds for the rod itself); the scene is validated once per number of
    edges and the members at other lengths are placed on it (:func:`placed_rod`, the same
    bits as a set-up). ``helix``: the scene's own closed form when the scene's length is
    ``max_value`` (its :func:`setup`'s), which is then that integration, not done again.

    Along ``lancret.M3``, ``lancret.kappa0`` or ``lancret.K0`` the scene is validated once
    per number of edges and each member's closed form is that of the first one with the
    parameter changed (:meth:`LancretHelix.with_parameters`: the quadratures of 1/B and 1/C
    do not depend on it and are shared), placed as a set-up places it: the same bits as
    the scene set up with that value, at about the cost of a member along rod.length. A
    value the scene would refuse goes through the full validation, which reports it."""
    if param not in SWEEPABLE:
        raise ValueError(f"cannot sweep {param!r}: choose one of {', '.join(SWEEPABLE)}")
    if param in LANCRET_PARAMS and scene.lancret is not None and not scene.rod.closed:
        return _lancret_family(scene, param)
    shared: dict = {}
    cached = param == "rod.length" and length_independent_closed_form(scene)
    # a member at another length placed on the scene validated at one length: only where
    # nothing else depends on L (EA the default 4B/r², which follows B; no line load, whose
    # expressions may use L)
    fast = cached and scene.raw.get("rod", {}).get("stretching") is None and scene.load is None
    if cached and max_value is not None:
        shared["at"] = float(max_value)
        if (helix is not None and scene.rod.length == shared["at"]
                and helix.length == shared["at"]):
            shared["helix"] = helix

    # the scene validated once per number of edges; a member whose length or stiffness looks
    # wrong goes through the full validation, which reports it
    validated: dict[int, Scene] = {}

    def family(value: float, edges: int | None = None) -> tuple[Rod, Boundary]:
        n = edges if edges is not None else edges_for(scene, param, value)
        on = None  # the closed form restricted to this length
        valid = SCALE_MIN <= value <= SCALE_MAX and value / n >= SCALE_MIN  # else: reported
        if cached and valid:
            if value > shared.get("at", 0.0):
                # without max_value (or beyond it): integrate to 1.5 × this length, so that a
                # sweep or a continuation nearby integrates only a few times
                shared["at"] = max(float(value), 1.5 * float(value) if max_value is None
                                   or value > max_value else float(max_value))
                shared.pop("helix", None)
            if "helix" not in shared:
                longest = scene_from_dict(scene.raw, scene.source,
                                          overrides={param: shared["at"]})
                shared["helix"] = closed_form(longest)
            on = restricted(shared["helix"], value)
            sc = validated.get(n) if fast else None
            if sc is not None and _profiles_positive(sc, float(value), n):
                rod, boundary, _ = placed_rod(sc, on, length=float(value))
                if all(
                        np.all(np.isfinite(a)) and 0.0 < np.min(a) and np.max(a) <= STIFFNESS_MAX
                        for a in (rod.B, rod.C, rod.EA)):
                    couple_tangents(rod, boundary)  # as setup() does
                    return rod, boundary
        sc = scene_from_dict(scene.raw, scene.source,
                             overrides={param: float(value), "rod.edges": n,
                                        "start.perturbation": 0.0})
        if fast:
            validated.setdefault(n, sc)
        su = setup(sc, helix=on)
        return su.rod, su.boundary

    return family


#: the family parameters that change the closed form only (derod.model.lancret)
LANCRET_PARAMS = {"lancret.M3": "M3", "lancret.kappa0": "kappa0", "lancret.K0": "K0"}


def _lancret_family(scene: Scene, param: str) -> Family:
    """The family of :func:`scene_family` along a [lancret] parameter (see there)."""
    key = LANCRET_PARAMS[param]
    # per (edges, K0 > 0): the scene validated with a first value and its closed form (a
    # positive K0 is checked against the stiffness by the validation, C/B constant)
    first: dict[tuple[int, bool], tuple[Scene, LancretHelix]] = {}

    def full(value: float, n: int):
        sc = scene_from_dict(scene.raw, scene.source,
                             overrides={param: float(value), "rod.edges": n,
                                        "start.perturbation": 0.0})
        su = setup(sc)
        return sc, su

    def family(value: float, edges: int | None = None) -> tuple[Rod, Boundary]:
        n = edges if edges is not None else edges_for(scene, param, value)
        v = float(value)
        K0 = v if key == "K0" else scene.lancret.K0
        ok = np.isfinite(v) and (v != 0.0 if key == "M3" else v >= 0.0)
        got = first.get((n, K0 > 0.0)) if ok else None
        if got is not None:
            sc, template = got
            try:
                helix = template.with_parameters(**{key: v})
            except DerodError:
                helix = None  # refused: the validation below says why
            if helix is not None:
                rod, boundary, _ = placed_rod(sc, helix)
                couple_tangents(rod, boundary)  # as setup() does
                return rod, boundary
        sc, su = full(v, n)
        first.setdefault((n, K0 > 0.0), (sc, su.helix))
        return su.rod, su.boundary

    return family


def _profiles_positive(scene: Scene, length: float, edges: int) -> bool:
    """B(s) and C(s) finite and positive at the nodes of a rod of ``length`` (where the
    validation samples them for the closed form); False sends the member to the validation,
    which reports what is wrong."""
    s = np.linspace(0.0, length, edges + 1)
    for fn in (scene.rod.bending_fn, scene.rod.twisting_fn):
        if fn is None:
            continue
        try:
            if not np.all(np.asarray(fn(s)) > 0.0):
                return False
        except ExpressionError:
            return False
    return True
