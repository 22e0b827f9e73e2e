"""From a validated scene to a rod, its boundary conditions and (if any) its closed form."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from derod.errors import DerodError
from derod.model.boundary import Boundary, End, EndError, LineLoad, axis_angle, clamp_frame
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.scene.schema import default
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


def setup(scene: Scene) -> Setup:
    """Build the rod of ``scene``: on the closed form (clamped at it) or from its shape.

    A clamped end edge is centred on its end point (docs/physics.md §4): the nodes of a
    straight rod or a helix sit at :meth:`Boundary.node_arclengths` and continuous stiffness
    profiles are sampled at those edge midpoints (per-edge arrays are taken as given).
    """
    spec = scene.rod
    boundary = boundary_of(scene)
    helix = closed_form(scene, boundary)
    sm = boundary.edge_midpoints(spec.length, spec.edges)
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
    if helix is not None:
        rod = rod_on_helix(helix, spec.edges, B, C, EA, radius=spec.radius, boundary=boundary)
        scale = helix.r0 if helix.kappa0 > 0 else spec.length
    else:
        if spec.shape is None:
            rod = Rod.straight(spec.length, spec.edges, B, C, EA, radius=spec.radius,
                               boundary=boundary, B2=B2,
                               director=spec.director or default("rod.director"))
        else:
            rod = Rod.from_nodes(np.array(spec.shape), B, C, EA, rest=spec.rest,
                                 radius=spec.radius, B2=B2, d1_first=spec.director)
        scale = spec.length
    boundary = _moved(boundary, rod, scene)
    fixed = (2 if boundary.start.kind == "clamp" else 1 if boundary.start.kind == "pin" else 0,
             2 if boundary.end.kind == "clamp" else 1 if boundary.end.kind == "pin" else 0)
    start = perturb(rod, scene.start.perturbation, scene.start.seed, scale,
                    fixed=(max(fixed[0], 1), max(fixed[1], 1)), held=fixed)
    return Setup(rod=rod, start=start, boundary=boundary, helix=helix, length_scale=scale)
