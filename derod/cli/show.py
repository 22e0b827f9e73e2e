"""``derod show STATE.npz --png FILE``: a PNG of a saved rod, coloured by a point field.

The rod is drawn as a shaded tube (`render_tube_png`, matplotlib Agg) coloured
by one scalar point field of `rod_fields` (``--field``, default ``B``), with the
closed-form centerline drawn over it as a thin black line when the state's scene has a
``[lancret]`` section. A state whose run did not converge is labelled so in the title.
"""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path

import numpy as np

from derod.cli.export import state_closed_form
from derod.errors import DerodError
from derod.output.figures import render_tube_png
from derod.output.report import rod_fields
from derod.output.state import read_state

DEFAULT_FIELD = "B"
DPI = 110
_INV_LENGTH = "1/length, scaled units"
#: units of the known point fields (for the colour-bar label)
UNITS = {
    "s": "arclength, scaled units",
    "curvature": _INV_LENGTH,
    "torsion": _INV_LENGTH,
    "twist": _INV_LENGTH,
    "B": "bending stiffness, scaled units",
    "C": "twisting stiffness, scaled units",
    "centerline_error": "|x - X(s)|, length, scaled units",
}
for _q in ("curvature", "torsion", "twist"):
    UNITS[f"{_q}_closed_form"] = _INV_LENGTH
    UNITS[f"{_q}_error"] = f"discrete - closed form, {_INV_LENGTH}"


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("state", type=Path, metavar="STATE.npz", help="a state file written by derod")
    p.add_argument("--png", type=Path, required=True, metavar="FILE",
                   help="the PNG file to write (its directory must exist)")
    p.add_argument("--field", default=DEFAULT_FIELD, metavar="NAME",
                   help="point field to colour by (default B): s, curvature, torsion, twist, B, "
                        "C and, with a closed form, *_closed_form, *_error, centerline_error")
    p.add_argument("--cmap", default="viridis", help="matplotlib colormap (default viridis)")


def _check_cmap(name: str) -> None:
    from matplotlib import colormaps

    if name not in colormaps:
        close = difflib.get_close_matches(name, list(colormaps), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise DerodError(f"unknown colormap {name!r}{hint}; e.g. viridis, plasma, coolwarm")


def run(args: argparse.Namespace) -> int:
    png = args.png
    if png.suffix.lower() != ".png":
        raise DerodError(f"--png must name a .png file, got '{png}'")
    if not png.parent.is_dir():
        raise DerodError(f"--png: directory '{png.parent}' does not exist")
    _check_cmap(args.cmap)
    state = read_state(args.state)  # validated: finite, every array of the right size
    rod, scene_dict = state.rod, state.scene
    helix = state_closed_form(args.state, scene_dict, rod.n_edges)
    pd, _ = rod_fields(rod, helix)
    scalar = {k: np.asarray(v) for k, v in pd.items() if np.ndim(v) == 1}
    if args.field not in scalar:
        raise DerodError(f"unknown field {args.field!r} for this state; valid fields: "
                         f"{', '.join(scalar)}")
    overlay = None
    if helix is not None:
        overlay = helix.centerline(np.linspace(0.0, helix.length, max(4 * rod.n_edges, 400) + 1))
    d1, _ = rod.material_frame()
    status = state.status
    title = str(scene_dict.get("title") or args.state.name)
    lines = [title, f"{rod.n_edges} edges, coloured by {args.field}; x, y, z in scaled units"]
    if helix is not None:
        lines[1] += "; black line: closed form"
    if status and status != "converged":
        lines.append(f"run status: {status.upper()} (not a converged equilibrium)")
    label = f"{args.field} ({UNITS[args.field]})" if args.field in UNITS else args.field
    render_tube_png(png, rod.nodes, d1, scalar[args.field], label, title="\n".join(lines),
                    cmap=args.cmap, overlay=overlay, dpi=DPI)
    print(f"wrote {png}")
    return 0
