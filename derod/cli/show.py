"""``derod show STATE.npz --png FILE``: a PNG of a saved rod, coloured by a point field.

The rod is drawn as a shaded tube (:func:`derod.output.rod_plot.plot_rod`, matplotlib Agg)
coloured by one field (``--field``, default ``B``; cell fields and vector magnitudes too), with the
closed-form centerline drawn over it as a thin black line when the state's scene has a
``[lancret]`` section. A state whose run did not converge is labelled so in the title.
"""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path

from derod.cli.export import state_closed_form
from derod.errors import DerodError
from derod.output.figures import save_figure
from derod.output.rod_plot import plot_rod
from derod.output.state import read_state
from derod.solvers.result import CONVERGED

DEFAULT_FIELD = "B"
DPI = 110


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("state", type=Path, metavar="STATE.npz", help="a state file written by derod")
    p.add_argument("--png", type=Path, required=True, metavar="FILE",
                   help="the PNG file to write (its directory must exist)")
    p.add_argument("--field", default=DEFAULT_FIELD, metavar="NAME",
                   help="field to colour by (default B): s, curvature, torsion, twist, B, C, "
                        "strain, edge_length, force, moment (magnitudes), d1_x … d2_z and, "
                        "with a closed form, *_closed_form, *_error, centerline_error")
    p.add_argument("--cmap", default="viridis", help="matplotlib colormap (default viridis)")
    p.add_argument("--dpi", type=int, default=DPI, help=f"resolution (default {DPI})")
    p.add_argument("--size", type=float, nargs=2, default=(8.0, 6.0), metavar=("W", "H"),
                   help="figure size in inches (default 8 6)")
    p.add_argument("--view", type=float, nargs=2, default=(20.0, -60.0),
                   metavar=("ELEV", "AZIM"), help="view angles in degrees (default 20 -60)")


def _check_cmap(name: str) -> None:
    from matplotlib import colormaps

    if name not in colormaps:
        close = difflib.get_close_matches(name, list(colormaps), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise DerodError(f"unknown colormap {name!r}{hint}; e.g. viridis, plasma, coolwarm")


def run(args: argparse.Namespace) -> int:
    png = args.png
    if args.dpi < 10 or args.dpi > 2000:
        raise DerodError(f"--dpi must be between 10 and 2000, got {args.dpi}")
    if not all(0.5 <= v <= 100 for v in args.size):
        raise DerodError(f"--size must be between 0.5 and 100 inches, got {args.size}")
    if png.suffix.lower() != ".png":
        raise DerodError(f"--png must name a .png file, got '{png}'")
    if not png.parent.is_dir():
        raise DerodError(f"--png: directory '{png.parent}' does not exist")
    _check_cmap(args.cmap)
    state = read_state(args.state)  # validated: finite, every array of the right size
    rod, scene_dict = state.rod, state.scene
    helix = state_closed_form(args.state, scene_dict, rod.n_edges)
    status = state.status
    title = str(scene_dict.get("title") or args.state.name)
    lines = [title, f"{rod.n_edges} edges, coloured by {args.field}; x, y, z in scaled units"]
    if helix is not None:
        lines[1] += "; black line: closed form"
    if status and status != CONVERGED:
        lines.append(f"run status: {status.upper()} (not a converged equilibrium)")
    fig = plot_rod(rod, args.field, helix, state.boundary, title="\n".join(lines),
                   cmap=args.cmap, view=tuple(args.view), size=tuple(args.size), dpi=args.dpi)
    save_figure(fig, png, dpi=args.dpi, bbox_inches="tight")
    print(f"wrote {png}")
    return 0
