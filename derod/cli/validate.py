"""``derod validate SCENE``: load and check a scene without running anything.

Prints ``SCENE: ok (title; N edges; …)`` and exits 0; a problem raises
:class:`~derod.errors.SceneError` listing every problem, which the main entry point reports on
one line (problems separated by ``; ``) with exit status 2.

validate runs exactly the checks ``derod relax`` runs before it computes: the scene's
(:func:`derod.scene.load_scene`), then the construction of the rod, its boundary and closed form
(:func:`derod.scene.setup.setup`, what relax builds before solving); only the solve is left out.
"""

from __future__ import annotations

import argparse

from derod.errors import DerodError
from derod.scene import Scene, load_scene, parse_override
from derod.scene.schema import describe


def scene_label(scene: str) -> str:
    """The name a scene's messages begin with (its file name, or the packaged name)."""
    return scene.replace("\\", "/").rsplit("/", 1)[-1]


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", nargs="?",
                        help="a packaged scene name or a .toml file")
    parser.add_argument("--keys", action="store_true",
                        help="print every scene key with its meaning and default, and exit")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key before validating, e.g. --set rod.edges=2000 (repeatable)",
    )


def _profile(value: object) -> str:
    if isinstance(value, list):
        return f"{len(value)} values"
    return str(value)


def summary(scene: Scene) -> str:
    """One line describing a validated scene."""
    rod = scene.rod
    raw = scene.raw["rod"]
    parts = [
        scene.title,
        f"{rod.edges} edges",
        f"L = {rod.length:g}",
        *([f"B = {_profile(raw['bending'])}"] if "bending" in raw else
          [f"B1 = {_profile(raw['bending1'])}", f"B2 = {_profile(raw['bending2'])}"]),
        f"C = {_profile(raw['twisting'])}",
    ]
    if scene.lancret is not None:
        lan = scene.lancret
        text = f"Lancret helix M3 = {lan.M3:g}, kappa0 = {lan.kappa0:g}"
        if lan.K0:
            text += f", K0 = {lan.K0:g}"
        parts.append(text)
    elif rod.shape is not None:
        parts.append(f"shape from file, rest {rod.rest}")
    b = scene.boundary
    if rod.closed:
        parts.append(f"closed, twist {rod.twist:g} turns")
    else:
        parts.append(f"ends {b.start}/{b.end}")
    parts.append(f"solver {scene.solver.method}")
    return "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    if args.keys:
        from derod.scene.stiffness import PROFILE_GRID

        print(describe())
        print(f"\n\"> 0 everywhere\": an expression profile is checked finite and > 0 at the edge "
              "midpoints where the rod samples it (a clamped end edge is centred on its end "
              f"point, so its midpoint is at s = 0 or L) and at {PROFILE_GRID} evenly spaced "
              "points from the first midpoint to the last (with [lancret], over [0, 2L], which "
              "the closed form integrates over); a list or a file is checked value by value, "
              "and is what the rod uses.")
        return 0
    if args.scene is None:
        raise DerodError("validate: give a SCENE (a packaged name or a .toml file), or --keys")
    overrides = dict(parse_override(item) for item in args.overrides)
    scene = load_scene(args.scene, overrides or None)
    from derod.scene.setup import setup  # the rod relax would build (loads the solvers)

    try:
        setup(scene)
    except (DerodError, ValueError) as exc:
        raise DerodError(f"{scene_label(args.scene)}: {exc}") from None
    print(f"{args.scene}: ok ({summary(scene)})")
    return 0
