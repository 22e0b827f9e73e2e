"""From a validated scene to a rod, its boundary conditions and (if any) its closed form."""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import numpy as np

from derod.energy.contact import enable_contact
from derod.energy.rod_energy import couple_tangents
from derod.errors import DerodError
from derod.model.boundary import Boundary, End, EndError, LineLoad, axis_angle, clamp_frame
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.scene.schema import default, midpoints
from derod.scene.spec import Scene


@dataclass
class Setup:
    """The unperturbed rod, the perturbed start, the boundary and the closed form."""

    rod: Rod
    start: Rod
    boundary: Boundary
    helix: LancretHelix | None
    length_scale: float  # r0, or L for a straight rod / a general rod


def _profile(fn, values: np.ndarray, sm: np.ndarray):
    """The continuous profile of a stiffness: the scene's B(s), or, for per-edge arrays, the
    piecewise-linear interpolant through the rod's actual edge midpoints ``sm``."""
    if fn is not None:
        return fn
    v = np.array(values, dtype=float)
    if v.size == 1 or np.ptp(v) == 0.0:
        return float(v[0])
    return lambda s: np.interp(s, sm, v)


def closed_form(scene: Scene, boundary: Boundary | None = None) -> LancretHelix | None:
    """The Lancret helix of a scene with ``[lancret]`` (None otherwise).

    Per-edge stiffness arrays are read at the edge midpoints of the rod as placed for
    ``boundary`` (default: the scene's own; a clamped end edge is centred on its end point).
    """
    lc = scene.lancret
    if lc is None:
        return None
    rod = scene.rod
    sm = (boundary or boundary_of(scene)).edge_midpoints(rod.length, rod.edges)
    B = _profile(rod.bending_fn, rod.bending, sm)
    C = _profile(rod.twisting_fn, rod.twisting, sm)
    return LancretHelix(B, C, lc.M3, lc.kappa0, rod.length, K0=lc.K0)


def _end(b, side: str) -> End:
    """One end of the scene's boundary; a DerodError naming ``boundary.<side>_<field>``."""
    try:
        return End(getattr(b, side), getattr(b, f"{side}_rotation"),
                   getattr(b, f"{side}_force"), getattr(b, f"{side}_couple"))
    except EndError as exc:
        key = side if exc.field == "kind" else f"{side}_{exc.field}"
        raise DerodError(f"boundary.{key}: {exc}") from None


def boundary_of(scene: Scene) -> Boundary:
    """The scene's end conditions and its distributed load ([load], if any)."""
    b = scene.boundary
    load = None if scene.load is None else LineLoad(scene.load.per_length)
    return Boundary(_end(b, "start"), _end(b, "end"), load=load)


def _moved(boundary: Boundary, rod: Rod, scene: Scene) -> Boundary:
    """Turn the scene's relative clamp motions (``boundary.<side>_displacement``, a 3-vector,
    and ``boundary.<side>_turn``, an axis-angle rotation about the end point, rad) into the
    absolute clamp ``position``/``orientation`` of the built rod."""
    b = scene.boundary
    ends = {}
    for side in ("start", "end"):
        end = getattr(boundary, side)
        disp = getattr(b, f"{side}_displacement", None)
        turn = getattr(b, f"{side}_turn", None)
        moves = [(k, v) for k, v in (("displacement", disp), ("turn", turn))
                 if v is not None and np.any(np.asarray(v, dtype=float) != 0.0)]
        if not moves:
            ends[side] = end
            continue
        if end.kind != "clamp":
            key = moves[0][0]
            raise DerodError(f"boundary.{side}_{key}: a prescribed {key} needs a clamped "
                             f"{side}, but boundary.{side} = '{end.kind}'")
        point, frame = clamp_frame(rod, side)
        try:
            R = axis_angle(turn) if turn is not None else np.eye(3)
            pos = point + (np.asarray(disp, dtype=float) if disp is not None else 0.0)
            ends[side] = replace(end, position=tuple(pos), orientation=R @ frame)
        except DerodError as exc:
            raise DerodError(f"boundary.{side}_{moves[-1][0]}: {exc}") from None
    return replace(boundary, start=ends["start"], end=ends["end"])


def _setup_closed(scene: Scene) -> Setup:
    """A closed rod (docs/physics.md §9): the regular polygon of circumference L (or
    ``rod.shape``), link ``rod.twist`` turns, stiffness at the edge midpoints (j + ½)L/N, no
    ends (a free/free boundary)."""
    spec = scene.rod
    sm = midpoints(spec.length, spec.edges)
    B = np.array(spec.bending) if spec.bending_fn is None else np.asarray(spec.bending_fn(sm))
    C = np.array(spec.twisting) if spec.twisting_fn is None else np.asarray(spec.twisting_fn(sm))
    B2 = None
    if spec.bending2 is not None:
        B2 = (np.array(spec.bending2) if spec.bending2_fn is None
              else np.asarray(spec.bending2_fn(sm)))
    EA = np.array(spec.stretching)
    bmean = (np.asarray(spec.bending) if spec.bending2 is None
             else np.sqrt(np.asarray(spec.bending) * np.asarray(spec.bending2)))
    if np.allclose(EA, 4.0 * bmean / spec.radius**2, rtol=1e-14, atol=0.0):
        # the derived default follows the resampled B (√(B1 B2) for an anisotropic section)
        EA = 4.0 * (B if B2 is None else np.sqrt(B * B2)) / spec.radius**2
    nodes = None if spec.shape is None else np.array(spec.shape)
    rod = Rod.ring(spec.length, spec.edges, B, C, EA, twist=spec.twist, radius=spec.radius,
                   nodes=nodes, B2=B2)
    if nodes is not None and spec.rest == "initial":
        # the initial polygon without twist is stress free (rod.twist = 0 is the rest state)
        rod.set_rest_from(Rod.ring(spec.length, spec.edges, B, C, EA, twist=0.0,
                                   radius=spec.radius, nodes=nodes))
    boundary = Boundary()
    _contact_on(rod, scene)
    start = perturb(rod, scene.start.perturbation, scene.start.seed, spec.length)
    _contact_on(start, scene)
    return Setup(rod=rod, start=start, boundary=boundary, helix=None, length_scale=spec.length)


def _contact_on(rod: Rod, scene: Scene) -> None:
    """Self-contact on ``rod`` as the scene's [contact] asks (nothing without one)."""
    c = scene.contact
    if c is not None:
        enable_contact(rod, c.radius, c.width, c.stiffness)


def length_independent_closed_form(scene: Scene) -> bool:
    """The scene's closed form on [0, L] is the restriction of the one on a longer rod (the
    stiffness is a function of s, not per-edge values placed by L/N), so one integration
    serves every rod.length up to it (:func:`restricted`)."""
    rod = scene.rod

    def free_of_length(fn, values):
        if fn is not None:  # a scene expression may use L; a Python callable takes s alone
            expression = getattr(fn, "expression", None)
            return expression is None or "L" not in expression.names
        return np.asarray(values).size == 1 or np.ptp(values) == 0.0

    return scene.lancret is not None and free_of_length(rod.bending_fn, rod.bending) and \
        free_of_length(rod.twisting_fn, rod.twisting)


def restricted(helix: LancretHelix, length: float) -> LancretHelix:
    """``helix`` seen as the closed form of a rod of ``length`` ≤ its own: the same
    integration (on [0, span]), so the same curve on the shorter range."""
    if not 0.0 < length <= helix.length:
        raise ValueError(f"length must lie in (0, {helix.length}], got {length!r}")
    out = copy.copy(helix)
    out.length = float(length)
    return out


def setup(scene: Scene, helix: LancretHelix | None = None) -> Setup:
    """Build the rod of ``scene``: on the closed form (clamped at it) or from its shape.

    A clamped end edge is centred on its end point (docs/physics.md §4): the nodes of a
    straight rod or a helix sit at :meth:`Boundary.node_arclengths` and continuous stiffness
    profiles are sampled at those edge midpoints (per-edge arrays are taken as given).
    ``helix``: the scene's closed form when already integrated (e.g. :func:`restricted` from
    a longer rod of a length sweep), instead of integrating it again.
    """
    if scene.rod.closed:
        return _setup_closed(scene)
    helix = closed_form(scene) if helix is None else helix
    rod, boundary, scale = placed_rod(scene, helix)
    couple_tangents(rod, boundary)  # the couples' axes from the scene's rod, not the start
    fixed = (2 if boundary.start.kind == "clamp" else 1 if boundary.start.kind == "pin" else 0,
             2 if boundary.end.kind == "clamp" else 1 if boundary.end.kind == "pin" else 0)
    _contact_on(rod, scene)
    start = perturb(rod, scene.start.perturbation, scene.start.seed, scale,
                    fixed=(max(fixed[0], 1), max(fixed[1], 1)), held=fixed)
    _contact_on(start, scene)
    return Setup(rod=rod, start=start, boundary=boundary, helix=helix, length_scale=scale)


def placed_rod(scene: Scene, helix: LancretHelix | None = None,
               length: float | None = None) -> tuple[Rod, Boundary, float]:
    """The unperturbed open rod of :func:`setup` on ``helix`` (None: the scene has no
    closed form), its boundary (clamp motions applied) and its length scale.

    ``length``: the rod at this rod.length instead of the scene's, on ``helix`` restricted to
    it, for a scene whose stiffness is a function of s (:func:`length_independent_closed_form`)
    and whose EA is constant or the default 4B/r²: a member of a family along rod.length,
    without validating the scene again at each length."""
    spec = scene.rod
    if length is not None and (helix is None or helix.length != length):
        raise ValueError("placed_rod: a length needs the closed form restricted to it")
    L = spec.length if length is None else float(length)
    boundary = boundary_of(scene)
    sm = boundary.edge_midpoints(L, spec.edges)
    B = np.array(spec.bending) if spec.bending_fn is None else np.asarray(spec.bending_fn(sm))
    C = np.array(spec.twisting) if spec.twisting_fn is None else np.asarray(spec.twisting_fn(sm))
    B2 = None
    if spec.bending2 is not None:
        B2 = (np.array(spec.bending2) if spec.bending2_fn is None
              else np.asarray(spec.bending2_fn(sm)))
    EA = np.array(spec.stretching)
    bmean = (np.asarray(spec.bending) if spec.bending2 is None
             else np.sqrt(np.asarray(spec.bending) * np.asarray(spec.bending2)))
    if np.allclose(EA, 4.0 * bmean / spec.radius**2, rtol=1e-14, atol=0.0):
        # the derived default follows the resampled B (√(B1 B2) for an anisotropic section)
        EA = 4.0 * (B if B2 is None else np.sqrt(B * B2)) / spec.radius**2
    elif length is not None and np.ptp(EA) != 0.0:
        raise ValueError("placed_rod: EA sampled at the scene's own length cannot be moved "
                         "to another length")
    if helix is not None:
        rod = rod_on_helix(helix, spec.edges, B, C, EA, radius=spec.radius, boundary=boundary)
        scale = helix.r0 if helix.kappa0 > 0 else L
    else:
        if spec.shape is None:
            rod = Rod.straight(spec.length, spec.edges, B, C, EA, radius=spec.radius,
                               boundary=boundary, B2=B2,
                               director=spec.director or default("rod.director"))
        else:
            rod = Rod.from_nodes(np.array(spec.shape), B, C, EA, rest=spec.rest,
                                 radius=spec.radius, B2=B2, d1_first=spec.director)
        scale = spec.length
    return rod, _moved(boundary, rod, scene), scale
