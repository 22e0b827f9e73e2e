"""From a validated scene to a rod, its boundary conditions and (if any) its closed form."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.model.boundary import Boundary, End
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod
from derod.scene.spec import Scene


@dataclass
class Setup:
    """The unperturbed rod, the perturbed start, the boundary and the closed form."""

    rod: Rod
    start: Rod
    boundary: Boundary
    helix: LancretHelix | None
    length_scale: float  # r0, or L for a straight rod / a general rod


def closed_form(scene: Scene) -> LancretHelix | None:
    """The Lancret helix of a scene with ``[lancret]`` (None otherwise)."""
    lc = scene.lancret
    if lc is None:
        return None
    rod = scene.rod
    B = rod.bending_fn if rod.bending_fn is not None else np.asarray(rod.bending)
    C = rod.twisting_fn if rod.twisting_fn is not None else np.asarray(rod.twisting)
    return LancretHelix(B, C, lc.M3, lc.kappa0, rod.length, K0=lc.K0)


def boundary_of(scene: Scene) -> Boundary:
    b = scene.boundary
    return Boundary(
        End(b.start, b.start_rotation, b.start_force, b.start_couple),
        End(b.end, b.end_rotation, b.end_force, b.end_couple),
    )


def setup(scene: Scene) -> Setup:
    """Build the rod of ``scene``: on the closed form (clamped at it) or from its shape."""
    spec = scene.rod
    boundary = boundary_of(scene)
    helix = closed_form(scene)
    B = np.array(spec.bending)
    C = np.array(spec.twisting)
    EA = np.array(spec.stretching)
    if helix is not None:
        rod = rod_on_helix(helix, spec.edges, B, C, EA, radius=spec.radius)
        scale = helix.r0 if helix.kappa0 > 0 else spec.length
    else:
        if spec.shape is None:
            rod = Rod.straight(spec.length, spec.edges, B, C, EA, radius=spec.radius)
        else:
            rod = Rod.from_nodes(np.array(spec.shape), B, C, EA, rest=spec.rest,
                                 radius=spec.radius)
        scale = spec.length
    fixed = (2 if boundary.start.kind == "clamp" else 1 if boundary.start.kind == "pin" else 0,
             2 if boundary.end.kind == "clamp" else 1 if boundary.end.kind == "pin" else 0)
    start = perturb(rod, scene.start.perturbation, scene.start.seed, scale,
                    fixed=(max(fixed[0], 1), max(fixed[1], 1)))
    return Setup(rod=rod, start=start, boundary=boundary, helix=helix, length_scale=scale)
