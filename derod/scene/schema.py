"""The scene schema, written once: every section and key with its meaning and default.

A scene is a TOML file with a top-level ``title`` and the sections below; every key is
optional unless it is *required*. :data:`SCHEMA` is the one source for the key names, their
help text and their defaults: the builders (:mod:`derod.scene.build`) read defaults from it,
``derod validate --keys`` prints it, the documentation's scene reference is generated from it,
and a test checks that the scene-format example of docs/guide/scenes.md names every key.
Stiffness profiles (``rod.bending`` or ``rod.bending1`` with ``rod.bending2``,
``rod.twisting``, ``rod.stretching``) are an expression in ``s`` and ``L``, a number, a list
of one value per edge, or the path of a ``.npy``/``.csv`` file; they are sampled at the edge
midpoints ``s_j = (j + 1/2) L / edges``. Instead of the stiffnesses, a material can be given:
``rod.E`` with ``rod.G`` or ``rod.poisson`` and ``rod.radius`` (a solid circular section:
B = E π r⁴/4, C = G π r⁴/2, EA = E π r²); the resolved scene then holds the stiffnesses.
Relative file paths are taken relative to the scene file (to the current directory for
overrides); ``output.dir`` is relative to the current directory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from derod.energy.contact import DEFAULT_WIDTH
from derod.model.rod import DEFAULT_RADIUS
from derod.solvers import defaults

if TYPE_CHECKING:
    from derod.scene.spec import Scene

BOUNDARY_KINDS = ("clamp", "pin", "free")
SOLVER_METHODS = ("newton", "minimize", "dynamics")
MAX_EDGES = 10_000_000
#: lengths, radii and time steps: energies involve B/|e|³ and EA/|e|, which must stay finite
SCALE_MIN, SCALE_MAX = 1e-100, 1e100
STIFFNESS_MAX = 1e100
ARRAY_SUFFIXES = (".npy", ".csv")
MISSING = object()  # "no default": the key is required where its section is given
#: the keys a stability study can follow (derod.scene.family.scene_family)
SWEEPABLE = ("rod.length", "lancret.kappa0", "lancret.M3", "lancret.K0", "rod.twist")


@dataclass(frozen=True)
class Key:
    """One scene key: ``help`` names it in messages; ``doc`` explains it (docs, --keys)."""

    help: str
    default: object = None
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is MISSING


_ZERO3 = (0.0, 0.0, 0.0)

#: section -> key -> :class:`Key` ("title" is the only top-level key)
SCHEMA: dict[str, dict[str, Key]] = {
    "rod": {
        "length": Key("the rod length L", MISSING, "> 0"),
        "edges": Key("the number of edges", MISSING,
                     "integer >= 3 (>= 4 with both ends clamped)"),
        "bending": Key("B(s), the bending stiffness", None,
                       "profile, > 0 (at every sample, see below); required unless "
                       "rod.bending1 and rod.bending2 are given instead"),
        "bending1": Key("B1(s), the stiffness against the curvature k1 (bending about d1)", None,
                        "profile, > 0 (at every sample); with rod.bending2 for an anisotropic "
                        "section, instead of rod.bending; not with [lancret] (docs/physics.md §3); "
                        "on a closed rod: d1 along the plane normal, so B1 resists the ring's "
                        "own (in-plane) curvature; rod.twist a multiple of 0.5, no rod.shape"),
        "bending2": Key("B2(s), the stiffness against the curvature k2 (bending about d2)", None,
                        "as bending1: a force along d1 bends the rod about d2, against B2"),
        "twisting": Key("C(s), the twisting stiffness", MISSING,
                        "profile, > 0 (at every sample)"),
        "stretching": Key("EA(s), the stretching stiffness", None,
                          "profile, > 0 (at every sample); default 4 B / radius²"),
        "radius": Key("the section radius for the default EA (and with rod.E)", DEFAULT_RADIUS,
                      "> 0; required with rod.E"),
        "E": Key("Young's modulus E of the material", None,
                 "> 0, a number; instead of rod.bending, rod.twisting and rod.stretching (not "
                 "with any of them), with rod.G or rod.poisson and rod.radius r: a solid "
                 "circular section, B = E π r⁴/4, C = G π r⁴/2, EA = E π r²"),
        "G": Key("the shear modulus G of the material", None,
                 "> 0, a number; with rod.E, instead of rod.poisson"),
        "poisson": Key("the Poisson ratio ν of the material", None,
                       "-1 < ν <= 0.5, a number; with rod.E, instead of rod.G: "
                       "G = E / (2 (1 + ν))"),
        "shape": Key("the initial centerline", "straight",
                     '"straight" (along +z) or a .npy/.csv file of (edges + 1, 3) nodes '
                     "((edges, 3) for a closed rod); not with [lancret]"),
        "rest": Key("the rest shape", "straight",
                    '"straight" or "initial" (the initial shape is stress free); '
                    "not with [lancret]"),
        "director": Key("the material director d1 at the start", (1.0, 0.0, 0.0),
                        "[dx, dy, dz] not parallel to the first edge (+z for a straight rod), "
                        "projected normal to it: d1 of every edge of a straight start, of the "
                        "first edge of rod.shape (transported along it); default +x, so "
                        "d2 = +y (+y for a rod.shape whose first edge is within 26° of x); "
                        "not with [lancret]"),
        "closed": Key("a closed rod (a ring)", False,
                      "true | false; true: edge N−1 joins the last node to the first, the start "
                      "is a circle of circumference length (or rod.shape); no [lancret], no "
                      "[boundary]"),
        "twist": Key("the link of a closed rod", 0.0,
                     "turns, finite; closed rods only: the material frame closes up to a "
                     "rotation 2π·twist (docs/physics.md §9); a multiple of 0.5 for an "
                     "anisotropic ring"),
    },
    "lancret": {
        "M3": Key("the torsional moment", MISSING, "!= 0"),
        "kappa0": Key("the Frenet curvature at s = 0", MISSING, ">= 0 (0: a straight rod)"),
        "K0": Key("the helical intrinsic curvature", 0.0,
                  "0 <= K0 <= kappa0·B(0); K0 > 0 needs C/B constant"),
    },
    "boundary": {
        "start": Key("the condition at s = 0", None,
                     "clamp | pin | free; default clamp with [lancret], free otherwise"),
        "end": Key("the condition at s = L", None, "as start"),
        "start_rotation": Key("the rotation of a clamped start", 0.0,
                              "rad, about the tangent (clamped ends only)"),
        "end_rotation": Key("the rotation of a clamped end", 0.0, "as start_rotation"),
        "start_force": Key("the dead force on the first node", _ZERO3,
                           "[fx, fy, fz] (not on a clamp)"),
        "end_force": Key("the dead force on the last node", _ZERO3, "as start_force"),
        "start_couple": Key("the couple on the start", _ZERO3,
                            "[mx, my, mz] (not on a clamp): conservative, docs/physics.md §4"),
        "end_couple": Key("the couple on the end", _ZERO3, "as start_couple"),
        "start_displacement": Key("the displacement of a clamped start", _ZERO3,
                                  "[dx, dy, dz]: the clamp point moved (clamped ends only)"),
        "end_displacement": Key("the displacement of a clamped end", _ZERO3,
                                "as start_displacement"),
        "start_turn": Key("the turn of a clamped start", _ZERO3,
                          "axis-angle [rx, ry, rz] (rad) about the end point (clamps only)"),
        "end_turn": Key("the turn of a clamped end", _ZERO3, "as start_turn"),
    },
    "load": {
        "per_length": Key("the dead load per unit length q(s)", _ZERO3,
                          "[qx, qy, qz] (force/length, lab frame): numbers or expressions in s "
                          "and L, e.g. [0, 0, -1] (self-weight along -z); lumped on the nodes "
                          "(docs/physics.md §4)"),
    },
    "start": {
        "perturbation": Key("the perturbation amplitude", 0.0,
                            ">= 0: nodes moved normal to the rod by at most A·r0 (helix) or "
                            "A·L (straight), edge lengths kept; angles by at most A rad"),
        "seed": Key("the random seed", 0, "integer >= 0"),
        "state": Key("a saved state to resume from", None, "path of a state.npz"),
    },
    "solver": {
        "method": Key("the solver", "newton", " | ".join(SOLVER_METHODS)),
        "tol": Key("the absolute residual tolerance", None,
                   "> 0: max |generalized force| on the free unknowns; unset: the relative "
                   "default rtol · force scale, never below 10 × the round-off floor"),
        "rtol": Key("the relative residual tolerance", defaults.RTOL,
                    "> 0: with tol unset, max |force| ≤ rtol · (B/L² + |F| + |M|/L + ∫|q| ds)"),
        "stall_iter": Key("the stagnation window", defaults.STALL_ITER,
                          "integer >= 1: stop when neither the residual nor the step has "
                          "halved in this many iterations (newton)"),
        "max_iter": Key("the iteration limit", None,
                        "integer >= 1; unset: the method's own ("
                        + ", ".join(f"{m} {n}" for m, n in defaults.MAX_ITER.items())
                        + "; dynamics counts time steps)"),
        "dt": Key("the time step", defaults.DT, "dynamics: > 0"),
        "damping": Key("the damping rate", defaults.DAMPING, "dynamics: >= 0 (1/time)"),
        "density": Key("the mass per unit length", defaults.DENSITY, "dynamics: > 0"),
        "frame_every": Key("the frame interval", defaults.FRAME_EVERY,
                           "dynamics: record every k-th step (0: none)"),
    },
    "contact": {
        "radius": Key("the contact radius a", None,
                      "> 0: strands touch at centreline distance 2a; default rod.radius. The "
                      "table turns frictionless self-contact on (docs/physics.md, "
                      "\"Self-contact\")"),
        "width": Key("the barrier width", None,
                     "> 0: the barrier acts where the gap d − 2a is below it; default "
                     f"{DEFAULT_WIDTH:g} · contact.radius"),
        "stiffness": Key("the barrier stiffness κ", None,
                         "> 0 (energy/length²): a pair of edges costs κ l_a l_b b(gap); default "
                         "B ĝ/a⁴ (B the mean bending stiffness, ĝ the width)"),
    },
    "output": {
        "dir": Key("the output directory", None, 'default "results/<scene name>"'),
        "tube_radius": Key("the radius of tube.vtu", None,
                           "> 0; default rod.radius (scaled along the rod by (B/B(0))^(1/4))"),
    },
}
#: an override of one of these keys removes the others from the base scene (the isotropic and
#: the anisotropic bending stiffness exclude each other; overrides win)
OVERRIDE_REPLACES: dict[str, tuple[str, ...]] = {
    "rod.bending": ("rod.bending1", "rod.bending2"),
    "rod.bending1": ("rod.bending",),
    "rod.bending2": ("rod.bending",),
    # the material replaces the stiffnesses, ν and G each other
    "rod.E": ("rod.bending", "rod.bending1", "rod.bending2", "rod.twisting", "rod.stretching"),
    "rod.G": ("rod.poisson",),
    "rod.poisson": ("rod.G",),
}
#: the material keys of [rod] (rod.E with rod.G or rod.poisson), instead of the stiffnesses
PHYSICAL_KEYS = ("E", "G", "poisson")
#: what "> 0" is checked on for a stiffness profile (derod.scene.checker, derod.scene.build)
PROFILE_NOTE = (
    "Stiffness profiles (rod.bending, rod.bending1, rod.bending2, rod.twisting, rod.stretching) "
    "are sampled at the edge midpoints s_j = (j + 1/2) L / edges, j = 0 … edges − 1: \"> 0\" "
    "means finite and > 0 at every one of those samples (for a list or a file, every value). "
    "With [lancret], rod.bending and rod.twisting given as an expression or a number are also "
    "checked > 0 at the edges + 1 nodes s_i = i L / edges, where the closed form samples them. "
    "A rod with a clamped end places its edges as in docs/physics.md §4 and refuses a "
    "non-positive sample of its own when it is built."
)
REQUIRED: dict[str, tuple[str, ...]] = {
    sec: tuple(k for k, key in keys.items() if key.required) for sec, keys in SCHEMA.items()
}
ALL_KEYS = ["title"] + [f"{sec}.{key}" for sec, keys in SCHEMA.items() for key in keys]


def default(dotted: str) -> object:
    """The default of ``section.key`` (:data:`MISSING` for a required key)."""
    section, key = dotted.split(".")
    return SCHEMA[section][key].default


def describe() -> str:
    """The schema as a Markdown table (``derod validate --keys``)."""
    rows = ["| key | meaning | default | values |", "|---|---|---|---|"]
    for sec, keys in SCHEMA.items():
        for name, key in keys.items():
            d = "*required*" if key.required else ("—" if key.default is None else
                                                   repr(key.default))
            rows.append(f"| `{sec}.{name}` | {key.help} | {d} | {key.doc} |")
    return "\n".join(rows) + "\n\n" + PROFILE_NOTE


def midpoints(length: float, edges: int) -> np.ndarray:
    """Arc lengths (edges,) of the edge midpoints, where the stiffness profiles are sampled."""
    return (np.arange(edges, dtype=np.float64) + 0.5) * (length / edges)


def edges_for(scene: Scene, param: str, value: float) -> int:
    """Edges at ``value``: the scene's, or (for rod.length) those keeping its edge length."""
    if param != "rod.length":
        return scene.rod.edges
    h = scene.rod.length / scene.rod.edges
    return max(4, int(round(value / h)))
