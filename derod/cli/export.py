"""``derod export STATE.npz --out DIR``: convert a saved state to VTK files.

Writes ``DIR/rod.vtu`` (centerline with the fields of :mod:`derod.output.rod_vtk`),
``DIR/tube.vtu`` and, when the state's scene has a ``[lancret]`` section, ``DIR/closed_form.vtu``
(the closed-form centerline rebuilt from that scene).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from derod.cli.arguments import positive_float
from derod.errors import DerodError
from derod.model.lancret import LancretHelix
from derod.output.files import prepare_output_dir
from derod.output.rod_vtk import write_vtk
from derod.output.state import read_state
from derod.scene import scene_from_dict
from derod.scene.setup import closed_form


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("state", type=Path, metavar="STATE.npz", help="a state file written by derod")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--force", action="store_true",
                   help="allow writing into a non-empty output directory")
    p.add_argument("--tube-radius", type=positive_float, metavar="R",
                   help="radius of tube.vtu (default: the scene's output.tube_radius, else its "
                        "rod.radius)")


def _scene_radius(scene: dict) -> float | None:
    """The tube radius a saved scene asks for (None: the default section radius)."""
    out = (scene.get("output") or {}).get("tube_radius")
    return out if out is not None else (scene.get("rod") or {}).get("radius")


def state_closed_form(path: Path, scene_dict: dict, n_edges: int) -> LancretHelix | None:
    """The closed form of a state's scene (None without ``[lancret]``); DerodError naming the
    state file if the saved scene is no longer valid."""
    if not scene_dict or "lancret" not in scene_dict:
        return None
    try:
        scene = scene_from_dict(scene_dict, source=f"<scene of {path}>")
        helix = closed_form(scene)
    except DerodError as exc:
        msg = str(exc).replace("\n", "; ")
        raise DerodError(f"state file '{path}': its scene cannot be rebuilt: {msg}") from None
    if scene.rod.edges != n_edges:
        raise DerodError(f"state file '{path}': the rod has {n_edges} edges but its scene "
                         f"{scene.rod.edges}")
    return helix


def run(args: argparse.Namespace) -> int:
    state = read_state(args.state)  # validated (finite, sizes) before anything is written
    rod, scene_dict = state.rod, state.scene
    helix = state_closed_form(args.state, scene_dict, rod.n_edges)
    out = prepare_output_dir(args.out, force=args.force, inputs=(args.state,))
    radius = args.tube_radius if args.tube_radius is not None else _scene_radius(scene_dict)
    written = write_vtk(rod, out, helix, state.boundary, tube_radius=radius)
    print(f"wrote {', '.join(p.name for p in written)} to {out}/")
    return 0
