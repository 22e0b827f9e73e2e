"""The stiffness of a scene's rod, for the builder (:mod:`derod.scene.build`): the material
(``rod.E`` with ``rod.G`` or ``rod.poisson``) as stiffnesses, the isotropic or anisotropic
bending tables, and the check of every profile on the domain its edges sample.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from derod.errors import ExpressionError
from derod.model.boundary import Boundary, End
from derod.scene.checker import Checker, num, scaled, show
from derod.scene.schema import PHYSICAL_KEYS, STIFFNESS_MAX
from derod.scene.spec import BoundarySpec


def material_stiffness(rod: Mapping, checker: Checker, radius: float | None) -> Mapping | None:
    """``rod.E`` with ``rod.G`` or ``rod.poisson`` (and ``rod.radius``): the stiffnesses of a
    solid circular section of one isotropic material, B = E I, C = G J, EA = E A with
    I = π r⁴/4, J = π r⁴/2, A = π r² and G = E / (2 (1 + ν)) (docs/physics.md §3). They are
    given to the rest of the checks as the numbers rod.bending, rod.twisting and rod.stretching
    (what a resolved scene keeps). Without rod.E the table is returned as it is; None when
    the material is invalid (reported)."""
    given = [k for k in PHYSICAL_KEYS if k in rod]
    if not given:
        return rod
    stiff = [k for k in ("bending", "bending1", "bending2", "twisting", "stretching") if k in rod]
    if stiff:
        checker.add(f"rod.{given[0]} conflicts with rod.{stiff[0]}: give the stiffnesses "
                    "(rod.bending, rod.twisting, rod.stretching) or the material (rod.E with "
                    "rod.G or rod.poisson, and rod.radius), not both")
        return None
    if "E" not in rod:
        checker.add(f"rod.{given[0]} needs rod.E (Young's modulus): a material is rod.E with "
                    "rod.G or rod.poisson")
        return None
    if ("G" in rod) == ("poisson" in rod):
        checker.add("rod.E needs exactly one of rod.G (the shear modulus) and rod.poisson (the "
                    "Poisson ratio ν, G = E / (2 (1 + ν)))" + (", not both" if "G" in rod
                                                                 else ""))
        return None
    if "radius" not in rod:
        checker.add("rod.E needs rod.radius (the radius of the solid circular section: "
                    "B = E π r⁴/4)")
        return None
    E = scaled(checker, "rod.E", checker.real(rod, "rod", "E", positive=True))
    if "G" in rod:
        G = scaled(checker, "rod.G", checker.real(rod, "rod", "G", positive=True))
    else:
        nu = checker.real(rod, "rod", "poisson")
        if nu is not None and not -1.0 < nu <= 0.5:
            checker.add(f"rod.poisson: the Poisson ratio of an isotropic material lies in "
                        f"(-1, 0.5], got {show(nu)}")
            nu = None
        G = None if E is None or nu is None else E / (2.0 * (1.0 + nu))
    if E is None or G is None or radius is None:
        return None
    area, inertia = math.pi * radius**2, math.pi * radius**4 / 4.0
    out = {k: v for k, v in rod.items() if k not in PHYSICAL_KEYS}
    out.update(bending=E * inertia, twisting=G * 2.0 * inertia, stretching=E * area)
    for key in ("bending", "twisting", "stretching"):
        if not (0.0 < out[key] <= STIFFNESS_MAX):
            checker.add(f"rod.E, rod.radius: the {key} stiffness {num(out[key])} is not in "
                        f"(0, {STIFFNESS_MAX:g}] (rescale the units)")
            return None
    return out


def bending_tables(rod: Mapping, checker: Checker, length: float | None, edges: int | None,
             has_lancret: bool, out: dict[str, Any]) -> None:
    """``rod.bending`` (isotropic), or ``rod.bending1`` and ``rod.bending2`` (anisotropic:
    ``out["bending"]`` is then B1 and ``out["bending2"]`` B2)."""
    given = [k for k in ("bending1", "bending2") if k in rod]
    if "bending" in rod and given:
        checker.add(f"rod.{given[0]} conflicts with rod.bending: give rod.bending (an "
                    "isotropic section) or rod.bending1 and rod.bending2, not both")
        return
    if not given:
        if "bending" not in rod:
            checker.add("missing required key 'rod.bending' (B(s), the bending stiffness; or "
                        "rod.bending1 and rod.bending2 for an anisotropic section)")
            return
        arr, fn, raw = checker.stiffness(rod, "bending", length, edges, True)
        out.update(bending=arr, bending_fn=fn)
        out["raw"]["bending"] = raw
        return
    if has_lancret:
        checker.add(f"rod.{given[0]} conflicts with [lancret] (the Lancret closed form is for "
                    "an isotropic section): use rod.bending")
        return
    if len(given) == 1:
        other = "bending2" if given[0] == "bending1" else "bending1"
        checker.add(f"missing key 'rod.{other}' (rod.{given[0]} is given: an anisotropic "
                    "section needs both rod.bending1 and rod.bending2)")
    results = {}
    for key in given:
        arr, fn, raw = checker.stiffness(rod, key, length, edges, True)
        results[key] = arr, fn
        out["raw"][key] = raw
    if len(given) == 2:
        (b1, f1), (b2, f2) = results["bending1"], results["bending2"]
        if b1 is not None and b2 is not None:
            out.update(bending=b1, bending_fn=f1, bending2=b2, bending2_fn=f2)


#: an expression profile is checked positive at this many evenly spaced points over the
#: arclengths where derod samples it (and at the edge midpoints), not only at the midpoints
PROFILE_GRID = 8193


def profile_domain(length: float, edges: int, boundary: BoundarySpec | None,
                   closed_form: bool) -> tuple[float, float, np.ndarray]:
    """(a, b, sm): the interval an expression profile is checked on and the edge midpoints sm
    where the rod samples it, as :meth:`derod.model.boundary.Boundary.edge_midpoints` places
    them (a centred end edge — a clamp, a free end with a couple — has its midpoint at s = 0 or L).
    With a closed form (``[lancret]``) the interval reaches L (1 + extend), which the
    closed form integrates over (derod.model.lancret.LancretHelix)."""
    if boundary is None:
        sm = length / edges * (np.arange(edges) + 0.5)
    else:
        sm = Boundary(*(End(kind, couple=couple if kind == "free" else (0.0, 0.0, 0.0))
                        for kind, couple in ((boundary.start, boundary.start_couple),
                                             (boundary.end, boundary.end_couple)))
                      ).edge_midpoints(length, edges)
    a, b = float(sm[0]), float(sm[-1])
    if closed_form:
        a, b = min(a, 0.0), max(b, length * (1.0 + _closed_form_extend()))
    return a, b, sm


@functools.cache
def _closed_form_extend() -> float:
    """The default ``extend`` of the closed form (its integration reaches L (1 + extend))."""
    import inspect

    from derod.model.lancret import LancretHelix

    return float(inspect.signature(LancretHelix).parameters["extend"].default)


def profiles_on_domain(rod: dict[str, Any], checker: Checker, boundary: BoundarySpec | None,
                        closed_form: bool) -> None:
    """Every expression profile positive (and finite) at the edge midpoints as placed for the
    boundary and on PROFILE_GRID points over the interval it is sampled on (issue 26: a
    negative band narrower than an edge, or a clamp edge at s = 0, passed the midpoint check)."""
    length, edges = rod["length"], rod["edges"]
    if length is None or edges is None:
        return
    a, b, sm = profile_domain(length, edges, boundary, closed_form)
    grid = np.concatenate([np.linspace(a, b, PROFILE_GRID), sm])
    aniso = rod["bending2"] is not None
    for name, key in (("bending1" if aniso else "bending", "bending"), ("bending2", "bending2"),
                      ("twisting", "twisting"), ("stretching", "stretching")):
        fn = rod.get(f"{key}_fn")
        if fn is None or rod[key] is None:  # no expression, or already reported
            continue
        try:
            with np.errstate(all="ignore"):
                vals = np.asarray(fn(grid), dtype=float)
        except ExpressionError as exc:
            checker.add(f"{exc} (checked on [{num(a)}, {num(b)}])")
            continue
        bad = np.flatnonzero(~(np.isfinite(vals) & (vals > 0)))
        if bad.size:
            i = int(bad[0])
            what = ("the closed form integrates over it" if closed_form and grid[i] > sm[-1]
                    else "the rod samples it at the edge midpoints")
            checker.add(f"rod.{name} must be positive everywhere, got {num(vals[i])} at "
                        f"s={num(grid[i])} (checked on {PROFILE_GRID} points over "
                        f"[{num(a)}, {num(b)}], where {what})")
